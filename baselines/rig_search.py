"""How much of the paper can a rig of this model reproduce? A search over the physics the paper
leaves open.

Draws parameter sets over the physically grounded parameters the paper does not give
(:data:`OPEN`, with their ranges and reasons), runs the paper's experiments on each rig with the
paper presets (PID/PID recalibrated to its 0.1 s lag on each rig, the protocol's one rule that
depends on the rig; the other presets as frozen) and counts which of the seven rows of
``docs/reproduction.md`` show the paper's effect and which of the paper's eight numbers come
within ±30 %. Nothing is fitted: a row that no drawn rig shows is a row that no calibration of
these parameters can predict, so the counts bound what a calibration inside the model reaches.

    python -m baselines.rig_search [--samples 4000] [--seed 0] [--workers 2]
        [--out docs/rig_search.md]

μΘ stays at 0.56, the value that gives the paper's 43 % slow-pull loss; the first row checks
that each rig still loses 43 ± 3 %.
"""

from __future__ import annotations

import argparse
import json
import os
import warnings
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from baselines import paper, preset_settings
from baselines import reproduce as rep
from exo_env import nominal_params, rig_params

#: The open parameters: (low, high, log-uniform?, why this range).
OPEN: dict[str, tuple[float, float, bool, str]] = {
    "inertia": (
        1e-5,
        2e-4,
        True,
        "J_e, not published for the HT-02; the nominal 4·10⁻⁵ kg·m² within a factor of 4 down "
        "and 5 up",
    ),
    "loop_rejection": (
        0.1,
        30.0,
        True,
        "the servo's load rejection λ, which the paper's no-load identification cannot see",
    ),
    "cable_ea_over_l": (
        2e4,
        5e5,
        True,
        "the inner cable's EA/L (training range 4·10⁴–2·10⁵ N/m), widened by 2 and 2.5",
    ),
    "presliding_ratio": (
        0.1,
        10.0,
        True,
        "the friction's pre-sliding stiffness σ₀/k_1 (training range 0.3–3), widened by 3",
    ),
    "friction_speed_coeff": (
        0.0,
        10.0,
        False,
        "the friction's speed dependence β, its validated range (0 for 30 % of the sets)",
    ),
    "torque_max": (7.6, 19.0, False, "peak torque, 1–2.5 × the rated 7.6 N·m (model.md 5)"),
    "friction_viscous": (
        10.0,
        2000.0,
        True,
        "the sheath's viscous drag c_v, from negligible to a share of the slow pull's 43 % that "
        "breaks it (0 for 30 % of the sets)",
    ),
    "force_cutoff": (
        33.0,
        1500.0,
        True,
        "the force sensor's low-pass, an assumption (model.md 5: 300 Hz; training range "
        "100–500 Hz), widened by 3",
    ),
    "force_delay": (
        0.0,
        9e-3,
        False,
        "the force signal's delay, an assumption (model.md 5: 1 ms; training range 0–3 ms), "
        "widened by 3",
    ),
    "friction_static_ratio": (
        1.0,
        3.0,
        False,
        "the sheath's static friction over its sliding friction ρ_s, its validated range (1 "
        "for 30 % of the sets)",
    ),
}
#: Share of the sets drawn with speed-independent friction (β = 0, the paper's capstan law),
#: and, drawn apart, without the sheath's viscous drag (c_v = 0) and without static friction
#: above the sliding friction (ρ_s = 1).
BETA_ZERO_SHARE = 0.3
VISCOUS_ZERO_SHARE = 0.3
STATIC_ONE_SHARE = 0.3
#: The parameters a draw may set to 0, outside their drawn range.
MAY_BE_ZERO = ("friction_speed_coeff", "friction_viscous")
ROW_NAMES = (
    "P: friction share",
    "PID/PID",
    "FFPD lag",
    "FFPD fast peaks",
    "DOB+FFPD lag",
    "DOB+FFPD second peak",
    "k1 against k2",
)


#: The paper's numbers (:data:`baselines.reproduce.PAPER_NUMBERS`).
LABELS = tuple(q for q, *_ in rep.PAPER_NUMBERS)


#: Idealisations of the nominal rig, one at a time and together, for the k1/k2 experiment.
_IDEAL_SENSOR = {
    "force_noise": 0.0,
    "force_resolution": 0.0,
    "encoder_bits": 24.0,
    "force_cutoff": 1e5,
}
_NO_DELAYS = {"loop_delay": 0.0, "force_delay": 0.0}
_EXACT_BELIEF = {"mu_theta": 0.0, **_NO_DELAYS, **_IDEAL_SENSOR}
IDEALISATIONS: dict[str, dict[str, float]] = {
    "the nominal rig": {},
    "no loop or sensor delay": _NO_DELAYS,
    "an ideal force sensor and encoder": _IDEAL_SENSOR,
    "a stiff servo (λ = 30)": {"loop_rejection": 30.0},
    "a rigid inner cable (EA/L = 10⁷ N/m)": {"cable_ea_over_l": 1e7},
    "no sheath friction (μΘ = 0)": {"mu_theta": 0.0},
    "no friction, delays or sensor error (K̂ exact)": _EXACT_BELIEF,
    "... and a stiff servo (λ = 30)": {**_EXACT_BELIEF, "loop_rejection": 30.0},
    "the `paper` rig (speed-dependent friction, β = {friction_speed_coeff:g} s/m)": (
        rig_params("paper")
    ),
    "the `viscous` rig (the sheath's viscous drag, c_v = {friction_viscous:g} N·s/m)": (
        rig_params("viscous")
    ),
    "the `stiction` rig (c_v = {friction_viscous:g} N·s/m, static friction ρ_s = "
    "{friction_static_ratio:g})": rig_params("stiction"),
}
#: The named rigs' rows name their values.
IDEALISATIONS = {name.format(**rig): rig for name, rig in IDEALISATIONS.items()}


def stiffness_error(rig: dict[str, float], spring: float) -> float:
    """Relative error of the paper presets' K̂ (the spring in series with the nominal cable, no
    friction; docs/controllers.md) against the rig's loading-branch stiffness."""
    from baselines.identification import loading_stiffness

    nominal = nominal_params()
    belief = loading_stiffness({**nominal, "mu_theta": 0.0, "spring_stiffness": spring})
    true = loading_stiffness({**nominal, **rig, "spring_stiffness": spring})
    return belief / true - 1.0


def k1_k2_decomposition() -> list[tuple[str, dict[str, float], dict[str, float]]]:
    """DOB+FFPD (paper preset) on the k1 and k2 springs under each of :data:`IDEALISATIONS`,
    with K̂'s error on each (``k_error``)."""
    out = []
    for name, rig in IDEALISATIONS.items():
        k1, k2 = (
            {
                **rep.knee_metrics(rep.knee_trace("dob_ffpd_paper", k, rig=rig)),
                "k_error": stiffness_error(rig, k),
            }
            for k in (rep.K1, rep.K2)
        )
        out.append((name, k1, k2))
    return out


def pd_misfit(result: dict) -> float:
    """Sum of squared log ratios of a rig's PD run to the paper's
    (:data:`baselines.paper.PD_RUN`), as :func:`baselines.paper.pd_misfit_on` on that rig."""
    return paper.log_misfit(result["pd"], paper.PD_RUN)


def draw(rng: np.random.Generator) -> dict[str, float]:
    """One parameter set over :data:`OPEN`."""
    rig = {}
    for name, (low, high, log, _) in OPEN.items():
        if log:
            rig[name] = float(np.exp(rng.uniform(np.log(low), np.log(high))))
        else:
            rig[name] = float(rng.uniform(low, high))
    if rng.random() < BETA_ZERO_SHARE:
        rig["friction_speed_coeff"] = 0.0
    if rng.random() < VISCOUS_ZERO_SHARE:
        rig["friction_viscous"] = 0.0
    if rng.random() < STATIC_ONE_SHARE:
        rig["friction_static_ratio"] = 1.0
    return rig


def paper_runs(rig: dict[str, float]) -> rep.Runs:
    """The friction test and the paper presets' knee runs on ``rig``, PID/PID recalibrated to its
    0.1 s lag there (to 2 %; an outer-gain scale of 10⁻³ where no scale reaches it)."""
    traces = {"friction": rep.friction_trace(rig=rig)}
    for run, (preset, spring) in rep.SETS["paper"].items():
        if run != "pid_pid":
            traces[run] = rep.knee_trace(preset, spring, rig=rig)
    try:
        scale = paper.pid_pid_scale(rig, rel=2e-2)
    except ValueError:
        scale = 1e-3
    tuned = preset_settings("pid_pid")
    traces["pid_pid"] = rep.knee_trace(
        "pid_pid", rig=rig, kp=tuned["kp"] * scale, kd=tuned["kd"] * scale
    )
    metrics = {"friction": rep.friction_loss(traces["friction"])}
    metrics.update({k: rep.knee_metrics(t) for k, t in traces.items() if k != "friction"})
    return rep.Runs(traces, metrics, {})


def evaluate(rig: dict[str, float]) -> dict:
    """The rows' verdicts and the paper's numbers on ``rig``; a rig on which a run ends before
    its third gait cycle (an episode terminated by the environment's limits, in PID/PID's
    recalibration too) shows no row and is counted as such (``ended_early``)."""
    try:
        with warnings.catch_warnings():  # the empty windows of a terminated run, caught below
            warnings.simplefilter("ignore", RuntimeWarning)
            runs = paper_runs(rig)
    except rep.RunEndedEarly:  # a metric's window past the end of a terminated episode
        return {
            "rig": rig,
            "rows": [False] * len(ROW_NAMES),
            "numbers": [float("nan")] * len(LABELS),
            "within": [False] * len(LABELS),
            "labels": list(LABELS),
            "pd": {k: float("nan") for k in paper.PD_RUN},
            "rmse_k1_k2": [float("nan"), float("nan")],
            "ended_early": True,
        }
    numbers = rep.paper_numbers(runs)
    return {
        "rig": rig,
        "ended_early": False,
        "rows": [bool(r[3]) for r in rep.comparison_rows(runs)],
        "numbers": [float(sim) for _, _, sim, _ in numbers],
        "within": rep.numbers_within(runs),
        "labels": list(LABELS),
        "pd": {k: float(runs.metrics["pd"][k]) for k in paper.PD_RUN},
        "rmse_k1_k2": [float(runs.metrics[k]["rmse"]) for k in ("dob_ffpd_k1", "dob_ffpd_k2")],
    }


def search(samples: int, seed: int = 0, workers: int = 1, progress: bool = True) -> list[dict]:
    """:func:`evaluate` on ``samples`` sets drawn with ``seed``, over ``workers`` processes."""
    from tqdm.auto import tqdm

    rng = np.random.default_rng(seed)
    rigs = [draw(rng) for _ in range(samples)]
    bar = tqdm(total=samples, desc="rigs", unit="rig", disable=not progress)
    with bar:
        if workers <= 1:
            out = []
            for rig in rigs:
                out.append(evaluate(rig))
                bar.update()
            return out
        with ProcessPoolExecutor(max_workers=workers) as pool:
            out = []
            for result in pool.map(evaluate, rigs, chunksize=8):
                out.append(result)
                bar.update()
            return out


def _fmt(rig: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.3g}" for k, v in rig.items())


def report(results: list[dict], samples: int, seed: int) -> str:
    """The markdown report of a search."""
    n = len(results)
    rows = np.array([r["rows"] for r in results], dtype=bool)
    within = np.array([r["within"] for r in results], dtype=bool)
    valid = rows[:, 0]
    shown = rows[:, 1:].sum(axis=1)
    labels = LABELS
    early = sum(r["ended_early"] for r in results)
    lines = [
        "# How much of the paper can a rig of the model reproduce?",
        "",
        f"Produced by `python -m baselines.rig_search --samples {samples} --seed {seed}`: "
        f"{n} rigs drawn over the physics the paper leaves open, each running the paper's "
        "experiments with the paper presets (PID/PID recalibrated to its 0.1 s lag on each rig). "
        "Nothing is fitted, so a row no rig shows is a row no calibration of these parameters "
        f"can predict. μΘ stays {nominal_params()['mu_theta']:g} (the 43 % loss); the friction "
        "row checks it. "
        f"On {early} rigs a run ended early (the environment's limits), which counts as "
        "showing no row.",
        "",
        "| parameter | range | drawn | why |",
        "|---|---|---|---|",
    ]
    for name, (low, high, log, why) in OPEN.items():
        lines.append(
            f"| `{name}` | {low:g} – {high:g} | {'log-uniform' if log else 'uniform'} | {why} |"
        )
    lines += [
        "",
        "## Rows of docs/reproduction.md that show the paper's effect",
        "",
        "| row | rigs that show it |",
        "|---|---|",
    ]
    for name, rate in zip(ROW_NAMES, rows.mean(axis=0), strict=True):
        lines.append(f"| {name} | {100 * rate:.1f} % |")
    counts = Counter(int(s) for s in shown[valid])
    lines += [
        "",
        f"Of the six rows after the friction share (all predictions on the nominal rig), how "
        f"many each of the {valid.sum()} rigs that keep the 43 ± 3 % loss shows:",
        "",
        "| rows shown | rigs |",
        "|---|---|",
        *(f"| {k} | {counts[k]} |" for k in sorted(counts)),
        "",
        "## The paper's numbers within ±30 %",
        "",
        "| quantity | rigs within ±30 % |",
        "|---|---|",
        *(f"| {q} | {100 * r:.1f} % |" for q, r in zip(labels, within.mean(axis=0), strict=True)),
        "",
        f"At most {within[valid].sum(axis=1).max(initial=0)} of the 8 numbers come within "
        "±30 % on one rig that keeps the 43 ± 3 % loss.",
        "",
        "## The rigs that show the most (of those that keep the 43 ± 3 % loss)",
        "",
        "| rows shown (of 6) | numbers within ±30 % (of 8) | rig |",
        "|---|---|---|",
    ]
    order = sorted(np.flatnonzero(valid), key=lambda i: (-shown[i], -within[i].sum()))
    for i in order[:10]:
        lines.append(f"| {shown[i]} | {within[i].sum()} | {_fmt(results[i]['rig'])} |")
    never = [name for name, ok in zip(ROW_NAMES, rows[valid].any(axis=0), strict=True) if not ok]
    far = [q for q, ok in zip(labels, within[valid].any(axis=0), strict=True) if not ok]
    lines += [
        "",
        "## What it bounds",
        "",
        f"Of the {valid.sum()} drawn rigs that keep the 43 % loss, none shows "
        f"{' or '.join(never) or 'no row'}"
        + (f", and none brings {', '.join(far)} within ±30 %. " if far else ". ")
        + f"Within these ranges a calibration is not expected to predict more than "
        f"{shown[valid].max(initial=0)} of the six rows"
        + (", nor all of the paper's figures" if far else "")
        + " (a sample of the ranges, not a proof).",
    ]
    fits = [i for i in np.flatnonzero(valid) if np.isfinite(pd_misfit(results[i]))]
    if fits:
        best = min(fits, key=lambda i: pd_misfit(results[i]))
        pd = results[best]["pd"]
        shown_rows = [n for n, ok in zip(ROW_NAMES[1:], rows[best, 1:], strict=True) if ok]
        lines += [
            "",
            "## A calibration on the one experiment no row judges",
            "",
            "The paper's PD run (section 4.4) is the comparison of the lag rows but not a row "
            "itself: it lags by about 0.1 s (FFPD's 0.06 s is 40 % less, DOB+FFPD's 0.07 s 30 % "
            "less) and answers both fast peaks with 7 N. The drawn rig that fits it best (least "
            "squares in log ratio) is "
            f"{_fmt(results[best]['rig'])}: PD lags by {1000 * pd['lag']:.0f} ms and reaches "
            f"{pd['fast1_response']:.0f} N and {pd['fast2_response']:.0f} N on the fast peaks. "
            f"As predictions it shows {len(shown_rows)} of the six rows "
            f"({', '.join(shown_rows) or 'none'}) and brings {within[best].sum()} of the 8 "
            "numbers within ±30 %.",
        ]
    else:
        lines += [
            "",
            "## A calibration on the one experiment no row judges",
            "",
            "No drawn rig keeps the 43 ± 3 % loss with a finite fit of the paper's PD run: "
            "draw more rigs (`--samples`).",
        ]
    tracking = np.array([r["rmse_k1_k2"] for r in results], dtype=float)
    k2_ahead = valid & (tracking[:, 1] <= tracking[:, 0])
    drag = np.array([r["rig"]["friction_viscous"] for r in results])
    ahead_drags = drag[k2_ahead & (drag > 0.0)]
    lines += [
        "",
        "## k2 tracking at least as well as k1",
        "",
        "The paper's k2 tracks better than k1 under DOB+FFPD (section 4.5). DOB+FFPD's RMSE with "
        "k2 is at most its RMSE with k1 on "
        f"{k2_ahead.sum()} of the {valid.sum()} rigs that keep the 43 ± 3 % loss: "
        f"{(k2_ahead & (drag == 0.0)).sum()} of the {(valid & (drag == 0.0)).sum()} without "
        f"the sheath's viscous drag and {len(ahead_drags)} of the {(valid & (drag > 0.0)).sum()} "
        "with it"
        + (
            f" (the least c_v among them: {ahead_drags.min():.0f} N·s/m)."
            if len(ahead_drags)
            else "."
        ),
    ]
    lines += [
        "",
        "## k1 against k2: what the k2 penalty comes from",
        "",
        "The paper's k2 spring tracks better than k1 under DOB+FFPD. DOB+FFPD (paper preset, "
        "K̂ for each spring) on the nominal rig with one "
        "idealisation at a time, then several together:",
        "",
        "| rig | K̂ error k1 / k2 | lag k1 / k2 (ms) | overshoot k1 / k2 (N) | RMSE k1 / k2 (N) |",
        "|---|---|---|---|---|",
    ]
    for name, k1, k2 in k1_k2_decomposition():
        lines.append(
            f"| {name} | {100 * k1['k_error']:+.0f} / {100 * k2['k_error']:+.0f} % | "
            f"{1000 * k1['lag']:.0f} / {1000 * k2['lag']:.0f} | "
            f"{k1['overshoot']:.1f} / {k2['overshoot']:.1f} | {k1['rmse']:.2f} / {k2['rmse']:.2f} |"
        )
    lines += [
        "",
        "K̂ is the spring in series with the nominal cable, without the friction's e^{μΘ} "
        "(docs/controllers.md); its error against the rig's loading stiffness is larger with "
        "the stiffer spring wherever there is friction, and with a rigid cable. With K̂ exact, no "
        "delays and ideal sensors, k2 still trails k1: the servo gives way under load (the I-P "
        "loop at the nominal J_e), and that give is a larger share of k2's smaller travel. With "
        "a stiff servo as well the two springs track alike. So the capstan law has two "
        "mechanisms that favour k1 and none that favours k2 once they are gone; the paper's "
        "order needs a loss that grows with k1's larger and faster travel. Friction that grows "
        "with speed is one. As a capstan ratio that falls with speed (the `paper` row: k1 now "
        "overshoots more) it is too weak, at the β the 43 % slow-pull share allows, to give k2 "
        "the lead in phase. As the sheath's viscous drag (the `viscous` row), which vanishes "
        "at the slow pull's speed and so leaves the share alone, it gives k2 the lead in phase "
        "and at least k1's tracking, though not k1's larger overshoot; with the sheath's "
        "static friction as well (the `stiction` row, whose drag keeps the slow pull from "
        "sticking), k1 overshoots more too.",
        "",
    ]
    return "\n".join(lines)


def figure(results: list[dict], path: Path) -> None:
    """Bars: the share of rigs that show each row, and that bring each number within ±30 %."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = np.array([r["rows"] for r in results], dtype=float).mean(axis=0)
    within = np.array([r["within"] for r in results], dtype=float).mean(axis=0)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    a.barh(ROW_NAMES[::-1], 100 * rows[::-1], color="tab:blue")
    a.set_xlabel("rigs that show the paper's effect (%)")
    a.set_xlim(0, 100)
    b.barh(LABELS[::-1], 100 * within[::-1], color="tab:orange")
    b.set_xlabel("rigs within ±30 % of the paper (%)")
    b.set_xlim(0, 100)
    b.tick_params(axis="y", labelsize=7)
    fig.suptitle(f"{len(results)} rigs over the physics the paper leaves open")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=Path("docs/rig_search.md"))
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument(
        "--results", type=Path, help="also write every rig's verdicts and numbers (JSON lines)"
    )
    args = ap.parse_args(argv)
    if args.samples < 1:
        ap.error(f"--samples must be at least 1, got {args.samples}")
    if args.workers < 1:
        ap.error(f"--workers must be at least 1, got {args.workers}")
    results = search(args.samples, args.seed, args.workers, progress=not args.no_progress)
    if args.results is not None:
        args.results.parent.mkdir(parents=True, exist_ok=True)
        args.results.write_text("".join(json.dumps(r) + "\n" for r in results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    png = args.out.parent / "figures" / f"{args.out.stem}.png"
    figure(results, png)
    text = report(results, args.samples, args.seed)
    text += f"\n![Rows and numbers over the rigs](figures/{png.name})\n"
    args.out.write_text(text)
    print(f"wrote {args.out} and {png}")


if __name__ == "__main__":
    main()
