"""Gymnasium environments of the Bowden-cable force-loading rig."""

from __future__ import annotations

import copy
import dataclasses
import inspect
from array import array
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from exo_env import _core
from exo_env.options import reset_params
from exo_env.references import load_reference

#: Every keyword of the environments, declared once in the core (``exo_env.env_specs()``).
ENV_SPECS: tuple[dict[str, Any], ...] = tuple(_core.env_specs())


class BowdenForceEnv(gym.Env[np.ndarray, np.ndarray]):
    """Force tracking with a servo pulling a Bowden cable against a spring.

    ## Description

    A wearable knee exoskeleton's integrated servo (HT-02, 6:1 reducer, 250 r/min rated) pulls
    the inner cable of a Bowden cable whose far end stretches a grounded spring; a force sensor
    reads the spring force. Sheath friction (capstan law, strong hysteresis: about 43 % of the
    motor-side tension is lost on the default rig) and the weak motor make tracking a force
    profile hard. The rig and its controllers are from "Active Loading Control Design for a
    Wearable Exoskeleton with a Bowden Cable for Transmission" (Actuators 10(6):108, 2021). The
    physics runs in Rust (``exo_env._core``) at ``control_dt / physics_substeps`` (10 kHz by
    default); the agent acts at ``control_dt × action_repeat``.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the servo speed command at the output shaft as a fraction
    of the rated speed (26.18 rad/s). Values outside [-1, 1], NaN or a wrong shape raise
    ``ValueError`` (nothing is clipped silently).

    ## Observation Space

    ``Box(-1e6, 1e6, (dim,), float32)`` (the phase entries in [-1, 1]) with one entry per row
    below that the options select, each a physical quantity divided by a fixed scale
    (``env.unwrapped.observation_scales``), named in ``env.unwrapped.observation_names``
    (``exo_env.observation_specs()`` lists the declaration):

    OBSERVATION_TABLE

    ## Rewards

    Per agent step: ``-error_weight · mean((F_ref − F)/force_scale)²`` over the held control
    periods (``F`` the true distal force), ``- rate_weight · (Δaction)²``, and
    ``- termination_penalty`` on a safety termination. The terms are in ``info`` as
    ``reward_tracking``, ``reward_rate``, ``reward_safety``, ``reward_residual`` (the
    residual penalty of ``residual_weight``, 0 elsewhere) and ``reward_harm`` (the harm
    penalty of ``residual_harm``: ``-λ max(0, r_base − r)`` against the tracking reward
    ``reward_tracking_base`` of the same episode driven by the base alone; 0 elsewhere) and
    ``reward_shaping`` (with ``slack_potential`` ``c``: ``Φ' − Φ`` for the potential
    ``Φ = −c max(0, −travel)`` of the travel since pre-tension, which telescopes over an episode
    and rewards the way back from a slack cable; 0 elsewhere).

    ## Starting State

    Each reset draws the episode's physical parameters (``randomize``), then pre-tensions the
    cable as on the rig: the slack is taken up and the motor turns at 0.2 r/min until the
    force reading exceeds 5 N (``pretension=False`` starts from a slack cable at rest).

    ## Episode End

    Terminated when the true force exceeds ``safety_force`` (300 N); truncated after
    ``episode_seconds`` (three gait cycles of the reference by default).

    ## Arguments

    Keyword-only; each is declared once in the core (``exo_env.env_specs()`` lists type,
    default, range, unit and meaning), and a bad value raises ``ValueError`` naming it:

    ARGUMENTS

    ``render_mode``: ``None`` or ``"rgb_array"`` (``render()`` draws the episode's latest
    ``RENDER_HISTORY`` = 20,000 agent steps). A ``reference`` dict ``{"name": "csv",
    "path": ...}`` loads a user profile (columns ``time,force``).

    ``reset(options={"params": {...}})`` fixes parameters for that episode (after randomisation).

    ## Version History

    - v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    _ID = "BowdenForce-v0"
    #: The option groups of ``ENV_SPECS`` this environment takes.
    _GROUPS: tuple[str, ...] = ("env",)

    def __init__(self, *, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported; allowed: None, 'rgb_array'"
            )
        #: Every keyword of this environment with its value (the given ones, the rest at their
        #: defaults), as an agent trained on it records them.
        self.keywords: dict[str, Any] = {**self.default_keywords(), **options}
        if "reference" in options:
            options["reference"] = load_reference(options["reference"])
        self._options = options
        self._core: Any = _core.CoreEnv(residual="residual" in self._GROUPS, **options)
        self.render_mode = render_mode
        self.observation_names: list[str] = list(self._core.observation_names)
        self.observation_scales = np.asarray(self._core.observation_scales, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        high = np.asarray(self._core.observation_bounds, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.max_steps: int = self._core.max_steps
        self.dt: float = self._core.step_seconds
        self._seeded = False
        self._history: dict[str, deque[float]] = {}
        # What get_state() needs to rebuild this state exactly: the resets since the last
        # seeded one (seed, parameters) and the actions of the running episode.
        self._resets: list[tuple[int | None, dict[str, float] | None]] = []
        self._actions = array("d")

    def get_state(self) -> dict[str, Any]:
        """The environment's whole state as plain, picklable data (``set_state`` restores it).

        The simulation is deterministic, so the state is the construction keywords, the resets
        since the last seeded one and the running episode's actions; ``set_state`` replays
        them, which makes a restored copy continue bit-exactly as the original would (a branch
        of a rollout). ``pickle`` and ``copy.deepcopy`` use it.
        """
        return {
            "options": dict(self._options),
            "render_mode": self.render_mode,
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "seeded": self._seeded,
            "resets": list(self._resets),
            "actions": self._actions.tolist(),
            "history": {k: list(v) for k, v in self._history.items()},
        }

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restores a state of ``get_state`` (of an environment with the same keywords)."""
        if dict(state["options"]) != self._options or state["render_mode"] != self.render_mode:
            raise ValueError(
                "set_state: the state is of an environment with other keywords; make one with "
                "the same keywords (type(env)(**state['options'])) or unpickle it"
            )
        for seed, params in state["resets"]:
            self._core.reset(seed=seed, params=params)
        for a in state["actions"]:
            self._core.step(a)
        self._resets = list(state["resets"])
        self._actions = array("d", state["actions"])
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self._seeded = state["seeded"]
        self._history = {k: deque(v, maxlen=RENDER_HISTORY) for k, v in state["history"].items()}

    def __getstate__(self) -> dict[str, Any]:
        return self.get_state()

    def __setstate__(self, state: dict[str, Any]) -> None:
        type(self).__init__(self, render_mode=state["render_mode"], **state["options"])
        self.set_state(state)

    def close(self) -> None:
        """Releases the simulator; any later call on this environment raises ``RuntimeError``."""
        self._core = _Closed()
        super().close()

    @property  # type: ignore[override]
    def spec(self) -> EnvSpec | None:
        """The registration spec (``gym.make`` sets it), with ``max_episode_steps`` this
        configuration's episode length in agent steps (the environment truncates by itself, so
        no ``TimeLimit`` is applied)."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        if value is not None and value.max_episode_steps is None:
            value = dataclasses.replace(value, max_episode_steps=self.max_steps)
        self.__dict__["_spec"] = value

    @classmethod
    def default_keywords(cls) -> dict[str, Any]:
        """Every keyword of this environment at its default."""
        # From the specs read once; the container defaults copied, so that no caller shares them.
        return {
            s["name"]: copy.deepcopy(s["default"])
            if isinstance(s["default"], (list, dict))
            else s["default"]
            for s in ENV_SPECS
            if s["group"] in cls._GROUPS
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_seed(seed)
        seed = None if seed is None else int(seed)  # numpy integers too
        super().reset(seed=seed)
        params = reset_params(options)
        if seed is not None:
            core_seed: int | None = int(seed)
        elif not self._seeded:
            core_seed = int(self.np_random.integers(0, 2**63))
        else:
            core_seed = None
        self._seeded = True
        obs, info = self._core.reset(seed=core_seed, params=params)
        if core_seed is not None:
            self._resets = []
        self._resets.append((core_seed, params))
        self._actions = array("d")
        if self.render_mode is not None:
            self._history = {
                k: deque([info[k]], maxlen=RENDER_HISTORY)
                for k in ("time", "force", "force_measured", "force_ref")
            }
        return obs, info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(action)
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise ValueError(
                f"action must be a real number array of shape (1,), got {type(action).__name__} "
                f"of dtype {a.dtype}"
            )
        if a.shape != (1,):
            raise ValueError(f"action must have shape (1,), got shape {a.shape}")
        obs, reward, terminated, truncated, info = self._core.step(float(a[0]))
        self._actions.append(float(a[0]))
        if self.render_mode is not None:
            for k, values in self._history.items():
                values.append(info[k])
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return render_force_plot(self._history)

    @property
    def params(self) -> dict[str, float]:
        """This episode's physical parameters."""
        return dict(self._core.params)

    def plant_state(self) -> dict[str, float]:
        """Internal state and energy bookkeeping of the plant (diagnostics and tests)."""
        return dict(self._core.plant_state())

    def rollout(self, controller: str, seed: int = 0, **gains: float) -> dict[str, Any]:
        """Runs one whole episode under a controller built into the core (``"p"``: gain
        ``kp`` in rad/s per N) and returns its trace as arrays (``time``, ``force``,
        ``force_measured``, ``force_ref``, ``tension_motor``, ``speed``, ``command``,
        ``angle``) with the episode's ``reward`` and ``terminated``."""
        return dict(self._core.rollout(controller, seed=seed, **gains))

    def reference_values(self, times: np.ndarray) -> np.ndarray:
        """The episode's reference at ``times``: rows of value and first three derivatives."""
        return self._core.reference_values(np.ascontiguousarray(times, dtype=np.float64))


#: Agent steps that ``render()`` draws: the latest ones of the episode.
RENDER_HISTORY = 20_000


class _Closed:
    """Stands in for the simulator of a closed environment."""

    def __getattr__(self, name: str) -> Any:
        raise RuntimeError("this environment is closed; make a new one")


class BowdenForceResidualEnv(BowdenForceEnv):
    """Residual force tracking: the agent adds a correction to a classical controller.

    ## Description

    As ``BowdenForce-v0``, but the servo command is ``u = u_base + α · ω_rated · a``: ``u_base``
    is a classical controller preset (DOB+FFPD by default) computed in Rust inside the
    environment every control period, ``a ∈ [-1, 1]`` the agent's action, held for
    ``action_repeat`` control periods while the base controller keeps running every period.
    With ``a = 0`` the trajectory is bit-identical to running the base preset as a policy on
    ``BowdenForce-v0``.

    ## Observation Space

    That of ``BowdenForce-v0``, and with ``observe_base`` a last entry ``base_command``: the
    base command of the coming control period as a fraction of the rated speed.

    ## Rewards

    As ``BowdenForce-v0``; the command-rate term acts on the summed command. ``info`` also
    carries ``residual_share``: the supervisor's share of the residual in the last control
    period's command (1 without a supervisor; the product of the floor's, the warm-up's and the
    harm monitor's factors with one, ``residual_error_floor``, ``residual_warmup``,
    ``residual_monitor_rate``; the gate aside). It is 0 in ``BowdenForce-v0``.

    ## Arguments

    Those of ``BowdenForce-v0``, and:

    ARGUMENTS

    ## Version History

    - v0: initial version.
    """

    _ID = "BowdenForceResidual-v0"
    _GROUPS = ("env", "residual")

    def __init__(self, *, render_mode: str | None = None, **options: Any) -> None:
        super().__init__(render_mode=render_mode, **options)
        settings = self._core.residual_settings
        assert settings is not None, "a residual environment has residual settings"
        self.base: str = settings["base"]
        self.residual_scale: float = settings["residual_scale"]

    @property
    def base_command(self) -> float:
        """The base command of the coming control period (fraction of the rated speed)."""
        return float(self._core.base_command)


def _signature(cls: type[BowdenForceEnv]) -> inspect.Signature:
    """The keyword-only signature of ``cls`` from the specs of its option groups."""
    parameters = [
        inspect.Parameter(spec["name"], inspect.Parameter.KEYWORD_ONLY, default=spec["default"])
        for spec in ENV_SPECS
        if spec["group"] in cls._GROUPS
    ]
    parameters.append(
        inspect.Parameter("render_mode", inspect.Parameter.KEYWORD_ONLY, default=None)
    )
    return inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD), *parameters],
        return_annotation=None,
    )


def _observation_table() -> str:
    """The docstring's table of observation entries, from the core's declaration."""
    rows = ["| entry | quantity | scale |", "|---|---|---|"]
    for spec in _core.observation_specs():
        name = f"``{spec['name']}``"
        when = {
            "per_preview": ", one per ``preview`` horizon",
            "travel": ", with ``observe_travel``",
            "base": ", residual environments with ``observe_base``",
            "stiffness": ", with ``observe_stiffness``",
            "friction": ", with ``observe_friction``",
        }.get(spec["presence"], "")
        if spec["presence"] == "per_preview":
            name = f"``{spec['name']}<ms>ms``"
        rows.append(f"| {name} | {spec['doc']} ({spec['unit']}){when} | {spec['scale']:.4g} |")
    return "\n    ".join(rows)


def _arguments(groups: Sequence[str]) -> str:
    """The docstring's list of arguments, from the specs."""
    lines = []
    for spec in ENV_SPECS:
        if spec["group"] not in groups:
            continue
        bounds = ""
        if spec["min"] is not None and spec["max"] is not None:
            bounds = f", in [{spec['min']:g}, {spec['max']:g}]"
        unit = f" {spec['unit']}" if spec["unit"] not in ("", "-") else ""
        lines.append(
            f"- ``{spec['name']}`` ({spec['type']}, default ``{spec['default']!r}``"
            f"{bounds}{unit}): {spec['doc']}"
        )
    return "\n    ".join(lines)


for _cls in (BowdenForceEnv, BowdenForceResidualEnv):
    _cls.__init__.__signature__ = _signature(_cls)  # type: ignore[attr-defined]
    if _cls.__doc__ is not None:
        _cls.__doc__ = _cls.__doc__.replace("ARGUMENTS", _arguments(_cls._GROUPS[-1:]))
        _cls.__doc__ = _cls.__doc__.replace("OBSERVATION_TABLE", _observation_table())


def check_seed(seed: Any, name: str = "seed") -> None:
    """A seed is ``None`` or an integer in [0, 2**64)."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{name} must be an integer in [0, 2**64) or None, got {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"{name} = {int(seed)} is out of range: allowed 0 <= {name} < 2**64")


def render_force_plot(history: Mapping[str, Sequence[float]]) -> np.ndarray:
    """Draws force and reference over time, like the paper's force-response figures."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 3.6), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    t = history.get("time", [])
    ax.plot(t, history.get("force_ref", []), "k--", lw=1.2, label="command $F_d$")
    ax.plot(t, history.get("force", []), "C3", lw=1.4, label="response $F$")
    ax.plot(t, history.get("force_measured", []), "C0", lw=0.6, alpha=0.5, label="sensor")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force (N)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
