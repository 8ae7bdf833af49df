"""Static friction of the sheath above its sliding friction (``friction_static_ratio`` ρ_s)
in the calibration of docs/paper_presets.md: what the slow pull's 43 % allows on the nominal rig
(:func:`static_friction`), and the ``stiction`` rig, the sheath's viscous drag and its static
friction fitted together to the paper's PD run (:func:`stiction`). ``python -m baselines.paper``
writes both sections of the report.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.paper import (
    FRICTION_SHARE,
    FRICTION_TOLERANCE,
    PD_RUN,
    ffpd_misfit_on,
    pd_misfit_on,
)
from exo_env import nominal_params

#: The ratios ρ_s of the sheath's static to its sliding friction (``friction_static_ratio``)
#: the static-friction calibration tries.
STATIC_RATIOS = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)
#: The sliding μΘ over which the static-friction calibration measures the slow pull's share.
STATIC_MU_THETA = tuple(round(0.2 + 0.02 * i, 2) for i in range(21))


def static_share(ratio: float, mu_theta: float) -> float:
    """The slow pull's friction share on the nominal rig with static friction ``ratio`` times the
    sliding friction ``mu_theta``."""
    from baselines.reproduce import friction_loss, friction_trace

    rig = {"friction_static_ratio": ratio, "mu_theta": mu_theta}
    return friction_loss(friction_trace(rig=rig))["loss_at_peak"]


def static_friction() -> list[dict[str, Any]]:
    """For each ρ_s of :data:`STATIC_RATIOS`: the slow pull's friction share over the sliding μΘ
    of :data:`STATIC_MU_THETA`; the least μΘ at which the slow pull sticks and slips (its share
    more than 5 points above the sliding law's 1 − e^{−μΘ}: the motor-side tension then peaks at
    each breakaway, at the static friction's ratio); the μΘ that keep the share within
    43 ± 3 %; and the paper presets' experiments (``baselines.rig_search.evaluate``: rows of the
    six after the friction share, numbers within ±30 % of eight; the FFPD misfit) at the
    nominal μΘ and, where that does not keep the share, at the kept μΘ nearest it."""
    from baselines.rig_search import evaluate

    nominal = nominal_params()["mu_theta"]

    def run(ratio: float, mu: float) -> dict[str, Any]:
        rig = {"friction_static_ratio": ratio, "mu_theta": mu}
        result = evaluate(rig)
        return {
            "mu_theta": mu,
            "share": static_share(ratio, mu),
            "misfit": ffpd_misfit_on(rig),
            "rows": int(sum(result["rows"][1:])),
            "within": int(sum(result["within"])),
            "within_each": dict(zip(result["labels"], result["within"], strict=True)),
            "numbers": dict(zip(result["labels"], result["numbers"], strict=True)),
        }

    out = []
    for ratio in STATIC_RATIOS:
        shares = [static_share(ratio, mu) for mu in STATIC_MU_THETA]
        slipping = [
            mu for mu, sh in zip(STATIC_MU_THETA, shares, strict=True) if sh > -np.expm1(-mu) + 0.05
        ]
        kept = [
            mu
            for mu, sh in zip(STATIC_MU_THETA, shares, strict=True)
            if abs(sh - FRICTION_SHARE) <= FRICTION_TOLERANCE
        ]
        entry: dict[str, Any] = {
            "ratio": ratio,
            "shares": shares,
            "stick_slip_from": min(slipping) if slipping else None,
            "kept": kept,
            "nominal": run(ratio, nominal),
            "kept_run": None,
        }
        if kept and nominal not in kept:
            entry["kept_run"] = run(ratio, min(kept, key=lambda m: abs(m - nominal)))
        out.append(entry)
    return out


#: The grid of the ``stiction`` rig's joint fit: the sheath's viscous drag c_v (N·s/m) and its
#: static friction over its sliding friction ρ_s.
STICTION_DRAGS = tuple(float(c) for c in range(0, 1001, 50))
STICTION_RATIOS = tuple(1.0 + 0.25 * i for i in range(9))


def stiction() -> tuple[dict[str, float], list[dict[str, float]]]:
    """The ``stiction`` rig and its grid: the sheath's viscous drag and static friction fitted
    together to the paper's PD run (its lag and both fast peaks, :data:`baselines.paper.PD_RUN`,
    a run no row of the reproduction judges), over the pairs of :data:`STICTION_DRAGS` ×
    :data:`STICTION_RATIOS` whose slow pull keeps 43 ± 3 % of the tension (the drag damps the
    slow pull's stick-slip, so with it a static friction that breaks the share on the nominal
    rig can keep it). Fitting the conventional controllers' runs (P, PD) leaves the rows of the
    paper's own controllers (FFPD, DOB+FFPD) as predictions. Each grid entry has the pair, its
    share and, where the share is kept, its PD misfit (``pd_misfit``) and, as a check, the
    misfit of the FFPD experiment the ``viscous`` rig is fitted to (``ffpd_misfit``)."""
    from baselines.reproduce import friction_loss, friction_trace

    grid = []
    for drag in STICTION_DRAGS:
        for ratio in STICTION_RATIOS:
            rig = {"friction_viscous": drag, "friction_static_ratio": ratio}
            share = friction_loss(friction_trace(rig=rig))["loss_at_peak"]
            entry = {**rig, "share": share, "pd_misfit": np.nan, "ffpd_misfit": np.nan}
            if abs(share - FRICTION_SHARE) <= FRICTION_TOLERANCE:
                entry["pd_misfit"] = pd_misfit_on(rig)
                entry["ffpd_misfit"] = ffpd_misfit_on(rig)
            grid.append(entry)
    kept = [e for e in grid if np.isfinite(e["pd_misfit"])]
    best = min(kept, key=lambda e: e["pd_misfit"])
    return {k: best[k] for k in ("friction_viscous", "friction_static_ratio")}, grid


def _span(shares) -> str:
    """A range of shares in per cent, one figure where both ends round alike."""
    low, high = (f"{100 * f(shares):.0f}" for f in (min, max))
    return f"{low} %" if low == high else f"{low}–{high} %"


def gait_loss(rig: dict[str, float]) -> dict[str, float]:
    """The share of the motor-side tension lost at its peak (:func:`baselines.reproduce.
    friction_loss`, the slow pull's definition) over gait cycles 2–3 of the knee profile with
    spring k1, for each of the paper presets ``pd_paper``, ``ffpd_paper`` and ``dob_ffpd_paper``
    on the nominal rig with ``rig``'s overrides: the friction at the gait's speeds, against the
    paper's "more than half of the motor torque is used to overcome the Bowden cable's friction
    when the speed increases" (its section 1, ref. [18])."""
    from baselines import reproduce as rep

    start, end = (rep.PERIOD * c for c in (rep.CYCLES[0], rep.CYCLES[-1] + 1))
    out = {}
    for preset in ("pd_paper", "ffpd_paper", "dob_ffpd_paper"):
        trace = rep.knee_trace(preset, rep.K1, rig=rig)
        inside = (trace["time"] >= start) & (trace["time"] < end)
        cycles = {k: np.asarray(trace[k])[inside] for k in ("tension_motor", "force")}
        out[preset] = rep.friction_loss(cycles)["loss_at_peak"]
    return out


def stiction_report(rig: dict[str, float], grid: list[dict[str, float]]) -> list[str]:
    """The report's section on the ``stiction`` rig (:func:`stiction`)."""
    from baselines import reproduce as rep
    from exo_env import rig_params

    kept = sorted((e for e in grid if np.isfinite(e["pd_misfit"])), key=lambda e: e["pd_misfit"])
    drag, ratio = rig["friction_viscous"], rig["friction_static_ratio"]
    edge = [
        e
        for e in grid
        if e["friction_viscous"] == drag
        and e["friction_static_ratio"] > ratio
        and not np.isfinite(e["pd_misfit"])
    ]
    check = min(kept, key=lambda e: e["ffpd_misfit"])
    runs = {
        name: rep.run_all(rig=rig_params(name), sweep=False) for name in ("stiction", "nominal")
    }
    pd = runs["stiction"].metrics["pd"]

    def rows_of(e: dict[str, float]) -> str:
        pair = {k: e[k] for k in ("friction_viscous", "friction_static_ratio")}
        return "".join("✓" if r[3] else "·" for r in rep.comparison_rows(rep.run_all(pair, False)))

    shown = [rows_of(e) for e in kept[:10]]
    alike = sum(s.count("✓") == shown[0].count("✓") for s in shown)
    lines = [
        "",
        "## The `stiction` rig: a sheath that drags the sliding cable and holds the resting one",
        "",
        "`exo_env.rig_params('stiction')` is the nominal rig with the sheath's viscous drag",
        "`friction_viscous` and its static friction `friction_static_ratio` fitted together to",
        "the paper's PD run (section 4.4), which no row of the reproduction judges: it lags by",
        f"about {PD_RUN['lag']:g} s (FFPD's 0.06 s is 40 % less, DOB+FFPD's 0.07 s 30 % less) and",
        f'answers both fast peaks with {PD_RUN["fast1_response"]:g} N ("from 7 N to 38 N", '
        '"from 7 N to 80 N"). Least squares of the log ratios of',
        "`pd_paper`'s lag and fast peaks to these, over the pairs c_v ∈ "
        f"{{{STICTION_DRAGS[0]:g}, {STICTION_DRAGS[1]:g}, …, {STICTION_DRAGS[-1]:g}}} N·s/m "
        "× ρ_s ∈ "
        f"{{{', '.join(f'{r:g}' for r in STICTION_RATIOS)}}} whose slow pull keeps "
        f"{100 * FRICTION_SHARE:.0f} ± {100 * FRICTION_TOLERANCE:.0f} %",
        f"of the tension ({len(kept)} of {len(grid)}: the drag damps the slow pull's",
        "stick-slip, so with it the static friction can stay above the onset that breaks the",
        "share on the nominal rig). The conventional controllers' runs (P, PD) calibrate the",
        "physics; every row of the paper's own controllers (FFPD, DOB+FFPD) is a prediction. The",
        "ten least misfits, with the FFPD experiment's misfit (lag and both fast peaks against",
        "0.06 s, 38 N and 14 N, the `viscous` rig's calibration) beside them as a check, and the",
        "rows each pair shows (✓, in the reproduction's order):",
        "",
        "| c_v (N·s/m) | ρ_s | slow-pull share | PD misfit | FFPD misfit | rows shown |",
        "|---|---|---|---|---|---|",
        *[
            f"| {e['friction_viscous']:g} | {e['friction_static_ratio']:g} | "
            f"{100 * e['share']:.1f} % | {e['pd_misfit']:.3f} | {e['ffpd_misfit']:.3f} | "
            f"{rows} |"
            for e, rows in zip(kept[:10], shown, strict=True)
        ],
        "",
        f"The least is at c_v = {drag:g} N·s/m, ρ_s = {ratio:g}, against "
        f"{min(e['pd_misfit'] for e in kept if e['friction_static_ratio'] == 1.0):.3f} for the "
        "best drag without static friction. There PD lags by "
        f"{1000 * pd['lag']:.0f} ms and reaches {pd['fast1_response']:.0f} N and "
        f"{pd['fast2_response']:.0f} N on the fast peaks: the fit moves PD towards the paper's",
        "run but stays far from it (the model's PD follows the fast peaks far better than the",
        "paper's). The misfit is rough in ρ_s: the cable either sticks at a reversal of the knee",
        "profile or it does not, and the figures jump with it: "
        + (
            "of the ten least misfits only the least shows this many rows."
            if alike == 1
            else f"{alike} of the ten least misfits show as many rows as the least."
        )
        + " Fitted to the FFPD experiment",
        "instead, the least FFPD misfit on the same grid is at c_v = "
        f"{check['friction_viscous']:g} N·s/m, ρ_s = {check['friction_static_ratio']:g} ("
        + (
            "the same pair: the two calibrations, on disjoint subsets of the paper's numbers, agree"
            if check["friction_viscous"] == drag and check["friction_static_ratio"] == ratio
            else "another pair: the two calibrations disagree"
        )
        + ").",
    ]
    if edge:
        nxt = min(edge, key=lambda e: e["friction_static_ratio"])
        lines += [
            f"The fit sits at an edge of the allowed set: at ρ_s = {nxt['friction_static_ratio']:g}"
            f" the slow pull sticks and slips and loses {100 * nxt['share']:.0f} %, as β's fit",
            "runs into the friction share.",
        ]
    fast, plain = gait_loss(rig), gait_loss({})
    lines += [
        "",
        "Not fitted either: at the gait's speeds the friction takes "
        f"{_span(fast.values())} of the motor-side "
        "tension at its peak under PD, FFPD and DOB+FFPD (the slow pull's measure, over gait",
        f"cycles 2–3; {_span(plain.values())} on the "
        "nominal rig, whose capstan law does not see speed): the paper's \"more than half of the",
        "motor torque is used to overcome the Bowden cable's friction when the speed increases\"",
        "(its section 1, ref. [18]).",
    ]
    (shown1, predicted), (shown0, predicted0) = (
        rep.rows_shown(runs[name], name) for name in ("stiction", "nominal")
    )
    from baselines.identification import estimate_errors

    episodes, preset = 128, "dob_ffpd_adaptive_robust"
    held = {
        name: np.abs(estimate_errors(preset, episodes, name).stiffness)
        for name in ("stiction", "nominal")
    }
    holds = bool(np.all(held["stiction"] < 0.1))
    verdict = (
        "It predicts fewer rows than the nominal rig or as many, so the nominal rig stays the "
        "default"
        if predicted <= predicted0
        else "It predicts more rows than the nominal rig"
        + (
            ", and the adaptive presets' stiffness estimate holds on it: it is the rig to make "
            "the default"
            if holds
            else ", the first condition for the default. But the controllers the benchmark "
            "judges by do not hold on it: the adaptive presets' online stiffness estimate (the "
            "K̂ of the best deployable classical controller, `dob_ffpd_adaptive_robust`, the "
            "adaptive residual agent's base) is within 10 % of the loading branch's after "
            f"one gait cycle on {100 * np.mean(held['stiction'] < 0.1):.0f} % of the "
            f"{episodes} held-out episodes with the rig's drag and static friction (median error "
            f"{100 * np.median(held['stiction']):.0f} %; on the nominal rig "
            f"{100 * np.mean(held['nominal'] < 0.1):.0f} %, median "
            f"{100 * np.median(held['nominal']):.1f} %; `python -m baselines.identification "
            "--rig stiction`): its secants read the drag and the sticking as a softer load "
            "path. So the nominal rig stays the default until the estimators model the "
            "sheath's drag and static friction, and until the residual recipe, trained there, "
            'stops making its base worse in some episodes (docs/agents.md, "Trained on the '
            'stiction rig")'
        )
    )
    lines += [
        "",
        f"**Default rig, by evidence**: with the paper presets it shows the paper's effect in "
        f"{shown1} of the 7 rows, {predicted} of them as predictions, against {shown0} and "
        f"{predicted0} on the nominal rig (docs/stiction_rig/reproduction.md). {verdict}; "
        "`stiction` ships as a named variant (`params=exo_env.rig_params('stiction')`, "
        "`python -m baselines.reproduce --rig stiction`, `exo-bench --rig stiction`).",
    ]
    return lines


def static_report(static: list[dict[str, Any]]) -> list[str]:
    """The report's section on static friction (:func:`static_friction`)."""
    nominal = nominal_params()["mu_theta"]
    ffpd2, dob2 = "FFPD second fast peak (N)", "DOB + FFPD second fast peak, k1 (N)"
    lines = [
        "",
        "## Static friction above the sliding friction",
        "",
        "`friction_static_ratio` ρ_s gives the sheath a static friction of ρ_s μΘ while the",
        "friction node sticks, and the sliding μΘ while it slides (docs/model.md section 3): the",
        "cable breaks away at a higher tension ratio than it slides at. On the nominal rig (no",
        "viscous drag of the sheath) the calibration tries",
        f"ρ_s ∈ {{{', '.join(f'{r:g}' for r in STATIC_RATIOS)}}} with the sliding μΘ from "
        f"{STATIC_MU_THETA[0]:g} to {STATIC_MU_THETA[-1]:g} in steps of 0.02, keeps the μΘ",
        "whose slow pull loses "
        f"{100 * FRICTION_SHARE:.0f} ± {100 * FRICTION_TOLERANCE:.0f} % of the tension, and runs",
        f"the paper presets' experiments at the nominal μΘ = {nominal:g}",
        "(`baselines.rig_search.evaluate`, as the rig search does; paper: FFPD's second fast",
        "peak 14 N, DOB+FFPD's 80 N):",
        "",
        "| ρ_s | slow pull sticks and slips from μΘ | μΘ that keep the share | "
        f"at μΘ = {nominal:g}: share | FFPD misfit | rows shown (of 6) | "
        "numbers within ±30 % (of 8) | FFPD / DOB+FFPD second fast peak (N) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in static:
        onset = "–" if e["stick_slip_from"] is None else f"{e['stick_slip_from']:g}"
        kept = f"{min(e['kept']):g} – {max(e['kept']):g}" if e["kept"] else "none"
        for r in (e["nominal"], e["kept_run"]):
            if r is None:
                continue
            at = "" if r is e["nominal"] else f" (at μΘ = {r['mu_theta']:g})"
            lines.append(
                f"| {e['ratio']:g}{at} | {onset} | {kept} | {100 * r['share']:.1f} % | "
                f"{r['misfit']:.3f} | {r['rows']} | {r['within']} | "
                f"{r['numbers'][ffpd2]:.1f} / {r['numbers'][dob2]:.1f} |"
            )
    plain = static[0]["nominal"]
    keeping = [
        (e["ratio"], r)
        for e in static
        for r in (e["nominal"], e["kept_run"])
        if r is not None and abs(r["share"] - FRICTION_SHARE) <= FRICTION_TOLERANCE
    ]
    rows_same = all(r["rows"] == plain["rows"] for _, r in keeping)
    from baselines import reproduce as rep

    paper_value = {q: v for q, v, *_ in rep.PAPER_NUMBERS}

    def moved_text(ratio: float, r: dict[str, Any], label: str) -> str:
        mean_within = abs(r["numbers"][label] / paper_value[label] - 1.0) <= rep.TOLERANCE
        why = " (within in the mean of the gait cycles, not in each)" if mean_within else ""
        return f"{label} at ρ_s = {ratio:g}{why}"

    moved = [
        moved_text(ratio, r, label)
        for ratio, r in keeping
        for label, within in r["within_each"].items()
        if within != plain["within_each"][label]
    ]
    better = min(r["misfit"] for _, r in keeping) < plain["misfit"]
    lines += [
        "",
        "While the slow pull slides steadily its share is the sliding law's, 1 − e^{−μΘ}, whatever",
        "ρ_s. Once it sticks and slips, the motor-side tension peaks at every breakaway, at the",
        "static friction's ratio, and the share jumps towards 1 − e^{−ρ_s μΘ}, past the band,",
        "at a sliding μΘ that falls as ρ_s rises. So the rigs that keep the",
        "paper's 43 % are the ones whose slow pull does not stick and slip: the nominal μΘ with",
        "ρ_s below the onset. On them the reproduction shows "
        + ("the same rows" if rows_same else "other rows (the table)")
        + " and "
        + (
            "the same numbers within ±30 % as without static friction"
            if not moved
            else "the same numbers within ±30 % as without static friction but " + ", ".join(moved)
        )
        + (
            ", and the FFPD misfit falls."
            if better
            else ", and the FFPD misfit does not fall: without the sheath's viscous drag the"
            " static friction the 43 % allows does not move the simulation towards the paper"
            " (with it, it can: the `stiction` rig below)."
        ),
        "Past the onset the paper presets do feel it (the rows of the table whose share leaves",
        "the band): there FFPD's second fast peak can fall while DOB+FFPD's holds, the paper's",
        "direction, but the slow pull then loses far more than 43 %.",
    ]
    return lines
