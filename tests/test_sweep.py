"""Sweeps on Ray Tune (the `sweep` extra): a tiny two-trial sweep, resume, the Ray benchmark
backend, and malformed sweep files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytest.importorskip("ray")

from agents.config import TrainConfig, load_hyperparams  # noqa: E402
from agents.sweep import Sweep, SweepError, main, run_sweep  # noqa: E402
from exo_bench import Grid, run_benchmark  # noqa: E402

TINY = {
    "name": "tiny",
    "algos": ["ppo"],
    "env_ids": ["exo_env/BowdenForceResidual-v0"],
    "seeds": [0],
    "timesteps": 512,
    "grid": {"env_kwargs.residual_scale": [0.2, 0.5], "n_steps": [128], "batch_size": [64]},
    "n_envs": 2,
    "eval_freq": 256,
    "eval_episodes": 1,
    "test_episodes": 2,
}


def test_a_two_trial_sweep_writes_its_table_and_best_models_and_resumes(tmp_path):
    rows = run_sweep(Sweep.from_dict(TINY), tmp_path, cpus=2, verbose=0)
    assert len(rows) == 2 and all(r["seeds"] == 1 and r["failed"] == 0 for r in rows)
    out = tmp_path / "tiny"
    trials = list(csv.DictReader((out / "trials.csv").open()))
    assert len(trials) == 2 and {t["status"] for t in trials} == {"ok"}
    assert all(float(t["test_rmse"]) > 0 and int(t["timesteps"]) >= 512 for t in trials)
    # The test set ran through each trial's export, in Rust.
    assert {t["test_runtime"] for t in trials} == {"rust"}
    assert all((Path(t["run"]) / "export" / "manifest.json").is_file() for t in trials)
    # Each trial trained the TrainConfig of its grid point (no command line in between).
    for t in trials:
        config = TrainConfig.load(Path(t["run"]) / "config.yml")
        scale = json.loads(t["overrides"])["env_kwargs.residual_scale"]
        defaults = load_hyperparams("ppo", "exo_env/BowdenForceResidual-v0")["env_kwargs"]
        assert config.env_kwargs == {**defaults, "residual_scale": scale}
        assert (config.n_envs, config.hyperparams["n_steps"], config.eval_freq) == (2, 128, 256)
        assert config.command == f"exo-sweep (sweep 'tiny', trial {Path(t['run']).name})"
    table = (out / "results.md").read_text()
    assert "residual_scale=0.2" in table and "residual_scale=0.5" in table
    for r in rows:
        best = out / "best" / r["configuration"]
        assert {"model.zip", "config.yml", "README.md", "training_curve.png", "results.json"} <= {
            p.name for p in best.iterdir()
        }
    # Resuming a finished sweep restores its state and reruns nothing.
    again = run_sweep(Sweep.from_dict(TINY), tmp_path, cpus=2, resume=True, verbose=0)
    assert [r["test_rmse_mean"] for r in again] == [r["test_rmse_mean"] for r in rows]


def test_ray_backend_gives_the_local_csv(tmp_path):
    grid = Grid.from_dict(
        {
            "mu_theta": [0.56, 1.2],
            "spring_stiffness": [1e4],
            "references": ["knee"],
            "seeds": 2,
            "heldout": 2,
        }  # fmt: skip
    )
    specs = ["baseline:dob_ffpd", "pretrained:residual_ppo"]
    run_benchmark(specs, grid, tmp_path / "local", progress=False, figures=False, chunk=3)
    run_benchmark(
        specs, grid, tmp_path / "ray", progress=False, figures=False, backend="ray", chunk=3
    )
    local = (tmp_path / "local" / "results.csv").read_bytes()
    assert local == (tmp_path / "ray" / "results.csv").read_bytes()
    assert local.count(b"\n") == 1 + 2 * 6


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"algos": ["a2c"]}, "algos has 'a2c'; allowed: ppo, sac, td3"),
        ({"env_ids": ["CartPole-v1"]}, "env_ids has 'CartPole-v1'"),
        ({"seeds": [0, -1]}, "seeds"),
        ({"timesteps": 0}, "timesteps must be an integer ≥ 1"),
        ({"grid": {"learning_rate": 3e-4}}, "grid.learning_rate must be a non-empty list"),
        ({"search": {"learning_rate": {"normal": [0, 1]}}}, "search.learning_rate must be one of"),
        ({"search": {"learning_rate": {"loguniform": [0, 1]}}}, "low > 0"),
        ({"budget": 5}, r"unknown key\(s\) \['budget'\]"),
    ],
)
def test_malformed_sweep_configs_are_clear_errors(change, match):
    with pytest.raises(SweepError, match=match):
        Sweep.from_dict({**TINY, **change})


def test_missing_keys_and_files_are_usage_errors(tmp_path, capsys):
    with pytest.raises(SweepError, match=r"missing key\(s\) \['timesteps'\]"):
        Sweep.from_dict({k: v for k, v in TINY.items() if k != "timesteps"})
    path = tmp_path / "sweep.yml"
    path.write_text("name: x\nalgos: [ppo\n")
    with pytest.raises(SystemExit) as info:
        main([str(path)])
    assert info.value.code == 2 and "is not valid YAML" in capsys.readouterr().err


def test_an_unreachable_ray_address_is_a_usage_error_within_seconds(tmp_path):
    import socket
    import subprocess
    import sys
    import time

    import yaml

    config = tmp_path / "tiny.yml"
    config.write_text(yaml.safe_dump(TINY))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"  # released: nothing listens there
    started = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "agents.sweep", str(config), "--out", str(tmp_path / "out")]
        + ["--address", address],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert time.monotonic() - started < 30
    assert res.returncode == 2, res.stderr
    assert (
        f"exo-sweep: error: --address {address!r}: no Ray cluster can be reached there "
        "(Connection refused)" in res.stderr
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"grid": {"env_kwargs.residual_scal": [0.5]}},
            "tiny.yml: grid: env_kwargs.residual_scal: exo_env/BowdenForceResidual-v0 has no "
            "keyword 'residual_scal' (did you mean 'residual_scale'?)",
        ),
        (
            {"grid": {"learning_rat": [1e-3]}},
            "tiny.yml: grid: unknown hyperparameter 'learning_rat' for ppo (did you mean "
            "'learning_rate'?)",
        ),
        (
            {"search": {"n_epoch": {"choice": [2, 3]}}},
            "tiny.yml: search: unknown hyperparameter 'n_epoch' for ppo (did you mean 'n_epochs'?)",
        ),
        (
            {"algos": ["ppo", "sac"], "grid": {"n_epochs": [2]}},
            "tiny.yml: grid: unknown hyperparameter 'n_epochs' for sac",
        ),
        (
            {"grid": {"env_kwargs.residual_scale": [0.5, -1.0]}},
            "tiny.yml: configuration ppo_BowdenForceResidual-v0_residual_scale=-1: env_kwargs: "
            "residual_scale",
        ),
        ({"seeds": [0, 100000]}, "tiny.yml: seeds must be below 100000, got 100000"),
        (
            {"search": {"gamma": {"uniform": [0.9, 1.2]}}},
            "gamma=1.2_n_steps=128: hyperparams.gamma must be a number in (0, 1], got 1.2",
        ),
        (
            {"search": {"n_epochs": {"choice": [4, 0]}}},
            "n_epochs=0_n_steps=128: hyperparams.n_epochs must be an integer of at least 1, got 0",
        ),
    ],
    ids=[
        "env-key",
        "algorithm-key",
        "search-key",
        "one-algorithm",
        "env-value",
        "seed",
        "search-upper-bound",
        "search-choice",
    ],
)
def test_every_configuration_is_checked_before_ray_starts(tmp_path, capsys, change, message):
    import ray
    import yaml

    config = tmp_path / "tiny.yml"
    config.write_text(yaml.safe_dump({**TINY, **change}))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main([str(config), "--out", str(out), "--cpus", "1"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "Traceback" not in err
    assert message in err.strip().splitlines()[-1], err
    assert not out.exists() and not ray.is_initialized()


def test_a_sweep_whose_trial_failed_exits_non_zero(tmp_path, capsys):
    """A value that passes the checks but with which training fails (a learning rate of 10⁴:
    the first update diverges) fails the trial: the table says so and the exit status is 1,
    not 0."""
    import yaml

    config = tmp_path / "tiny.yml"
    grid = {"n_steps": [64], "batch_size": [64], "learning_rate": [1e4]}
    sweep = {**TINY, "grid": grid, "timesteps": 512}
    config.write_text(yaml.safe_dump(sweep))
    with pytest.raises(SystemExit) as info:
        main([str(config), "--out", str(tmp_path / "out"), "--cpus", "1", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 1
    assert "1 trials failed" in captured.err and "--resume" in captured.err
    assert "| 0 (1 failed) |" in captured.out
    trials = list(csv.DictReader((tmp_path / "out" / "tiny" / "trials.csv").open()))
    assert [t["status"].split(":")[0] for t in trials] == ["error"]
    assert "training diverged" in trials[0]["status"]
