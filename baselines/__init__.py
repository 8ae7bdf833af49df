"""The paper's classical controllers as policies with stable-baselines3's ``predict`` interface.

The controllers live in Rust (``exo_env._core``); this package only wraps them::

    import gymnasium as gym
    import exo_env
    from baselines import make_policy

    env = gym.make("exo_env/BowdenForce-v0")
    policy = make_policy("dob_ffpd", env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=True)

``stable_baselines3.common.evaluation.evaluate_policy(policy, vec_env)`` runs them unchanged:
a policy keeps one controller per environment of a batch and resets the ones whose
``episode_start`` is set.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from exo_env import _core

#: Names of the presets: P, PD, PID force loop around a PID speed loop, FFPD, DOB + FFPD, and
#: the open-loop speed command used for identification sweeps.
PRESETS: tuple[str, ...] = tuple(_core.preset_names())

#: The named rigs (:func:`exo_env.rig_params`) with presets tuned for them, ``<preset>_<rig>``
#: (``python -m baselines.tune --robust --rig NAME``, docs/<rig>_rig/baselines.md).
TUNED_RIGS: tuple[str, ...] = ("stiction",)

__all__ = ["PRESETS", "TUNED_RIGS", "ControllerPolicy", "make_policy", "preset_settings"]


def preset_settings(name: str, **overrides: float) -> dict[str, float]:
    """Every setting of preset ``name`` (its tuned defaults with ``overrides`` applied)."""
    return dict(_core.preset_settings(name, **overrides))


class ControllerPolicy:
    """A classical controller preset served with SB3's ``predict`` interface.

    Args:
        preset: one of :data:`PRESETS`.
        dt: the environment's step (control period × action repeat), s.
        observation_names: the entries of the observations it reads (an environment's
            ``observation_names``; by default the default environment's). The core decodes
            them with the environment's own layout.
        **settings: overrides of the preset's settings (see :func:`preset_settings`).
    """

    def __init__(
        self,
        preset: str,
        dt: float = 1e-3,
        observation_names: Sequence[str] | None = None,
        **settings: float,
    ):
        self.preset = preset
        self.dt = float(dt)
        self._controllers = _core.Controllers(
            preset, 1, dt=self.dt, observation_names=observation_names, **settings
        )
        self.observation_names: list[str] = list(
            observation_names
            if observation_names is not None
            else _core.CoreEnv().observation_names
        )
        self._fresh = True

    @property
    def settings(self) -> dict[str, float]:
        """Every setting in effect."""
        return dict(self._controllers.settings)

    def reset(self) -> None:
        """Resets every controller (as at the start of an episode)."""
        self._controllers.reset()

    def set_plant(self, params: Sequence[Mapping[str, float]]) -> None:
        """Tells the i-th controller of the batch its episode's true plant, ``params[i]`` (as an
        environment's ``params(i)`` or reset info gives them), after each reset. Only the
        oracle presets (``*_oracle``, ``*_oracle_robust``, not deployable) use it; the others
        ignore it."""
        if len(self._controllers) != len(params):
            self._controllers.resize(len(params))
            self._controllers.reset()
        for i, p in enumerate(params):
            self._controllers.set_plant(i, dict(p))

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | bool | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Actions for one observation ``(dim,)`` or a batch ``(n, dim)``: ``(action, state)``.

        ``episode_start`` (a bool or one per environment) resets the matching controllers. A
        change of batch size resets all of them.
        """
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = np.ascontiguousarray(obs[None] if single else obs)
        if batch.ndim != 2:
            raise ValueError(f"observation must have shape (dim,) or (n, dim), got {obs.shape}")
        n = batch.shape[0]
        if len(self._controllers) != n:
            self._controllers.resize(n)
            self._controllers.reset()
        if episode_start is not None:
            mask = np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
            self._controllers.reset(np.ascontiguousarray(mask))
        actions = self._controllers.act(batch)
        return (actions[0] if single else actions), state

    def core_policy(self, n: int) -> Any:
        """The Rust controllers for a batch of ``n`` environments (resized and reset as
        ``predict`` would on a batch of a new size), for
        :meth:`exo_env.vector.BowdenForceVectorEnv.run_episodes`."""
        if len(self._controllers) != n:
            self._controllers.resize(n)
            self._controllers.reset()
        return self._controllers

    def __repr__(self) -> str:
        return f"ControllerPolicy({self.preset!r}, dt={self.dt})"


def _env_layout(env: Any) -> tuple[float, list[str]]:
    """The step ``dt`` and observation names of a Gymnasium env, vector env or SB3 VecEnv."""
    if hasattr(env, "get_attr"):  # SB3 VecEnv
        dt = env.get_attr("dt", [0])[0]
        names = env.get_attr("observation_names", [0])[0]
    else:
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "observation_names") and hasattr(env, "envs"):
            base = env.envs[0].unwrapped  # gymnasium SyncVectorEnv
        dt = base.dt
        names = base.observation_names
    return float(dt), list(names)


def make_policy(name: str, env: Any = None, **overrides: float) -> ControllerPolicy:
    """The controller preset ``name`` as a policy.

    With ``env`` (a BowdenForce environment, a vector of them or an SB3 VecEnv, with any
    observation options) the controller runs at its step and reads its observation layout;
    without, at 1 ms on the default environment's layout.
    ``overrides`` change the preset's settings; an unknown name or setting raises ``ValueError``.
    """
    if env is None:
        return ControllerPolicy(name, **overrides)
    dt, names = _env_layout(env)
    return ControllerPolicy(name, dt=dt, observation_names=names, **overrides)
