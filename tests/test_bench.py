"""exo-bench: metrics on hand-built signals, the harness end to end, determinism and errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from exo_bench import BenchError, Grid, load_policy, run_benchmark
from exo_bench import metrics as m
from exo_bench.cli import main
from exo_bench.harness import run_policy

DT = 1e-3


def gait(t: np.ndarray, period: float = 1.0, scales=(1.0, 1.0)) -> np.ndarray:
    """Two Gaussian peaks per cycle on a 5 N base: 40 N at 0.3 and 80 N at 0.7 of the cycle."""
    phase = np.mod(t, period)
    return (
        5.0
        + scales[0] * 40.0 * np.exp(-0.5 * ((phase - 0.3) / 0.04) ** 2)
        + scales[1] * 80.0 * np.exp(-0.5 * ((phase - 0.7) / 0.03) ** 2)
    )


def test_rmse_nrmse_and_max_error_of_known_signals():
    t = np.arange(0, 2, DT)
    ref = 10.0 + 5.0 * np.sin(2 * np.pi * t)
    assert m.rmse(ref, ref + 2.0) == pytest.approx(2.0)
    assert m.rmse(ref, ref + 3.0 * np.sin(2 * np.pi * t)) == pytest.approx(3.0 / math.sqrt(2))
    ref_rms = math.sqrt(10.0**2 + 5.0**2 / 2)
    assert m.normalised_rmse(ref, ref + 2.0) == pytest.approx(2.0 / ref_rms)
    assert m.max_abs_error(ref, ref - 7.0 * (t > 1.5)) == pytest.approx(7.0)


@pytest.mark.parametrize("delay", [0.0, 0.012, 0.030, -0.020])
def test_a_delayed_sine_has_that_lag(delay):
    t = np.arange(0, 4, DT)
    ref = np.sin(2 * np.pi * 1.3 * t)
    force = 0.7 * np.sin(2 * np.pi * 1.3 * (t - delay)) + 3.0
    assert m.phase_lag(ref, force, DT) == pytest.approx(delay, abs=2e-4)


def test_lag_is_found_between_samples():
    t = np.arange(0, 4, DT)
    ref = np.sin(2 * np.pi * 2.0 * t)
    force = np.sin(2 * np.pi * 2.0 * (t - 0.0305))
    assert m.phase_lag(ref, force, DT) == pytest.approx(0.0305, abs=2e-4)


def test_batched_metrics_are_each_episodes_own_to_the_bit(monkeypatch):
    # Episodes of three lengths in one call, in one batch per length and in batches of two:
    # each row's figures are those it gives alone, and the lag agrees with a direct (non-FFT)
    # cross-correlation's.
    rng = np.random.default_rng(5)
    t = np.arange(0, 6, DT)
    refs, forces, commands, periods = [], [], [], []
    for k, n in enumerate((2000, 3000, 2000, 3000, 2500, 2000)):
        ref = 5.0 + 40.0 * np.sin(2 * np.pi * (1.0 + 0.2 * k) * t[:n]) ** 2
        delay = rng.uniform(0.0, 0.08)
        refs.append(ref)
        forces.append(np.interp(t[:n] - delay, t[:n], ref) + rng.normal(0.0, 0.5, n))
        commands.append(rng.normal(size=n))
        periods.append(None if k % 2 else 1.0)
    batch = m.episodes_metrics(refs, forces, commands, DT, periods)
    monkeypatch.setattr(m, "LAG_CHUNK", 2)
    assert m.episodes_metrics(refs, forces, commands, DT, periods) == batch
    for k in range(len(refs)):
        assert batch[k] == m.episode_metrics(refs[k], forces[k], commands[k], DT, periods[k])
        n = len(refs[k])
        lags = np.arange(-200, 201)
        rho = [
            np.corrcoef(forces[k][max(j, 0) : n + min(j, 0)], refs[k][max(-j, 0) : n - max(j, 0)])[
                0, 1
            ]
            for j in lags
        ]
        assert batch[k]["lag_ms"] == pytest.approx(lags[int(np.argmax(rho))], abs=1.0)
    with pytest.raises(ValueError, match="refs, forces, commands and periods"):
        m.episodes_metrics(refs, forces[:2], commands, DT, periods)
    with pytest.raises(ValueError, match="same shape"):
        m.phase_lags(np.zeros((2, 10)), np.zeros((3, 10)), DT)


def test_peak_ratios_per_peak_of_the_cycle_and_overshoot():
    t = np.arange(0, 3, DT)
    ref = gait(t)
    assert len(m.reference_peaks(ref)) == 6
    # The first peak of each cycle reaches 80 % of its height, the second overshoots by 10 %.
    force = gait(t, scales=(0.8, 1.1))
    out = m.peak_responses(ref, force, DT, period=1.0)
    assert out["peak1_ratio"] == pytest.approx(0.8, abs=1e-3)
    assert out["peak2_ratio"] == pytest.approx(1.1, abs=1e-3)
    assert out["peak_ratio"] == pytest.approx(0.95, abs=1e-3)
    assert out["overshoot"] == pytest.approx(10.0, abs=0.1)
    # A response that lags by 40 ms is still matched to its peak.
    late = m.peak_responses(ref, gait(t - 0.04), DT, period=1.0)
    assert late["peak_ratio"] == pytest.approx(1.0, abs=1e-3)
    assert late["overshoot"] == pytest.approx(0.0, abs=1e-6)
    # Without a period only the mean; a flat reference has no peaks.
    assert "peak1_ratio" not in m.peak_responses(ref, force, DT)
    assert math.isnan(m.peak_responses(np.full(100, 5.0), np.zeros(100), DT)["peak_ratio"])


def test_command_effort_and_confidence_interval():
    effort = m.command_effort(np.array([1.0, -1.0, 2.0, 2.0]))
    assert effort == {"mean_abs_command": 1.5, "mean_abs_dcommand": pytest.approx(5.0 / 3.0)}
    mean, half = m.mean_ci([1.0, 2.0, 3.0, 4.0])
    # t(0.975, 3) = 3.1824; s = 1.2910; n = 4.
    assert mean == 2.5
    assert half == pytest.approx(3.18245 * 1.290994 / 2.0, rel=1e-4)
    assert m.mean_ci([1.0])[0] == 1.0 and math.isnan(m.mean_ci([1.0])[1])
    assert m.mean_ci([1.0, math.nan, 3.0]) == m.mean_ci([1.0, 3.0])
    assert m.mean_ci([1.0, math.nan, 3.0])[0] == 2.0
    assert all(math.isnan(v) for v in m.mean_ci([math.nan]))
    assert m.format_ci(2.5, 1.234) == "2.50 ± 1.23" and m.format_ci(2.5, math.nan) == "2.50"
    assert m.format_ci(math.nan, math.nan) == "–"


TINY = {"mu_theta": [0.56, 1.2], "spring_stiffness": [1e4], "references": ["knee"], "seeds": 2}


def test_tiny_grid_writes_every_output_and_reruns_identically(tmp_path):
    grid = Grid.from_dict({**TINY, "heldout": 2})
    specs = ["baseline:ffpd", "baseline:dob_ffpd", "pretrained:residual_ppo"]
    meta = run_benchmark(specs, grid, tmp_path / "a", progress=False)
    files = {p.name for p in (tmp_path / "a").iterdir()}
    assert {
        "results.csv",
        "metadata.json",
        "report.md",
        "robustness.png",
        "improvement_heatmap.png",
        "knee_traces.png",
    } <= files
    lines = (tmp_path / "a" / "results.csv").read_text().splitlines()
    assert len(lines) == 1 + 3 * (2 * 2 + 2)
    header = lines[0].split(",")
    for col in (
        "policy",
        "mu_theta",
        "spring_stiffness",
        "seed",
        "ood",
        "rmse",
        "lag_ms",
        "peak1_ratio",
        "overshoot",
        "mean_abs_dcommand",
        "terminated",
    ):
        assert col in header
    # μΘ = 1.2 lies beyond the training range: marked out of distribution.
    ood = header.index("ood")
    mu = header.index("mu_theta")
    group = header.index("group")
    for line in lines[1:]:
        cells = line.split(",")
        if cells[group] == "grid":
            assert cells[ood] == str(float(cells[mu]) > 1.0)
    saved = json.loads((tmp_path / "a" / "metadata.json").read_text())
    assert saved["grid"]["mu_theta"] == [0.56, 1.2]
    assert saved["git"]["commit"] is None or len(saved["git"]["commit"]) == 40
    assert {p["label"] for p in meta["policies"]} == {"FFPD", "DOB+FFPD", "residual_ppo"}
    report = (tmp_path / "a" / "report.md").read_text()
    assert "1.2 †" in report and "Δ RMSE vs DOB+FFPD" in report
    run_benchmark(specs, grid, tmp_path / "b", progress=False, figures=False)
    assert (tmp_path / "b" / "results.csv").read_bytes() == (
        tmp_path / "a" / "results.csv"
    ).read_bytes()


def test_heldout_set_is_that_of_agents_evaluate():
    from agents.evaluate import evaluate
    from agents.evaluate import load_policy as load_eval

    expected = evaluate(load_eval("baseline:dob_ffpd"), 3)
    conditions = Grid.from_dict({**TINY, "heldout": 3}).conditions()
    held = [c for c in conditions if c.group == "heldout"]
    rmse = [r["rmse"] for r in run_policy(load_policy("baseline:dob_ffpd"), held).rows]
    # The same episodes, the same metric and the same interval: one definition of each.
    assert rmse == expected["per_episode_rmse"]
    assert (expected["rmse"]["mean"], expected["rmse"]["ci95"]) == m.mean_ci(rmse)


def test_policies_see_the_same_conditions_whatever_else_runs():
    grid = Grid.from_dict({**TINY, "heldout": 1})
    alone = run_policy(load_policy("baseline:pd"), grid.conditions()).rows
    again = run_policy(load_policy("baseline:pd"), grid.conditions()[::-1]).rows[::-1]
    assert [r["rmse"] for r in alone] == [r["rmse"] for r in again]


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("dob_ffpd", "unknown policy spec"),
        ("baseline:lqr", "unknown preset 'lqr'"),
        ("torch:model.pt", "unknown policy scheme 'torch'"),
        ("sb3:no/such/model.zip", "does not exist"),
        ("pretrained:nope", "no pretrained model 'nope'"),
        ("=baseline:p", "empty label"),
    ],
)
def test_bad_policy_specs_are_clear_errors(spec, match):
    with pytest.raises(BenchError, match=match):
        load_policy(spec)


def test_a_model_without_config_or_corrupt_is_a_clear_error(tmp_path):
    model = tmp_path / "model.zip"
    model.write_bytes(b"not a zip")
    with pytest.raises(BenchError, match="config.yml"):
        load_policy(f"sb3:{model}")
    (tmp_path / "config.yml").write_text("algo: ppo\nenv_id: exo_env/BowdenForce-v0\n")
    with pytest.raises(BenchError, match="cannot load"):
        load_policy(f"sb3:{model}")
    (tmp_path / "config.yml").write_text("algo: a2c\nenv_id: exo_env/BowdenForce-v0\n")
    with pytest.raises(BenchError, match="unknown algo 'a2c'"):
        load_policy(f"sb3:{model}")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("mu_theta: [0.2, 0.5]\nfriction: 3\n", r"unknown key\(s\) \['friction'\]"),
        ("mu_theta: 0.5\n", "mu_theta must be a non-empty list"),
        ("mu_theta: [0.2, -1]\n", r"mu_theta value -1 must be a number in \[0.0, 3.0\]"),
        ("spring_stiffness: [1e4, 1e4]\n", "repeated"),
        ("references: [knee, walk]\n", "unknown reference 'walk'"),
        ("references: [knee, knee]\n", "references has repeated names"),
        ("seeds: 0\n", r"seeds must be an integer in \[1, 100000\]"),
        ("heldout: 2.5\n", "heldout must be an integer"),
        ("- 1\n- 2\n", "must hold a mapping"),
        ("mu_theta: [0.2\n", "not valid YAML"),
    ],
)
def test_malformed_grid_files_are_clear_errors(tmp_path, text, match):
    path = tmp_path / "grid.yml"
    path.write_text(text)
    with pytest.raises(BenchError, match=match):
        Grid.from_yaml(path)


def test_a_binary_grid_file_is_a_clear_error(tmp_path):
    path = tmp_path / "grid.yml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(BenchError, match="is not UTF-8 text"):
        Grid.from_yaml(path)


def test_cli_reports_bad_input_as_usage_errors(tmp_path, capsys):
    for argv, match in (
        (["--policy", "baseline:lqr"], "unknown preset"),
        (["--grid", str(tmp_path / "missing.yml")], "does not exist"),
        (["--mu-theta", "low"], "--mu-theta takes numbers"),
        (["--policy", "baseline:p", "--policy", "baseline:p"], "labels must differ"),
        (["--chunk", "0"], "--chunk must be at least 1"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main([*argv, "--out", str(tmp_path / "x"), "--no-progress"])
        assert exit_info.value.code == 2
        assert match in capsys.readouterr().err


def test_cli_runs_a_grid_file_and_prints_the_table(tmp_path, capsys):
    path = tmp_path / "grid.yml"
    path.write_text("mu_theta: [0.4]\nspring_stiffness: [30000]\nreferences: [hip]\nseeds: 1\n")
    main(
        [
            "--grid",
            str(path),
            "--heldout",
            "0",
            "--policy",
            "baseline:dob_ffpd",
            "--policy",
            "mine=baseline:ffpd",
            "--out",
            str(tmp_path / "run"),
            "--no-progress",
            "--no-figures",
        ]
    )
    out = capsys.readouterr().out
    assert "| mine | classical |" in out and "report.md" in out
    rows = (tmp_path / "run" / "results.csv").read_text().splitlines()
    assert len(rows) == 3


def test_a_named_rig_runs_every_condition_on_its_parameters_and_out_of_distribution(tmp_path):
    from exo_env import rig_params

    grid = Grid(mu_theta=[0.56], spring_stiffness=[1e4], references=["knee"], seeds=1, heldout=2)
    assert "rig" not in grid.as_dict() and grid.rig_in_distribution()
    sticky = Grid(**{**grid.as_dict(), "rig": "stiction"})
    assert sticky.as_dict()["rig"] == "stiction" and not sticky.rig_in_distribution()
    for plain, rigged in zip(grid.conditions(), sticky.conditions(), strict=True):
        assert rigged.ood and rigged.rig == "stiction"
        assert rigged.env_kwargs()["params"] == {
            **rig_params("stiction"),
            **plain.env_kwargs().get("params", {}),
        }
    # The episodes run with the rig's sheath: the same seeds, other forces.
    policy = load_policy("baseline:ffpd")
    before = [r["rmse"] for r in run_policy(policy, grid.conditions()).rows]
    after = [r["rmse"] for r in run_policy(policy, sticky.conditions()).rows]
    assert all(a != b for a, b in zip(before, after, strict=True))
    main(
        ["--rig", "stiction", "--mu-theta", "0.56", "--stiffness", "1e4", "--references"]
        + ["knee", "--seeds", "1", "--heldout", "1", "--policy", "baseline:ffpd", "--out"]
        + [str(tmp_path / "run"), "--no-progress", "--no-figures"]
    )
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["grid"]["rig"] == "stiction"
    assert "`friction_static_ratio` = 2.75" in (tmp_path / "run" / "report.md").read_text()


def test_the_default_set_on_a_rig_adds_the_presets_tuned_for_it():
    # The classical side's best shot on a named rig: its FFPD family tuned for that rig, beside
    # the ones tuned for the whole range; a rig without such presets keeps the default set.
    from baselines import PRESETS, TUNED_RIGS, preset_settings
    from baselines.tune import GRIDS
    from exo_bench.cli import DEFAULT_POLICIES, RIG_TUNED_FAMILY, default_policies

    for rig in TUNED_RIGS:  # every tuned preset of the rig exists
        assert all(f"{family}_{rig}" in PRESETS for family in GRIDS)

    assert default_policies() == default_policies("paper") == DEFAULT_POLICIES
    sticky = default_policies("stiction")
    added = [s for s in sticky if s not in DEFAULT_POLICIES]
    assert added == [f"baseline:{f}_stiction" for f in RIG_TUNED_FAMILY]
    at = sticky.index("baseline:dob_ffpd_adaptive_robust")
    assert list(sticky[at + 1 : at + 5]) == added
    for family in RIG_TUNED_FAMILY:  # other settings than the robust tuning's
        assert preset_settings(f"{family}_stiction") != preset_settings(f"{family}_robust")


def test_an_unknown_rig_is_a_clear_error():
    with pytest.raises(BenchError, match="unknown rig 'stiktion' .did you mean 'stiction'.*"):
        Grid(rig="stiktion")


def _row(policy, mu, seed, rmse, kind="classical"):
    return {
        "policy": policy,
        "kind": kind,
        "group": "grid",
        "reference": "knee",
        "mu_theta": mu,
        "spring_stiffness": 1e4,
        "seed": seed,
        "ood": False,
        "rmse": rmse,
    }


def test_residual_agents_are_compared_with_their_own_base_per_cell():
    from exo_bench import report

    rows = []
    for seed, noise in enumerate([0.01, -0.02, 0.015, 0.0, -0.01]):
        rows += [_row("base", 0.4, seed, 3.0 + noise), _row("base", 0.8, seed, 5.0 + noise)]
        # Worse by 0.5 N at μΘ = 0.4 in every seed; no different at 0.8 (noise of both signs).
        rows += [_row("agent", 0.4, seed, 3.5 + noise, "residual RL")]
        rows += [_row("agent", 0.8, seed, 5.0 + 2 * noise, "residual RL")]
    res = report.Results(rows, None)
    deltas = {d.mu_theta: d for d in report.against_base(res, "agent", "base")}
    assert deltas[0.4].worse and deltas[0.4].mean == pytest.approx(0.5)
    assert not deltas[0.8].worse and not deltas[0.8].better
    table = report.markdown_against_base(res, {"agent": "base"})
    assert "| agent | base | 2 | 1 | 0 | knee, 0.4, 10000: +0.50" in table


def test_episode_differences_count_worse_and_better_episodes_and_name_the_worst():
    c = m.episode_differences([1.0, 2.0, 3.0, 4.0], [1.5, 2.0, 2.95, 3.7], by=0.1)
    assert c["worse"] == 1 and c["better"] == 1  # +0.3 and −0.5; 0 and +0.05 within 0.1 N
    assert c["worst"] == {
        "index": 3,
        "difference": pytest.approx(0.3),
        "rmse": 4.0,
        "rmse_other": 3.7,
    }
    assert c["difference"]["mean"] == pytest.approx((-0.5 + 0.0 + 0.05 + 0.3) / 4)
    assert m.episode_differences([2.0], [2.0], by=0.0)["worse"] == 0
    with pytest.raises(ValueError, match="two equal, non-empty lists"):
        m.episode_differences([1.0, 2.0], [1.0], by=0.1)


def test_residual_agents_are_compared_with_their_own_base_episode_by_episode_held_out():
    from exo_bench import report
    from exo_env.seeds import TEST_SEED

    def held(policy, i, rmse):
        return {**_row(policy, 0.56, TEST_SEED + i, rmse), "group": "heldout"}

    rows = [held("base", i, 3.0) for i in range(4)]
    rows += [held("agent", i, r) for i, r in enumerate([2.0, 3.05, 3.4, 2.5])]
    table = report.markdown_heldout_against_base(report.Results(rows, None), {"agent": "base"})
    assert "| agent | base | 4 | -0.26 ± " in table
    assert "| 1 | 2 | 2: 3.40 / 3.00 N |" in table


def test_a_residual_agents_base_joins_the_run_and_its_cells_are_reported(tmp_path):
    grid = Grid.from_dict({**TINY, "heldout": 0})
    meta = run_benchmark(["pretrained:residual_ppo"], grid, tmp_path, progress=False)
    assert meta["residual_bases"] == {"residual_ppo": "DOB+FFPD"}
    assert {p["label"] for p in meta["policies"]} == {"residual_ppo", "DOB+FFPD"}
    assert "## Residual agents against their own base" in (tmp_path / "report.md").read_text()


USER_POLICIES = '''
import numpy as np

class Hold:
    """Holds the motor still."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 1), np.float32), state

class Proportional:
    """Reads the environment's layout when it is built."""

    def __init__(self, env):
        self.f = env.observation_names.index("force_measured")
        self.r = env.observation_names.index("force_ref")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.clip(2.0 * (obs[:, self.r] - obs[:, self.f]), -1, 1)[:, None], state

def proportional(obs):
    return np.clip(2.0 * (obs[:, 1:2] - obs[:, 0:1]), -1, 1)

class Residual:
    env_id = "exo_env/BowdenForceResidual-v0"
    env_kwargs = {"base": "pd"}

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 1), np.float32), state
'''


def test_user_policies_enter_the_benchmark_by_spec_and_by_object(tmp_path, monkeypatch):
    (tmp_path / "my_ctl.py").write_text(USER_POLICIES)
    monkeypatch.chdir(tmp_path)
    grid = Grid(mu_theta=[0.5], spring_stiffness=[1e4], references=["knee"], seeds=1, heldout=0)
    specs = [f"python:{tmp_path / 'my_ctl.py'}:{n}" for n in ("Hold", "Proportional")]
    meta = run_benchmark(
        [*specs, "mine=python:my_ctl.py:proportional", "python:my_ctl.py:Residual", "baseline:pd"],
        grid,
        tmp_path / "by_spec",
        progress=False,
        figures=False,
    )
    labels = [p["label"] for p in meta["policies"]]
    assert labels[:4] == ["Hold", "Proportional", "mine", "Residual"]
    rmse = {e["policy"]: e["grid_id_rmse"] for e in meta["summary"]}
    # The class built with the environment and the function compute the same law.
    assert rmse["Proportional"][0] == pytest.approx(rmse["mine"][0])
    # A zero residual on PD is PD.
    assert rmse["Residual"][0] == rmse["PD"][0]
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        import my_ctl  # type: ignore[import-not-found]
    finally:
        sys.path.remove(str(tmp_path))
    by_object = run_benchmark(
        [my_ctl.Hold(), my_ctl.proportional, "baseline:pd"],
        grid,
        tmp_path / "by_object",
        progress=False,
        figures=False,
    )
    again = {e["policy"]: e["grid_id_rmse"] for e in by_object["summary"]}
    assert again["proportional"] == rmse["mine"] and again["Hold"] == rmse["Hold"]
    assert (tmp_path / "by_object" / "report.md").exists()


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("python:nofile.py:X", "no file 'nofile.py'"),
        ("python:my_ctl.py", "needs FILE_OR_MODULE:ATTR"),
        ("python:my_ctl.py:Hld", r"has no attribute 'Hld' \(did you mean 'Hold'\?\)"),
        ("python:no_such_module_xyz:X", "importing 'no_such_module_xyz' failed"),
        ("python:my_ctl.py:np", "neither a policy"),
    ],
)
def test_bad_user_policy_specs_are_clear_errors(tmp_path, monkeypatch, spec, match):
    (tmp_path / "my_ctl.py").write_text(USER_POLICIES)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(BenchError, match=match):
        load_policy(spec)


def test_a_run_of_other_policies_in_the_named_folder_is_kept(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    tiny = ["--mu-theta", "0.5", "--stiffness", "1e4", "--references", "knee", "--seeds", "1"]
    tiny += ["--heldout", "0", "--no-figures", "--no-progress"]
    main(["--policy", "baseline:pd", *tiny])
    main(["--policy", "baseline:pd", *tiny])  # the same run again: replaced
    with pytest.raises(SystemExit) as exit_info:
        main(["--policy", "baseline:p", *tiny])
    assert exit_info.value.code == 2
    assert "results/default holds a run of other policies" in capsys.readouterr().err
    main(["--policy", "baseline:p", *tiny, "--overwrite"])
    meta = json.loads((tmp_path / "results" / "default" / "metadata.json").read_text())
    assert meta["request"]["policies"] == ["baseline:p"]


def test_every_policy_has_a_line_of_its_own_and_the_yardsticks_the_strongest_colours():
    from exo_bench import plots, report

    kinds = ["classical"] * 12 + ["oracle"] * 3 + ["residual RL"] * 2 + ["pure RL", "user"]
    rows = [_row(f"p{i}", 0.4, 0, 10.0 - 0.1 * i, kind) for i, kind in enumerate(kinds)]
    rows += [{**_row("p3", 0.4, 1, 1.0), "group": "heldout"}]  # the best deployable classical
    res = report.Results(rows, None)
    assert res.best_label == "p3"
    styles = plots.policy_styles(res)
    assert len({s["color"] for s in styles.values()}) == len(kinds)  # 19 colours, no repeat
    import matplotlib

    strong = set(matplotlib.colormaps["tab20"].colors[0::2])
    for p in ("p18", "p15", "p16", "p17", "p3"):  # the user's, the learned, the yardstick
        assert styles[p]["color"] in strong, p
    assert styles["p15"]["linestyle"] == "--" and styles["p15"]["lw"] > styles["p0"]["lw"]
    assert styles["p12"]["linestyle"] == ":" and styles["p0"]["linestyle"] == "-"


def test_the_committed_benchmark_page_opens_with_the_header_it_is_written_with():
    # docs/benchmark.md is make bench-docs' output: an edit of its opening by hand would be
    # lost at the next run; the header's text lives in exo_bench/doc_header.md.
    from pathlib import Path

    from exo_bench.cli import DOC_HEADER

    page = Path(__file__).resolve().parent.parent / "docs" / "benchmark.md"
    assert page.read_text().startswith(DOC_HEADER.read_text() + "\n## The committed run\n")


def test_a_run_is_of_uncommitted_changes_only_where_the_code_differs(tmp_path):
    # The committed runs write into docs/ of the checkout: that is not a change of the code.
    import subprocess

    from exo_bench.cli import _git_commit

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "report.md").write_text("old\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    assert _git_commit(tmp_path)["dirty"] is False
    (tmp_path / "docs" / "report.md").write_text("new\n")
    assert _git_commit(tmp_path)["dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    assert _git_commit(tmp_path)["dirty"] is True


def test_the_heatmap_colours_halving_and_doubling_alike():
    from exo_bench import plots

    np.testing.assert_allclose(plots.change_colour([100.0, -50.0, 0.0, 300.0]), [1, -1, 0, 2])
    assert plots.change_colour([700.0])[0] > plots.HEATMAP_OCTAVES  # beyond: saturated
