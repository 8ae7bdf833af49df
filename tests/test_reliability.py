"""Faults from outside: Ctrl-C during long calls, odd numbers, memory, concurrent calls, and
states that a rejected call must leave as they were."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from exo_env import _core

# A child that sends itself SIGINT `delay` seconds into CALL (a statement run after the
# import), and prints the exception it got with the time from the signal to the exception.
# It installs Python's own SIGINT handler first: a child of a background job of a
# non-interactive shell (`make test &` in a script) inherits SIGINT ignored, and Python then
# installs none, so Ctrl-C would never reach the call.
CHILD = """
import os, signal, sys, threading, time
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
import exo_env._core as c
{setup}
sent = []
def kill():
    time.sleep({delay})
    sent.append(time.monotonic())
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=kill, daemon=True).start()
try:
    {call}
    print("finished", flush=True)
except BaseException as err:
    late = time.monotonic() - sent[0] if sent else -1.0
    print(type(err).__name__, round(late, 3), flush=True)
"""


def interrupted(setup: str, call: str, delay: float = 0.3) -> tuple[str, float]:
    code = CHILD.format(setup=textwrap.dedent(setup), call=call, delay=delay)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    words = out.stdout.split()
    return words[0], float(words[1]) if len(words) > 1 else -1.0


def test_a_rollout_stops_at_ctrl_c_with_keyboardinterrupt():
    # The first numpy conversion of the process happens after the signal: it is not a panic.
    kind, late = interrupted("env = c.CoreEnv(episode_seconds=3000.0)", "env.rollout('dob_ffpd')")
    assert kind == "KeyboardInterrupt"
    assert late < 0.2


def test_episodes_run_in_rust_stop_at_ctrl_c_inside_one_long_call():
    setup = """
    from exo_env.vector import BowdenForceVectorEnv
    from baselines import make_policy
    venv = BowdenForceVectorEnv(4, episode_seconds=3000.0)
    policy = make_policy("dob_ffpd", venv).core_policy(4)
    venv.reset(seed=0)
    """
    kind, late = interrupted(setup, "venv.run_episodes(policy, chunk=10**9)")
    assert kind == "KeyboardInterrupt"
    assert late < 0.2


def test_a_pretension_that_is_never_reached_stops_at_ctrl_c():
    setup = """
    env = c.CoreEnv(control_dt=1e-4, physics_substeps=100,
                    pretension={"force": 250.0, "timeout": 3600.0, "fast_forward": False})
    """
    kind, late = interrupted(setup, "env.reset(seed=0)")
    assert kind == "KeyboardInterrupt"
    assert late < 0.2


def test_an_interrupted_reset_leaves_an_environment_that_asks_for_a_reset():
    setup = """
    env = c.CoreEnv(control_dt=1e-4, physics_substeps=100,
                    pretension={"force": 250.0, "timeout": 3600.0, "fast_forward": False})
    def reset_then_step():
        try:
            env.reset(seed=0)
        except KeyboardInterrupt:
            pass
        env.step(0.0)
    """
    # The step after the interrupted reset is refused, not run on a half-reset rig.
    kind, _ = interrupted(setup, "reset_then_step()")
    assert kind == "RuntimeError"


def test_identification_stops_at_ctrl_c():
    setup = """
    t = np.arange(500_000) * 1e-5
    u = np.sin(2 * np.pi * 5 * t)
    y = np.sin(2 * np.pi * 5 * (t - 0.003))
    """
    call = "c.identify_velocity_loop(t, u, y, max_delay=0.5)"
    kind, late = interrupted(setup, call, delay=1.0)
    assert kind == "KeyboardInterrupt"
    assert late < 0.2


def test_identification_work_does_not_grow_with_the_sample_rate():
    # 1e-12 s samples and a 1 s delay range: ten delays per sample would be 1e13 fits; the grid
    # is capped, so this finishes (it ran for minutes before), with an error or a fit.
    t = np.arange(400) * 1e-12
    u = np.sin(2 * np.pi * 5e9 * t)
    start = time.monotonic()
    try:
        _core.identify_velocity_loop(t, u, np.roll(u, 3), max_delay=1.0, settle=0.0)
    except ValueError:
        pass
    assert time.monotonic() - start < 60.0


def test_a_pretension_force_at_or_above_the_safety_force_is_refused():
    with pytest.raises(ValueError, match=r"pretension\.force.*safety_force"):
        _core.CoreEnv(pretension={"force": 400.0}, safety_force=300.0)
    _core.CoreEnv(pretension={"force": 250.0}, safety_force=300.0)


def test_a_randomisation_range_is_checked_against_the_constraints_between_parameters():
    # damping must stay below 2 zeta omega_n J_e; a range whose top reaches it would make some
    # episodes fail to start, so it is refused when the environment is made.
    with pytest.raises(ValueError, match=r"randomize\[damping\]\.high"):
        _core.CoreEnv(randomize={"damping": (0.0, 0.012)})
    # ... and so is a range of the other parameters that brings the limit below the damping.
    with pytest.raises(ValueError, match=r"damping"):
        _core.CoreEnv(params={"damping": 0.009}, randomize={"inertia": (1e-6, 2e-6)})


def test_batch_actions_are_checked_in_float64_like_a_single_envs():
    from exo_env.vector import BowdenForceVectorEnv

    envs = BowdenForceVectorEnv(num_envs=2)
    envs.reset(seed=0)
    # 1 + 5e-8 rounds to 1.0 in float32: it must be refused, as the single env refuses it.
    with pytest.raises(ValueError, match=r"actions\[1\]"):
        envs.step(np.array([0.0, 1.00000005]))
    single = _core.CoreEnv()
    single.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        single.step(1.00000005)


@pytest.mark.parametrize("n", [-1, 0, 2**64, 2**70])
def test_num_envs_out_of_range_is_a_value_error(n):
    with pytest.raises(ValueError, match="num_envs"):
        _core.BatchCore(n, _core.CoreEnv())


def test_num_envs_is_bounded_by_the_memory_the_configuration_needs():
    # A 1 us physics step with a 20 ms loop delay needs a 20,000-sample delay line per
    # environment: ten million of them would need terabytes, so the bound is far lower.
    heavy = _core.CoreEnv(params={"loop_delay": 0.02}, physics_substeps=1000)
    with pytest.raises(ValueError, match=r"num_envs = 10000000 is out of range"):
        _core.BatchCore(10_000_000, heavy)
    _core.BatchCore(10_000_000 // 1000, heavy)


def test_a_step_while_another_runs_is_a_runtime_error_and_moves_nothing():
    from exo_env.vector import BowdenForceVectorEnv

    envs = BowdenForceVectorEnv(num_envs=3)
    obs, _ = envs.reset(seed=0)
    with envs._batch.exclusive("step"), pytest.raises(RuntimeError, match="another thread"):
        envs.step(np.zeros(3))
    infos = envs._infos()
    np.testing.assert_array_equal(infos["time"], 0.0)


def test_info_arrays_are_fresh_per_key_and_step():
    from exo_env.sb3 import RustVecEnv
    from exo_env.vector import BowdenForceVectorEnv

    envs = BowdenForceVectorEnv(num_envs=2)
    envs.reset(seed=0)
    a = envs.step(np.zeros(2))[4]
    b = envs.step(np.zeros(2))[4]
    a["_force"][0] = False
    assert a["_force_ref"][0] and b["_force"][0]
    venv = RustVecEnv(num_envs=2, seed=0)
    venv.reset()
    venv.step_async(np.zeros((2, 1)))
    first = venv.step_wait()[3]
    first[0]["mine"] = 1
    venv.step_async(np.zeros((2, 1)))
    second = venv.step_wait()[3]
    assert first[0] is not second[0] and "mine" not in second[0]


def test_a_table_reference_is_shared_by_a_batchs_environments():
    # A 40 MB smoothed table for 32 environments, reset twice: one copy, not 32 or 64.
    code = """
import resource, numpy as np, exo_env._core as c
t = np.linspace(0.0, 2400.0, 1000)
ref = {"name": "table", "times": t, "values": 20 + 10 * np.sin(t), "smoothing": 0.001}
env = c.CoreEnv(reference=ref, episode_seconds=0.01)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
batch = c.BatchCore(32, env)
obs = np.zeros((32, env.observation_dim), np.float32)
batch.reset(obs, seed=0)
batch.reset(obs, seed=1)
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) < 40e6, f"{int(out.stdout) / 1e6:.0f} MB for 32 environments"


def test_numpy_scalars_are_accepted_where_python_ones_are():
    import gymnasium as gym

    env = gym.make("exo_env/BowdenForceResidual-v0", observe_base=np.bool_(True))
    obs, _ = env.reset(seed=np.int64(3))
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, again)


@pytest.mark.parametrize("value", [2**70, 2**1100, -(2**70)])
def test_an_integer_beyond_64_bits_is_out_of_range(value):
    with pytest.raises(ValueError, match="physics_substeps .* is out of range"):
        _core.CoreEnv(physics_substeps=value)


def test_rustvecenv_seeds_and_indices_are_checked():
    from exo_env.sb3 import RustVecEnv

    with pytest.raises(ValueError, match="seed = -1 is out of range"):
        RustVecEnv(num_envs=2, seed=-1)
    venv = RustVecEnv(num_envs=2, seed=0)
    with pytest.raises(ValueError, match="indices: 5 is out of range"):
        venv.env_method("reset", indices=[5])
    with pytest.raises(ValueError, match="seed must be an integer"):
        venv.env_method("reset", seed="x")
    with pytest.raises(ValueError, match="indices"):
        venv.get_attr("dt", indices=[2])


def test_reference_values_refuse_a_non_finite_time():
    env = _core.CoreEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"times\[1\] must be finite"):
        env.reference_values(np.array([0.0, np.nan]))


def test_observations_stay_inside_the_observation_space_for_an_extreme_reference():
    from exo_env import BowdenForceEnv

    ref = {"name": "sweep", "amplitude": 1e4, "f0": 1000.0, "f1": 1000.0}
    env = BowdenForceEnv(reference=ref, safety_force=1e5, pretension=False)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        assert env.observation_space.contains(obs)
        obs = env.step(np.zeros(1, np.float32))[0]


def test_preview_horizons_get_distinct_names_or_a_clear_error():
    from exo_env import BowdenForceEnv

    env = BowdenForceEnv(preview=[0.0101, 0.0104, 0.05])
    previews = [n for n in env.observation_names if "preview" in n]
    assert previews == [
        "force_ref_preview_10.1ms",
        "force_ref_preview_10.4ms",
        "force_ref_preview_50ms",
    ]
    with pytest.raises(ValueError, match="preview"):
        BowdenForceEnv(preview=[0.0101, 0.01010001])


def test_render_history_is_bounded():
    from exo_env import BowdenForceEnv
    from exo_env.envs import RENDER_HISTORY

    env = BowdenForceEnv(render_mode="rgb_array", episode_seconds=30.0)
    env.reset(seed=0)
    for _ in range(RENDER_HISTORY + 10):
        env.step(np.zeros(1, np.float32))
    assert all(len(v) == RENDER_HISTORY for v in env._history.values())


def test_a_closed_environment_refuses_calls():
    from exo_env import BowdenForceEnv

    env = BowdenForceEnv()
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(1, np.float32))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


@pytest.mark.parametrize("harm", [0.0, 1.0])
def test_pickle_and_deepcopy_continue_bit_exactly(harm):
    import copy
    import pickle

    import gymnasium as gym

    env = gym.make("exo_env/BowdenForceResidual-v0", randomize=True, residual_harm=harm)
    env.reset(seed=3)
    env.reset()  # the copy must also continue the unseeded reset sequence
    for k in range(40):
        env.step(np.array([0.1 * np.sin(k)], np.float32))
    copies = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for k in range(60):
        a = np.array([0.2 * np.cos(k)], np.float32)
        want = env.step(a)
        for c in copies:
            got = c.step(a)
            np.testing.assert_array_equal(got[0], want[0])
            assert got[1:4] == want[1:4]
    want = env.reset()[0]
    for c in copies:
        np.testing.assert_array_equal(c.reset()[0], want)


def test_a_forked_child_steps_large_batches_without_leaking():
    # The parent steps a batch big enough for the thread pool; a child forked afterwards has
    # the pool's state but not its threads, and must not hand it jobs that never run.
    code = """
import os, numpy as np
from exo_env.vector import BowdenForceVectorEnv
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096
envs = BowdenForceVectorEnv(num_envs=64)
envs.reset(seed=0)
for _ in range(10):
    envs.step(np.zeros(64))
pid = os.fork()
if pid == 0:
    for _ in range(6000):
        envs.step(np.zeros(64))
    before = rss()
    for _ in range(30000):
        envs.step(np.zeros(64))
    print(rss() - before, flush=True)
    os._exit(0)
os.waitpid(pid, 0)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    # Before, each step leaked about 250 bytes: 7.5 MB over these steps.
    assert int(out.stdout) < 1_500_000, f"{int(out.stdout)} bytes over 30,000 steps"


def test_csv_references_name_their_encoding_and_header_errors(tmp_path):
    from exo_env.references import read_profile_csv

    bom = tmp_path / "bom.csv"
    bom.write_bytes("time,force\n0,5\n1,10\n".encode("utf-8-sig"))
    assert read_profile_csv(bom) == ([0.0, 1.0], [5.0, 10.0])
    latin = tmp_path / "latin.csv"
    latin.write_bytes("time,force,note\n0,5,caf\xe9\n1,10,x\n".encode("latin-1"))
    with pytest.raises(ValueError, match="not UTF-8"):
        read_profile_csv(latin)
    twice = tmp_path / "twice.csv"
    twice.write_text("time,force,force\n0,5,6\n1,10,11\n")
    with pytest.raises(ValueError, match="'force' 2 times"):
        read_profile_csv(twice)


def test_a_large_batch_reset_stops_at_ctrl_c_and_asks_for_a_new_reset():
    setup = """
    template = c.CoreEnv()
    batch = c.BatchCore(200_000, template)
    obs = np.zeros((200_000, template.observation_dim), np.float32)
    out = (obs, np.zeros(200_000), np.zeros(200_000, bool), np.zeros(200_000, bool), obs.copy())
    def reset_then_step():
        try:
            batch.reset(obs, seed=0)
        except KeyboardInterrupt:
            print("KeyboardInterrupt", round(time.monotonic() - sent[0], 3))
        batch.step(np.zeros(200_000), *out)
    """
    code = CHILD.format(setup=textwrap.dedent(setup), call="reset_then_step()", delay=0.5)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = out.stdout.splitlines()
    first, late = lines[0].split()
    assert first == "KeyboardInterrupt" and float(late) < 0.2, out.stdout + out.stderr
    # The step after it is refused: no environment runs a half-reset batch's episode.
    assert lines[1].split()[0] == "RuntimeError", out.stdout


def test_a_large_batch_step_stops_at_ctrl_c_and_asks_for_a_reset():
    # A signal that arrives after a step's last poll (the core polls every 20 ms) is raised by
    # Python between two steps, with the batch whole: the next step then runs. The child tries
    # again until a signal lands inside a step, and reports every try.
    setup = """
    n = 200_000
    template = c.CoreEnv()
    batch = c.BatchCore(n, template)
    obs = np.zeros((n, template.observation_dim), np.float32)
    batch.reset(obs, seed=0)
    out = (obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), obs.copy())
    def tries():
        for attempt in range(8):
            if attempt > 0:
                threading.Thread(target=kill, daemon=True).start()
            try:
                while True:
                    batch.step(np.zeros(n), *out)
            except KeyboardInterrupt:
                late = round(time.monotonic() - sent[-1], 3)
            try:
                batch.step(np.zeros(n), *out)
                print("between", late, flush=True)
            except RuntimeError:
                print("inside", late, flush=True)
                return
    """
    code = CHILD.format(setup=textwrap.dedent(setup), call="tries()", delay=0.7)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = [line.split() for line in out.stdout.splitlines()]
    assert lines and all(float(late) < 0.2 for _, late in lines[:-1]), out.stdout + out.stderr
    # Every signal is honoured within 0.2 s; one that stopped a step midway (some environments
    # had stepped and others not) leaves a batch that refuses to step until it is reset.
    assert [kind for kind, _ in lines[:-2]] == ["between"] * (len(lines) - 2), out.stdout
    assert lines[-2][0] == "inside" and float(lines[-2][1]) < 0.2, out.stdout
    assert lines[-1][0] == "finished", out.stdout + out.stderr


def test_the_long_stress_run_stops_at_ctrl_c():
    kind, late = interrupted("", "c.stress_long(10_000_000)")
    assert kind == "KeyboardInterrupt"
    assert late < 0.2
