"""Property tests from Python: any validated parameters and any actions keep the state finite,
the tensions non-negative and the friction passive."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import exo_env

SPECS = {s["name"]: s for s in exo_env.param_specs()}
#: Parameters drawn over their whole validated range (the rest stay nominal).
DRAWN = [
    "mu_theta",
    "bend_amplitude",
    "cable_ea_over_l",
    "presliding_ratio",
    "spring_stiffness",
    "slack",
    "inertia",
    "loop_omega_n",
    "loop_delay",
    "torque_max",
    "speed_max",
    "encoder_bits",
    "force_noise",
    "force_cutoff",
    "force_delay",
    "friction_speed_coeff",
    "friction_viscous",
    "friction_static_ratio",
    "loop_rejection",
]


def value(name: str) -> st.SearchStrategy[float]:
    s = SPECS[name]
    if s["integer"]:
        return st.integers(int(s["min"]), int(s["max"])).map(float)
    return st.floats(s["min"], s["max"], allow_nan=False, allow_infinity=False)


params_strategy = st.fixed_dictionaries({name: value(name) for name in DRAWN})
actions_strategy = st.lists(
    st.one_of(st.sampled_from([-1.0, 1.0, 0.0]), st.floats(-1.0, 1.0)), min_size=1, max_size=40
)


@settings(max_examples=40, deadline=None)
@given(params=params_strategy, actions=actions_strategy, hold=st.integers(1, 50))
def test_any_validated_parameters_and_actions_stay_physical(params, actions, hold):
    inertia_floor = SPECS["damping"]["default"] / (2 * 0.6458 * params["loop_omega_n"])
    params["inertia"] = max(params["inertia"], 1.01 * inertia_floor)  # keeps k_p > 0
    env = exo_env.BowdenForceEnv(params=params, episode_seconds=0.5, pretension=False)
    env.reset(seed=0)
    for k in range(500):
        a = np.array([actions[(k // hold) % len(actions)]], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert info["force"] >= 0.0 and info["tension_motor"] >= 0.0
        state = env.plant_state()
        slack = state["motor_work_error_bound"] + 1e-9 * (1.0 + abs(state["motor_work"]))
        assert state["motor_work"] >= state["stored_energy"] - slack
        if terminated or truncated:
            break
