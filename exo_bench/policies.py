"""The policy protocol the benchmark runs, and the policy specs of the command line.

The harness needs only :class:`Policy`: a label, the environment it acts in and a batched
``predict`` as in stable-baselines3. Specs name where a policy comes from:

- ``baseline:PRESET`` — a classical controller preset (``baseline:dob_ffpd``);
- ``sb3:PATH`` — a model zip saved by ``agents.train`` (its ``config.yml`` beside it names
  the algorithm, the environment id and its keywords);
- ``pretrained:NAME`` — a model shipped in ``agents/pretrained/NAME/``.

``LABEL=SPEC`` sets the label shown in tables and figures.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

PRETRAINED = Path(__file__).resolve().parent.parent / "agents" / "pretrained"

#: Labels of the classical presets in tables.
PRESET_LABELS = {
    "p": "P",
    "pd": "PD",
    "pid_pid": "PID/PID",
    "ffpd": "FFPD",
    "dob_ffpd": "DOB+FFPD",
    "open_loop": "open loop",
}

#: The reference policy of every paired comparison.
REFERENCE_POLICY = "baseline:dob_ffpd"


class BenchError(ValueError):
    """A bad policy spec, model file or grid (the message says what and what is allowed)."""


@runtime_checkable
class Predictor(Protocol):
    """Anything with SB3's ``predict``: ``(obs, state, episode_start) -> (actions, state)``."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


@dataclass
class Policy:
    """A policy as the benchmark sees it.

    Attributes:
        label: its name in tables and figures.
        spec: where it came from (``baseline:dob_ffpd``, ``sb3:...``).
        env_id: the environment it acts in.
        env_kwargs: keywords of that environment it was built for (``residual_scale``, ...);
            the benchmark's conditions override ``reference``, ``params`` and ``randomize``.
        predictor: the object whose ``predict`` gives the actions.
        kind: ``"classical"``, ``"residual RL"`` or ``"pure RL"``.
    """

    label: str
    spec: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    predictor: Predictor
    kind: str
    info: dict[str, Any] = field(default_factory=dict)

    def predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        actions, _ = self.predictor.predict(obs, episode_start=episode_start, deterministic=True)
        return np.asarray(actions, dtype=np.float32).reshape(len(obs), 1)


def pretrained_names() -> list[str]:
    """Names of the shipped models."""
    if not PRETRAINED.is_dir():
        return []
    return sorted(p.name for p in PRETRAINED.iterdir() if (p / "model.zip").is_file())


def _spec_help() -> str:
    from baselines import PRESETS

    return (
        f"baseline:PRESET (PRESET one of {', '.join(PRESETS)}), sb3:PATH/TO/model.zip, or "
        f"pretrained:NAME (NAME one of {', '.join(pretrained_names()) or 'none shipped'}), "
        "optionally preceded by LABEL="
    )


def load_policy(spec: str) -> Policy:
    """The policy a spec names; :class:`BenchError` for an unknown spec or a missing file."""
    label = None
    text = spec
    if "=" in text.split(":", 1)[0]:
        label, text = text.split("=", 1)
        if not label:
            raise BenchError(f"policy spec {spec!r} has an empty label; expected {_spec_help()}")
    scheme, sep, arg = text.partition(":")
    if not sep or not arg:
        raise BenchError(f"unknown policy spec {spec!r}; expected {_spec_help()}")
    if scheme == "baseline":
        policy = _baseline(arg)
    elif scheme == "sb3":
        policy = _sb3(Path(arg), text)
    elif scheme == "pretrained":
        if arg not in pretrained_names():
            raise BenchError(
                f"no pretrained model {arg!r} in {PRETRAINED}; shipped: "
                f"{', '.join(pretrained_names()) or 'none'}"
            )
        policy = _sb3(PRETRAINED / arg / "model.zip", text)
        policy.label = arg
    else:
        raise BenchError(f"unknown policy scheme {scheme!r} in {spec!r}; expected {_spec_help()}")
    if label:
        policy.label = label
    return policy


def _baseline(name: str) -> Policy:
    from baselines import PRESETS, make_policy

    if name not in PRESETS:
        raise BenchError(
            f"unknown preset {name!r} in baseline:{name}; presets: {', '.join(PRESETS)}"
        )
    return Policy(
        label=PRESET_LABELS.get(name, name),
        spec=f"baseline:{name}",
        env_id="exo_env/BowdenForce-v0",
        env_kwargs={},
        predictor=_LazyController(name, make_policy),
        kind="classical",
    )


class _LazyController:
    """A preset whose controller is built for the environment's layout on first use."""

    def __init__(self, name: str, factory: Any) -> None:
        self.name = name
        self.factory = factory
        self.policy: Any = None

    def bind(self, env: Any) -> None:
        self.policy = self.factory(self.name, env)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self.policy is None:
            raise RuntimeError("bind() the controller to its environment first")
        return self.policy.predict(observation, state, episode_start, deterministic)


def _sb3(path: Path, spec: str) -> Policy:
    import yaml

    if not path.is_file():
        raise BenchError(f"model file {str(path)!r} (from {spec!r}) does not exist")
    config_path = path.parent / "config.yml"
    if not config_path.is_file():
        raise BenchError(
            f"{str(config_path)!r} is missing: the config saved by agents.train beside the "
            "model names its algorithm and environment"
        )
    try:
        config = yaml.safe_load(config_path.read_text())
        algo, env_id = config["algo"], config["env_id"]
        env_kwargs = dict((config.get("hyperparams") or {}).get("env_kwargs") or {})
    except (yaml.YAMLError, KeyError, TypeError, AttributeError) as err:
        raise BenchError(f"{str(config_path)!r} is not a training config: {err}") from None
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise BenchError(f"{str(config_path)!r}: unknown algo {algo!r}; allowed: ppo, sac, td3")
    try:
        model = classes[algo].load(path, device="cpu")
    except Exception as err:  # a corrupt or foreign zip
        raise BenchError(f"cannot load {str(path)!r} as a {algo} model: {err}") from None
    residual = "Residual" in env_id
    predictor: Predictor = model
    normalize = (config.get("hyperparams") or {}).get("normalize")
    if normalize in (True, "obs"):
        predictor = _Normalized(model, path.parent / "vecnormalize.pkl")
    return Policy(
        label=path.parent.name,
        spec=spec,
        env_id=env_id,
        env_kwargs=env_kwargs,
        predictor=predictor,
        kind="residual RL" if residual else "pure RL",
        info={"algo": algo, "path": str(path)},
    )


class _Normalized:
    """A model trained under ``VecNormalize``: observations normalised with its saved statistics."""

    def __init__(self, model: Any, stats: Path) -> None:
        import pickle

        if not stats.is_file():
            raise BenchError(
                f"{str(stats)!r} is missing: the model was trained on normalised observations"
            )
        with stats.open("rb") as f:
            self.normalizer = pickle.load(f)  # SB3's VecNormalize, as VecNormalize.load does
        self.model = model
        self.observation_space = model.observation_space

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self.normalizer.normalize_obs(observation)
        return self.model.predict(obs, state, episode_start, deterministic)


def bind(policy: Policy, env: Any) -> None:
    """Prepares ``policy`` for ``env`` (a batched env): checks the observation and binds
    classical controllers to its layout."""
    if isinstance(policy.predictor, _LazyController):
        policy.predictor.bind(env)
        return
    space = getattr(policy.predictor, "observation_space", None)
    expected = env.single_observation_space.shape
    if space is not None and space.shape != expected:
        raise BenchError(
            f"policy {policy.label!r} expects observations of shape {space.shape}, but "
            f"{policy.env_id} with {dict(policy.env_kwargs)} gives {expected}"
        )
