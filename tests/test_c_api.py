"""The C ABI (rust/exo_ffi): the example program is built against the static library and run
against the simulated rig; its episodes are the Python environment's, to rounding."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FFI = ROOT / "rust" / "exo_ffi"
EXPORT = ROOT / "agents" / "pretrained" / "residual_ppo_adaptive" / "export"

pytestmark = pytest.mark.xdist_group("c_example")  # one build of the example


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler (cc) is needed to build the C example"
    # The static library of the test build `make test-rust` leaves (`cargo test --all-features`,
    # the same command, so that `make test` builds nothing here); the example's timings are the
    # release build's (docs/deployment.md).
    built = subprocess.run(
        ["cargo", "test", "--all-features", "--no-run", "--quiet", "--message-format=json"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    )
    messages = [json.loads(line) for line in built.stdout.splitlines()]
    (library,) = {
        Path(name)
        for message in messages
        if message["reason"] == "compiler-artifact"
        for name in message["filenames"]
        if Path(name).name == "libexo.a"
    }
    out = tmp_path_factory.mktemp("c") / "residual_loop"
    source = FFI / "examples" / "residual_loop.c"
    flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-I", str(FFI / "include")]
    libraries = [str(library), "-lm", "-lpthread", "-ldl"]
    subprocess.run([cc, *flags, str(source), *libraries, "-o", str(out)], check=True)
    return out


def run(example: Path, *args: str) -> dict:
    done = subprocess.run(
        [str(example), *args], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def python_rmse(policy, env, seed: int) -> tuple[int, float]:
    obs, _ = env.reset(seed=seed)
    errors, done, start = [], False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(1))
        errors.append(info["force_ref"] - info["force"])
        done = terminated or truncated
    return len(errors), float(np.sqrt(np.mean(np.square(errors))))


def test_the_c_loop_gives_the_python_environments_episode_of_the_exported_agent(example):
    from exo_env.learned import ExportedPolicy

    policy = ExportedPolicy(EXPORT)
    for seed in (7, 21):
        out = run(example, str(EXPORT), str(seed), "--fast")
        steps, rmse = python_rmse(policy, policy.make_env(), seed)
        assert out["steps"] == steps
        assert out["rmse"] == pytest.approx(rmse, rel=1e-12)


def test_the_c_library_reads_the_mean_clip_as_python_does(example, tmp_path):
    """An export whose mean is bounded before its squash (SAC's gSDE ``clip_mean``; here put on
    the shipped residual's mean, tightly enough to change its episode) runs the same in C."""
    from exo_env.learned import ExportedPolicy

    bounded = tmp_path / "bounded"
    shutil.copytree(EXPORT, bounded)
    manifest = json.loads((bounded / "manifest.json").read_text())
    (bounded / "manifest.json").write_text(json.dumps({**manifest, "mean_clip": 0.05}))
    policy = ExportedPolicy(bounded)
    out = run(example, str(bounded), "7", "--fast")
    steps, rmse = python_rmse(policy, policy.make_env(), 7)
    assert out["steps"] == steps and out["rmse"] == pytest.approx(rmse, rel=1e-12)
    assert out["rmse"] != run(example, str(EXPORT), "7", "--fast")["rmse"]


def test_the_c_loop_runs_a_classical_preset_as_the_python_policy_does(example):
    from baselines import make_policy
    from exo_env import BowdenForceEnv

    env = BowdenForceEnv()
    out = run(example, "preset:dob_ffpd", "3", "--fast")
    steps, rmse = python_rmse(make_policy("dob_ffpd", env), env, 3)
    assert out["steps"] == steps
    assert out["rmse"] == pytest.approx(rmse, rel=1e-12)


def test_the_wall_clock_loop_reports_latency_and_jitter_and_keeps_the_episode(example):
    fast = run(example, str(EXPORT), "7", "--fast")
    timed = run(example, str(EXPORT), "7", "--sleep")
    assert timed["mode"] == "sleep" and timed["rmse"] == fast["rmse"]
    for key in ("latency_us", "jitter_us"):
        assert 0 < timed[key]["p50"] <= timed[key]["p99"] <= timed[key]["max"]


def test_what_the_library_refuses_it_names(example, tmp_path):
    done = subprocess.run([str(example), str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 1 and "manifest.json" in done.stderr
    done = subprocess.run([str(example), "preset:nope"], capture_output=True, text=True)
    assert done.returncode == 1 and "unknown controller preset" in done.stderr
    done = subprocess.run([str(example), "preset:dob_ffpd_oracle"], capture_output=True, text=True)
    assert done.returncode == 1 and "oracle" in done.stderr
    bad = tmp_path / "bad"
    shutil.copytree(EXPORT, bad)
    manifest = json.loads((bad / "manifest.json").read_text())
    manifest["observation_names"] = manifest["observation_names"][:-1]
    (bad / "manifest.json").write_text(json.dumps(manifest))
    done = subprocess.run([str(example), str(bad)], capture_output=True, text=True)
    assert done.returncode == 1 and "observation_names" in done.stderr
    original = json.loads((EXPORT / "manifest.json").read_text())
    for field, value in (("mean_clip", -1.0), ("squash", "sigmoid")):
        (bad / "manifest.json").write_text(json.dumps({**original, field: value}))
        done = subprocess.run([str(example), str(bad)], capture_output=True, text=True)
        assert done.returncode == 1 and f"field {field}" in done.stderr, done.stderr
