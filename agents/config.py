"""The training configuration: what one training run is, saved as its ``config.yml``.

``agents.train``'s command line and ``agents.sweep``'s trials both build a
:class:`TrainConfig`; training writes it, resolved and with the run's outcome, as
``config.yml`` beside the model, and :mod:`agents.models` reads it back from there (nothing
else parses the file). :data:`ALGORITHMS` is the one table of the algorithms a run may use.

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` keyed by env id; an override sets
one entry, a dotted key (``env_kwargs.residual_scale``) a nested one. A ``config.yml``::

    algo: ppo
    env_id: exo_env/BowdenForceResidual-v0
    seed: 1
    hyperparams: {n_envs: 16, n_timesteps: 3000000, ..., env_kwargs: {...}}
    eval_freq: 20000          # environment steps between validation evaluations
    eval_episodes: 8          # validation episodes per evaluation
    checkpoint_freq: 50000    # environment steps between checkpoints
    command: python -m agents.train ...
    train_seeds: ...          # the seed scheme in words (written for the reader, not read)
    eval_seeds: ...
    versions: {exo_env: ..., stable_baselines3: ..., torch: ..., ...}
    resumed_with: [...]       # the commands that continued the run, if any
    wall_time_s: 297.8        # once trained
    timesteps: 3002368
    interrupted: {signal: SIGINT, checkpoint: ...}   # while stopped by a signal
    deployment: {residual_error_floor: 3.0, ...}     # set after training, if any

``deployment`` holds keywords set after training that the agent runs with wherever it is
deployed (:data:`exo_env.options.DEPLOYMENT_KEYWORDS`: the residual supervisor, chosen on
validation conditions by ``python -m agents.supervise``); training keeps
``hyperparams.env_kwargs``, and the agent's environment is both
(:attr:`TrainConfig.agent_env_kwargs`).

Files written before ``eval_freq``, ``eval_episodes`` and ``checkpoint_freq`` were recorded
load with the defaults; ``seed`` and ``hyperparams`` default to 0 and none.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from exo_env.options import AGENT_KEYWORDS, DEPLOYMENT_KEYWORDS, did_you_mean
from exo_env.seeds import TRAIN_SEED_STRIDE, VALIDATION_SEED

#: The algorithms a run may use: name in configs and on the command line -> stable-baselines3
#: class name.
ALGORITHMS = {"ppo": "PPO", "sac": "SAC", "td3": "TD3"}
HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams"
#: Training seeds are below this (their environments' seeds stay below the validation block).
SEED_LIMIT = VALIDATION_SEED // TRAIN_SEED_STRIDE
#: Keys of ``config.yml`` derived from the others (written, never read back).
DERIVED_KEYS = ("train_seeds", "eval_seeds")


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e-4`` and ``5E3`` are numbers (PyYAML
    follows YAML 1.1, which reads them as strings)."""


Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def load_yaml(text: Any) -> Any:
    """``text`` (a string or a file) parsed as YAML with :class:`Yaml12Loader`."""
    return yaml.load(text, Loader=Yaml12Loader)  # noqa: S506 - a SafeLoader subclass


class ConfigError(ValueError):
    """A training configuration that cannot be used (the message says what and why)."""


#: The allowed ranges (inclusive; ``None``: no upper bound) of a config's integer settings, by
#: ``config.yml`` key (``hyperparams.KEY`` for a hyperparameter). Training also keeps the seed
#: below :data:`SEED_LIMIT` and ``n_envs`` at most ``TRAIN_SEED_STRIDE`` (a run's environments
#: are seeded within its block of seeds); a model trained otherwise can still be evaluated.
LIMITS: dict[str, tuple[int, int | None]] = {
    "seed": (0, None),
    "hyperparams.n_envs": (1, None),
    "hyperparams.n_timesteps": (1, None),
    "eval_freq": (1, None),
    "eval_episodes": (1, None),
    "checkpoint_freq": (1, None),
}


def out_of_range(name: str, value: Any, low: int, high: int | None) -> str | None:
    """Why ``value`` is not an integer in ``[low, high]`` (``None``: it is), naming ``name``."""
    if isinstance(value, int) and not isinstance(value, bool):
        if low <= value and (high is None or value <= high):
            return None
    allowed = f"in [{low}, {high}]" if high is not None else f"of at least {low}"
    return f"{name} must be an integer {allowed}, got {value!r}"


def hyperparams_entry(
    algo: str, env_id: str, path: Path | None = None
) -> tuple[dict[str, Any], str]:
    """The entry of ``env_id`` in the hyperparameter file ``path`` (default the shipped
    ``{algo}.yml``; one's own in the same format, keyed by env id) and how messages name it;
    :class:`ConfigError` naming the file if it is missing, not YAML or has no such entry."""
    if path is None:
        path = HYPERPARAMS / f"{algo}.yml"
    name = repr(str(path))
    if not path.is_file():
        raise ConfigError(f"hyperparameter file {name} does not exist")
    try:
        table = load_yaml(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        problem = " ".join(str(err).split())
        raise ConfigError(f"hyperparameter file {name} is not valid YAML: {problem}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"hyperparameter file {name} must map environment ids to entries")
    if env_id not in table:
        entries = [str(k) for k in table]
        raise ConfigError(
            f"{name} has no entry for env id {env_id!r}{did_you_mean(env_id, entries)}; "
            f"entries: {sorted(entries)}"
        )
    entry = table[env_id]
    if not isinstance(entry, dict):
        raise ConfigError(f"{name}: the entry of {env_id!r} must be a mapping, got {entry!r}")
    return dict(entry), f"{name} ({env_id})"


def load_hyperparams(
    algo: str,
    env_id: str,
    overrides: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
    path: Path | None = None,
) -> dict[str, Any]:
    """The entry of ``env_id`` in ``{algo}.yml`` (or in the file ``path``) with ``overrides``
    applied in order."""
    config, _ = hyperparams_entry(algo, env_id, path)
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    for key, value in items:
        set_dotted(config, key, value)
    return config


#: Hyperparameters that training consumes itself (the others are keywords of the algorithm's
#: constructor), with the algorithms each applies to.
PROJECT_KEYS: dict[str, tuple[str, ...]] = {
    "n_envs": tuple(ALGORITHMS),
    "n_timesteps": tuple(ALGORITHMS),
    "policy": tuple(ALGORITHMS),
    "normalize": tuple(ALGORITHMS),
    "zero_init_actor": tuple(ALGORITHMS),
    "env_kwargs": tuple(ALGORITHMS),
    "action_noise_std": ("td3",),
    "critic_warmup": ("sac", "td3"),
}
#: Keywords of the algorithms' constructors that training sets itself, with what sets them.
SET_BY_TRAINING = {
    "env": "the run's environments (--env and env_kwargs)",
    "seed": "the run's seed (--seed)",
    "device": "training (the CPU)",
    "verbose": "training",
    "tensorboard_log": "training (the run folder's tensorboard/)",
    "_init_setup_model": "training",
    "action_noise": "action_noise_std (td3)",
}
#: Keywords of a policy's constructor that the algorithm sets, with what sets them.
SET_BY_ALGORITHM = {
    "observation_space": "the environment",
    "action_space": "the environment",
    "lr_schedule": "learning_rate",
    "use_sde": "the algorithm's use_sde",
}
#: Hyperparameters whose entries are checked too: the environment's keywords and the policy's.
NESTED_KEYS = ("env_kwargs", "policy_kwargs")


def _parameters(function: Any) -> list[str]:
    import inspect

    return [
        name
        for name, p in inspect.signature(function).parameters.items()
        if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]


def hyperparameter_names(algo: str) -> list[str]:
    """The hyperparameters a run of ``algo`` takes: the project's (:data:`PROJECT_KEYS`) and
    the keywords of the stable-baselines3 class that training does not set itself."""
    from agents.models import algorithm_class

    own = [k for k, algos in PROJECT_KEYS.items() if algo in algos]
    sb3 = [k for k in _parameters(algorithm_class(algo).__init__) if k not in SET_BY_TRAINING]
    return sorted({*own, *sb3})


def policy_names(algo: str) -> list[str]:
    """The policies of ``algo`` (the ``policy`` hyperparameter)."""
    from agents.models import algorithm_class

    return list(algorithm_class(algo).policy_aliases)


def policy_keyword_names(algo: str, policy: str) -> list[str]:
    """The entries ``policy_kwargs`` may have for ``policy`` of ``algo``: the keywords of the
    policy's constructor that the algorithm does not set."""
    from agents.models import algorithm_class

    cls = algorithm_class(algo).policy_aliases[policy]
    return [k for k in _parameters(cls.__init__) if k not in SET_BY_ALGORITHM]


def check_env_id(env_id: str, source: str = "env_id") -> None:
    """:class:`ConfigError` unless ``env_id`` is an environment training can run (batched)."""
    from exo_env.vector import ENV_CLASSES

    if env_id not in ENV_CLASSES:
        hint = did_you_mean(str(env_id), list(ENV_CLASSES))
        raise ConfigError(
            f"{source}: unknown environment id {env_id!r}{hint}; allowed: {', '.join(ENV_CLASSES)}"
        )


def check_key(algo: str, env_id: str, key: str, source: str, policy: Any = "MlpPolicy") -> None:
    """:class:`ConfigError` unless the (dotted) hyperparameter ``key`` is one a run of ``algo``
    on ``env_id`` takes: see :func:`hyperparameter_names`; ``env_kwargs.NAME`` a keyword of the
    environment (``exo_env.env_specs()``), ``policy_kwargs.NAME`` one of ``policy``'s. The
    message starts with ``source`` (where the key was written), names the key, suggests the
    closest valid name and lists the allowed ones."""
    from exo_env import env_specs
    from exo_env.vector import ENV_CLASSES

    if not isinstance(key, str):
        raise ConfigError(f"{source}: hyperparameter names must be strings, got {key!r}")
    head, _, rest = key.partition(".")
    if head in SET_BY_TRAINING:
        raise ConfigError(
            f"{source}: {head} is not a hyperparameter: it is set by {SET_BY_TRAINING[head]}"
        )
    if head in PROJECT_KEYS and algo not in PROJECT_KEYS[head]:
        raise ConfigError(
            f"{source}: {head} applies to {', '.join(PROJECT_KEYS[head])} only, not to {algo}"
        )
    allowed = hyperparameter_names(algo)
    if head not in allowed:
        raise ConfigError(
            f"{source}: unknown hyperparameter {head!r} for {algo}{did_you_mean(head, allowed)}; "
            f"allowed: {', '.join(allowed)}"
        )
    if not rest or head not in NESTED_KEYS:
        return
    name = rest.split(".")[0]
    if head == "env_kwargs":
        check_env_id(env_id, source)
        names = list(ENV_CLASSES[env_id].default_keywords())
        if name in names:
            return
        groups = {s["name"]: s["group"] for s in env_specs()}
        if name in groups:
            raise ConfigError(
                f"{source}: {key}: {name!r} is a keyword of the {groups[name]} environments, "
                f"not of {env_id}; its keywords: {', '.join(names)}"
            )
        owner = env_id
    else:
        if policy not in policy_names(algo):
            return  # the policy itself is refused by check_hyperparams
        names = policy_keyword_names(algo, policy)
        if name in names:
            return
        if name in SET_BY_ALGORITHM:
            raise ConfigError(f"{source}: {key} is set by {SET_BY_ALGORITHM[name]}")
        owner = f"{algo}'s {policy}"
    raise ConfigError(
        f"{source}: {key}: {owner} has no keyword {name!r}{did_you_mean(name, names)}; "
        f"its keywords: {', '.join(names)}"
    )


def check_environment(env_id: str, env_kwargs: Mapping[str, Any], source: str) -> None:
    """:class:`ConfigError` (starting with ``source``) if the environment ``env_id`` refuses
    ``env_kwargs``: one is built, as training builds its own, and closed."""
    from exo_env.sb3 import RustVecEnv

    check_env_id(env_id, source)
    try:
        RustVecEnv(env_id, num_envs=1, **env_kwargs).close()
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{source}: env_kwargs: {err}") from None


def hyperparameter_keys(key: str, value: Any) -> list[str]:
    """``key`` and, for a mapping of :data:`NESTED_KEYS`, the dotted keys of its entries."""
    if key in NESTED_KEYS and isinstance(value, Mapping):
        return [key, *(f"{key}.{k}" if isinstance(k, str) else k for k in value)]
    return [key]


def check_hyperparams(
    algo: str,
    env_id: str,
    hyperparams: Mapping[str, Any],
    source: str = "hyperparams",
    keys: Iterable[tuple[str, Any]] | None = None,
) -> None:
    """:class:`ConfigError` for the first key of ``hyperparams`` (or of the ``(key, value)``
    pairs ``keys`` set in it) that a run of ``algo`` on ``env_id`` does not take, and for a
    ``policy`` that is not one of ``algo``'s (see :func:`check_key`). Runs before anything is
    created: a misspelt key never reaches the algorithm's constructor."""
    policy = hyperparams.get("policy", "MlpPolicy")
    pairs = hyperparams.items() if keys is None else keys
    for key, value in pairs:
        for dotted in hyperparameter_keys(key, value):
            check_key(algo, env_id, dotted, source, policy)
    for name in ("env_kwargs", "policy_kwargs"):
        value = hyperparams.get(name)
        if value is not None and not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {name} must be a mapping, got {value!r}")
    if "policy" in hyperparams and policy not in policy_names(algo):
        raise ConfigError(
            f"{source}: unknown policy {policy!r} for {algo}"
            f"{did_you_mean(str(policy), policy_names(algo))}; allowed: "
            f"{', '.join(policy_names(algo))}"
        )


def set_dotted(config: dict[str, Any], key: str, value: Any) -> None:
    """Sets ``config[key]``; a dotted key (``env_kwargs.residual_scale``) sets a nested entry."""
    *parents, last = key.split(".")
    node = config
    for name in parents:
        child = node.get(name)
        if child is None:
            child = node[name] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"cannot set {key}: {name!r} is not a mapping")
        node = child
    node[last] = value


def normalize_flags(value: Any) -> tuple[bool, bool]:
    """``(norm_obs, norm_reward)`` of the ``normalize`` setting: ``false`` (neither), ``true``
    (both), ``"reward"`` (returns only: the policy then needs no statistics at inference) or
    ``"obs"``."""
    table = {
        False: (False, False),
        True: (True, True),
        "reward": (False, True),
        "obs": (True, False),
    }
    if value is None:
        return False, False
    if value not in table or isinstance(value, int) and not isinstance(value, bool):
        raise ConfigError(f"normalize must be false, true, 'reward' or 'obs', got {value!r}")
    return table[value]


@dataclass
class TrainConfig:
    """One training run (see the module docstring for its file).

    Attributes:
        algo: a key of :data:`ALGORITHMS`.
        env_id: the environment trained on.
        seed: the run's seed; training environment ``i`` starts from
            ``seed · TRAIN_SEED_STRIDE + i``.
        hyperparams: the resolved hyperparameters (``n_envs``, ``n_timesteps``, ``policy``,
            ``normalize``, ``zero_init_actor``, ``env_kwargs``, ... and the algorithm's own).
        eval_freq, eval_episodes: validation evaluation every ``eval_freq`` environment steps
            on ``eval_episodes`` episodes (model selection; seeds from ``VALIDATION_SEED``).
        checkpoint_freq: environment steps between checkpoints.
        command: how the run was started.
        versions, resumed_with, wall_time_s, timesteps, interrupted: the run's record, filled
            in by training.
        deployment: keywords of :data:`exo_env.options.DEPLOYMENT_KEYWORDS` set after
            training (``agents.supervise``), with which the agent is deployed.
    """

    algo: str
    env_id: str
    seed: int = 0
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 20_000
    eval_episodes: int = 8
    checkpoint_freq: int = 50_000
    command: str = ""
    versions: dict[str, str] = field(default_factory=dict)
    resumed_with: list[str] = field(default_factory=list)
    wall_time_s: float | None = None
    timesteps: int | None = None
    interrupted: dict[str, str] | None = None
    deployment: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """:class:`ConfigError` naming the first field whose value cannot be used, with what
        is allowed."""
        if not isinstance(self.algo, str) or self.algo not in ALGORITHMS:
            raise ConfigError(f"unknown algo {self.algo!r}; allowed: {', '.join(ALGORITHMS)}")
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ConfigError(f"env_id must be an environment id, got {self.env_id!r}")
        if not isinstance(self.hyperparams, dict):
            raise ConfigError(f"hyperparams must be a mapping, got {self.hyperparams!r}")
        for key, (low, high) in LIMITS.items():
            if key.startswith("hyperparams."):
                name = key.removeprefix("hyperparams.")
                if name not in self.hyperparams:
                    continue
                value = self.hyperparams[name]
            else:
                value = getattr(self, key)
            problem = out_of_range(key, value, low, high)
            if problem:
                raise ConfigError(problem)
        env_kwargs = self.hyperparams.get("env_kwargs")
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise ConfigError(f"hyperparams.env_kwargs must be a mapping, got {env_kwargs!r}")
        normalize_flags(self.hyperparams.get("normalize"))
        from agents.ranges import check_ranges
        from agents.schedules import check_schedules

        check_schedules(self.algo, self.hyperparams)
        check_ranges(self.algo, self.hyperparams)
        if not isinstance(self.deployment, dict):
            raise ConfigError(f"deployment must be a mapping, got {self.deployment!r}")
        for key in self.deployment:
            if key not in DEPLOYMENT_KEYWORDS:
                allowed = f"allowed: {', '.join(DEPLOYMENT_KEYWORDS)}"
                if key in AGENT_KEYWORDS:
                    raise ConfigError(
                        f"deployment: {key!r} changes what the agent learned and can only be "
                        f"set for training (hyperparams.env_kwargs); {allowed}"
                    )
                hint = did_you_mean(str(key), DEPLOYMENT_KEYWORDS)
                raise ConfigError(
                    f"deployment: {key!r} is not a deployment keyword{hint}; {allowed}"
                )
            if key in self.env_kwargs:
                raise ConfigError(
                    f"deployment: {key} is also a training keyword (hyperparams.env_kwargs.{key}); "
                    "set it in one place"
                )
        if self.deployment:
            # The core install's environment classes (no stable-baselines3 needed to load).
            from exo_env.vector import ENV_CLASSES

            if self.env_id not in ENV_CLASSES:
                raise ConfigError(
                    f"deployment: {self.env_id!r} is not an exo-env environment "
                    f"({', '.join(sorted(ENV_CLASSES))}): it has no deployment keywords"
                )
            try:
                ENV_CLASSES[self.env_id](**self.agent_env_kwargs).close()
            except (TypeError, ValueError) as err:
                raise ConfigError(f"deployment: {err}") from None
        for name, kind in (("command", str), ("versions", dict), ("resumed_with", list)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(
                    f"{name} must be a {'string' if kind is str else kind.__name__}, "
                    f"got {getattr(self, name)!r}"
                )

    @classmethod
    def resolve(
        cls,
        algo: str,
        env_id: str,
        seed: int = 0,
        overrides: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
        *,
        timesteps: int | None = None,
        n_envs: int | None = None,
        hyperparams_file: Path | None = None,
        overrides_source: str = "override",
        **settings: Any,
    ) -> TrainConfig:
        """A new run: the hyperparameters of ``algo`` for ``env_id`` (from ``hyperparams_file``,
        by default the shipped ``{algo}.yml``) with ``overrides`` (key -> value, dotted keys for
        nested entries), ``timesteps`` and ``n_envs`` setting ``n_timesteps`` and ``n_envs``;
        ``settings`` are the other fields (``eval_freq``, ...). The file's entry and the
        overrides are checked key by key (:func:`check_hyperparams`), a bad key named with the
        file or with ``overrides_source`` (``--set`` on the command line)."""
        if algo not in ALGORITHMS:
            raise ConfigError(f"unknown algo {algo!r}; allowed: {', '.join(ALGORITHMS)}")
        check_env_id(env_id)
        hyperparams, source = hyperparams_entry(algo, env_id, hyperparams_file)
        check_hyperparams(algo, env_id, hyperparams, source)
        items = list(overrides.items() if isinstance(overrides, Mapping) else overrides)
        for key, value in items:
            set_dotted(hyperparams, key, value)
        check_hyperparams(algo, env_id, hyperparams, overrides_source, items)
        if timesteps is not None:
            hyperparams["n_timesteps"] = timesteps
        if n_envs is not None:
            hyperparams["n_envs"] = n_envs
        return cls(algo=algo, env_id=env_id, seed=seed, hyperparams=hyperparams, **settings)

    @property
    def n_envs(self) -> int:
        return int(self.hyperparams["n_envs"])

    @property
    def total_timesteps(self) -> int:
        return int(self.hyperparams["n_timesteps"])

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keywords of the environment the run trains on."""
        return dict(self.hyperparams.get("env_kwargs") or {})

    @property
    def agent_env_kwargs(self) -> dict[str, Any]:
        """Keywords of the environment the agent acts in: the training ones and the
        deployment ones."""
        return {**self.env_kwargs, **self.deployment}

    @property
    def normalize(self) -> tuple[bool, bool]:
        """``(norm_obs, norm_reward)``: whether ``VecNormalize`` normalises observations (the
        model then needs its statistics at inference) and returns."""
        return normalize_flags(self.hyperparams.get("normalize"))

    def to_dict(self) -> dict[str, Any]:
        """The ``config.yml`` mapping, in its key order."""
        out: dict[str, Any] = {
            "algo": self.algo,
            "env_id": self.env_id,
            "seed": self.seed,
            "hyperparams": self.hyperparams,
            "eval_freq": self.eval_freq,
            "eval_episodes": self.eval_episodes,
            "checkpoint_freq": self.checkpoint_freq,
            "command": self.command,
            "train_seeds": f"env i starts from seed {self.seed * TRAIN_SEED_STRIDE} + i",
            "eval_seeds": f"held-out: env i starts from seed {VALIDATION_SEED} + i",
            "versions": self.versions,
        }
        if self.resumed_with:
            out["resumed_with"] = self.resumed_with
        for key in ("wall_time_s", "timesteps", "interrupted"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.deployment:
            out["deployment"] = self.deployment
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "config") -> TrainConfig:
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(allowed) - set(DERIVED_KEYS))
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {unknown}; allowed: {', '.join(allowed)}")
        missing = [k for k in ("algo", "env_id") if k not in data]
        if missing:
            raise ConfigError(f"{source} is not a training config: missing key(s) {missing}")
        values = {k: v for k, v in data.items() if k in allowed}
        hyperparams = values.get("hyperparams")
        if hyperparams is None:
            values["hyperparams"] = {}
        elif isinstance(hyperparams, dict):
            values["hyperparams"] = dict(hyperparams)
        try:
            return cls(**values)
        except ConfigError as err:
            raise ConfigError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        """The config saved in ``path`` (a ``config.yml``)."""
        source = repr(str(path))
        try:
            data = load_yaml(path.read_text())
        except yaml.YAMLError as err:
            raise ConfigError(f"{source} is not a training config: {err}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{source} is not a training config: not a mapping")
        return cls.from_dict(data, source)

    def save(self, path: Path) -> None:
        """Writes the config to ``path`` atomically (complete or absent, never truncated)."""
        from agents.checkpoints import atomic_write

        text = self.to_yaml()
        atomic_write(path, lambda p: p.write_text(text))
