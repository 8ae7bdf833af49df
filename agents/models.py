"""Trained models on disk: the files of a run or of a shipped agent, and loading them.

A model is a ``.zip`` saved by ``agents.train`` (``model.zip``, ``best_model.zip`` or a
checkpoint) with the run's ``config.yml`` beside it (a :class:`agents.config.TrainConfig`:
algorithm, environment and its keywords) and, for a model trained on normalised observations,
``vecnormalize.pkl``. The shipped agents are such folders in ``agents/pretrained/``.

This module is the only one that knows that layout and the pretrained folder: ``exo-bench``
(``exo_bench.policies``) and ``agents.evaluate`` load models through :func:`load_model` and
:func:`pretrained`, never the reverse (nothing here imports the benchmark). stable-baselines3
(and torch) is imported when a model is loaded, not before.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.config import ALGORITHMS, ConfigError, TrainConfig
from exo_env.options import AGENT_KEYWORDS, did_you_mean, env_id_of, keyword_value, keywords_of

#: The shipped agents, one folder each.
PRETRAINED = Path(__file__).resolve().parent / "pretrained"
#: The files of a run's folder (and of a shipped agent's): the final model, the run's config
#: and, for a run on normalised observations or returns, the normaliser's statistics.
MODEL_FILE = "model.zip"
CONFIG_FILE = "config.yml"
NORMALIZER_FILE = "vecnormalize.pkl"


class ModelError(ValueError):
    """A missing, corrupt or incompatible model file (the message names the file and why)."""


def algorithm_class(algo: str) -> Any:
    """The stable-baselines3 class of ``algo`` (a key of :data:`agents.config.ALGORITHMS`)."""
    import stable_baselines3

    return getattr(stable_baselines3, ALGORITHMS[algo])


def saved_algorithm(path: Path) -> str | None:
    """The algorithm (a key of :data:`agents.config.ALGORITHMS`) whose policy class the SB3
    file ``path`` was saved with; ``None`` where the file does not tell (not an SB3 file, or
    another algorithm's)."""
    import json
    import zipfile

    from stable_baselines3.common.save_util import json_to_data

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        policy = json_to_data(json.dumps({"policy_class": data["policy_class"]}))["policy_class"]
    except Exception:  # a truncated or foreign file: loading it says why
        return None
    if not isinstance(policy, type):
        return None
    for algo in ALGORITHMS:
        aliases = algorithm_class(algo).policy_aliases.values()
        if any(issubclass(policy, alias) for alias in aliases):
            return algo
    return None


def check_algorithm(path: Path, algo: str, config: str, what: str = "model") -> None:
    """:class:`ModelError` if the SB3 file ``path`` (a ``what``) holds a model of an algorithm
    other than ``algo``, what ``config`` (the config file that goes with it) says."""
    saved = saved_algorithm(path)
    if saved is not None and saved != algo:
        raise ModelError(
            f"{what} {str(path)!r} was saved by {ALGORITHMS[saved]}, but {config} says algo: "
            f"{algo}: the {what}'s algorithm ({ALGORITHMS[saved]}) differs from the config's "
            f"({ALGORITHMS[algo]})"
        )


def require_training_extra(what: str) -> None:
    """:class:`ModelError` naming the extra to install when torch or stable-baselines3 is
    missing (the core install runs the environments and the classical policies only)."""
    import importlib.util

    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if missing:
        raise ModelError(
            f"{what} needs {' and '.join(missing)}, which the core install leaves out: install "
            "the `train` extra (pip install '.[train]' in the repository, or "
            "'exo_env-<version>.whl[train]' for a wheel)"
        )


@dataclass
class Model:
    """A model loaded from disk, ready to act.

    Attributes:
        path: its ``.zip``.
        config: the run's configuration (``config.yml`` beside it).
        predictor: the object whose ``predict`` gives the actions (SB3's, with the saved
            observation normalisation where the run used it).
    """

    path: Path
    config: TrainConfig
    predictor: Any

    @property
    def algo(self) -> str:
        return self.config.algo

    @property
    def env_id(self) -> str:
        return self.config.env_id

    @property
    def env_kwargs(self) -> Mapping[str, Any]:
        """The keywords of the environment the agent acts in: its training keywords and its
        deployment ones (``config.yml``'s ``deployment``)."""
        return self.config.agent_env_kwargs

    @property
    def kind(self) -> str:
        """``"residual RL"`` (acting on a residual environment) or ``"pure RL"``."""
        return "residual RL" if "Residual" in self.config.env_id else "pure RL"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """The agent's action, as SB3's ``predict`` (deterministic by default)."""
        return self.predictor.predict(observation, state, episode_start, deterministic)

    def agent_keywords(self) -> dict[str, Any]:
        """The training values of the keywords that fix what the agent observes and what its
        action does (:data:`exo_env.options.AGENT_KEYWORDS`), defaults filled in."""
        from exo_env.vector import ENV_CLASSES

        if self.env_id not in ENV_CLASSES:
            raise ModelError(
                f"{str(self.path)!r} was trained on {self.env_id!r}, not an exo-env environment "
                f"({', '.join(sorted(ENV_CLASSES))})"
            )
        keywords = ENV_CLASSES[self.env_id].default_keywords()
        keywords.update(self.env_kwargs)
        return {k: keywords[k] for k in AGENT_KEYWORDS if k in keywords}

    def check_env(self, env: Any) -> None:
        """:class:`ModelError` naming the first keyword of ``env`` (a BowdenForce environment,
        a vector of them or an SB3 VecEnv) whose value differs from the agent's training value,
        with both values; also for an environment of another id."""
        env_id = env_id_of(env)
        if env_id is not None and env_id != self.env_id:
            raise ModelError(
                f"{self.path.parent.name!r} was trained on {self.env_id!r}, not on {env_id!r}"
            )
        here = _keywords(env)
        for key, trained in self.agent_keywords().items():
            if key in here and keyword_value(here[key]) != keyword_value(trained):
                raise ModelError(
                    f"{self.path.parent.name!r} was trained with {key}={trained!r}, but the "
                    f"environment has {key}={here[key]!r}: make it with "
                    f"load_agent(...) or Model.make_env(), or pass {key}={trained!r}"
                )

    def make_env(self, **conditions: Any) -> Any:
        """The environment the agent was trained for (``gym.make`` of its id with its training
        keywords), with ``conditions`` (parameters, randomisation, reference, ...) updating
        them; :class:`ModelError` if a condition changes one of
        :data:`exo_env.options.AGENT_KEYWORDS`."""
        import gymnasium as gym

        import exo_env  # noqa: F401  (registers the environments)

        trained = self.agent_keywords()
        for key, value in conditions.items():
            if key in trained and keyword_value(value) != keyword_value(trained[key]):
                raise ModelError(
                    f"{self.path.parent.name!r} was trained with {key}={trained[key]!r}; "
                    f"{key}={value!r} would change what it observes or does"
                )
        return gym.make(self.env_id, **{**self.env_kwargs, **conditions})


def _keywords(env: Any) -> Mapping[str, Any]:
    keywords = keywords_of(env)
    if keywords is None:
        raise ModelError(
            f"cannot check a {type(env).__name__}: expected a BowdenForce environment, a vector "
            "of them or exo_env's RustVecEnv"
        )
    return keywords


def load_agent(name_or_path: str | Path, **conditions: Any) -> tuple[Model, Any]:
    """A shipped agent (by name, :func:`pretrained_names`) or a trained one (the path of its
    ``.zip``) with the environment it was trained for (:meth:`Model.make_env` with
    ``conditions``)::

        model, env = load_agent("residual_ppo")
        obs, _ = env.reset(seed=0)
        action, _ = model.predict(obs)
    """
    text = str(name_or_path)
    path = pretrained(text) if text in pretrained_names() else Path(text)
    model = load_model(path, source=None if path == Path(text) else text)
    return model, model.make_env(**conditions)


def pretrained_names() -> list[str]:
    """Names of the shipped agents."""
    if not PRETRAINED.is_dir():
        return []
    return sorted(p.name for p in PRETRAINED.iterdir() if (p / MODEL_FILE).is_file())


def pretrained(name: str) -> Path:
    """The model file of the shipped agent ``name``; :class:`ModelError` if none is shipped."""
    if name not in pretrained_names():
        hint = did_you_mean(name, pretrained_names())
        raise ModelError(
            f"no pretrained model {name!r}{hint} in {PRETRAINED}; shipped: "
            f"{', '.join(pretrained_names()) or 'none'}"
        )
    return PRETRAINED / name / MODEL_FILE


def load_model(path: Path, source: str | None = None) -> Model:
    """The model saved at ``path`` with its config; :class:`ModelError` for a missing file, a
    missing or malformed ``config.yml``, or a file SB3 cannot load. ``source`` (what the user
    wrote, if it was not the path) is named in the message for a missing file."""
    if not path.is_file():
        origin = f" (from {source!r})" if source else ""
        raise ModelError(f"model file {str(path)!r}{origin} does not exist")
    config_path = path.parent / CONFIG_FILE
    if not config_path.is_file():
        raise ModelError(
            f"{str(config_path)!r} is missing: the config saved by agents.train beside the "
            "model names its algorithm and environment"
        )
    try:
        config = TrainConfig.load(config_path)
        norm_obs, _ = config.normalize
    except ConfigError as err:
        raise ModelError(str(err)) from None
    require_training_extra(f"the learned policy {str(path)!r}")
    check_algorithm(path, config.algo, repr(str(config_path)))
    try:
        model = algorithm_class(config.algo).load(path, device="cpu")
    except Exception as err:  # a corrupt or foreign zip
        raise ModelError(f"cannot load {str(path)!r} as a {config.algo} model: {err}") from None
    predictor = _Normalized(model, path.parent / NORMALIZER_FILE) if norm_obs else model
    return Model(path=path, config=config, predictor=predictor)


class _Normalized:
    """A model trained under ``VecNormalize``: observations normalised with its saved statistics."""

    def __init__(self, model: Any, stats: Path) -> None:
        import pickle

        if not stats.is_file():
            raise ModelError(
                f"{str(stats)!r} is missing: the model was trained on normalised observations"
            )
        with stats.open("rb") as f:
            self.normalizer = pickle.load(f)  # SB3's VecNormalize, as VecNormalize.load does
        self.model = model
        self.observation_space = model.observation_space

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self.normalizer.normalize_obs(observation)
        return self.model.predict(obs, state, episode_start, deterministic)
