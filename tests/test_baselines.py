"""The classical controllers as SB3-style policies, pole placement and identification."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import exo_env
from baselines import PRESETS, make_policy, preset_settings
from exo_env import BowdenForceEnv

ENV_ID = "exo_env/BowdenForce-v0"
CLASSICAL = ("p", "pd", "pid_pid", "ffpd", "dob_ffpd")


def knee_rmse(policy_name: str, seed: int = 0, **env_kwargs) -> float:
    env = BowdenForceEnv(**env_kwargs)
    policy = make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    forces, refs = [info["force"]], [info["force_ref"]]
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=start)
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        forces.append(info["force"])
        refs.append(info["force_ref"])
        if terminated or truncated:
            break
    return float(np.sqrt(np.mean((np.array(forces) - np.array(refs)) ** 2)))


@pytest.mark.parametrize("name", CLASSICAL)
def test_every_preset_runs_full_episodes_through_evaluate_policy(name):
    single = gym.make(ENV_ID, randomize=True)
    policy = make_policy(name, single)
    mean, std = evaluate_policy(policy, single, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean) and np.isfinite(std)
    vec = DummyVecEnv([lambda: gym.make(ENV_ID, randomize=True) for _ in range(3)])
    vec.seed(5)
    policy = make_policy(name, vec)
    rewards, lengths = evaluate_policy(
        policy, vec, n_eval_episodes=4, return_episode_rewards=True, warn=False
    )
    assert len(rewards) == 4 and all(np.isfinite(rewards))
    assert all(length == 3450 for length in lengths)


def test_batched_policy_matches_single_policies_and_resets_per_env():
    envs = [BowdenForceEnv(randomize=True) for _ in range(3)]
    batch = make_policy("dob_ffpd", envs[0])
    singles = [make_policy("dob_ffpd", e) for e in envs]
    obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(envs)])
    starts = np.ones(3, dtype=bool)
    for step in range(300):
        actions, _ = batch.predict(obs, episode_start=starts)
        for i, p in enumerate(singles):
            expected, _ = p.predict(obs[i], episode_start=bool(starts[i]))
            np.testing.assert_array_equal(actions[i], expected)
        starts = np.zeros(3, dtype=bool)
        if step == 150:  # env 1 starts a new episode: only its controller resets
            obs[1] = envs[1].reset(seed=10)[0]
            starts[1] = True
        new = []
        for i, e in enumerate(envs):
            if step == 150 and i == 1:
                new.append(obs[1])
                continue
            new.append(e.step(actions[i])[0])
        obs = np.stack(new)


def test_paper_order_on_the_nominal_knee():
    pd, ffpd, dob_ffpd = (knee_rmse(n) for n in ("pd", "ffpd", "dob_ffpd"))
    assert dob_ffpd < ffpd < pd


def test_unknown_preset_and_invalid_settings_raise_value_error_naming_them():
    with pytest.raises(ValueError, match="lqr"):
        make_policy("lqr")
    with pytest.raises(ValueError, match="ki"):
        make_policy("pd", ki=1.0)
    with pytest.raises(ValueError, match="kp"):
        make_policy("p", kp=-1.0)
    with pytest.raises(ValueError, match="kp"):
        make_policy("p", kp=float("nan"))
    with pytest.raises(ValueError, match="sum to"):
        make_policy("ffpd", pole1=100.0)
    with pytest.raises(ValueError, match="tau_q"):
        make_policy("dob_ffpd", tau_q=0.0)
    with pytest.raises(ValueError, match="observation"):
        make_policy("p").predict(np.zeros((2, 3, 4), dtype=np.float32))


def test_place_poles_and_its_errors():
    kp, kd = exo_env._core.place_poles([60.0, 69.05 + 40j, 69.05 - 40j])
    assert kp == pytest.approx(60.0 * (69.05**2 + 1600.0))
    assert kd == pytest.approx(2 * 60.0 * 69.05 + 69.05**2 + 1600.0 - 23520.0)
    with pytest.raises(ValueError, match=r"sum to b̂ = 198.1"):
        exo_env._core.place_poles([50.0, 60.0, 70.0])
    with pytest.raises(ValueError, match="conjugate"):
        exo_env._core.place_poles([60.0, 69.05 + 40j, 69.05 + 40j])


def test_robust_stability_check_of_eq15():
    ok = exo_env._core.robust_stability(23490.0, 198.1, 23520.0, delay=0.005, tau_q=0.003)
    assert ok["stable"] and ok["peak"] < 1.0
    bad = exo_env._core.robust_stability(23490.0, 198.1, 23520.0, delay=0.005, tau_q=0.001)
    assert not bad["stable"]


def sweep_data(**params):
    """The paper's 1–7 Hz sweep at 45 r/min as the speed command, cable slack (no load)."""
    env = BowdenForceEnv(
        reference="sweep",
        pretension=False,
        params={"slack": 0.05, **params},
    )
    trace = env.rollout("open_loop", seed=0)
    return trace["time"], trace["command"], trace["speed_measured"]


def test_identification_recovers_the_nominal_model_at_no_load():
    t, u, w = sweep_data()
    fit = exo_env.identify_velocity_loop(t, u, w)
    for key, nominal in (("g", 6 * 3915.0), ("b", 198.1), ("c", 23520.0)):
        assert fit[key] == pytest.approx(nominal, rel=0.02), (key, fit)
    # The rig's 5 ms loop delay (the recorded command and the differenced encoder speed both
    # describe the same control period, so sampling adds nothing).
    assert fit["delay"] == pytest.approx(0.005, abs=5e-4)
    assert fit["residual"] < 0.05


def test_identification_rejects_bad_data():
    t = np.linspace(0.0, 1.0, 200)
    with pytest.raises(ValueError, match="same length"):
        exo_env.identify_velocity_loop(t, t[:100], t)
    with pytest.raises(ValueError, match="uniformly"):
        exo_env.identify_velocity_loop(t**2, t, t)


def test_tuned_presets_match_their_documentation():
    doc = (Path(__file__).resolve().parent.parent / "docs" / "baselines.md").read_text()
    for name in CLASSICAL:
        row = next(line for line in doc.splitlines() if line.startswith(f"| `{name}` |"))
        for key, value in re.findall(r"`(\w+)` = ([-\d.e+]+)", row):
            assert preset_settings(name)[key] == pytest.approx(float(value), rel=1e-5), (name, key)
    assert set(CLASSICAL) < set(PRESETS)


def test_tuning_for_a_named_rig_starts_from_the_robust_tuning_and_writes_its_page(tmp_path, capsys):
    from baselines import tune

    with pytest.raises(SystemExit):
        tune.main(["--rig", "stiction"])
    assert "--rig needs --robust" in capsys.readouterr().err
    out = tmp_path / "page.md"
    tune.main(
        ["--robust", "--rig", "stiction", "--presets", "p", "--passes", "1", "--out", str(out)]
    )
    page = out.read_text()
    assert "# Classical baselines tuned for the `stiction` rig" in page
    assert "`friction_viscous` = 700" in page
    # One pass from p_robust's gain lands on the frozen p_stiction (the search's first pass
    # already reaches it: its second changes nothing, docs/stiction_rig/baselines.md).
    kp = preset_settings("p_stiction")["kp"]
    assert f"| `p_stiction` | `kp` = {kp:g} |" in page
