"""Batched environments: equivalence with single environments, thread independence, and the
Gymnasium and SB3 vector contracts."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from exo_env import BowdenForceEnv, BowdenForceVectorEnv
from exo_env.sb3 import RustVecEnv

ENV_ID = "exo_env/BowdenForce-v0"
KWARGS = {"randomize": True, "episode_seconds": 0.12}


def actions_for(step: int, n: int) -> np.ndarray:
    i = np.arange(n)
    return (0.4 * np.sin(0.05 * step * (i + 1))).astype(np.float32).reshape(n, 1)


def test_env_i_is_bit_identical_to_a_single_env_over_episodes_with_resets():
    n, seed = 4, 21
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **KWARGS)
    obs, _ = venv.reset(seed=seed)
    singles = [BowdenForceEnv(**KWARGS) for _ in range(n)]
    [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    ends = 0
    for step in range(400):  # several 120-step episodes
        actions = actions_for(step, n)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(actions[i])
            assert r == rewards[i] and te == terminated[i] and tr == truncated[i]
            if te or tr:
                ends += 1
                np.testing.assert_array_equal(infos["final_obs"][i], o)
                assert infos["final_info"]["force"][i] == info["force"]
                o, info = env.reset()
            np.testing.assert_array_equal(obs[i], o)
            assert infos["force"][i] == info["force"]
    assert ends >= 3 * n


def run_batch(threads: int) -> str:
    code = (
        "import numpy as np, hashlib\n"
        "from exo_env.sb3 import RustVecEnv\n"
        "v = RustVecEnv(num_envs=300, seed=3, randomize=True, episode_seconds=0.05)\n"
        "h = hashlib.sha256(v.reset().tobytes())\n"
        "for k in range(150):\n"
        "    a = (0.3 * np.sin(0.1 * k + np.arange(300))).astype(np.float32)[:, None]\n"
        "    o, r, d, _ = v.step(a)\n"
        "    h.update(o.tobytes()); h.update(r.tobytes()); h.update(d.tobytes())\n"
        "print(h.hexdigest())\n"
    )
    env = {**os.environ, "RAYON_NUM_THREADS": str(threads)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_results_are_identical_for_one_and_two_threads():
    assert run_batch(1) == run_batch(2)


def test_gymnasium_vector_contract():
    n = 3
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **KWARGS)
    assert isinstance(venv, BowdenForceVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert venv.single_action_space == BowdenForceEnv().action_space
    obs, infos = venv.reset(seed=0)
    assert obs in venv.observation_space and obs.shape == (n, 13)
    assert infos["force"].shape == (n,) and infos["_force"].all()
    seen_end = False
    for _step in range(130):
        obs, rewards, terminated, truncated, infos = venv.step(venv.action_space.sample() * 0)
        assert obs in venv.observation_space
        assert rewards.shape == (n,) and terminated.dtype == bool
        if (terminated | truncated).any():
            seen_end = True
            assert infos["_final_obs"].tolist() == (terminated | truncated).tolist()
            for i in np.flatnonzero(truncated):
                assert infos["final_obs"][i] in venv.single_observation_space
                # The returned observation starts the next episode: reference at t = 0.
                assert not np.array_equal(obs[i], infos["final_obs"][i])
    assert seen_end
    # Per-environment seeds and reset options.
    obs_a, _ = venv.reset(seed=[5, 6, 7])
    obs_b, _ = venv.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    _, _ = venv.reset(seed=1, options={"params": {"mu_theta": 0.3}})
    assert all(venv.params(i)["mu_theta"] == 0.3 for i in range(n))


def _episodes(venv, steps, seed):
    """Per environment, the (obs, reward, terminated, truncated) of each step taken in an
    episode and the first observation of each episode, under actions that follow each
    environment's own step in its episode; under next-step autoreset, its reset steps
    are checked and folded in as the same-step batch reports them."""
    n = venv.num_envs
    next_step = venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=seed)
    record = [[("first", obs[i].copy())] for i in range(n)]
    at = np.zeros(n, dtype=int)
    waiting = np.zeros(n, dtype=bool)
    for _ in range(steps):
        actions = (0.3 * np.sin(0.07 * at * (np.arange(n) + 2)))[:, None]
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i in range(n):
            if waiting[i]:  # the reset step: the first observation, nothing earned
                assert (rewards[i], terminated[i], truncated[i]) == (0.0, False, False)
                record[i].append(("first", obs[i].copy()))
                waiting[i] = False
                continue
            ended = terminated[i] or truncated[i]
            last = infos["final_obs"][i] if ended and not next_step else obs[i]
            record[i].append((last.copy(), rewards[i], terminated[i], truncated[i]))
            if ended:
                at[i] = 0
                if next_step:
                    assert "final_obs" not in infos
                    waiting[i] = True
                else:
                    record[i].append(("first", obs[i].copy()))
            else:
                at[i] += 1
    return record


def test_next_step_autoreset_draws_the_same_episodes_and_serves_gymnasiums_wrappers():
    conditions = [{"episode_seconds": s} for s in (0.02, 0.05, 0.03)]
    same = _episodes(BowdenForceVectorEnv(conditions=conditions, randomize=True), 140, 3)
    nxt = BowdenForceVectorEnv(conditions=conditions, randomize=True, autoreset_mode="NextStep")
    assert nxt.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert BowdenForceVectorEnv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    got = _episodes(nxt, 140, 3)
    for i, (a, b) in enumerate(zip(same, got, strict=True)):
        assert sum(isinstance(e[0], str) for e in b) >= 3, i  # episodes begun by resets
        for x, y in zip(a[: len(b)], b, strict=True):
            assert len(x) == len(y)
            for u, v in zip(x, y, strict=True):
                np.testing.assert_array_equal(u, v)
    # Gymnasium's observation wrappers take it (they refuse same-step autoreset), and
    # make_vec passes the mode on.
    venv = gym.make_vec(
        ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.NEXT_STEP,
        episode_seconds=0.03,
    )
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.wrappers.vector.NormalizeObservation(BowdenForceVectorEnv(2))
    wrapped = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.wrappers.vector.NormalizeObservation(venv)
    )
    wrapped.reset(seed=0)
    lengths = []
    for _ in range(70):
        *_, infos = wrapped.step(np.zeros((2, 1)))
        if "episode" in infos:
            lengths.append(infos["episode"]["l"].tolist())
    assert lengths[0] == [30, 30]
    # The evaluation loop records the same-step episodes whatever the batch's own mode.
    from baselines import make_policy

    template = BowdenForceVectorEnv(conditions=conditions)

    runs = []
    for mode in AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP:
        venv = BowdenForceVectorEnv(conditions=conditions, autoreset_mode=mode)
        venv.reset(seed=1)
        runs.append(venv.run_episodes(make_policy("pd", template).core_policy(3)))
        assert venv.metadata["autoreset_mode"] == mode
    for key in ("force", "command", "length"):
        np.testing.assert_array_equal(runs[0][key], runs[1][key])


@pytest.mark.parametrize("mode", ["Disabled", AutoresetMode.DISABLED, "next_step", 1])
def test_an_autoreset_mode_the_batch_does_not_step_is_refused_by_name(mode):
    with pytest.raises(ValueError, match=r"autoreset_mode must be one of .*NEXT_STEP.*got"):
        BowdenForceVectorEnv(2, autoreset_mode=mode)


@pytest.mark.parametrize(
    "actions",
    [
        np.full((3, 1), np.nan, dtype=np.float32),
        np.full((3, 1), 2.0, dtype=np.float32),
        np.zeros((2, 1), dtype=np.float32),
        np.zeros((3, 2), dtype=np.float32),
        np.array([["a"], ["b"], ["c"]]),
    ],
)
def test_bad_action_batches_raise_value_error(actions):
    venv = BowdenForceVectorEnv(num_envs=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(actions)
    sb3 = RustVecEnv(num_envs=3, seed=0)
    sb3.reset()
    with pytest.raises(ValueError, match="actions"):
        sb3.step(actions)


def test_sb3_same_step_reset_semantics_and_attributes():
    venv = RustVecEnv(ENV_ID, num_envs=2, seed=4, **KWARGS)
    obs = venv.reset()
    single = BowdenForceEnv(**KWARGS)
    o_single, _ = single.reset(seed=5)
    np.testing.assert_array_equal(obs[1], o_single)
    for _step in range(120):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        o_single, r, te, tr, _ = single.step(np.zeros(1, dtype=np.float32))
        assert rewards[1] == np.float32(r)
    assert dones.all()
    assert infos[1]["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(infos[1]["terminal_observation"], o_single)
    assert venv.get_attr("dt") == [1e-3, 1e-3]
    assert venv.get_attr("params", 0)[0]["mu_theta"] != venv.get_attr("params", 1)[0]["mu_theta"]
    venv.set_attr("tag", "a", indices=[1])
    assert venv.get_attr("tag", [1]) == ["a"]
    with pytest.raises(AttributeError):
        venv.get_attr("nonexistent")
    with pytest.raises(AttributeError):
        venv.set_attr("dt", 1.0)
    options = {"params": {"slack": 0.0}}
    ((obs0, info0),) = venv.env_method("reset", indices=[0], seed=9, options=options)
    assert info0["params"]["slack"] == 0.0
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    assert venv.seed(10) == [10, 11]
    np.testing.assert_array_equal(venv.reset()[0], BowdenForceEnv(**KWARGS).reset(seed=10)[0])


def test_sb3_wrappers_monitor_and_normalize():
    venv = VecNormalize(VecMonitor(RustVecEnv(num_envs=4, seed=0, **KWARGS)))
    venv.reset()
    episodes = []
    for _ in range(250):
        _, rewards, dones, infos = venv.step(np.zeros((4, 1), dtype=np.float32))
        assert np.all(np.isfinite(rewards))
        episodes += [info["episode"] for info in infos if "episode" in info]
    assert len(episodes) >= 8
    assert all(e["l"] == 120 for e in episodes)


def test_unknown_env_id_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown environment id"):
        RustVecEnv("CartPole-v1", num_envs=2)


def test_one_configuration_per_environment_matches_single_envs():
    conditions = [
        {"reference": "knee", "params": {"mu_theta": 0.2}},
        {"reference": "hip", "params": {"spring_stiffness": 3e4}},
        {"reference": "multisine", "randomize": True},
    ]
    venv = BowdenForceVectorEnv(env_id="exo_env/BowdenForce-v0", conditions=conditions)
    assert venv.num_envs == 3
    seeds = [11, 5, 2_000_000_000]
    obs, _ = venv.reset(seed=seeds)
    singles = [BowdenForceEnv(**c) for c in conditions]
    single_obs = [e.reset(seed=s)[0] for e, s in zip(singles, seeds, strict=True)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-0.3, 0.5, size=(3, 1)).astype(np.float32)
        obs, rewards, *_ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, *_ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
    assert venv.params(1)["spring_stiffness"] == 3e4


def test_conditions_must_agree_on_the_observation():
    with pytest.raises(ValueError, match=r"conditions\[1\]"):
        BowdenForceVectorEnv(conditions=[{}, {"preview": [0.01]}])
    with pytest.raises(ValueError, match="at least one"):
        BowdenForceVectorEnv(conditions=[])


def test_results_are_identical_across_processes_and_batch_sizes():
    """The same seed gives the same trajectory in another process, and environment i of a
    large batch (stepped in parallel) equals environment i of a small one (stepped serially)."""
    assert run_batch(2) == run_batch(2)
    small = RustVecEnv(num_envs=3, seed=3, randomize=True, episode_seconds=0.05)
    large = RustVecEnv(num_envs=300, seed=3, randomize=True, episode_seconds=0.05)
    o_small, o_large = small.reset(), large.reset()
    np.testing.assert_array_equal(o_small, o_large[:3])
    for k in range(150):
        a = (0.3 * np.sin(0.1 * k + np.arange(300))).astype(np.float32)[:, None]
        o_small, r_small, d_small, _ = small.step(a[:3])
        o_large, r_large, d_large, _ = large.step(a)
        np.testing.assert_array_equal(o_small, o_large[:3])
        np.testing.assert_array_equal(r_small, r_large[:3])
        np.testing.assert_array_equal(d_small, d_large[:3])


def test_rustvecenv_infos_carry_the_documented_keys_like_the_gymnasium_vector_env():
    from exo_env.sb3 import RustVecEnv
    from exo_env.vector import INFO_KEYS, BowdenForceVectorEnv

    venv = RustVecEnv(num_envs=2, seed=0, episode_seconds=0.005)
    gvec = BowdenForceVectorEnv(num_envs=2, episode_seconds=0.005)
    venv.reset()
    gvec.reset(seed=0)
    for _ in range(5):
        venv.step_async(np.zeros((2, 1)))
        _, _, dones, infos = venv.step_wait()
        _, _, term, trunc, ginfo = gvec.step(np.zeros(2))
        for key in INFO_KEYS:
            # The last step of an episode that ended; the Gymnasium env keeps it in final_info.
            want = ginfo["final_info"][key] if dones.any() else ginfo[key]
            assert [i[key] for i in infos] == list(want)
    assert dones.all() and "terminal_observation" in infos[0]
    quiet = RustVecEnv(num_envs=2, seed=0, info_keys=())
    quiet.reset()
    quiet.step_async(np.zeros((2, 1)))
    assert quiet.step_wait()[3] == [{}, {}]
    with pytest.raises(ValueError, match="info_keys"):
        RustVecEnv(num_envs=2, info_keys=("torque",))


def test_registered_specs_give_the_episode_length():
    import gymnasium as gym

    assert gym.make("exo_env/BowdenForce-v0").spec.max_episode_steps == 3450
    env = gym.make("exo_env/BowdenForceResidual-v0", episode_seconds=2.0, action_repeat=4)
    assert env.spec.max_episode_steps == env.unwrapped.max_steps == 500
