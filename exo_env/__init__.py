"""exo-env: force control of a Bowden-cable wearable actuator, simulated in Rust.

Quick start::

    import gymnasium as gym
    import exo_env  # registers the environments

    env = gym.make("exo_env/BowdenForce-v0", randomize=True)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from exo_env._core import (
    RATED_SPEED,
    CoreEnv,
    env_specs,
    identify_velocity_loop,
    observation_specs,
    param_specs,
    rig_names,
    rig_params,
    training_ranges,
)
from exo_env._core import __version__ as __version__
from exo_env.envs import BowdenForceEnv, BowdenForceResidualEnv
from exo_env.references import read_profile_csv
from exo_env.vector import BowdenForceVectorEnv

__all__ = [
    "RATED_SPEED",
    "BowdenForceEnv",
    "BowdenForceResidualEnv",
    "BowdenForceVectorEnv",
    "CoreEnv",
    "env_specs",
    "identify_velocity_loop",
    "nominal_params",
    "observation_specs",
    "param_specs",
    "read_profile_csv",
    "rig_names",
    "rig_params",
    "training_ranges",
]


def nominal_params() -> dict[str, float]:
    """The nominal rig: every physical parameter at its default (``param_specs``), by name."""
    return {s["name"]: s["default"] for s in param_specs()}


for _id, _cls, _vector in (
    ("exo_env/BowdenForce-v0", "BowdenForceEnv", "make_vector_env"),
    ("exo_env/BowdenForceResidual-v0", "BowdenForceResidualEnv", "make_residual_vector_env"),
):
    if _id not in registry:
        register(
            id=_id,
            entry_point=f"exo_env.envs:{_cls}",
            vector_entry_point=f"exo_env.vector:{_vector}",
        )
