"""The install profiles, each from a fresh virtual environment: the core install (no torch, no
stable-baselines3) runs the environments, the classical baselines, exo-evaluate and exo-bench
for classical policies, and says which extra a learned policy needs; the wheel is one abi3 wheel
for every CPython >= 3.10."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# One core install for the module: under pytest-xdist (`--dist loadgroup`, as `make test` runs
# it) its tests stay on one worker.
pytestmark = pytest.mark.xdist_group("core_install")


@pytest.fixture(scope="module")
def core_venv(tmp_path_factory) -> Path:
    dist = tmp_path_factory.mktemp("dist")
    maturin = Path(sys.executable).with_name("maturin")
    env = {**os.environ, "PYO3_PYTHON": sys.executable}
    # The wheel of the release build `make build` leaves (same profile and features, so cargo
    # rebuilds nothing; the `testing` feature adds only fault-injection hooks, which nothing here
    # calls): what is checked is the wheel's tag and the core install's dependencies.
    subprocess.run(
        [
            str(maturin),
            "build",
            "--release",
            "--features",
            "testing",
            "--quiet",
            "--out",
            str(dist),
        ],
        cwd=ROOT,
        env=env,
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("*.whl")
    assert "-cp310-abi3-" in wheel.name, wheel.name
    where = tmp_path_factory.mktemp("core") / "venv"
    venv.create(where, with_pip=True)
    subprocess.run(
        [str(where / "bin" / "pip"), "install", "--quiet", str(wheel)],
        check=True,
        capture_output=True,
    )
    return where / "bin"


def run(bin_dir: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(bin_dir / args[0]), *args[1:]], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_the_core_install_has_no_torch_and_runs_the_environments(core_venv, tmp_path):
    code = (
        "import sys, gymnasium as gym, exo_env, baselines\n"
        "env = gym.make('exo_env/BowdenForceResidual-v0')\n"
        "env.reset(seed=0); env.step(env.action_space.sample())\n"
        "policy = baselines.make_policy('dob_ffpd', exo_env.BowdenForceEnv())\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "import importlib.util as u; assert u.find_spec('torch') is None\n"
        "print('ok')\n"
    )
    out = run(core_venv, "python", "-c", code, cwd=tmp_path)
    assert out.stdout.strip() == "ok", out.stderr


def bench(bin_dir: Path, policy: str, tmp_path: Path, heldout: int = 0):
    """exo-bench in the core install: ``policy`` on a one-cell grid."""
    grid = ["--mu-theta", "0.5", "--stiffness", "1e4", "--references", "knee", "--seeds", "1"]
    args = ["--policy", policy, *grid, "--heldout", str(heldout), "--out", str(tmp_path / "bench")]
    return run(bin_dir, "exo-bench", *args, "--no-progress", cwd=tmp_path)


def test_the_core_install_benchmarks_and_evaluates_classical_policies(core_venv, tmp_path):
    for cli in ("exo-bench", "exo-evaluate", "exo-train", "exo-sweep"):
        out = run(core_venv, cli, "--help", cwd=tmp_path)
        assert out.returncode == 0, (cli, out.stderr)
    out = bench(core_venv, "baseline:pd", tmp_path, heldout=2)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "bench" / "report.md").exists()
    out = run(core_venv, "exo-evaluate", "baseline:pd", "--episodes", "2", cwd=tmp_path)
    assert out.returncode == 0, out.stderr


def test_a_learned_policy_without_torch_names_the_extra_to_install(core_venv, tmp_path):
    out = bench(core_venv, "pretrained:residual_ppo", tmp_path)
    assert out.returncode == 2, out.stderr
    assert "train" in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_an_exported_agent_runs_in_the_core_install(core_venv, tmp_path):
    from agents import export

    export.export("residual_ppo_adaptive", tmp_path / "export")
    out = bench(core_venv, f"rust:{tmp_path / 'export'}", tmp_path)
    assert out.returncode == 0, out.stderr
    assert "export" in (tmp_path / "bench" / "report.md").read_text()
