"""The markdown report of the paper's experiments in simulation (``docs/reproduction.md`` and
the named rigs' ``docs/<rig>_rig/reproduction.md``), from the runs of
:func:`baselines.reproduce.run_all`: the claims table with each row's role, the paper's numbers,
the metrics of every run, the velocity-loop identification and the disagreements explained.
"""

from __future__ import annotations

from baselines.reproduce import (
    ADAPTIVE_RUNS,
    CYCLES,
    FFPD_FIT,
    FITTED,
    KNEE_RUNS,
    RIG_TEXT,
    SETS,
    TOLERANCE,
    Runs,
    comparison_rows,
    mean_rows,
    number_cycles,
    numbers_within,
    paper_numbers,
    roles,
    rows_shown,
    run_name,
    tuned_set,
)
from baselines.reproduce_figures import FIGURE_CYCLE


def _claims_table(rows, roles=None) -> list[str]:
    head = "| experiment | paper | simulation | same effect? |" + (" role |" if roles else "")
    lines = [head, "|---|---|---|---|" + ("---|" if roles else "")]
    for i, (experiment, paper, sim, same, _) in enumerate(rows):
        role = f" {roles[i]} |" if roles else ""
        lines.append(f"| {experiment} | {paper} | {sim} | {'yes' if same else 'no'} |{role}")
    return lines


def _metrics_line(label: str, x: dict[str, float]) -> str:
    return (
        f"| {label} | {1000 * x['lag']:.0f} | {x['broad_response']:.1f} / "
        f"{x['broad_command']:.1f} | {x['fast1_response']:.1f} / {x['fast1_command']:.1f} | "
        f"{x['fast2_response']:.1f} / {x['fast2_command']:.1f} | {x['overshoot']:.1f} | "
        f"{x['rmse']:.2f} |"
    )


def report(
    runs: Runs, figures: dict[str, str], rig: str = RIG_TEXT, rig_name: str = "nominal"
) -> str:
    rows = comparison_rows(runs, "paper")
    row_roles = roles(rig_name)
    same, predicted = rows_shown(runs, rig_name)
    numbers = paper_numbers(runs)
    fit = FITTED.get(rig_name)
    if fit and fit[1] == FFPD_FIT:
        numbers = [
            (q, p, sim, f"calibration ({fit[0]})" if q.startswith("FFPD") else role)
            for q, p, sim, role in numbers
        ]
    calibration = []
    if fit:
        from baselines.paper import PD_RUN

        pd = runs.metrics["pd"]
        calibration = [
            f"- **the rig's friction**: {fit[0]} fitted to {fit[1]} of the paper (section 4.4;",
            "  `docs/paper_presets.md`)"
            + (
                "; its two rows are then calibration targets."
                if fit[1] == FFPD_FIT
                else f", which no row judges: there PD lags by {1000 * pd['lag']:.0f} ms and "
                f"reaches {pd['fast1_response']:.0f} N and {pd['fast2_response']:.0f} N on the "
                f"fast peaks (paper: about {PD_RUN['lag']:g} s, {PD_RUN['fast1_response']:g} N and "
                f"{PD_RUN['fast2_response']:g} N). The lag rows compare with this "
                "calibrated PD."
            ),
        ]
    m = runs.metrics
    lines = [
        "# Reproduction of the paper's experiments in simulation",
        "",
        f"Produced by `make reproduce` (`python -m baselines.reproduce`) on {rig}, sensor-noise",
        "seed 0, knee reference of `docs/model.md`, with two sets of controllers:",
        "",
        "- **the paper's presets** (`*_paper`, `docs/paper_presets.md`): every setting from a",
        "  rule the paper states or implies (`python -m baselines.paper`), with three of the",
        "  paper's numbers (b̂ of Eq. 27, the 5 ms loop delay, PID/PID's 0.1 s lag). The claims",
        "  are judged on these: what the paper did;",
        *(
            [
                "- **the tuned presets** (`docs/baselines.md`): least tracking error on the "
                "simulated rig,",
                "  what the rig can do.",
            ]
            if tuned_set(rig_name) is SETS["tuned"]
            else [
                f"- **the presets tuned for this rig** (`<preset>_{rig_name}`,",
                f"  `docs/{rig_name}_rig/baselines.md`): tuned on randomised validation episodes",
                "  with its parameters, what the rig can do.",
            ]
        ),
        *calibration,
        "",
        "## The paper's claims against the simulation (paper presets)",
        "",
        f"{same} of {len(rows)} rows show the paper's effect, {predicted} of them as predictions "
        f"(of {row_roles.count('prediction')} rows that are predictions; the role column says "
        "which figures were fitted).",
        "",
        *_claims_table(rows, row_roles),
        "",
        "How each row is judged (on the mean of gait cycles 2 and 3, and on each of them alone:",
        "a row shows the paper's effect when it does in all three, and the simulation column",
        "names a cycle that does not, with its figures):",
        "",
        *[f"- {experiment}: {note}" for experiment, _, _, _, note in rows],
        "",
        "## The paper's numbers (paper presets)",
        "",
        "| quantity | paper | simulation | simulation / paper | within ±30 %? | role |",
        "|---|---|---|---|---|---|",
    ]
    for (quantity, paper, sim, role), within, each in zip(
        numbers, numbers_within(runs), number_cycles(runs), strict=True
    ):
        ratio = sim / paper
        cycles = ""
        if not within and abs(ratio - 1) <= TOLERANCE:
            cycles = (
                " ("
                + ", ".join(
                    f"cycle {c + 1} alone {v:.3g}" for c, v in zip(CYCLES, each, strict=True)
                )
                + ")"
            )
        lines.append(
            f"| {quantity} | {paper:g} | {sim:.3g}{cycles} | {ratio:.2f} | "
            f"{'yes' if within else 'no'} | {role} |"
        )
    lines += [
        "",
        "## The same claims with the tuned presets",
        "",
        *_claims_table(comparison_rows(runs, "tuned")),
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
    for set_name, members in (("paper", SETS["paper"]), ("tuned", tuned_set(rig_name))):
        for run in KNEE_RUNS:
            spring = run.partition("_k")[2]
            label = members[run][0] + (f" k{spring}" if spring else "")
            lines.append(_metrics_line(label, m[run_name(run, set_name)]))
    for run in ADAPTIVE_RUNS:
        spring = run.rpartition("_k")[2]
        lines.append(_metrics_line(f"dob_ffpd_adaptive k{spring}", m[run]))
    lines += [
        "",
        "Peak columns are response / command. `dob_ffpd_adaptive` runs the k1/k2 experiment",
        "without a hand-set K̂: it starts from the k1 belief on both springs and follows its",
        "online stiffness estimate (docs/controllers.md).",
        "",
        "## Velocity loop: nominal model against the actual loop (Fig. 13)",
        "",
        "Identified from the 1–7 Hz, 45 r/min sweep at no load with",
        "`exo_env.identify_velocity_loop` (paper: g = 6·3915 = 23490, b = 198.1, c = 23520 in the",
        "output frame; the actual loop lags the nominal model by about 5 ms, Fig. 13, and the",
        "command by 15 ms in the sweep's 3–7 Hz band, Fig. 5). The lag is the paper's lag",
        "(`window_lag`) of the output speed behind the command over the times the chirp spends in",
        "3–7 Hz; the run goes on at 7 Hz past the sweep for the lag search's 0.3 s, and the fit",
        "takes the sweep alone. The actual loop's lag follows from two of the paper's numbers",
        "the model is built on, Eq. (27) and the 5 ms delay: it checks the paper's figures",
        "against each other more than it predicts.",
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
    lines += ["## Where the simulation disagrees (paper presets)", ""]
    disagreements = [r for r in rows if not r[3]]
    if not disagreements:
        lines.append("Every row shows the paper's effect.")
    from baselines.disagreements import explanations

    why = explanations(runs)
    in_the_mean = {r[0] for r in mean_rows(runs, "paper") if r[3]}
    for experiment, paper, sim, _, _ in disagreements:
        because = (
            "The run does not repeat from one gait cycle to the next: the mean of cycles 2 and 3 "
            "shows the paper's effect, a cycle alone does not (the figures draw cycle "
            f"{FIGURE_CYCLE + 1}, and cycle {FIGURE_CYCLE + 2}'s force dotted)."
            if experiment in in_the_mean
            else why[experiment]
        )
        lines.append(f"- **{experiment}** — paper: {paper}; simulation: {sim}. {because}")
    lines.append("")
    return "\n".join(lines)
