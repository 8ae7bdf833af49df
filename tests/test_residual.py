"""The residual environment BowdenForceResidual-v0: zero residual is the base policy bit for
bit, single and batched; options and errors."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from baselines import make_policy
from exo_env import BowdenForceResidualEnv
from exo_env.sb3 import RustVecEnv

PLAIN, RESIDUAL = "exo_env/BowdenForce-v0", "exo_env/BowdenForceResidual-v0"
KWARGS = {"randomize": True, "episode_seconds": 0.3}


def test_zero_residual_reproduces_dob_ffpd_bit_for_bit():
    plain, residual = gym.make(PLAIN, **KWARGS), gym.make(RESIDUAL, **KWARGS)
    policy = make_policy("dob_ffpd", plain)
    op, _ = plain.reset(seed=7)
    orr, _ = residual.reset(seed=7)
    start = True
    for _ in range(1200):  # four episodes
        action, _ = policy.predict(op, episode_start=start)
        start = False
        assert orr[-1] == action[0]  # the observed base command is the policy's action
        op, rp, tp, trp, _ = plain.step(action)
        orr, rr, tr, trr, _ = residual.step(np.zeros(1, dtype=np.float32))
        np.testing.assert_array_equal(op, orr[:-1])
        assert (rp, tp, trp) == (rr, tr, trr)
        if tp or trp:
            op, _ = plain.reset()
            orr, _ = residual.reset()
            start = True


def test_zero_residual_reproduces_dob_ffpd_batched():
    n = 5
    plain = RustVecEnv(PLAIN, num_envs=n, seed=2, **KWARGS)
    residual = RustVecEnv(RESIDUAL, num_envs=n, seed=2, **KWARGS)
    policy = make_policy("dob_ffpd", plain)
    op, orr = plain.reset(), residual.reset()
    starts = np.ones(n, dtype=bool)
    for _ in range(700):
        actions, _ = policy.predict(op, episode_start=starts)
        op, rp, dp, _ = plain.step(actions)
        orr, rr, dr, _ = residual.step(np.zeros((n, 1), dtype=np.float32))
        np.testing.assert_array_equal(op, orr[:, :-1])
        np.testing.assert_array_equal(rp, rr)
        np.testing.assert_array_equal(dp, dr)
        starts = dp


def test_residual_env_passes_the_env_checker():
    env = gym.make(RESIDUAL, randomize=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_the_residual_moves_the_command_by_alpha():
    env = BowdenForceResidualEnv(residual_scale=0.5, pretension=False)
    env.reset(seed=0)
    base = env.base_command
    _, _, _, _, info = env.step(np.full(1, 0.4, dtype=np.float32))
    a = float(np.float32(0.4))
    assert info["command"] == pytest.approx((base + 0.5 * a) * 26.179938779914941, rel=1e-12)
    clipped = BowdenForceResidualEnv(residual_scale=2.0, pretension=False)
    clipped.reset(seed=0)
    _, _, _, _, info = clipped.step(np.ones(1, dtype=np.float32))
    assert info["command"] == pytest.approx(26.179938779914941)  # clipped to the servo's range


def test_the_residual_penalty_is_minus_w_a_squared_and_zero_at_zero():
    weighted = gym.make(RESIDUAL, residual_weight=0.5, **KWARGS)
    plain = gym.make(RESIDUAL, **KWARGS)
    weighted.reset(seed=3)
    plain.reset(seed=3)
    for a in (0.0, 0.2, -0.4):
        action = np.array([a], np.float32)
        _, r_w, _, _, info_w = weighted.step(action)
        _, r_p, _, _, info_p = plain.step(action)
        assert info_w["reward_residual"] == pytest.approx(-0.5 * float(action[0]) ** 2)
        assert info_p["reward_residual"] == 0.0
        assert r_w == r_p + info_w["reward_residual"]
        assert info_w["force"] == info_p["force"]  # the penalty changes no physics


def test_the_harm_penalty_charges_only_the_error_the_residual_adds_over_its_base():
    harmed = gym.make(RESIDUAL, residual_harm=2.0, randomize=True, episode_seconds=0.3)
    plain = gym.make(RESIDUAL, randomize=True, episode_seconds=0.3)
    # At zero action the shadow is the episode itself: the same noise, no harm.
    for env in (harmed, plain):
        env.reset(seed=5)
    zero = np.zeros(1, np.float32)
    for _ in range(50):
        _, r_h, _, _, info_h = harmed.step(zero)
        _, r_p, _, _, info_p = plain.step(zero)
        assert info_h["reward_tracking_base"] == info_h["reward_tracking"]
        assert info_h["reward_harm"] == 0.0 and r_h == r_p
    # A residual that pulls the cable away from the reference adds error: charged λ times.
    charged = 0
    for _ in range(200):
        _, r, terminated, truncated, info = harmed.step(np.full(1, 0.8, np.float32))
        excess = max(0.0, info["reward_tracking_base"] - info["reward_tracking"])
        assert info["reward_harm"] == pytest.approx(-2.0 * excess, abs=1e-15)
        charged += info["reward_harm"] < 0.0
        parts = info["reward_tracking"] + info["reward_rate"] + info["reward_safety"]
        parts += info["reward_shaping"]
        assert r == pytest.approx(parts + info["reward_residual"] + info["reward_harm"])
        if terminated or truncated:
            break
    assert charged > 100
    # The shadow follows every reset, the next episode's draw included.
    harmed.reset()
    _, _, _, _, info = harmed.step(zero)
    assert info["reward_tracking_base"] == info["reward_tracking"]


def test_the_gate_leaves_a_slack_cable_to_the_base():
    # A slack cable at rest: the reading is below the gate, the residual is not applied.
    gated = BowdenForceResidualEnv(residual_scale=0.5, residual_gate=2.0, pretension=False)
    gated.reset(seed=0)
    base = gated.base_command
    _, _, _, _, info = gated.step(np.full(1, -0.4, dtype=np.float32))
    assert info["force_measured"] < 2.0
    assert info["command"] == pytest.approx(base * 26.179938779914941, rel=1e-12)
    # Taut (pre-tensioned to 5 N): applied.
    taut = BowdenForceResidualEnv(residual_scale=0.5, residual_gate=2.0)
    _, info = taut.reset(seed=0)
    base = taut.base_command
    _, _, _, _, info = taut.step(np.full(1, -0.4, dtype=np.float32))
    a = float(np.float32(-0.4))
    assert info["command"] == pytest.approx((base + 0.5 * a) * 26.179938779914941, rel=1e-12)


def test_the_deadband_leaves_the_base_alone_bit_for_bit_and_passes_larger_actions_on():
    # Actions within the deadband: the same episode as the base alone, to the bit.
    banded = BowdenForceResidualEnv(residual_scale=0.5, residual_deadband=0.1)
    alone = BowdenForceResidualEnv(residual_scale=0.5)
    obs_b, _ = banded.reset(seed=3)
    obs_a, _ = alone.reset(seed=3)
    rng = np.random.default_rng(0)
    zero = np.zeros(1, dtype=np.float32)
    for _ in range(300):
        a = rng.uniform(-0.1, 0.1, size=1).astype(np.float32)
        obs_b, r_b, _, _, info_b = banded.step(a)
        obs_a, r_a, _, _, info_a = alone.step(zero)
        assert np.array_equal(obs_b, obs_a) and info_b["command"] == info_a["command"]
    # Past it: the excess, rescaled so that a = ±1 still adds the whole α.
    for a in (0.4, -0.4, 1.0):
        base = banded.base_command
        _, _, _, _, info = banded.step(np.full(1, a, dtype=np.float32))
        x = float(np.float32(a))
        expected = np.clip(base + 0.5 * np.sign(x) * (abs(x) - 0.1) / 0.9, -1.0, 1.0)
        assert info["command"] == pytest.approx(expected * 26.179938779914941, rel=1e-12)
    with pytest.raises(ValueError, match=r"residual_deadband.*0 <= residual_deadband <= 0.9"):
        BowdenForceResidualEnv(residual_deadband=0.95)


def test_the_supervisor_leaves_a_base_that_tracks_within_its_floor_alone():
    # A floor no error reaches: any action gives the base-only episode, to the bit.
    kw = {"residual_scale": 0.5, "randomize": True}
    held = BowdenForceResidualEnv(residual_error_floor=100.0, **kw)
    alone = BowdenForceResidualEnv(**kw)
    obs_h, _ = held.reset(seed=5)
    obs_a, _ = alone.reset(seed=5)
    rng = np.random.default_rng(1)
    zero = np.zeros(1, dtype=np.float32)
    for _ in range(300):
        obs_h, _, _, _, info_h = held.step(rng.uniform(-1, 1, size=1).astype(np.float32))
        obs_a, _, _, _, info_a = alone.step(zero)
        assert np.array_equal(obs_h, obs_a) and info_h["command"] == info_a["command"]
    # A floor the errors cross (an agent that pays out): the command is the base's plus
    # α s a, with s = clamp(ē/e₀ − 1, 0, 1) and ē the running RMS of reference − reading.
    floor, window = 2.0, 0.05
    env = BowdenForceResidualEnv(
        residual_scale=0.5, residual_error_floor=floor, residual_error_window=window
    )
    env.reset(seed=2)
    mean_square, shares = 0.0, []
    a = float(np.float32(-0.6))
    for _ in range(400):
        base = env.base_command
        share = min(max(np.sqrt(mean_square) / floor - 1.0, 0.0), 1.0)
        _, _, terminated, truncated, info = env.step(np.full(1, a, dtype=np.float32))
        expected = np.clip(base + 0.5 * share * a, -1.0, 1.0) * 26.179938779914941
        assert info["command"] == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert info["residual_share"] == pytest.approx(share, rel=1e-9, abs=1e-12)
        shares.append(share)
        e = info["force_ref"] - info["force_measured"]
        mean_square += min(1e-3 / window, 1.0) * (e * e - mean_square)
        if terminated or truncated:
            break
    assert shares[0] == 0.0 and max(shares) == 1.0 and any(0.0 < s < 1.0 for s in shares)
    with pytest.raises(ValueError, match=r"residual_error_floor.*0 <= residual_error_floor <= 100"):
        BowdenForceResidualEnv(residual_error_floor=-1.0)
    with pytest.raises(ValueError, match=r"residual_error_window.*0.001 <= residual_error_window"):
        BowdenForceResidualEnv(residual_error_window=0.0)


def test_the_warmup_brings_the_residual_in_over_the_start_of_an_episode():
    # With a warm-up of 0.25 s the first command is the base's whatever the action; command k
    # is the base's plus α·min(1, k·Δt/T_w)·a, and from 0.25 s on the whole residual acts.
    warmup, dt, a = 0.25, 1e-3, float(np.float32(0.4))
    env = BowdenForceResidualEnv(residual_scale=0.5, randomize=True, residual_warmup=warmup)
    alone = BowdenForceResidualEnv(residual_scale=0.5, randomize=True)
    env.reset(seed=7)
    alone.reset(seed=7)
    zero = np.zeros(1, dtype=np.float32)
    assert env.step(np.ones(1, np.float32))[4]["command"] == alone.step(zero)[4]["command"]
    for k in range(1, 400):
        base = env.base_command
        _, _, terminated, truncated, info = env.step(np.full(1, a, dtype=np.float32))
        ramp = min(1.0, k * dt / warmup)
        expected = np.clip(base + 0.5 * ramp * a, -1.0, 1.0) * 26.179938779914941
        assert info["command"] == pytest.approx(expected, rel=1e-9, abs=1e-12), k
        assert not (terminated or truncated)
    # A reset starts the warm-up again.
    env.reset(seed=7)
    alone.reset(seed=7)
    assert env.step(np.ones(1, np.float32))[4]["command"] == alone.step(zero)[4]["command"]
    with pytest.raises(ValueError, match=r"residual_warmup.*0 <= residual_warmup <= 100"):
        BowdenForceResidualEnv(residual_warmup=-0.5)


def _feedback_episode(gain: float, base: str, **kw) -> tuple[float, list[float], list[float]]:
    """The knee-gait episode of the nominal rig with a residual that adds ``gain`` times the
    observed tracking error (reference minus reading, scaled): its RMS error (N), commands and
    the supervisor's shares."""
    env = BowdenForceResidualEnv(base=base, residual_scale=0.5, reference="knee", **kw)
    obs, _ = env.reset(seed=3)
    i = list(env.observation_names).index("tracking_error")
    errors, commands, shares, done = [], [], [], False
    while not done:
        action = np.clip(gain * obs[i : i + 1], -1.0, 1.0).astype(np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        errors.append(info["force_ref"] - info["force"])
        commands.append(info["command"])
        shares.append(info["residual_share"])
        done = terminated or truncated
    return float(np.sqrt(np.mean(np.square(errors)))), commands, shares


@pytest.mark.parametrize("split", [False, True])
def test_the_monitor_holds_back_a_residual_that_raises_the_error_and_passes_one_that_lowers_it(
    split,
):
    # Against the error (a = −2 e): unsupervised it raises DOB+FFPD's error by a fifth; the
    # monitor keeps the episode the base's within 0.5 %, its first command the base's own.
    # Split, it judges the pulls and the releases apart, and does the same for a residual that
    # pulls and releases alike.
    monitor = {"residual_monitor_rate": 2.0, "residual_monitor_split": split}
    base, base_commands, unsupervised = _feedback_episode(0.0, "dob_ffpd")
    plain, _, _ = _feedback_episode(-2.0, "dob_ffpd")
    held, held_commands, shares = _feedback_episode(-2.0, "dob_ffpd", **monitor)
    assert plain > 1.1 * base
    assert held < 1.005 * base
    assert held_commands[0] == base_commands[0]
    # info["residual_share"] is the monitor's factor: zero at the start and small throughout
    # here (the correlation is noisy where the gait is quiet; split, each factor's correlation
    # rests on half the contributions, and its largest excursion is 0.31); the whole residual
    # without a supervisor.
    assert shares[0] == 0.0 and np.mean(shares) < 0.1 and max(shares) < (0.4 if split else 0.3)
    assert set(unsupervised) == {1.0}
    # Along the error (a = 0.5 e) on PD, which it helps: the monitor lets it in.
    base, _, _ = _feedback_episode(0.0, "pd")
    plain, _, _ = _feedback_episode(0.5, "pd")
    passed, _, shares = _feedback_episode(0.5, "pd", **monitor)
    assert plain < 0.97 * base and passed < 0.97 * base
    assert shares[0] < 0.01 and max(shares) > 0.9
    # The share rises no faster than γ = 2 per second.
    assert all(s <= 2.0 * 1e-3 * (k + 1) + 1e-12 for k, s in enumerate(shares))
    # The plain environment has no residual.
    plain_env = gym.make(PLAIN)
    plain_env.reset(seed=0)
    assert plain_env.step(np.zeros(1, np.float32))[4]["residual_share"] == 0.0
    for name, value, allowed in (
        ("residual_monitor_rate", -1.0, "0 <= residual_monitor_rate <= 100"),
        ("residual_monitor_window", 0.0, "0.001 <= residual_monitor_window <= 100"),
        ("residual_monitor_delay", 0.5, "0 <= residual_monitor_delay <= 0.25"),
    ):
        with pytest.raises(ValueError, match=rf"{name}.*{allowed}"):
            BowdenForceResidualEnv(**{name: value})
    with pytest.raises((TypeError, ValueError), match="residual_monitor_split"):
        BowdenForceResidualEnv(residual_monitor_split=0.5)


def test_the_latched_gate_keeps_the_residual_off_until_the_reading_is_back_above_twice_the_gate():
    # A gate at 10 N, which the knee gait's 5 N troughs cross: judged alone, the residual is
    # back as soon as a reading passes 10 N; latched, only above 20 N.
    common = {"residual_scale": 1.0, "residual_gate": 10.0, "episode_seconds": 2.0}
    shares = {}
    for latch in (False, True):
        env = BowdenForceResidualEnv(**common, residual_gate_latch=latch)
        env.reset(seed=0)
        rows = []
        for _ in range(2000):
            _, _, term, trunc, info = env.step(np.full(1, 0.01, np.float32))
            rows.append((info["force_measured"], info["residual_share"]))
            if term or trunc:
                break
        shares[latch] = np.array(rows)
    force, share = shares[True][:, 0], shares[True][:, 1]
    # The share a period reports follows the readings before it: the latch closes after a
    # reading at or below 10 N and opens after one above 20 N.
    closed = np.flatnonzero(share[1:] == 0.0) + 1
    assert len(closed) > 0 and np.all(force[closed - 1] <= 20.0)
    between = np.flatnonzero((force[:-1] > 10.0) & (force[:-1] <= 20.0)) + 1
    assert np.any(share[between] == 0.0) and np.all(shares[False][:, 1] > 0.0)
    assert np.all(share[np.flatnonzero(force[:-1] > 20.0) + 1] > 0.0)
    with pytest.raises((TypeError, ValueError), match="residual_gate_latch"):
        BowdenForceResidualEnv(residual_gate_latch=0.5)
    with pytest.raises(ValueError, match=r"residual_gate_latch.*needs residual_gate > 0"):
        BowdenForceResidualEnv(residual_gate_latch=True)


def test_options_and_errors():
    env = BowdenForceResidualEnv(base="pd", observe_base=False)
    assert env.observation_space.shape == (13,)
    with pytest.raises(ValueError, match="lqr"):
        BowdenForceResidualEnv(base="lqr")
    with pytest.raises(ValueError, match="residual_scale"):
        BowdenForceResidualEnv(residual_scale=-1.0)
    with pytest.raises(ValueError, match="kp"):
        BowdenForceResidualEnv(base="p", base_settings={"kp": -1.0})
    with pytest.raises(ValueError, match="observe_base"):
        BowdenForceResidualEnv(observe_base="yes")
    with pytest.raises(ValueError, match="residual_scale"):
        gym.make(PLAIN, residual_scale=0.1)
