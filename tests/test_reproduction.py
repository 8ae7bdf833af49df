"""docs/reproduction.md is what `make reproduce` writes, and its metrics are well defined."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baselines import reproduce, reproduce_report
from exo_bench.metrics import window_lag
from exo_env import rig_params

DOCS = Path(__file__).resolve().parent.parent / "docs"


@pytest.mark.parametrize(
    "rig, folder",
    [
        ("nominal", DOCS),
        ("paper", DOCS / "paper_rig"),
        ("viscous", DOCS / "viscous_rig"),
        ("stiction", DOCS / "stiction_rig"),
    ],
)
def test_committed_report_matches_a_rerun(rig, folder):
    runs = reproduce.run_all(rig=rig_params(rig), tuned_for=rig)
    committed = (folder / "reproduction.md").read_text()
    figures = {}
    lines = committed.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("### "):
            figures[line[4:]] = lines[i + 2].split("(")[-1].rstrip(")")
    assert figures, "the report lists its figures"
    assert reproduce_report.report(runs, figures, reproduce.rig_text(rig), rig) == committed
    for file in figures.values():
        assert (folder / file).is_file(), file


def test_the_viscous_rig_favours_the_stiffer_spring_as_its_explanation_says():
    # The k1/k2 explanation of every report states this of the `viscous` rig: with the paper
    # preset DOB+FFPD, k2 tracks at least as well as k1 and leads it in phase, while the
    # overshoot window still sees more excess force with k2; the nominal rig favours k1.
    def k1_k2(rig):
        m = reproduce.run_all(rig=rig_params(rig), sweep=False).metrics
        return m["dob_ffpd_k1"], m["dob_ffpd_k2"]

    k1, k2 = k1_k2("viscous")
    assert k2["rmse"] <= k1["rmse"] and k2["lag"] < k1["lag"]
    assert k2["overshoot"] > k1["overshoot"]
    k1, k2 = k1_k2("nominal")
    assert k2["rmse"] > k1["rmse"]
    # ... and of the `stiction` rig: k2 tracks better and leads in phase, and k1 overshoots more.
    k1, k2 = k1_k2("stiction")
    assert k2["rmse"] < k1["rmse"] and k2["lag"] < k1["lag"]
    assert k1["overshoot"] > k2["overshoot"]


def test_a_row_shows_the_effect_only_when_each_cycle_does():
    # DOB+FFPD's force delayed by 150 ms in cycle 2 alone: the mean of cycles 2 and 3 still
    # lags 20 % less than PD, cycle 2 alone does not, so the row does not show the effect and
    # names the cycle; the other rows are as before.
    runs = reproduce.run_all(sweep=False)
    before = reproduce.comparison_rows(runs)
    trace = dict(runs.traces["dob_ffpd_k1"])
    force, t = trace["force"].copy(), trace["time"]
    cycle = np.flatnonzero((t >= reproduce.PERIOD) & (t < 2 * reproduce.PERIOD))
    force[cycle] = trace["force"][cycle - 150]
    trace["force"] = force
    runs.traces["dob_ffpd_k1"] = trace
    runs.metrics["dob_ffpd_k1"] = reproduce.knee_metrics(trace)
    row = "DOB + FFPD: phase lag in 0–0.4 s, against PD"
    mean = {r[0]: r for r in reproduce.mean_rows(runs)}
    after = {r[0]: r for r in reproduce.comparison_rows(runs)}
    assert mean[row][3] and not after[row][3]
    assert "not in cycle 2 alone" in after[row][2] and "cycle 3" not in after[row][2]
    assert {r[0]: r[3] for r in before}[row]
    unchanged = [r for r in before if r[0] not in (row, "DOB + FFPD, k1 against k2")]
    assert all(after[r[0]][3] == r[3] for r in unchanged)


def test_a_number_is_within_30_percent_only_when_each_cycle_is():
    # DOB+FFPD k1's second fast peak cut to 60 % in cycle 2 alone: the mean stays within ±30 %
    # of the paper's 80 N, cycle 2 does not, so the number is not within.
    runs = reproduce.run_all(sweep=False)
    index = [q for q, *_ in reproduce.PAPER_NUMBERS].index("DOB + FFPD second fast peak, k1 (N)")
    assert reproduce.numbers_within(runs)[index]
    trace = dict(runs.traces["dob_ffpd_k1"])
    t, force = trace["time"], trace["force"].copy()
    start = reproduce.PERIOD + reproduce.PEAK_WINDOWS["fast2"][0]
    peak = (t >= start) & (t < reproduce.PERIOD + reproduce.PEAK_WINDOWS["fast2"][1])
    force[peak] *= 0.6
    trace["force"] = force
    runs.traces["dob_ffpd_k1"] = trace
    runs.metrics["dob_ffpd_k1"] = reproduce.knee_metrics(trace)
    mean = reproduce.paper_numbers(runs)[index][2]
    cycle2, cycle3 = reproduce.number_cycles(runs)[index]
    assert abs(mean / 80.0 - 1.0) <= 0.3 and abs(cycle2 / 80.0 - 1.0) > 0.3
    assert not reproduce.numbers_within(runs)[index]


def test_a_run_that_ended_early_is_named_as_such():
    # A knee run the environment terminated after 3.2 s, before the third cycle's second fast
    # peak: its metrics would need samples it does not have.
    trace = reproduce.knee_trace("dob_ffpd_paper")
    short = {k: v[:3200] for k, v in trace.items() if isinstance(v, np.ndarray)}
    with pytest.raises(reproduce.RunEndedEarly, match=r"ends at 3\.199 s, before .* 3\.25–3\.40 s"):
        reproduce.knee_metrics(short)
    assert reproduce.knee_metrics(trace)["rmse"] > 0.0


def test_window_lag_of_a_delayed_sine():
    t = np.arange(0.0, 1.0, 1e-3)
    command = np.sin(2 * np.pi * 2.5 * t)
    response = np.sin(2 * np.pi * 2.5 * (t - 0.03))
    assert window_lag(t, command, response, (0.2, 0.6)) == pytest.approx(0.03, abs=1e-9)
    # Every shift of −50 to 300 ms needs its samples: a window too near either end is refused,
    # where a search cut short would return its largest shift left as the lag.
    for edge in ((0.05, 0.45), (0.29, 0.69)):  # whole periods, at the first and last shifts
        assert window_lag(t, command, response, edge) == pytest.approx(0.03, abs=1e-9)
    for window, needs in (((0.4, 0.8), "0.35 to 1.1 s"), ((0.04, 0.4), "-0.01 to 0.7 s")):
        with pytest.raises(ValueError, match=f"needs samples from {needs}; the signals cover"):
            window_lag(t, command, response, window)


def test_the_sweeps_lag_in_its_band_is_eq_27s_phase_and_the_loop_delay():
    # Eq. (27)'s own phase delay, arg G(jω)/ω, averaged over the 3–7 Hz band: about 8.6 ms. The
    # whole-sample lag of the nominal loop is within a sample of it, and the actual loop lags it
    # by the 5 ms transport delay (within a sample). A window that ran to the trace's end would
    # admit no shift past one sample.
    f = np.linspace(*reproduce.SWEEP_BAND, 401)
    w = 2 * np.pi * f
    phase = np.angle(23520.0 / (23520.0 - w * w + 1j * 198.1 * w))
    eq27 = float(np.mean(-phase / w))
    assert 0.008 < eq27 < 0.009
    band = reproduce.sweep_band_window()
    assert band == pytest.approx((2.0, 6.0))
    lags = {}
    for nominal in (True, False):
        tr = reproduce.sweep_trace(nominal)
        assert tr["time"][-1] >= band[1] + 0.3 - 1e-9, "the run goes on for the largest shift"
        lags[nominal] = window_lag(tr["time"], tr["command"], tr["speed"], band)
        assert len(reproduce.sweep_part(tr)["time"]) == 6001  # 0 to 6 s, for the fit
    assert abs(lags[True] - eq27) <= 1e-3 + 1e-9
    assert abs(lags[False] - lags[True] - 0.005) <= 1e-3 + 1e-9


def test_friction_loss_at_the_peak():
    trace = {"tension_motor": np.array([1.0, 10.0, 4.0]), "force": np.array([1.0, 6.0, 4.0])}
    assert reproduce.friction_loss(trace)["loss_at_peak"] == pytest.approx(0.4)


def test_a_rig_fitted_to_the_pd_run_keeps_every_controller_row_a_prediction():
    # The `stiction` rig's friction is fitted to the PD run, which no row judges; the `paper`
    # and `viscous` rigs' to the FFPD experiment, whose two rows then are calibration targets.
    assert reproduce.roles("stiction")[2:] == ("prediction",) * 5
    for rig in ("paper", "viscous"):
        assert [r.startswith("calibration") for r in reproduce.roles(rig)[2:]] == [
            True,
            True,
            False,
            False,
            False,
        ]
    assert reproduce.roles("nominal").count("prediction") == 5


def test_the_friction_at_the_gaits_speeds_is_the_slow_pulls_on_the_capstan_law():
    # docs/paper_presets.md: the knee profile loses the slow pull's 43 % on the nominal rig,
    # whose capstan law has no speed in it, and more than half on the `stiction` rig.
    from baselines import stiction

    plain = stiction.gait_loss({})
    assert all(abs(share - 0.43) < 0.02 for share in plain.values()), plain
    assert min(stiction.gait_loss(rig_params("stiction")).values()) > 0.5
