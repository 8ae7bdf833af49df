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


def load_hyperparams(
    algo: str, env_id: str, overrides: Mapping[str, Any] | Iterable[tuple[str, Any]] = ()
) -> dict[str, Any]:
    """The entry of ``env_id`` in ``{algo}.yml`` with ``overrides`` applied in order."""
    path = HYPERPARAMS / f"{algo}.yml"
    with path.open() as f:
        table = load_yaml(f)
    if env_id not in table:
        raise ConfigError(f"{path} has no entry for env id {env_id!r}; entries: {sorted(table)}")
    config = dict(table[env_id])
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    for key, value in items:
        set_dotted(config, key, value)
    return config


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
        **settings: Any,
    ) -> TrainConfig:
        """A new run: the hyperparameters of ``algo`` for ``env_id`` with ``overrides``
        (key -> value, dotted keys for nested entries), ``timesteps`` and ``n_envs`` setting
        ``n_timesteps`` and ``n_envs``; ``settings`` are the other fields (``eval_freq``, ...)."""
        if algo not in ALGORITHMS:
            raise ConfigError(f"unknown algo {algo!r}; allowed: {', '.join(ALGORITHMS)}")
        hyperparams = load_hyperparams(algo, env_id, overrides)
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
