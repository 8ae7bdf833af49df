"""The Gymnasium environment BowdenForce-v0: API contract, seeding, options and errors."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import exo_env
from exo_env import BowdenForceEnv

ENV_ID = "exo_env/BowdenForce-v0"


def rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs.copy(), 0.0, info["force"])]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        out.append((obs.copy(), reward, info["force"]))
        if terminated or truncated:
            obs, info = env.reset()
            out.append((obs.copy(), 0.0, info["force"]))
    return out


def test_gymnasium_env_checker_passes_without_warnings():
    env = gym.make(ENV_ID, render_mode="rgb_array", randomize=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_sb3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(BowdenForceEnv(randomize=True), warn=True)


def test_spaces_and_observation_names():
    env = gym.make(ENV_ID)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    names = env.unwrapped.observation_names
    assert env.observation_space.shape == (len(names),)
    for required in (
        "force_measured",
        "force_ref",
        "force_ref_d1",
        "force_ref_d2",
        "force_ref_d3",
        "tracking_error",
        "speed_measured",
        "command",
        "phase_sin",
        "phase_cos",
    ):
        assert required in names
    assert sum(n.startswith("force_ref_preview_") for n in names) == 3
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32
    # Scaled quantities are O(1): the 5 N pre-tension reads about 0.05.
    assert 0.04 < obs[names.index("force_measured")] < 0.1


def test_observed_travel_tells_the_stiffness_and_leaves_the_rest_unchanged():
    actions = np.full(300, 0.3, dtype=np.float32)
    plain = rollout(gym.make(ENV_ID, randomize=True), 5, actions)
    env = gym.make(ENV_ID, randomize=True, observe_travel=True)
    names = env.unwrapped.observation_names
    at = names.index("travel")
    assert names[at - 1] == "command" and names[-2:] == ["phase_sin", "phase_cos"]
    with_travel = rollout(env, 5, actions)
    assert with_travel[0][0][at] == 0.0
    for (o1, r1, f1), (o2, r2, f2) in zip(plain, with_travel, strict=True):
        np.testing.assert_array_equal(o1, np.delete(o2, at))
        assert (r1, f1) == (r2, f2)
    # The same travel loads a stiffer spring harder.
    ratios = []
    for k in (5e3, 3e4):
        env.reset(seed=1, options={"params": {"spring_stiffness": k}})
        for _ in range(100):
            obs, *_ = env.step(np.array([0.3], dtype=np.float32))
        ratios.append(obs[0] / obs[at])
    assert ratios[1] > 2 * ratios[0] > 0


def test_info_carries_the_physical_quantities():
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=1)
    assert set(info["params"]) == {s["name"] for s in exo_env.param_specs()}
    _, reward, _, _, info = env.step(np.array([0.1], dtype=np.float32))
    for key in ("force", "force_measured", "force_ref", "tension_motor", "speed", "command"):
        assert np.isfinite(info[key])
    assert info["command"] == pytest.approx(0.1 * exo_env.RATED_SPEED, rel=1e-6)
    parts = info["reward_tracking"] + info["reward_rate"] + info["reward_safety"]
    parts += info["reward_residual"] + info["reward_harm"] + info["reward_shaping"]
    assert reward == pytest.approx(parts)
    assert info["tension_motor"] >= info["force"] > 0.0


def test_same_seed_same_trajectory_and_different_seed_differs():
    actions = np.random.default_rng(0).uniform(-1, 1, 600)
    kwargs = dict(randomize=True, episode_seconds=0.25)
    a = rollout(gym.make(ENV_ID, **kwargs), 11, actions)
    b = rollout(gym.make(ENV_ID, **kwargs), 11, actions)
    assert len(a) == len(b)
    for (oa, ra, fa), (ob, rb, fb) in zip(a, b, strict=False):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb and fa == fb
    c = rollout(gym.make(ENV_ID, **kwargs), 12, actions)
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=False))


def test_randomization_draws_new_parameters_each_episode_within_ranges():
    env = gym.make(ENV_ID, randomize=True)
    ranges = exo_env.training_ranges()
    seen = set()
    env.reset(seed=3)
    for _ in range(5):
        _, info = env.reset()
        p = info["params"]
        seen.add(p["mu_theta"])
        for name, (low, high, _) in ranges.items():
            assert low <= p[name] <= high, name
    assert len(seen) == 5


def test_randomize_accepts_a_dict_of_ranges():
    env = gym.make(
        ENV_ID,
        randomize={"mu_theta": (0.3, 0.4), "spring_stiffness": (1e4, 3e4, "log_uniform")},
    )
    for seed in range(4):
        _, info = env.reset(seed=seed)
        assert 0.3 <= info["params"]["mu_theta"] <= 0.4
        assert 1e4 <= info["params"]["spring_stiffness"] <= 3e4
        assert info["params"]["slack"] == 0.002  # not listed: nominal


def test_reset_options_fix_parameters_for_the_episode():
    env = gym.make(ENV_ID, randomize=True)
    _, info = env.reset(seed=0, options={"params": {"mu_theta": 0.2, "spring_stiffness": 3e4}})
    assert info["params"]["mu_theta"] == 0.2
    assert info["params"]["spring_stiffness"] == 3e4
    _, info = env.reset(options={})
    assert info["params"]["mu_theta"] != 0.2


def test_constructor_params_set_the_base_rig():
    env = gym.make(ENV_ID, params={"spring_stiffness": 3e4})
    _, info = env.reset(seed=0)
    assert info["params"]["spring_stiffness"] == 3e4


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan], dtype=np.float32),
        np.array([np.inf], dtype=np.float32),
        np.array([-np.inf]),
        np.array([1.5], dtype=np.float32),
        np.array([-1.01]),
    ],
)
def test_bad_action_values_raise_value_error_naming_action(action):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize(
    "action", [np.zeros(2), np.zeros((1, 1)), np.float32(0.5), np.array(["a"]), [0.1, 0.2]]
)
def test_badly_shaped_or_typed_actions_raise_value_error(action):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(action)


def test_step_before_reset_is_a_clear_error():
    env = BowdenForceEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"stiffness": 1e4}, "stiffness"),
        ({"control_dt": 0.0}, "control_dt"),
        ({"control_dt": float("nan")}, "control_dt"),
        ({"physics_substeps": 0}, "physics_substeps"),
        ({"physics_substeps": 2.5}, "physics_substeps"),
        ({"action_repeat": 0}, "action_repeat"),
        ({"episode_seconds": -1.0}, "episode_seconds"),
        ({"safety_force": 0.0}, "safety_force"),
        ({"rate_weight": -1.0}, "rate_weight"),
        ({"force_scale": "big"}, "force_scale"),
        ({"preview": [0.01, -0.1]}, "preview"),
        ({"params": {"mu_theta": -0.1}}, "mu_theta"),
        ({"params": {"spring_stiffness": float("inf")}}, "spring_stiffness"),
        ({"params": {"encoder_bits": 13.5}}, "encoder_bits"),
        ({"params": {"friction": 0.5}}, "friction"),
        ({"params": {"mu_theta": "high"}}, "mu_theta"),
        ({"randomize": {"mu_theta": (0.9, 0.1)}}, "mu_theta"),
        ({"randomize": {"slack": (0.0, 1.0)}}, "slack"),
        ({"randomize": {"nope": (0.0, 1.0)}}, "nope"),
        ({"randomize": {"mu_theta": (0.1, 0.5, "gaussian")}}, "gaussian"),
        ({"reference": "walk"}, "walk"),
        ({"reference": {"name": "knee", "speed": 2}}, "speed"),
        ({"reference": {"name": "knee", "period": -1}}, "period"),
        ({"pretension": {"force": -5}}, "pretension"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"observe_travel": 1}, "observe_travel"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode.*:UserWarning")
def test_bad_keywords_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(ENV_ID, **kwargs)


def test_out_of_range_error_states_the_allowed_range():
    message = r"mu_theta = -0.1 is out of range: allowed 0 <= mu_theta <= 3"
    with pytest.raises(ValueError, match=message):
        BowdenForceEnv(params={"mu_theta": -0.1})


@pytest.mark.parametrize(
    ("options", "name"),
    [
        ({"params": {"mu_theta": 5.0}}, "mu_theta"),
        ({"params": {"unknown": 1.0}}, "unknown"),
        ({"params": [1, 2]}, "params"),
        ({"seed": 3}, "seed"),
    ],
)
def test_bad_reset_options_raise_value_error(options, name):
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match=name):
        env.reset(seed=0, options=options)


def test_truncation_at_three_gait_cycles_by_default():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert steps == round(3 * 1.15 / 1e-3)


def test_safety_limit_terminates_with_the_penalty():
    env = gym.make(ENV_ID, safety_force=40.0, termination_penalty=50.0)
    env.reset(seed=0)
    for _ in range(5000):
        _, reward, terminated, truncated, info = env.step(np.ones(1, dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated
    assert info["force"] > 40.0
    assert info["reward_safety"] == -50.0


def test_action_repeat_holds_the_command():
    env = gym.make(ENV_ID, action_repeat=5)
    assert env.unwrapped.dt == pytest.approx(5e-3)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(1, 0.2, dtype=np.float32))
    assert info["time"] == pytest.approx(5e-3)


def test_pretension_can_be_disabled():
    _, info = gym.make(ENV_ID, pretension=False).reset(seed=0)
    assert info["force"] == 0.0
    _, info = gym.make(ENV_ID).reset(seed=0)
    assert info["force_measured"] > 5.0


def test_render_returns_an_rgb_array():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(200):
        env.step(np.full(1, 0.05, dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn


def test_physics_substeps_and_control_dt_are_configurable():
    env = gym.make(ENV_ID, control_dt=2e-3, physics_substeps=4, episode_seconds=0.5)
    env.reset(seed=0)
    assert env.unwrapped.max_steps == 250
    _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["time"] == pytest.approx(2e-3)


def test_the_slack_potential_telescopes_and_rewards_the_way_back():
    kwargs = dict(randomize=True, episode_seconds=0.5, observe_travel=True)
    shaped = gym.make(ENV_ID, slack_potential=2.0, **kwargs)
    plain = gym.make(ENV_ID, **kwargs)
    shaped.reset(seed=4)
    plain.reset(seed=4)
    travel = shaped.unwrapped.observation_names.index("travel")
    total, signs = 0.0, []
    for i in range(400):
        a = np.array([-1.0 if i < 150 else 0.6], np.float32)
        obs, r_s, _, _, info_s = shaped.step(a)
        _, r_p, _, _, info_p = plain.step(a)
        assert info_s["force"] == info_p["force"]  # shaping changes no physics
        assert r_s == pytest.approx(r_p + info_s["reward_shaping"], abs=1e-12)
        assert info_p["reward_shaping"] == 0.0
        total += info_s["reward_shaping"]
        signs.append(np.sign(info_s["reward_shaping"]))
    assert -1.0 in signs[:150] and 1.0 in signs[150:]  # letting out costs, taking up pays
    # Telescoping: the sum is the potential at the end, −c·max(0, −travel).
    assert total == pytest.approx(-2.0 * max(0.0, -float(obs[travel])), rel=1e-5, abs=1e-9)


def test_the_payout_limit_stops_paying_out_and_leaves_pulling_alone():
    kwargs = dict(randomize=True, episode_seconds=0.4, observe_travel=True)
    limited = gym.make(ENV_ID, payout_limit=0.2, **kwargs)
    plain = gym.make(ENV_ID, **kwargs)
    limited.reset(seed=8)
    plain.reset(seed=8)
    travel = limited.unwrapped.observation_names.index("travel")
    lowest = {"limited": 0.0, "plain": 0.0}
    before = 0.0  # the travel the step's command is decided on
    held = 0
    for i in range(400):
        a = np.array([-1.0 if i < 300 else 0.3], np.float32)
        obs_l, *_, info_l = limited.step(a)
        obs_p, *_, info_p = plain.step(a)
        lowest["limited"] = min(lowest["limited"], float(obs_l[travel]))
        lowest["plain"] = min(lowest["plain"], float(obs_p[travel]))
        if before > -0.2 or a[0] > 0:
            # Above the stop a command passes as it is, and so does pulling at it.
            assert info_l["command"] == pytest.approx(float(a[0]) * exo_env.RATED_SPEED)
        else:
            assert info_l["command"] == 0.0  # paying out at the stop is held at zero
            held += 1
        before = float(obs_l[travel])
    assert held > 200
    assert lowest["plain"] < -5.0
    # 0.1 s of pulling takes the limited cable taut again; the free one stays slack.
    assert info_l["force"] > 5.0 and info_p["force"] == 0.0
    # Past the stop by the servo's stopping distance from the rated speed, no more.
    assert -0.2 - 0.5 < lowest["limited"] <= -0.2
    with pytest.raises(ValueError, match=r"payout_limit.*0 <= payout_limit <= 1000"):
        gym.make(ENV_ID, payout_limit=-0.1)
