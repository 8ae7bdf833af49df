"""The batched episode loop: a policy on a set of conditions, in one Rust vector environment.

With :mod:`exo_bench.metrics` this is the evaluation layer, the one place where policies run
for evaluation: ``agents.evaluate`` (and through it ``agents.package`` and ``agents.sweep``)
and ``exo-bench`` call :func:`run_policy`. It imports the environments (:mod:`exo_env`) and
the classical presets (:mod:`baselines`), nothing from ``agents`` nor from the rest of
``exo_bench``; a trained model reaches it as anything with stable-baselines3's ``predict``
(``agents.models`` loads them from disk, :meth:`Policy.from_model` wraps one).

Every environment of the batch is one :class:`Condition` (its own reference, parameters and
seed), so the whole set advances in one call per control step; the first episode of each is
kept. Policies see the same conditions and the same noise seeds (a paired comparison).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from exo_bench.metrics import episodes_metrics
from exo_env.options import did_you_mean
from exo_env.seeds import TEST_SEED

#: Reference profiles with a gait cycle (their peaks are also scored per place in the cycle).
GAIT_REFERENCES = ("knee", "hip", "ankle")
#: Keywords the conditions set; a policy's own values of them are dropped.
CONDITION_KEYS = ("randomize", "reference", "params")
#: Keywords that change only the reward, which an evaluation does not read, and the values it
#: runs them at: ``residual_harm`` steps a second, base-only episode beside each one (its
#: episodes are the same without it, tests/test_rust_loop.py), at three times the cost.
REWARD_ONLY = {"residual_harm": 0.0}
#: Labels of the classical presets in tables and model cards.
PRESET_LABELS = {
    "p": "P",
    "pd": "PD",
    "pid_pid": "PID/PID",
    "ffpd": "FFPD",
    "dob_ffpd": "DOB+FFPD",
    "open_loop": "open loop",
    "ffpd_adaptive": "FFPD adaptive",
    "dob_ffpd_adaptive": "DOB+FFPD adaptive",
    "ffpd_robust": "FFPD robust",
    "dob_ffpd_robust": "DOB+FFPD robust",
    "ffpd_adaptive_robust": "FFPD adaptive robust",
    "dob_ffpd_adaptive_robust": "DOB+FFPD adaptive robust",
    "ffpd_oracle": "FFPD oracle",
    "dob_ffpd_oracle": "DOB+FFPD oracle",
    "dob_ffpd_oracle_robust": "DOB+FFPD oracle robust",
    "p_stiction": "P for stiction",
    "pd_stiction": "PD for stiction",
    "pid_pid_stiction": "PID/PID for stiction",
    "ffpd_stiction": "FFPD for stiction",
    "dob_ffpd_stiction": "DOB+FFPD for stiction",
    "ffpd_adaptive_stiction": "FFPD adaptive for stiction",
    "dob_ffpd_adaptive_stiction": "DOB+FFPD adaptive for stiction",
}


class BenchError(ValueError):
    """A bad policy spec, model file or grid (the message says what and what is allowed)."""


@dataclass(frozen=True)
class Condition:
    """One evaluated episode's conditions.

    ``group`` is ``"grid"`` (the nominal rig with ``mu_theta`` and ``spring_stiffness`` set),
    ``"heldout"`` (every parameter drawn from the training ranges; the two read back from the
    episode) or ``"nominal"`` (the nominal rig). ``rig`` names the rig of
    :func:`exo_env.rig_params` whose parameters replace the nominal ones (before the
    randomisation of a held-out episode, which draws the parameters of the training ranges and
    leaves the rig's others).
    """

    group: str
    reference: str
    seed: int
    mu_theta: float = math.nan
    spring_stiffness: float = math.nan
    ood: bool = False
    rig: str = "nominal"

    def env_kwargs(self) -> dict[str, Any]:
        from exo_env import rig_params

        rig = rig_params(self.rig)
        if self.group == "heldout":
            kwargs = {"randomize": True, "reference": self.reference}
        elif self.group == "nominal":
            kwargs = {"randomize": False, "reference": self.reference}
        else:
            grid = {"mu_theta": self.mu_theta, "spring_stiffness": self.spring_stiffness}
            return {"randomize": False, "reference": self.reference, "params": {**rig, **grid}}
        return {**kwargs, "params": rig} if rig else kwargs


def heldout_conditions(episodes: int, nominal: bool = False, start: int = 0) -> list[Condition]:
    """The held-out test set: ``episodes`` randomised knee-gait episodes seeded ``TEST_SEED + i``
    for ``start ≤ i < start + episodes`` (never used in training nor in model selection), or
    with ``nominal`` the nominal rig with the same noise seeds."""
    group = "nominal" if nominal else "heldout"
    return [Condition(group, "knee", TEST_SEED + i) for i in range(start, start + episodes)]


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


class SavedModel(Protocol):
    """What :meth:`Policy.from_model` reads of a model loaded from disk (``agents.models``)."""

    path: Path
    algo: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    kind: str
    predictor: Predictor

    def check_env(self, env: Any) -> None: ...


@dataclass
class Policy:
    """A policy as the evaluation sees it.

    Attributes:
        label: its name in tables and figures.
        spec: where it came from (``baseline:dob_ffpd``, ``sb3:...``).
        env_id: the environment it acts in.
        env_kwargs: keywords of that environment it was built for (``residual_scale``, ...);
            the conditions override ``reference``, ``params`` and ``randomize``.
        predictor: the object whose ``predict`` gives the actions.
        kind: ``"classical"``, ``"residual RL"`` or ``"pure RL"``.
        check_env: for a trained model, raises if an environment's keywords differ from the
            ones it was trained with (``agents.models.Model.check_env``).
    """

    label: str
    spec: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    predictor: Predictor
    kind: str
    info: dict[str, Any] = field(default_factory=dict)
    check_env: Callable[[Any], None] | None = None

    def predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        actions, _ = self.predictor.predict(obs, episode_start=episode_start, deterministic=True)
        return np.asarray(actions, dtype=np.float32).reshape(len(obs), 1)

    @classmethod
    def from_model(cls, model: SavedModel, spec: str, label: str | None = None) -> Policy:
        """A trained model (labelled by its run folder unless ``label`` is given)."""
        return cls(
            label=label or model.path.parent.name,
            spec=spec,
            env_id=model.env_id,
            env_kwargs=dict(model.env_kwargs),
            predictor=model.predictor,
            kind=model.kind,
            info={"algo": model.algo, "path": str(model.path)},
            check_env=model.check_env,
        )


#: The environment a user's policy acts in unless it names one (its ``env_id`` attribute).
DEFAULT_ENV_ID = "exo_env/BowdenForce-v0"


def user_policy(obj: Any, label: str, spec: str | None = None) -> Policy:
    """A user's policy: an object with SB3's ``predict``, a class of such objects (built with
    no arguments, or with the environment it acts in if its constructor needs one), or a plain
    function of the observation batch that returns the actions.

    The object (or class, or function) may say where it acts with the attributes ``env_id``
    (default ``exo_env/BowdenForce-v0``) and ``env_kwargs`` (keywords of that environment,
    default none), and what it is with ``kind`` (default ``"user"``).
    """
    import inspect

    from exo_env.vector import ENV_CLASSES

    spec = spec or f"python:{label}"
    env_id = getattr(obj, "env_id", DEFAULT_ENV_ID)
    env_kwargs = dict(getattr(obj, "env_kwargs", None) or {})
    kind = str(getattr(obj, "kind", "user"))
    if not isinstance(env_id, str) or env_id not in ENV_CLASSES:
        raise BenchError(f"{spec}: env_id must be one of {', '.join(ENV_CLASSES)}, got {env_id!r}")
    if inspect.isclass(obj):
        if not callable(getattr(obj, "predict", None)):
            raise BenchError(f"{spec}: the class {obj.__name__} has no predict method")
        required = [
            p
            for p in inspect.signature(obj).parameters.values()
            if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]
        if not required:
            predictor = obj()
        elif len(required) == 1:
            import gymnasium as gym

            predictor = obj(gym.make(env_id, **env_kwargs).unwrapped)
        else:
            names = ", ".join(p.name for p in required)
            raise BenchError(
                f"{spec}: {obj.__name__}() needs {names}; a policy class is built with no "
                "arguments or with the environment only"
            )
    elif callable(getattr(obj, "predict", None)):
        predictor = obj
    elif callable(obj):
        predictor = _Function(obj)
    else:
        raise BenchError(
            f"{spec}: {type(obj).__name__} is neither a policy (an object or class with "
            "predict) nor a function of the observations"
        )
    return Policy(
        label=label,
        spec=spec,
        env_id=env_id,
        env_kwargs=env_kwargs,
        predictor=predictor,
        kind=kind,
    )


class _Function:
    """A function of the observation batch as a predictor."""

    def __init__(self, f: Callable[[np.ndarray], Any]) -> None:
        self.f = f

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.asarray(self.f(observation), dtype=np.float32), state


def baseline_policy(name: str, env_id: str = "exo_env/BowdenForce-v0") -> Policy:
    """The classical preset ``name`` (:data:`baselines.PRESETS`), built for the layout of the
    environment it is run in; :class:`BenchError` for an unknown preset."""
    from baselines import PRESETS

    if name not in PRESETS:
        raise BenchError(
            f"unknown preset {name!r} in baseline:{name}{did_you_mean(name, PRESETS)}; "
            f"presets: {', '.join(PRESETS)}"
        )
    return Policy(
        label=PRESET_LABELS.get(name, name),
        spec=f"baseline:{name}",
        env_id=env_id,
        env_kwargs={},
        predictor=_Preset(name),
        kind="oracle" if "_oracle" in name else "classical",
    )


class _Preset:
    """A preset whose controller is built for the environment's layout on first use."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.policy: Any = None

    def bind(self, env: Any) -> None:
        from baselines import make_policy

        self.policy = make_policy(self.name, env)

    def set_plant(self, params) -> None:
        """The episodes' true plants, for an oracle preset (the others ignore them)."""
        self.policy.set_plant(params)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self.policy is None:
            raise RuntimeError("bind() the controller to its environment first")
        return self.policy.predict(observation, state, episode_start, deterministic)


def forward_fingerprint(policy: Policy) -> str | None:
    """A hash of a learned policy's actions on fixed observations (``None`` for a policy
    without an observation space, such as a classical preset).

    torch's float32 kernels differ between processors in the last bits, and a closed loop
    amplifies such differences into other episodes; a benchmark's learned rows are reproduced
    bit for bit where this hash is the recorded one.
    """
    space = getattr(policy.predictor, "observation_space", None)
    if space is None or isinstance(policy.predictor, _Preset):
        return None
    import hashlib

    rng = np.random.default_rng(0)
    obs = (0.5 * rng.standard_normal((64, *space.shape))).astype(np.float32)
    actions, _ = policy.predictor.predict(obs, deterministic=True)
    data = np.ascontiguousarray(np.asarray(actions, dtype=np.float32)).tobytes()
    return hashlib.sha256(data).hexdigest()[:16]


def bind(policy: Policy, env: Any) -> None:
    """Prepares ``policy`` for ``env`` (a batched env): checks the observation and binds
    classical controllers to its layout."""
    if isinstance(policy.predictor, _Preset):
        policy.predictor.bind(env)
        return
    if policy.check_env is not None:
        try:
            policy.check_env(env)
        except ValueError as err:
            raise BenchError(str(err)) from None
    space = getattr(policy.predictor, "observation_space", None)
    expected = env.single_observation_space.shape
    if space is not None and space.shape != expected:
        raise BenchError(
            f"policy {policy.label!r} expects observations of shape {space.shape}, but "
            f"{policy.env_id} with {dict(policy.env_kwargs)} gives {expected}"
        )


@dataclass
class Trace:
    """One episode's signals, for figures."""

    time: np.ndarray
    ref: np.ndarray
    force: np.ndarray
    command: np.ndarray


@dataclass
class PolicyResult:
    rows: list[dict[str, Any]]
    traces: dict[int, Trace]
    wall_s: float
    steps: int


def core_policy(policy: Policy, n: int) -> Any:
    """The Rust object of a policy that steps in Rust (an exported actor, a classical preset)
    for a batch of ``n`` environments, or ``None`` (a torch model, a user's object)."""
    predictor = policy.predictor
    if isinstance(predictor, _Preset):
        predictor = predictor.policy
    getter = getattr(predictor, "core_policy", None)
    return None if getter is None else getter(n)


def run_policy(
    policy: Policy,
    conditions: Sequence[Condition],
    progress: Any = None,
    keep_traces: Sequence[int] = (),
    rust_loop: bool = True,
) -> PolicyResult:
    """Metrics of ``policy`` on every condition (one row each) and the traces asked for.

    ``progress`` (a tqdm bar or ``None``) is advanced by one per control step of the batch.
    A policy that steps in Rust (:func:`core_policy`) runs its episodes in one loop inside Rust
    (:meth:`exo_env.vector.BowdenForceVectorEnv.run_episodes`), the others through their
    ``predict`` once per step; both loops give the same episodes to the bit (``rust_loop=False``
    runs every policy through ``predict``).
    """
    from exo_env.vector import BowdenForceVectorEnv

    start = time.perf_counter()
    common = {k: v for k, v in dict(policy.env_kwargs).items() if k not in CONDITION_KEYS}
    common.update({k: v for k, v in REWARD_ONLY.items() if k in common})
    venv = BowdenForceVectorEnv(
        env_id=policy.env_id, conditions=[c.env_kwargs() for c in conditions], **common
    )
    bind(policy, venv)
    n = venv.num_envs
    obs, _ = venv.reset(seed=[c.seed for c in conditions])
    params = [venv.params(i) for i in range(n)]
    if isinstance(policy.predictor, _Preset):
        policy.predictor.set_plant(params)
    core = core_policy(policy, n) if rust_loop else None
    if core is not None:
        run = venv.run_episodes(core, progress)
        force, ref, command = run["force"], run["force_ref"], run["command"]
        length, terminated_any = run["length"], run["terminated"]
        steps = len(force)
    else:
        force, ref, command, length, terminated_any, steps = _python_loop(
            policy, venv, obs, progress
        )
    dt = float(venv.dt)
    rows = []
    traces = {}
    # Each episode's signals as a contiguous row (a column of the record is strided): the
    # metrics are the same to the bit, and cheaper on contiguous arrays.
    ref, force, command = (np.ascontiguousarray(x.T) for x in (ref, force, command))
    lengths = [int(m) for m in length]
    signals = [[x[i, :m] for i, m in enumerate(lengths)] for x in (ref, force, command)]
    periods = [
        params[i]["gait_period"] if c.reference in GAIT_REFERENCES else None
        for i, c in enumerate(conditions)
    ]
    metrics = episodes_metrics(*signals, dt, periods)
    for i, c in enumerate(conditions):
        rows.append(
            {
                "policy": policy.label,
                "kind": policy.kind,
                "group": c.group,
                "reference": c.reference,
                "mu_theta": params[i]["mu_theta"],
                "spring_stiffness": params[i]["spring_stiffness"],
                "seed": c.seed,
                "ood": c.ood,
                "steps": lengths[i],
                "terminated": bool(terminated_any[i]),
                **metrics[i],
            }
        )
        if i in keep_traces:
            ref_i, force_i, command_i = (x[i].copy() for x in signals)
            traces[i] = Trace(
                time=dt * np.arange(1, lengths[i] + 1), ref=ref_i, force=force_i, command=command_i
            )
    return PolicyResult(rows, traces, time.perf_counter() - start, steps * n)


def _python_loop(policy: Policy, venv: Any, obs: np.ndarray, progress: Any) -> tuple:
    """One episode of every environment of ``venv`` through ``policy.predict`` per step:
    ``(force, force_ref, command, length, terminated, steps)`` as ``run_episodes`` gives them."""
    n = venv.num_envs
    forces, refs, commands = [], [], []
    done = np.zeros(n, dtype=bool)
    terminated_any = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)
    starts = np.ones(n, dtype=bool)
    steps = 0
    while not done.all():
        actions = policy.predict(obs, starts)
        starts[:] = False
        obs, _, terminated, truncated, infos = venv.step(actions)
        ended = terminated | truncated
        if ended.any():
            final = infos["final_info"]
            pick = {
                k: np.where(ended, final[k], infos[k]) for k in ("force", "force_ref", "command")
            }
        else:
            pick = infos
        # The vector env hands out fresh arrays each step: kept as they are.
        forces.append(pick["force"])
        refs.append(pick["force_ref"])
        commands.append(pick["command"])
        live = ~done
        length[live] += 1
        terminated_any |= live & terminated
        done |= ended
        starts |= ended
        steps += 1
        if progress is not None:
            progress.update(1)
    force, ref, command = np.asarray(forces), np.asarray(refs), np.asarray(commands)
    return force, ref, command, length, terminated_any, steps
