"""The paper's experiments (section 4) in simulation on the nominal rig.

Runs the P-control friction test (Figs. 8–9), PID/PID (10–12), the nominal versus actual sweep
(13), FFPD with its PD comparison (14–16) and DOB + FFPD with the k1 and k2 springs (17–19);
writes PNG figures in the paper's style and a markdown report whose table has one row per
claim of the paper, with the simulation's figure and whether it shows the same effect.

    python -m baselines.reproduce [--out docs]          (also: make reproduce)

Everything runs through the Rust core (controllers included); this module only measures and
plots, with the metrics of the evaluation layer (:mod:`exo_bench.metrics`). Metrics, each
computed on gait cycles 2 and 3 (cycle 1 starts from the pre-tension):

- phase lag: :func:`exo_bench.metrics.window_lag`, the shift τ in [-50, 300] ms maximising the
  cross-correlation of the mean-removed command and response over the window 0–0.4 s of the
  cycle (the paper's window);
- peak response: the largest force in each peak's window (broad 0–0.4 s, first fast peak
  0.8–0.95 s, second fast peak 0.95–1.1 s), next to the command's;
- overshoot: the largest excess of force over command in 1.05–1.25 s of the cycle (the paper's
  "at 1.2 s").

A row of the paper's claims shows its effect when the mean of the two cycles does and each cycle
alone does too (:func:`comparison_rows`); a number of the paper's comes within ±30 % on the same
terms (:func:`numbers_within`).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reproduce_figures import figure_dob, figure_friction, figure_knee, figure_sweep
from exo_bench.metrics import WINDOW_LAGS, rmse, window_lag
from exo_env import (
    BowdenForceEnv,
    identify_velocity_loop,
    nominal_params,
    rig_names,
    rig_params,
)

PERIOD = 1.15
CYCLES = (1, 2)  # zero-based: the second and third gait cycles
LAG_WINDOW = (0.0, 0.4)
PEAK_WINDOWS = {"broad": (0.0, 0.4), "fast1": (0.8, 0.95), "fast2": (0.95, 1.1)}
OVERSHOOT_WINDOW = (1.05, 1.25)
K1, K2 = 1.0e4, 3.0e4
#: The paper's identification sweep (sections 3 and 4.4, Figs. 5 and 13): a 1–7 Hz linear chirp
#: over 6 s, at the `sweep` profile's 45 r/min.
SWEEP = {"name": "sweep", "f0": 1.0, "f1": 7.0, "duration": 6.0}
#: The band of the sweep in which the paper reads the loop's lag (Hz).
SWEEP_BAND = (3.0, 7.0)
#: How the report names the rig it ran on.
RIG_TEXT = "the nominal rig (default parameters)"


def rig_text(name: str) -> str:
    """How the report names the rig ``name``."""
    if name == "nominal":
        return RIG_TEXT
    overrides = ", ".join(f"`{k}` = {v:g}" for k, v in rig_params(name).items())
    return f"the `{name}` rig (the nominal rig with {overrides}; docs/paper_presets.md)"


#: Slow loading for the friction test: two 4 s load-unload cycles from 5 N to 80 N.
LOADING = {"name": "gait", "period": 4.0, "peaks": [[2.0, 0.3, 75.0]]}
FRICTION_KP = 0.2


# ---------------------------------------------------------------- metrics


def _cycle_windows(window, cycles=CYCLES):
    return [(k * PERIOD + window[0], k * PERIOD + window[1]) for k in cycles]


class RunEndedEarly(RuntimeError):
    """A knee run that ended (the environment terminated it) before a window of its metrics.

    Not a ``ValueError``: the calibrations that search over settings
    (:func:`baselines.paper.pid_pid_scale`) read a ``ValueError`` as "no setting reaches the
    target", which is another outcome."""


def knee_metrics(
    trace: dict[str, np.ndarray], cycles: tuple[int, ...] = CYCLES
) -> dict[str, float]:
    """Lag, peak responses and overshoot of a knee-profile trace, averaged over ``cycles``
    (zero-based; cycles 2–3 by default); :class:`RunEndedEarly` where the trace ends before one
    of their windows."""
    t, f, ref = trace["time"], trace["force"], trace["force_ref"]
    for window in (LAG_WINDOW, *PEAK_WINDOWS.values(), OVERSHOOT_WINDOW):
        for a, b in _cycle_windows(window, cycles):
            if not ((t >= a) & (t < b)).any():
                raise RunEndedEarly(
                    f"the run ends at {t[-1]:.3f} s, before the metrics' window {a:.2f}–{b:.2f} s "
                    "(the environment terminated it)"
                )
    # A run that reaches each cycle's overshoot window (from 1.05 s) has every sample the lag
    # search needs (to 0.4 + 0.3 s).
    lag = np.mean([window_lag(t, ref, f, w) for w in _cycle_windows(LAG_WINDOW, cycles)])
    out = {"lag": float(lag)}
    for name, window in PEAK_WINDOWS.items():
        resp, cmd = [], []
        for a, b in _cycle_windows(window, cycles):
            inside = (t >= a) & (t < b)
            resp.append(f[inside].max())
            cmd.append(ref[inside].max())
        out[f"{name}_response"] = float(np.mean(resp))
        out[f"{name}_command"] = float(np.mean(cmd))
    over = []
    for a, b in _cycle_windows(OVERSHOOT_WINDOW, cycles):
        inside = (t >= a) & (t < b)
        over.append(max(0.0, float((f[inside] - ref[inside]).max())))
    out["overshoot"] = float(np.mean(over))
    out["rmse"] = rmse(ref, f)
    return out


def friction_loss(trace: dict[str, np.ndarray]) -> dict[str, float]:
    """Share of motor-side tension lost to friction at the peak of slow loading."""
    tp, td = np.asarray(trace["tension_motor"]), np.asarray(trace["force"])
    peak = int(np.argmax(tp))
    return {
        "peak_tension_motor": float(tp[peak]),
        "peak_tension_distal": float(td[peak]),
        "loss_at_peak": float(1.0 - td[peak] / tp[peak]),
    }


# ---------------------------------------------------------------- experiments


@dataclass
class Runs:
    traces: dict[str, dict[str, np.ndarray]]
    metrics: dict[str, dict[str, float]]
    sweep: dict[str, Any]


def friction_trace(
    kp: float = FRICTION_KP, seed: int = 0, rig: dict | None = None
) -> dict[str, np.ndarray]:
    """P-controlled slow loading of the nominal rig (paper 4.2)."""
    env = BowdenForceEnv(reference=LOADING, episode_seconds=8.0, params=dict(rig or {}))
    return env.rollout("p", seed=seed, kp=kp)


#: The runs of each controller set: run name → (preset, spring). The paper's presets are judged;
#: the tuned ones show what the simulated rig can do.
SETS: dict[str, dict[str, tuple[str, float]]] = {
    "paper": {
        "pd": ("pd_paper", K1),
        "pid_pid": ("pid_pid_paper", K1),
        "ffpd": ("ffpd_paper", K1),
        "dob_ffpd_k1": ("dob_ffpd_paper", K1),
        "dob_ffpd_k2": ("dob_ffpd_paper", K2),
    },
    "tuned": {
        "pd": ("pd", K1),
        "pid_pid": ("pid_pid", K1),
        "ffpd": ("ffpd", K1),
        "dob_ffpd_k1": ("dob_ffpd", K1),
        "dob_ffpd_k2": ("dob_ffpd", K2),
    },
}
KNEE_RUNS = tuple(SETS["paper"])


def tuned_set(rig_name: str = "nominal") -> dict[str, tuple[str, float]]:
    """The tuned set's runs on the named rig ``rig_name``: with the presets tuned for it
    (``<preset>_<rig>``) on a rig of :data:`baselines.TUNED_RIGS`, the nominal tuning elsewhere."""
    from baselines import TUNED_RIGS

    if rig_name not in TUNED_RIGS:
        return SETS["tuned"]
    return {run: (f"{p}_{rig_name}", spring) for run, (p, spring) in SETS["tuned"].items()}


#: The k1/k2 experiment with the adaptive DOB+FFPD (no hand-set K̂).
ADAPTIVE_RUNS = {"adaptive_dob_ffpd_k1": K1, "adaptive_dob_ffpd_k2": K2}


def run_name(run: str, set_name: str) -> str:
    """Key of a knee run of a controller set in :attr:`Runs.metrics` (the paper set's plain)."""
    return run if set_name == "paper" else f"{set_name}_{run}"


def knee_trace(
    preset: str, spring: float = K1, seed: int = 0, rig: dict | None = None, **settings
) -> dict[str, np.ndarray]:
    """The knee profile on the nominal rig (with ``rig``'s parameters) with spring ``spring``;
    a preset with a spring belief is given the spring in use, as the paper re-designed FFPD."""
    env = BowdenForceEnv(reference="knee", params={**(rig or {}), "spring_stiffness": spring})
    from baselines import preset_settings

    if "spring_stiffness" in preset_settings(preset):
        settings.setdefault("spring_stiffness", spring)
    return env.rollout(preset, seed=seed, **settings)


def sweep_trace(nominal: bool) -> dict[str, np.ndarray]:
    """The 1–7 Hz, 45 r/min sweep as speed command at no load; ``nominal`` removes the loop's
    transport delay so that the servo is exactly Eq. (27). The run goes on past the sweep's end
    (at 7 Hz) for the lag search's largest shift, so that the band's last samples have their
    response; :func:`sweep_part` is the sweep alone."""
    params: dict[str, float] = {"slack": 0.05}
    if nominal:
        params["loop_delay"] = 0.0
    env = BowdenForceEnv(
        reference=SWEEP,
        pretension=False,
        episode_seconds=SWEEP["duration"] + WINDOW_LAGS[1],
        params=params,
    )
    return env.rollout("open_loop", seed=0)


def sweep_part(trace: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The samples of a :func:`sweep_trace` within the sweep itself (time 0 to its duration)."""
    t = trace["time"]
    inside = t <= SWEEP["duration"] + 0.5 * float(t[1] - t[0])
    return {k: v[inside] for k, v in trace.items() if np.ndim(v) == 1 and len(v) == len(t)}


def sweep_band_window() -> tuple[float, float]:
    """The times (s) at which the linear chirp :data:`SWEEP` passes the ends of
    :data:`SWEEP_BAND`."""
    f0, f1, duration = SWEEP["f0"], SWEEP["f1"], SWEEP["duration"]
    lo, hi = ((f - f0) / (f1 - f0) * duration for f in SWEEP_BAND)
    return lo, hi


def run_all(rig: dict | None = None, sweep: bool = True, tuned_for: str = "nominal") -> Runs:
    """Every experiment on the nominal rig (with ``rig``'s parameter overrides); the tuned set
    is :func:`tuned_set` of the named rig ``tuned_for``."""
    traces = {"friction": friction_trace(rig=rig)}
    for set_name, runs in (("paper", SETS["paper"]), ("tuned", tuned_set(tuned_for))):
        for run, (preset, spring) in runs.items():
            traces[run_name(run, set_name)] = knee_trace(preset, spring, rig=rig)
    # The k1/k2 experiment without a hand-set K̂: the adaptive DOB+FFPD starts from the nominal
    # belief on both springs and estimates the stiffness while it runs.
    for run, spring in ADAPTIVE_RUNS.items():
        traces[run] = knee_trace("dob_ffpd_adaptive", spring, rig=rig, spring_stiffness=K1)
    metrics: dict[str, dict[str, float]] = {"friction": friction_loss(traces["friction"])}
    for name, trace in traces.items():
        if name != "friction":
            metrics[name] = knee_metrics(trace)
    result = {}
    if sweep:
        traces["sweep_nominal"] = sweep_trace(True)
        traces["sweep_actual"] = sweep_trace(False)
        for name in ("sweep_nominal", "sweep_actual"):
            tr, part = traces[name], sweep_part(traces[name])
            result[name] = identify_velocity_loop(
                part["time"], part["command"], part["speed_measured"]
            )
            result[name]["lag_3_7hz"] = window_lag(
                tr["time"], tr["command"], tr["speed"], sweep_band_window()
            )
    return Runs(traces, metrics, result)


# ---------------------------------------------------------------- the comparison table


#: What each row of the paper set is to the protocol (``baselines.paper``): fitted or predicted.
ROLES = (
    "calibration (μΘ)",
    "lag: calibration; amplitudes: prediction",
    "prediction",
    "prediction",
    "prediction",
    "prediction",
    "prediction",
)


def comparison_rows(runs: Runs, set_name: str = "paper") -> list[tuple[str, str, str, bool, str]]:
    """(experiment, paper, simulation, same effect, note) for each line of the paper's claims,
    with the controller set ``set_name``.

    The figures are the mean of the measured gait cycles (:data:`CYCLES`); a row shows the
    paper's effect when it does there and in each cycle alone, since a run that shows it in one
    cycle and not in the next does not repeat the paper's experiment. The simulation's text
    names a cycle that does not, with that cycle's figures."""
    rows = mean_rows(runs, set_name)
    each = [_rows(_cycle_metrics(runs, set_name, c), set_name) for c in CYCLES]
    out = []
    for i, (experiment, paper, sim, same, note) in enumerate(rows):
        failing = [
            (c, cycle[i][2]) for c, cycle in zip(CYCLES, each, strict=True) if not cycle[i][3]
        ]
        if same and failing:
            sim += "; " + "; ".join(f"not in cycle {c + 1} alone ({text})" for c, text in failing)
        out.append((experiment, paper, sim, same and not failing, note))
    return out


def mean_rows(runs: Runs, set_name: str = "paper") -> list[tuple[str, str, str, bool, str]]:
    """:func:`comparison_rows` judged on the mean of the cycles alone."""
    return _rows(runs.metrics, set_name)


def _cycle_metrics(runs: Runs, set_name: str, cycle: int) -> dict[str, dict[str, float]]:
    """The metrics :func:`_rows` reads, of the set ``set_name``'s runs in gait cycle ``cycle``
    alone (zero-based)."""
    m = {"friction": runs.metrics["friction"]}
    for k in KNEE_RUNS:
        name = run_name(k, set_name)
        m[name] = knee_metrics(runs.traces[name], (cycle,))
    return m


def _rows(m: dict[str, dict[str, float]], set_name: str) -> list[tuple[str, str, str, bool, str]]:
    """:func:`comparison_rows` of the metrics ``m`` alone."""
    pd, pid, ff, k1, k2 = (m[run_name(k, set_name)] for k in KNEE_RUNS)
    loss = m["friction"]["loss_at_peak"]
    rows = []
    rows.append(
        (
            "P control: share of motor-side tension lost to friction",
            "43 %",
            f"{100 * loss:.1f} %",
            abs(loss - 0.43) <= 0.03,
            f"μΘ = {nominal_params()['mu_theta']:g} is the model's nominal value, chosen so that "
            "steady sliding loses 43 %.",
        )
    )
    fast = max(pid["fast1_response"] - 5.0, pid["fast2_response"] - 5.0)
    fast_cmd = min(pid["fast1_command"], pid["fast2_command"]) - 5.0
    broad_ratio = (pid["broad_response"] - 5.0) / (pid["broad_command"] - 5.0)
    rows.append(
        (
            "PID/PID: phase lag in 0–0.4 s; amplitude; response to the fast peaks",
            "about 0.1 s, little amplitude loss; almost no response to the fast peaks",
            f"{1000 * pid['lag']:.0f} ms, broad peak reaches {100 * broad_ratio:.0f} % of the "
            f"command; fast peaks reach {pid['fast1_response']:.0f} N and "
            f"{pid['fast2_response']:.0f} N (commands {pid['fast1_command']:.0f} N, "
            f"{pid['fast2_command']:.0f} N)",
            pid["lag"] >= 0.05 and broad_ratio >= 0.8 and fast <= 0.5 * fast_cmd,
            "Same effect requires a lag of at least 50 ms, at least 80 % of the broad peak and at "
            "most half of the fast peaks (above the 5 N pre-tension).",
        )
    )
    rows.append(
        (
            "FFPD: phase lag in 0–0.4 s, against PD",
            "about 0.06 s, 40 % less than PD",
            f"{1000 * ff['lag']:.0f} ms against PD's {1000 * pd['lag']:.0f} ms "
            f"({_change(ff['lag'], pd['lag'])})",
            ff["lag"] <= 0.8 * pd["lag"],
            "Same effect requires at least 20 % less lag than PD.",
        )
    )
    rows.append(
        (
            "FFPD: fast peaks' response amplitude",
            "first 7 → 38 N, second only 14 N",
            f"first {ff['fast1_response']:.0f} N (command {ff['fast1_command']:.0f} N), second "
            f"{ff['fast2_response']:.0f} N (command {ff['fast2_command']:.0f} N)",
            _ratio(ff, "fast2") < _ratio(ff, "fast1"),
            "Same effect: the second, fastest peak is followed less well than the first.",
        )
    )
    rows.append(
        (
            "DOB + FFPD: phase lag in 0–0.4 s, against PD",
            "about 0.07 s, 30 % less than PD",
            f"{1000 * k1['lag']:.0f} ms against PD's {1000 * pd['lag']:.0f} ms "
            f"({_change(k1['lag'], pd['lag'])})",
            k1["lag"] <= 0.8 * pd["lag"],
            "Same effect requires at least 20 % less lag than PD.",
        )
    )
    rows.append(
        (
            "DOB + FFPD: second fast peak",
            "7 → 80 N (k1), 66 N (k2)",
            f"{k1['fast2_response']:.0f} N (k1), {k2['fast2_response']:.0f} N (k2); FFPD alone "
            f"{ff['fast2_response']:.0f} N; command {k1['fast2_command']:.0f} N",
            k1["fast2_response"] - 5.0 >= 1.5 * (ff["fast2_response"] - 5.0),
            "Same effect: with the DOB the second fast peak rises at least 1.5 times as high "
            "above the pre-tension as with FFPD alone.",
        )
    )
    rows.append(
        (
            "DOB + FFPD, k1 against k2",
            "k1: 8 N overshoot at 1.2 s; k2: none, and ahead in phase",
            f"overshoot {k1['overshoot']:.1f} N (k1), {k2['overshoot']:.1f} N (k2); lag "
            f"{1000 * k1['lag']:.0f} ms (k1), {1000 * k2['lag']:.0f} ms (k2)",
            k1["overshoot"] > k2["overshoot"] and k2["lag"] < k1["lag"],
            "Same effect requires more overshoot with k1 and less lag with k2.",
        )
    )
    return rows


#: Each number the paper gives: (quantity, the paper's value, run, metric, role).
PAPER_NUMBERS: tuple[tuple[str, float, str, str, str], ...] = (
    ("PID/PID lag in 0–0.4 s (s)", 0.1, "pid_pid", "lag", "calibration"),
    ("FFPD lag in 0–0.4 s (s)", 0.06, "ffpd", "lag", "prediction"),
    ("FFPD first fast peak (N)", 38.0, "ffpd", "fast1_response", "prediction"),
    ("FFPD second fast peak (N)", 14.0, "ffpd", "fast2_response", "prediction"),
    ("DOB + FFPD lag in 0–0.4 s, k1 (s)", 0.07, "dob_ffpd_k1", "lag", "prediction"),
    ("DOB + FFPD second fast peak, k1 (N)", 80.0, "dob_ffpd_k1", "fast2_response", "prediction"),
    ("DOB + FFPD second fast peak, k2 (N)", 66.0, "dob_ffpd_k2", "fast2_response", "prediction"),
    ("DOB + FFPD overshoot at 1.2 s, k1 (N)", 8.0, "dob_ffpd_k1", "overshoot", "prediction"),
)


#: How close a simulated number must come to the paper's: within ±30 %.
TOLERANCE = 0.3


def paper_numbers(runs: Runs) -> list[tuple[str, float, float, str]]:
    """(quantity, paper, simulation, role) for each number the paper gives, paper set."""
    m = runs.metrics
    return [(q, paper, m[run][key], role) for q, paper, run, key, role in PAPER_NUMBERS]


def number_cycles(runs: Runs) -> list[list[float]]:
    """Each of :func:`paper_numbers`' figures in each gait cycle of :data:`CYCLES` alone."""
    cycles = [_cycle_metrics(runs, "paper", c) for c in CYCLES]
    return [[m[run][key] for m in cycles] for _, _, run, key, _ in PAPER_NUMBERS]


def numbers_within(runs: Runs) -> list[bool]:
    """Whether each of :func:`paper_numbers` comes within ±:data:`TOLERANCE` of the paper's,
    in the mean and in each cycle alone (as a row shows its effect: :func:`comparison_rows`)."""
    return [
        all(abs(v / paper - 1.0) <= TOLERANCE for v in (sim, *each))
        for (_, paper, sim, _), each in zip(paper_numbers(runs), number_cycles(runs), strict=True)
    ]


def _ratio(metrics: dict[str, float], peak: str) -> float:
    return (metrics[f"{peak}_response"] - 5.0) / (metrics[f"{peak}_command"] - 5.0)


def _change(value: float, reference: float) -> str:
    if reference == 0:
        return "n/a"
    return f"{100 * (value / reference - 1):+.0f} %"


# ---------------------------------------------------------------- report


#: What each named rig fits to the paper (docs/paper_presets.md): the parameter, and the run
#: it is fitted to — the FFPD experiment (lag, both fast peaks) or the PD run, which no row
#: judges (:data:`baselines.paper.PD_RUN`).
FFPD_FIT = "the FFPD experiment"
FITTED = {
    "paper": ("β", FFPD_FIT),
    "viscous": ("c_v", FFPD_FIT),
    "stiction": ("c_v and ρ_s", "the PD run"),
}


def roles(rig: str) -> tuple[str, ...]:
    """What each row is to the calibration on rig ``rig`` (:data:`FITTED`): a rig fitted to the
    FFPD experiment makes its two rows calibration targets; the PD run is judged by no row."""
    if rig == "nominal":
        return ROLES
    name, run = FITTED[rig]
    first = ROLES[0] + f" and the bound on {name}"
    if run != FFPD_FIT:
        return (first, *ROLES[1:])
    fitted = f"calibration ({name}, with the FFPD figures)"
    return (first, ROLES[1], fitted, fitted, *ROLES[4:])


def rows_shown(runs: Runs, rig_name: str = "nominal") -> tuple[int, int]:
    """How many rows show the paper's effect with the paper presets, and how many of those are
    predictions on the named rig ``rig_name`` (:func:`roles`)."""
    shown = [r[3] for r in comparison_rows(runs, "paper")]
    predicted = sum(
        s for s, role in zip(shown, roles(rig_name), strict=True) if role == "prediction"
    )
    return sum(shown), predicted


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    parser.add_argument(
        "--rig",
        default="nominal",
        choices=rig_names(),
        help="named rig (exo_env.rig_params): nominal, paper (a capstan ratio that falls with "
        "speed), viscous (a sheath that drags the sliding cable) or stiction (a sheath that "
        "drags the sliding cable and holds the resting one)",
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rig = rig_params(args.rig)
    runs = run_all(rig=rig, tuned_for=args.rig)
    fig_dir = args.out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures = {
        "Figures 8–9: P control and the friction hysteresis": "fig08_09_friction.png",
        "Figures 10–12: PID/PID (paper preset)": "fig10_12_pid_pid.png",
        "Figure 13: nominal model and actual loop on the sweep": "fig13_sweep.png",
        "Figures 14–16: FFPD with PD for comparison (paper presets)": "fig14_16_ffpd.png",
        "Figures 17–19: DOB + FFPD with springs k1 and k2 (paper preset)": "fig17_19_dob_ffpd.png",
        "Figures 14–16 with the tuned presets": "fig14_16_ffpd_tuned.png",
        "Figures 17–19 with the tuned preset": "fig17_19_dob_ffpd_tuned.png",
    }
    tr = runs.traces
    figure_friction(tr["friction"], fig_dir / "fig08_09_friction.png")
    figure_knee(tr["pid_pid"], "Fig. 10–12 PID/PID", fig_dir / "fig10_12_pid_pid.png")
    figure_sweep(
        tr["sweep_nominal"], tr["sweep_actual"], sweep_band_window(), fig_dir / "fig13_sweep.png"
    )
    for set_name, suffix in (("paper", ""), ("tuned", "_tuned")):
        run = {k: tr[run_name(k, set_name)] for k in KNEE_RUNS}
        figure_knee(
            run["ffpd"],
            f"Fig. 14–16 FFPD{' (tuned)' if suffix else ''}",
            fig_dir / f"fig14_16_ffpd{suffix}.png",
            [("PD", run["pd"], "C2:")],
        )
        figure_dob(
            run["dob_ffpd_k1"],
            run["dob_ffpd_k2"],
            fig_dir / f"fig17_19_dob_ffpd{suffix}.png",
        )
    from baselines.reproduce_report import report

    links = {k: f"figures/{v}" for k, v in figures.items()}
    text = report(runs, links, rig_text(args.rig), args.rig)
    (args.out / "reproduction.md").write_text(text)
    (args.out / "figures" / "reproduction_metrics.json").write_text(
        json.dumps({"metrics": runs.metrics, "sweep": runs.sweep}, indent=2, sort_keys=True) + "\n"
    )
    for experiment, paper, sim, same, _ in comparison_rows(runs):
        print(
            f"[{'same' if same else 'DIFFERS'}] {experiment}\n    paper: {paper}\n    sim:   {sim}"
        )
    elapsed = time.perf_counter() - start
    print(f"wrote {args.out / 'reproduction.md'} and {fig_dir}/ in {elapsed:.1f} s")


if __name__ == "__main__":
    main()
