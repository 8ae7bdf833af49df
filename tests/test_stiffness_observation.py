"""``observe_stiffness`` and ``observe_friction`` add the online estimates to the observation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import exo_env  # noqa: F401
from baselines import make_policy


def _loading_stiffness(p: dict[str, float]) -> float:
    k1 = 2.0 * p["cable_ea_over_l"]
    k2 = 1.0 / (1.0 / k1 + 1.0 / p["spring_stiffness"])
    return 1.0 / (math.exp(p["mu_theta"]) / k1 + 1.0 / k2)


def test_the_estimate_is_observed_and_moves_toward_the_truth():
    env = gym.make(
        "exo_env/BowdenForce-v0", observe_stiffness=True, params={"spring_stiffness": 5e3}
    )
    names = env.unwrapped.observation_names
    assert names[-2:] == ["stiffness_estimate", "stiffness_std"]
    obs, info = env.reset(seed=3)
    start = obs[-2] * 1e4
    policy = make_policy("ffpd", env)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    assert np.all(np.isfinite(obs))
    truth = _loading_stiffness(info["params"])
    end = obs[-2] * 1e4
    assert abs(end / truth - 1.0) < 0.1, (start, end, truth)
    assert abs(end - truth) < 0.5 * abs(start - truth)
    # A new episode starts from the nominal value again.
    obs, _ = env.reset(seed=4)
    assert obs[-2] * 1e4 == start


def test_the_friction_estimate_is_observed_and_finds_the_dead_band():
    env = gym.make(
        "exo_env/BowdenForce-v0",
        observe_friction=True,
        params={"mu_theta": 0.8, "spring_stiffness": 2e4},
    )
    names = env.unwrapped.observation_names
    assert names[-2:] == ["hysteresis_width", "mu_theta_estimate"]
    scale = env.unwrapped.observation_scales[-2]
    obs, info = env.reset(seed=5)
    p = info["params"]
    assert math.isclose(obs[-1], 0.56, rel_tol=1e-6)  # the nominal rig's μΘ
    policy = make_policy("dob_ffpd_adaptive", env)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    truth = 2.0 * math.sinh(p["mu_theta"]) / (2.0 * p["cable_ea_over_l"])
    assert abs(obs[-2] * scale / truth - 1.0) < 0.15, (obs[-2] * scale, truth)
    # With the nominal cable, μΘ follows.
    assert abs(obs[-1] - 0.8) < 0.1, obs[-1]


def test_docs_identification_md_matches_a_rerun():
    from pathlib import Path

    from baselines import identification

    doc = Path(__file__).resolve().parent.parent / "docs" / "identification.md"
    errors = identification.estimate_errors("dob_ffpd_adaptive_robust", 128)
    assert identification.report("dob_ffpd_adaptive_robust", errors) == doc.read_text()


def test_a_named_rig_reaches_the_estimates_and_the_stiction_rigs_drag_misleads_them():
    # docs/paper_presets.md holds the `stiction` rig back from the default with this: its
    # drag and static friction leave the stiffness estimate far from the loading branch's.
    from baselines import identification

    preset = "dob_ffpd_adaptive_robust"
    plain = np.abs(identification.estimate_errors(preset, 8).stiffness)
    sticky = np.abs(identification.estimate_errors(preset, 8, "stiction").stiffness)
    assert plain.max() < 0.1
    assert np.median(sticky) > 0.1
    with pytest.raises(ValueError, match="stiktion"):
        identification.estimate_errors(preset, 1, "stiktion")
