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
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_bench.metrics import rmse, window_lag
from exo_env import BowdenForceEnv, identify_velocity_loop

PERIOD = 1.15
CYCLES = (1, 2)  # zero-based: the second and third gait cycles
LAG_WINDOW = (0.0, 0.4)
PEAK_WINDOWS = {"broad": (0.0, 0.4), "fast1": (0.8, 0.95), "fast2": (0.95, 1.1)}
OVERSHOOT_WINDOW = (1.05, 1.25)
K1, K2 = 1.0e4, 3.0e4

#: Slow loading for the friction test: two 4 s load-unload cycles from 5 N to 80 N.
LOADING = {"name": "gait", "period": 4.0, "peaks": [[2.0, 0.3, 75.0]]}
FRICTION_KP = 0.2


# ---------------------------------------------------------------- metrics


def _cycle_windows(window, cycles=CYCLES):
    return [(k * PERIOD + window[0], k * PERIOD + window[1]) for k in cycles]


def knee_metrics(trace: dict[str, np.ndarray]) -> dict[str, float]:
    """Lag, peak responses and overshoot of a knee-profile trace, averaged over cycles 2–3."""
    t, f, ref = trace["time"], trace["force"], trace["force_ref"]
    lag = np.mean([window_lag(t, ref, f, w) for w in _cycle_windows(LAG_WINDOW)])
    out = {"lag": float(lag)}
    for name, window in PEAK_WINDOWS.items():
        resp, cmd = [], []
        for a, b in _cycle_windows(window):
            inside = (t >= a) & (t < b)
            resp.append(f[inside].max())
            cmd.append(ref[inside].max())
        out[f"{name}_response"] = float(np.mean(resp))
        out[f"{name}_command"] = float(np.mean(cmd))
    over = []
    for a, b in _cycle_windows(OVERSHOOT_WINDOW):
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


def friction_trace(kp: float = FRICTION_KP, seed: int = 0) -> dict[str, np.ndarray]:
    """P-controlled slow loading of the nominal rig (paper 4.2)."""
    env = BowdenForceEnv(reference=LOADING, episode_seconds=8.0)
    return env.rollout("p", seed=seed, kp=kp)


def knee_trace(preset: str, spring: float = K1, seed: int = 0, **settings) -> dict[str, np.ndarray]:
    env = BowdenForceEnv(reference="knee", params={"spring_stiffness": spring})
    if preset in ("ffpd", "dob_ffpd"):
        settings.setdefault("spring_stiffness", spring)
    return env.rollout(preset, seed=seed, **settings)


def sweep_trace(nominal: bool) -> dict[str, np.ndarray]:
    """The 1–7 Hz, 45 r/min sweep as speed command at no load; ``nominal`` removes the loop's
    transport delay so that the servo is exactly Eq. (27)."""
    params: dict[str, float] = {"slack": 0.05}
    if nominal:
        params["loop_delay"] = 0.0
    env = BowdenForceEnv(reference="sweep", pretension=False, params=params)
    return env.rollout("open_loop", seed=0)


def run_all() -> Runs:
    traces = {
        "friction": friction_trace(),
        "pd": knee_trace("pd"),
        "pid_pid": knee_trace("pid_pid"),
        "ffpd": knee_trace("ffpd"),
        "dob_ffpd_k1": knee_trace("dob_ffpd", K1),
        "dob_ffpd_k2": knee_trace("dob_ffpd", K2),
        "sweep_nominal": sweep_trace(True),
        "sweep_actual": sweep_trace(False),
    }
    metrics: dict[str, dict[str, float]] = {"friction": friction_loss(traces["friction"])}
    for name in ("pd", "pid_pid", "ffpd", "dob_ffpd_k1", "dob_ffpd_k2"):
        metrics[name] = knee_metrics(traces[name])
    sweep = {}
    for name in ("sweep_nominal", "sweep_actual"):
        tr = traces[name]
        sweep[name] = identify_velocity_loop(tr["time"], tr["command"], tr["speed_measured"])
        t = tr["time"]
        sweep[name]["lag_3_7hz"] = window_lag(t, tr["command"], tr["speed"], (3.0, 6.0))
    return Runs(traces, metrics, sweep)


# ---------------------------------------------------------------- the comparison table


def comparison_rows(runs: Runs) -> list[tuple[str, str, str, bool, str]]:
    """(experiment, paper, simulation, same effect, note) for each line of the paper's claims."""
    m = runs.metrics
    pd, pid, ff, k1, k2 = (m[k] for k in ("pd", "pid_pid", "ffpd", "dob_ffpd_k1", "dob_ffpd_k2"))
    loss = m["friction"]["loss_at_peak"]
    rows = []
    rows.append(
        (
            "P control: share of motor-side tension lost to friction",
            "43 %",
            f"{100 * loss:.1f} %",
            abs(loss - 0.43) <= 0.03,
            "μΘ = 0.56 is the model's nominal value, chosen so that steady sliding loses 43 %.",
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


def _ratio(metrics: dict[str, float], peak: str) -> float:
    return (metrics[f"{peak}_response"] - 5.0) / (metrics[f"{peak}_command"] - 5.0)


def _change(value: float, reference: float) -> str:
    if reference == 0:
        return "n/a"
    return f"{100 * (value / reference - 1):+.0f} %"


# ---------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def _cycle(trace, k=1):
    t = trace["time"]
    inside = (t >= k * PERIOD) & (t < (k + 1) * PERIOD + 0.15)
    return inside, t[inside] - k * PERIOD


def figure_friction(trace, path: Path) -> None:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    t = trace["time"]
    a.plot(t, trace["force_ref"], "k--", lw=1, label="command $F_d$")
    a.plot(t, trace["tension_motor"], "C0", label="motor side $F_i$ (1#)")
    a.plot(t, trace["force"], "C3", label="distal $F$ (3#)")
    a.set(xlabel="time (s)", ylabel="force (N)", title="Fig. 8: P control")
    a.legend()
    b.plot(trace["tension_motor"], trace["force"], "C3")
    top = float(np.max(trace["tension_motor"]))
    b.plot([0, top], [0, top], "k:", lw=0.8, label="no friction")
    b.set(xlabel="$F_i$ (N)", ylabel="$F$ (N)", title="Fig. 9: tension at 1# and 3#")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure_knee(trace, title: str, path: Path, extra=None) -> None:
    """Force response, speed response and speed integral (the paper's Figs. 10–12 layout)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    inside, t = _cycle(trace)
    a, b, c = axes
    a.plot(t, trace["force_ref"][inside], "k--", lw=1, label="command $F_d$")
    a.plot(t, trace["force"][inside], "C3", label="response $F$")
    for label, other, style in extra or []:
        a.plot(t, other["force"][inside], style, lw=1, label=label)
    a.set(xlabel="time in gait cycle (s)", ylabel="force (N)", title=f"{title}: force")
    a.legend(fontsize=7)
    b.plot(t, trace["command"][inside], "k--", lw=1, label="speed command")
    b.plot(t, trace["speed"][inside], "C0", label="speed response")
    b.set(xlabel="time in gait cycle (s)", ylabel="output speed (rad/s)", title=f"{title}: speed")
    b.legend(fontsize=7)
    angle = trace["angle"][inside] - trace["angle"][inside][0]
    force = trace["force"][inside]
    scale = np.ptp(angle) / max(np.ptp(force), 1e-9)
    c.plot(t, angle, "C0", label="speed integral (rad)")
    c.plot(t, (force - force[0]) * scale, "C3", label="$F_m$: force, scaled")
    c.set(xlabel="time in gait cycle (s)", ylabel="rad", title=f"{title}: speed integral")
    c.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure_sweep(nominal, actual, path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.4))
    t = nominal["time"]
    window = (t >= 3.0) & (t <= 6.0)
    ax.plot(t[window], nominal["command"][window], "k--", lw=0.8, label="command")
    ax.plot(t[window], nominal["speed"][window], "C2", label="nominal model (NM, Eq. 27)")
    ax.plot(t[window], actual["speed"][window], "C3", label="actual, no load (WAM)")
    ax.set(xlabel="time (s)", ylabel="output speed (rad/s)", title="Fig. 13: 1–7 Hz sweep, 3–7 Hz")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure_dob(k1, k2, path: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    inside, t = _cycle(k1)
    a, b, c = axes
    a.plot(t, k1["force_ref"][inside], "k--", lw=1, label="command $F_d$")
    a.plot(t, k1["force"][inside], "C3", label="response, k1")
    a.plot(t, k2["force"][inside], "C0", label="response, k2")
    a.set(xlabel="time in gait cycle (s)", ylabel="force (N)", title="Fig. 17: DOB + FFPD")
    a.legend(fontsize=7)
    for ax, tr, name in ((b, k1, "Fig. 18: speed, k1"), (c, k2, "Fig. 19: speed, k2")):
        ax.plot(t, tr["command"][inside], "k--", lw=1, label="speed command")
        ax.plot(t, tr["speed"][inside], "C0", label="speed response")
        ax.set(xlabel="time in gait cycle (s)", ylabel="output speed (rad/s)", title=name)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


# ---------------------------------------------------------------- report


def report(runs: Runs, figures: dict[str, str]) -> str:
    rows = comparison_rows(runs)
    m = runs.metrics
    lines = [
        "# Reproduction of the paper's experiments in simulation",
        "",
        "Produced by `make reproduce` (`python -m baselines.reproduce`) on the nominal rig",
        "(default parameters, sensor-noise seed 0), knee reference of `docs/model.md`, the",
        "controller presets of `docs/baselines.md`. The plant was not tuned to agree: its",
        "parameters are those of `docs/model.md`, and each controller preset was tuned once for",
        "tracking error, not for these figures.",
        "",
        "## The paper's claims against the simulation",
        "",
        "| experiment | paper | simulation | same effect? |",
        "|---|---|---|---|",
    ]
    for experiment, paper, sim, same, _ in rows:
        lines.append(f"| {experiment} | {paper} | {sim} | {'yes' if same else 'no'} |")
    lines += ["", "How each row is judged:", ""]
    lines += [f"- {experiment}: {note}" for experiment, _, _, _, note in rows]
    lines += [
        "",
        "## Metrics",
        "",
        "Computed in `baselines/reproduce.py` on gait cycles 2 and 3 (averaged; cycle 1 starts",
        "from the pre-tension):",
        "",
        "- phase lag: the shift in [−50, 300] ms that maximises the cross-correlation of the",
        "  mean-removed command and force over 0–0.4 s of the cycle, the paper's window;",
        "- peak response: the largest force in each peak's window (broad peak 0–0.4 s, first",
        "  fast peak 0.8–0.95 s, second fast peak 0.95–1.1 s), beside the command's;",
        "- overshoot: the largest excess of force over command in 1.05–1.25 s of the cycle.",
        "",
        "| run | lag (ms) | broad peak (N) | fast peak 1 (N) | fast peak 2 (N) "
        "| overshoot (N) | RMSE (N) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ("pd", "pid_pid", "ffpd", "dob_ffpd_k1", "dob_ffpd_k2"):
        x = m[name]
        lines.append(
            f"| {name} | {1000 * x['lag']:.0f} | {x['broad_response']:.1f} / "
            f"{x['broad_command']:.1f} | {x['fast1_response']:.1f} / {x['fast1_command']:.1f} | "
            f"{x['fast2_response']:.1f} / {x['fast2_command']:.1f} | {x['overshoot']:.1f} | "
            f"{x['rmse']:.2f} |"
        )
    lines += [
        "",
        "Peak columns are response / command.",
        "",
        "## Velocity loop: nominal model against the actual loop (Fig. 13)",
        "",
        "Identified from the 1–7 Hz, 45 r/min sweep at no load with",
        "`exo_env.identify_velocity_loop` (paper: g = 6·3915 = 23490, b = 198.1, c = 23520 in the",
        "output frame; the actual loop lags the nominal model by about 5 ms):",
        "",
        "| run | g | b | c | delay (ms) | fit residual | speed lag at 3–7 Hz (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, label in (
        ("sweep_nominal", "nominal (no transport delay)"),
        ("sweep_actual", "actual"),
    ):
        s = runs.sweep[name]
        lines.append(
            f"| {label} | {s['g']:.0f} | {s['b']:.1f} | {s['c']:.0f} | {1000 * s['delay']:.1f} | "
            f"{s['residual']:.4f} | {1000 * s['lag_3_7hz']:.1f} |"
        )
    lines += ["", "## Figures", ""]
    for caption, file in figures.items():
        lines += [f"### {caption}", "", f"![{caption}]({file})", ""]
    lines += ["## Where the simulation disagrees", ""]
    disagreements = [r for r in rows if not r[3]]
    if not disagreements:
        lines.append("Every row shows the paper's effect.")
    why = explanations(runs)
    for experiment, paper, sim, _, _ in disagreements:
        lines.append(f"- **{experiment}** — paper: {paper}; simulation: {sim}. {why[experiment]}")
    lines.append("")
    return "\n".join(lines)


def explanations(runs: Runs) -> dict[str, str]:
    """Why a row disagrees, from the model's mechanisms, with the run's own numbers."""
    m = runs.metrics
    tp = m["friction"]["peak_tension_motor"]
    pid, pd, ff, k1, k2 = (m[k] for k in ("pid_pid", "pd", "ffpd", "dob_ffpd_k1", "dob_ffpd_k2"))
    trace = runs.traces["pid_pid"]
    tension = float(np.max(trace["tension_motor"]))
    speed = float(np.max(np.abs(trace["command"])))
    capable = (
        "The simulated servo is the identified loop of Eq. (27), 24 Hz, with the 5 ms transport "
        "delay the paper reports, and on the knee profile it stays far from its limits (under "
        f"PID/PID the motor-side tension peaks at {tension:.0f} N, {0.03 * tension:.1f} N·m at "
        f"the output of the 15.2 N·m available, and the speed command at {speed:.1f} rad/s of "
        "26.2). The presets were tuned for the least tracking "
        "error on this rig, so they use its bandwidth, and every controller follows the fast "
        "peaks. A lag of 0.1 s, far above the 5 ms delay plus the 15 ms lag of the nominal loop "
        "(paper Fig. 5), points to effects on the real rig that the model leaves out (or to much "
        "lower gains than the tuned ones)."
    )
    return {
        "PID/PID: phase lag in 0–0.4 s; amplitude; response to the fast peaks": capable,
        "FFPD: phase lag in 0–0.4 s, against PD": (
            f"Both lags ({1000 * ff['lag']:.0f} and {1000 * pd['lag']:.0f} ms) are close to "
            "the control period, so the lag no longer separates the two; the feedforward's gain "
            f"shows in the tracking error instead (RMSE {ff['rmse']:.2f} N against PD's "
            f"{pd['rmse']:.2f} N), and in PD's oscillation in the low-force phase of Fig. 14."
        ),
        "FFPD: fast peaks' response amplitude": (
            "FFPD reaches both fast peaks here: the simulated inner loop, loaded and without the "
            "DOB, stays close enough to Ĝ2 in this band for the feedforward to work, while the "
            "paper's Fig. 15 shows a real inner loop that fell far behind its command."
        ),
        "DOB + FFPD: second fast peak": (
            f"FFPD alone already reaches the second fast peak ({ff['fast2_response']:.0f} N), so "
            "the DOB cannot raise it further; its gain is in the whole trace (RMSE "
            f"{k1['rmse']:.2f} N against FFPD's {ff['rmse']:.2f} N)."
        ),
        "DOB + FFPD, k1 against k2": (
            "With K̂ matched to each spring the designed error dynamics are the same, and the DOB "
            "keeps the simulated inner loop near Ĝ2 for both springs, so the paper's mechanism "
            "(a larger inner-loop model error with k1) is absent. What remains is that with k2 "
            "the same speed error makes about three times the force error, so the unmodelled "
            f"5 ms delay costs more: k2 overshoots more ({k2['overshoot']:.1f} N against "
            f"{k1['overshoot']:.1f} N) and lags more ({1000 * k2['lag']:.0f} against "
            f"{1000 * k1['lag']:.0f} ms)."
        ),
        "P control: share of motor-side tension lost to friction": (
            f"The peak motor-side tension was {tp:.0f} N."
        ),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    runs = run_all()
    fig_dir = args.out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures = {
        "Figures 8–9: P control and the friction hysteresis": "fig08_09_friction.png",
        "Figures 10–12: PID/PID": "fig10_12_pid_pid.png",
        "Figure 13: nominal model and actual loop on the sweep": "fig13_sweep.png",
        "Figures 14–16: FFPD (with PD for comparison)": "fig14_16_ffpd.png",
        "Figures 17–19: DOB + FFPD with springs k1 and k2": "fig17_19_dob_ffpd.png",
    }
    tr = runs.traces
    figure_friction(tr["friction"], fig_dir / "fig08_09_friction.png")
    figure_knee(tr["pid_pid"], "Fig. 10–12 PID/PID", fig_dir / "fig10_12_pid_pid.png")
    figure_sweep(tr["sweep_nominal"], tr["sweep_actual"], fig_dir / "fig13_sweep.png")
    figure_knee(
        tr["ffpd"], "Fig. 14–16 FFPD", fig_dir / "fig14_16_ffpd.png", [("PD", tr["pd"], "C2:")]
    )
    figure_dob(tr["dob_ffpd_k1"], tr["dob_ffpd_k2"], fig_dir / "fig17_19_dob_ffpd.png")
    text = report(runs, {k: f"figures/{v}" for k, v in figures.items()})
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
