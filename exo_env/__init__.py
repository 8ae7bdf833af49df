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
    identify_velocity_loop,
    param_specs,
    training_ranges,
)
from exo_env._core import __version__ as __version__
from exo_env.envs import BowdenForceEnv
from exo_env.references import read_profile_csv
from exo_env.vector import BowdenForceVectorEnv

__all__ = [
    "RATED_SPEED",
    "BowdenForceEnv",
    "BowdenForceVectorEnv",
    "CoreEnv",
    "identify_velocity_loop",
    "param_specs",
    "read_profile_csv",
    "training_ranges",
]

if "exo_env/BowdenForce-v0" not in registry:
    register(
        id="exo_env/BowdenForce-v0",
        entry_point="exo_env.envs:BowdenForceEnv",
        vector_entry_point="exo_env.vector:make_vector_env",
        disable_env_checker=False,
    )
