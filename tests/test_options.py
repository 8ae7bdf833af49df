"""Reset options: one check for the single env, the Gymnasium vector env and the SB3 VecEnv."""

from __future__ import annotations

import pytest

from exo_env import BowdenForceEnv, BowdenForceVectorEnv, param_specs
from exo_env.options import reset_params
from exo_env.sb3 import RustVecEnv

UNKNOWN = r"unknown reset option\(s\) \['param'\]; allowed: 'params'"


def _sb3_reset(options):
    venv = RustVecEnv(num_envs=2, seed=0)
    venv.set_options(options)
    venv.reset()


@pytest.mark.parametrize(
    "reset",
    [
        lambda o: BowdenForceEnv().reset(seed=0, options=o),
        lambda o: BowdenForceVectorEnv(num_envs=2).reset(seed=0, options=o),
        _sb3_reset,
        lambda o: RustVecEnv(num_envs=2, seed=0).env_method("reset", seed=1, options=o),
    ],
    ids=["env", "vector", "sb3-reset", "sb3-env-method"],
)
def test_every_front_end_rejects_the_same_bad_options(reset):
    with pytest.raises(ValueError, match=UNKNOWN):
        reset({"param": {}})
    with pytest.raises(ValueError, match="options must be a dict, got"):
        reset(["params"])


def test_reset_params_reads_the_params_option():
    assert reset_params(None) is None and reset_params({}) is None
    assert reset_params({"params": {"mu_theta": 0.3}}) == {"mu_theta": 0.3}


def test_sb3_options_per_environment_fix_each_ones_parameters():
    venv = RustVecEnv(num_envs=3, seed=0)
    venv.set_options([{"params": {"mu_theta": 0.3}}, {}, {"params": {"mu_theta": 0.7}}])
    venv.reset()
    nominal = next(s["default"] for s in param_specs() if s["name"] == "mu_theta")
    assert [p["mu_theta"] for p in venv.get_attr("params")] == [0.3, nominal, 0.7]
    venv.set_options({"params": {"mu_theta": 0.5}})
    venv.reset()
    assert [p["mu_theta"] for p in venv.get_attr("params")] == [0.5] * 3
    # Indices as stable-baselines3 reads them.
    assert venv.get_attr("dt", 1) == [BowdenForceEnv().dt]
    assert len(venv.get_attr("params", [0, 2])) == 2
