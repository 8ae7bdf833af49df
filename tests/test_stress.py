"""The reduced stress run (the full one is `make stress`)."""

from __future__ import annotations

import json

import pytest

from benchmarks import stress
from exo_env import _core


def test_reduced_stress_run_has_no_failures(tmp_path, capsys):
    code = stress.main(
        ["--episodes", "3000", "--long-steps", "200000", "--out", str(tmp_path), "--no-progress"]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    report = json.loads((tmp_path / "stress.json").read_text())
    assert report["episodes"]["episodes"] == 3000 and report["episodes"]["failures"] == 0
    assert min(report["episodes"][k] for k in ("random", "bang_bang", "slack_phases")) > 500
    assert report["episodes"]["min_energy_margin"] >= 0.0
    assert report["long"]["steps"] == 200_000 and report["long"]["failure"] is None
    assert report["long"]["held_force"] > 20.0 and report["long"]["held_drift"] < 1e-3
    assert "3,000 episodes" in out


def test_stress_inputs_are_checked():
    with pytest.raises(ValueError, match="episode_seconds = 0 is out of range"):
        _core.stress_episodes(0, 1, 0.0)
    with pytest.raises(ValueError, match="steps = 0 is out of range"):
        _core.stress_long(0)
