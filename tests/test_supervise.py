"""The supervisor chosen after training (agents.supervise) and the deployment keywords that
carry it with the agent (config.yml's ``deployment``)."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from agents import supervise  # noqa: E402
from agents.config import ConfigError, TrainConfig  # noqa: E402
from agents.models import ModelError, load_agent, load_model  # noqa: E402
from exo_bench.grid import Grid  # noqa: E402
from exo_env.options import keywords_of  # noqa: E402
from exo_env.seeds import GRID_SEED, TEST_SEED, VALIDATION_SEED  # noqa: E402

SHIPPED = Path(__file__).resolve().parent.parent / "agents" / "pretrained"
FLOOR = {"residual_error_floor": 2.5, "residual_error_window": 2.0}


def shipped_copy(tmp_path: Path, name: str = "residual_ppo_adaptive") -> Path:
    folder = tmp_path / name
    shutil.copytree(SHIPPED / name, folder)
    return folder


def test_the_validation_conditions_share_nothing_with_the_benchmark():
    grid = Grid()
    conditions = supervise.validation_conditions()
    cells = [c for c in conditions if c.group == "grid"]
    assert cells and not {c.mu_theta for c in cells} & set(grid.mu_theta)
    assert not {c.spring_stiffness for c in cells} & set(grid.spring_stiffness)
    seeds = {c.seed for c in conditions}
    assert all(VALIDATION_SEED <= s < TEST_SEED for s in seeds)
    assert not any(s >= GRID_SEED for s in seeds)
    assert not any(c.ood for c in cells)


def test_the_validation_grid_reaches_both_edges_of_the_training_ranges():
    # A no-harm choice is claimed for the whole training range, and a residual's harm gathers at
    # its edges: the outer validation values lie within 2 % of the range of each bound (of the
    # log-range for the log-uniform stiffness), inside it.
    from exo_env import training_ranges

    ranges = training_ranges()
    for name, values in (
        ("mu_theta", supervise.MU_THETA),
        ("spring_stiffness", supervise.SPRING_STIFFNESS),
    ):
        lo, hi, law = ranges[name]
        to_unit = np.log if law == "log_uniform" else (lambda x: x)
        share = [(to_unit(v) - to_unit(lo)) / (to_unit(hi) - to_unit(lo)) for v in values]
        assert all(0.0 < s < 1.0 for s in share), (name, share)
        assert min(share) <= 0.02 and max(share) >= 0.98, (name, share)


def test_choose_takes_the_lowest_error_without_harm_and_says_when_none_passes():
    entries = [
        {"label": "none", "worse": 3, "validation_rmse": 1.0},
        {"label": "a", "worse": 0, "validation_rmse": 2.0},
        {"label": "b", "worse": 0, "validation_rmse": 1.5},
        {"label": "c", "worse": 1, "validation_rmse": 1.2},
    ]
    assert supervise.choose(entries) == (entries[2], True)
    failing = [entries[0], entries[3]]
    assert supervise.choose(failing) == (entries[3], False)


def test_a_floor_the_base_never_reaches_gives_the_base_on_every_condition(monkeypatch):
    """The measurement itself: with e₀ = 100 N the agent's episodes are its base's, so no cell
    is worse or better and the validation error is the base's; the unsupervised agent differs."""
    monkeypatch.setattr(supervise, "MU_THETA", (0.45,))
    monkeypatch.setattr(supervise, "SPRING_STIFFNESS", (1.7e4,))
    monkeypatch.setattr(supervise, "REFERENCES", ("knee", "multisine"))
    monkeypatch.setattr(supervise, "SEEDS", 3)
    monkeypatch.setattr(supervise, "EPISODES", 3)
    model = load_model(SHIPPED / "residual_ppo_adaptive" / "model.zip")
    choices = [{}, {"residual_error_floor": 100.0, "residual_error_window": 1.0}]
    base, entries = supervise.measure(
        model, choices, supervise.validation_conditions(), progress=False
    )
    assert base["policy"] == "baseline:dob_ffpd_adaptive_robust"
    plain, off = entries
    assert off["cells"] == plain["cells"] == 2
    assert off["worse"] == off["better"] == 0
    assert off["validation_rmse"] == base["validation_rmse"]
    assert plain["validation_rmse"] != base["validation_rmse"]


def test_the_candidates_run_in_rust_as_the_export_deploys_them_and_agree_with_torch(monkeypatch):
    """The ladder steps each candidate in Rust (the agent's export, as a rig runs it); the same
    measurement through torch gives the same cells and the same validation errors but for the
    closed loop's amplification of last-bit action differences (docs/deployment.md: a median
    of 10⁻⁵ relative per episode; here within 10⁻³ over three episodes)."""
    monkeypatch.setattr(supervise, "MU_THETA", (0.45,))
    monkeypatch.setattr(supervise, "SPRING_STIFFNESS", (1.7e4,))
    monkeypatch.setattr(supervise, "REFERENCES", ("knee",))
    monkeypatch.setattr(supervise, "SEEDS", 3)
    monkeypatch.setattr(supervise, "EPISODES", 3)
    model = load_model(SHIPPED / "residual_ppo_adaptive" / "model.zip")
    exported = supervise.rust_policy(model)
    choice = {"residual_monitor_rate": 2.0, "residual_monitor_split": True}
    policy = supervise.candidate_policy(model, exported, choice)
    assert policy.info["runtime"] == "rust"
    assert policy.env_kwargs["residual_monitor_split"] is True
    assert policy.env_kwargs["residual_monitor_rate"] == 2.0
    conditions = supervise.validation_conditions()
    _, rust = supervise.measure(model, [{}, choice], conditions, progress=False)
    monkeypatch.setattr(supervise, "rust_policy", lambda model: None)
    _, torch = supervise.measure(model, [{}, choice], conditions, progress=False)
    for r, t in zip(rust, torch, strict=True):
        assert (r["worse"], r["better"], r["cells"]) == (t["worse"], t["better"], t["cells"])
        assert r["validation_rmse"] == pytest.approx(t["validation_rmse"], rel=1e-3)


def test_the_candidates_monitors_are_split_unless_asked_for_whole_ones():
    split = supervise.candidates(floors=(1.0,), windows=(1.0,), rates=(0.0, 2.0))
    whole = supervise.candidates(floors=(1.0,), windows=(1.0,), rates=(0.0, 2.0), split=False)
    assert [c.get("residual_monitor_split") for c in split] == [None, None, True, True]
    assert all("residual_monitor_split" not in c for c in whole)
    assert [supervise.label(c) for c in split] == [
        "none",
        "1 N, 1 s",
        "split monitor 2/s",
        "1 N, 1 s; split monitor 2/s",
    ]


def test_the_candidates_latch_the_gate_after_the_agent_as_trained_when_asked():
    latched = supervise.candidates(floors=(1.0,), windows=(1.0,), rates=(0.0, 2.0), latch=True)
    assert latched[0] == {}
    assert all(c["residual_gate_latch"] is True for c in latched[1:])
    assert len(latched) == 1 + len(
        supervise.candidates(floors=(1.0,), windows=(1.0,), rates=(0.0, 2.0))
    )
    assert supervise.label(latched[1]) == "latched gate"
    assert supervise.label(latched[-1]) == "1 N, 1 s; split monitor 2/s; latched gate"


def test_deployment_keywords_travel_with_the_agent(tmp_path):
    folder = shipped_copy(tmp_path)
    config = TrainConfig.load(folder / "config.yml")
    config.deployment = dict(FLOOR)
    config.save(folder / "config.yml")
    model, env = load_agent(str(folder / "model.zip"))
    assert model.config.env_kwargs.get("residual_error_floor") is None  # training keeps its own
    keywords = keywords_of(env)
    assert keywords["residual_error_floor"] == 2.5
    assert keywords["residual_error_window"] == 2.0
    model.check_env(env)
    with pytest.raises(ModelError, match=r"residual_error_floor=2\.5.*residual_error_floor=0"):
        model.check_env(_plain_env(model))
    with pytest.raises(ModelError, match="residual_error_floor"):
        model.make_env(residual_error_floor=1.0)


def _plain_env(model):
    import gymnasium as gym

    return gym.make(model.env_id, **model.config.env_kwargs)


@pytest.mark.parametrize(
    ("deployment", "message"),
    [
        ({"residual_scale": 0.5}, r"'residual_scale' changes what the agent learned.*allowed: "),
        ({"learning_rate": 0.5}, r"'learning_rate' is not a deployment keyword; allowed: "),
        ({"residual_error_flor": 1.0}, r"did you mean 'residual_error_floor'"),
        ({"residual_error_floor": -1.0}, r"deployment: .*residual_error_floor.*0 <= "),
        ({"residual_error_window": 0.0}, r"deployment: .*residual_error_window"),
        ([1.0], r"deployment must be a mapping"),
    ],
)
def test_bad_deployment_keywords_are_refused_with_what_is_allowed(tmp_path, deployment, message):
    folder = shipped_copy(tmp_path)
    data = yaml.safe_load((folder / "config.yml").read_text())
    data["deployment"] = deployment
    (folder / "config.yml").write_text(yaml.safe_dump(data))
    with pytest.raises((ConfigError, ModelError), match=message):
        load_model(folder / "model.zip")


def test_a_deployment_keyword_set_in_training_too_is_refused():
    with pytest.raises(ConfigError, match="also a training keyword"):
        TrainConfig(
            algo="ppo",
            env_id="exo_env/BowdenForceResidual-v0",
            hyperparams={"env_kwargs": {"residual_error_floor": 1.0}},
            deployment={"residual_error_floor": 2.0},
        )


def test_write_records_the_choice_and_reexports(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(supervise, "MU_THETA", (0.45,))
    monkeypatch.setattr(supervise, "SPRING_STIFFNESS", (1.7e4,))
    monkeypatch.setattr(supervise, "REFERENCES", ("knee",))
    monkeypatch.setattr(supervise, "SEEDS", 2)
    monkeypatch.setattr(supervise, "EPISODES", 2)
    folder = shipped_copy(tmp_path)
    # Of no supervisor, a floor of 100 N, a warm-up and a harm monitor, the choice is whichever
    # has no harm and the lowest error on these few conditions; it is written with the table.
    options = "--floors 100 --windows 1 --warmups 0 0.5 --rates 0 2 --write --force --no-progress"
    supervise.main([str(folder / "model.zip"), *options.split()])
    out = capsys.readouterr().out
    assert "← chosen" in out

    record = json.loads((folder / supervise.RECORD).read_text())
    chosen = record["chosen"]
    labels = [c["label"] for c in record["candidates"]]
    # The agent has a gate, so every candidate after the agent as trained latches it.
    assert labels == ["none"] + [
        f"{label}; latched gate" if label else "latched gate"
        for label in [
            "",
            "100 N, 1 s",
            "split monitor 2/s",
            "100 N, 1 s; split monitor 2/s",
            "warm-up 0.5 s",
            "100 N, 1 s; warm-up 0.5 s",
            "warm-up 0.5 s; split monitor 2/s",
            "100 N, 1 s; warm-up 0.5 s; split monitor 2/s",
        ]
    ]
    assert TrainConfig.load(folder / "config.yml").deployment == chosen
    manifest = json.loads((folder / "export" / "manifest.json").read_text())
    for key, value in chosen.items():
        assert manifest["env_kwargs"][key] == value
    model = load_model(folder / "model.zip")
    assert {k: model.env_kwargs[k] for k in chosen} == chosen
    assert np.isfinite(record["base"]["validation_rmse"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["pure_ppo"], "pure RL agent"),
        (["residual_ppo", "--floors", "0"], "--floors: 0 is out of range: allowed 0 < E0 <= 100"),
        (["residual_ppo", "--windows", "nan"], "--windows: nan is out of range"),
        (["residual_ppo", "--warmups", "-1"], "--warmups: -1 is out of range: allowed 0 <= T"),
        (["residual_ppo", "--rates", "101"], "--rates: 101 is out of range: allowed 0 <= GAMMA"),
        (["no_such_agent.zip"], "does not exist"),
    ],
)
def test_the_command_line_refuses_what_it_cannot_supervise(argv, message, capsys):
    with pytest.raises(SystemExit):
        supervise.main(argv)
    assert message in capsys.readouterr().err


def test_write_refuses_a_supervisor_that_switches_the_agent_off(tmp_path, monkeypatch, capsys):
    """Where the only harmless candidate keeps less than half of the agent's gain, --write
    writes nothing unless forced; the table says how much each keeps."""
    entries = [
        {
            "deployment": {},
            "label": "none",
            "cells": 4,
            "worse": 2,
            "better": 2,
            "worse_cells": [],
            "validation_rmse": 2.0,
        },
        {
            "deployment": dict(FLOOR),
            "label": "2.5 N, 2 s",
            "cells": 4,
            "worse": 0,
            "better": 0,
            "worse_cells": [],
            "validation_rmse": 3.9,
        },
    ]
    base = {"policy": "baseline:dob_ffpd_adaptive_robust", "validation_rmse": 4.0}
    assert supervise.gain_kept(base, entries, entries[1]) == pytest.approx(0.05)
    monkeypatch.setattr(supervise, "measure", lambda *a, **k: (base, entries))
    folder = shipped_copy(tmp_path)
    before = (folder / "config.yml").read_text()
    record = folder / supervise.RECORD
    record_before = record.read_text() if record.exists() else None
    with pytest.raises(SystemExit):
        supervise.main([str(folder / "model.zip"), "--write", "--no-progress"])
    captured = capsys.readouterr()
    assert "keeps 5 % of the unsupervised agent's validation gain" in captured.out
    assert "nothing written: 2.5 N, 2 s keeps 5 % of the agent's gain" in captured.err
    assert (folder / "config.yml").read_text() == before
    assert (record.read_text() if record.exists() else None) == record_before


def test_packaging_ships_the_seed_that_is_best_as_deployed_where_every_seed_has_a_supervisor(
    tmp_path,
):
    from agents.package import deployed_validation, shipped

    folder = shipped_copy(tmp_path)
    config = TrainConfig.load(folder / "config.yml")
    record = json.loads((folder / supervise.RECORD).read_text())
    chosen = next(c for c in record["candidates"] if c["deployment"] == record["chosen"])
    assert deployed_validation(folder, config) == chosen["validation_rmse"]
    # A record of another deployment than the one in config.yml says nothing about this one.
    other = dataclasses.replace(config, deployment={"residual_monitor_rate": 0.5})
    assert deployed_validation(folder, other) is None
    # A record measured on other validation conditions is not compared with today's.
    stale = {**record, "validation": {**record["validation"], "mu_theta": [0.25, 0.45]}}
    (folder / supervise.RECORD).write_text(json.dumps(stale))
    assert deployed_validation(folder, config) is None
    # A record without its chosen candidate says nothing; a broken one is a clear error.
    (folder / supervise.RECORD).write_text(json.dumps({**record, "candidates": []}))
    assert deployed_validation(folder, config) is None
    (folder / supervise.RECORD).write_text("{not json")
    with pytest.raises(ValueError, match="is not a supervisor record of agents.supervise"):
        deployed_validation(folder, config)
    (folder / supervise.RECORD).unlink()
    assert deployed_validation(folder, config) is None
    rows = [
        {"run": "a", "validation": -3.0, "deployed_validation": 2.9},
        {"run": "b", "validation": -5.0, "deployed_validation": 2.7},
        {"run": "c", "validation": -4.0, "deployed_validation": 2.8},
    ]
    assert shipped(rows) == (rows[1], True)
    # Without a supervisor for every seed, the final validation return decides, as before.
    rows[2]["deployed_validation"] = None
    assert shipped(rows) == (rows[0], False)
