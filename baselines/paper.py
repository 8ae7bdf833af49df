"""The paper's controllers as the paper ran them: the calibration protocol of the ``*_paper``
presets.

The tuned presets (``baselines.tune``) use whatever bandwidth gives the least error on the
simulated rig. The paper presets instead take every free setting from a rule the paper states
or implies, with as few of the paper's numbers as possible:

- **Error poles (FFPD, DOB+FFPD, PD)**: Eq. (26) fixes the poles' sum to b̂ = 198.1 1/s (Eq. 27).
  With nothing else required, the pole set whose slowest pole is fastest for that sum is the
  triple real pole b̂/3 = 66.0 1/s. One set for FFPD and DOB+FFPD, so that their comparison
  isolates the DOB, as the paper's does.
- **Q-filter (DOB)**: the fastest second-order Q for which the robust-stability condition of
  Eq. (15) against the paper's actual loop (Eq. 27 with the 5 ms transport delay of its
  section 4.4) holds with a gain margin of 2, ``sup |Q Δ| = 1/2``. The DOB is switched off
  while the cable is slack and restarts when it is taut (``slack_restart``): the paper has no
  slack phase in its plots.
- **Derivative filter**: the force error's derivative is filtered with the Q-filter's time
  constant (one noise bandwidth for the controller).
- **PD**: FFPD's feedback alone (the same k_p, k_d), as Fig. 14 compares them: the difference
  is the feedforward.
- **PID/PID**: the paper gives no gains. The outer loop's gains are scaled together from the
  tuned preset's until the broad peak lags by the paper's 0.1 s (Fig. 10), the one figure this
  protocol fits; its amplitudes remain predictions.

The paper's numbers used: b̂ = 198.1 1/s (Eq. 27; model.md), the 5 ms delay of the actual loop
(section 4.4; also the rig's nominal ``loop_delay``) and PID/PID's 0.1 s lag (section 4.3).
Every other row of ``docs/reproduction.md`` is a prediction. The named rigs ``paper`` (β) and
``viscous`` (c_v) also fit their friction to the FFPD experiment (:func:`speed_dependence`,
:func:`viscous_drag`); ``stiction`` (c_v with the static friction ρ_s) fits it to the PD run
instead, which no row judges (:data:`PD_RUN`, :func:`baselines.stiction.stiction`), so that the
rows of the paper's own controllers stay predictions there.

    python -m baselines.paper [--out docs/paper_presets.md]

recomputes the rules, checks them against the values frozen in
``rust/exo_core/src/control/preset.rs`` and writes the report.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from baselines import preset_settings
from exo_env import _core, nominal_params, rig_params

B_HAT = 198.1
#: The paper's actual velocity loop: Eq. (27) in the output frame and its 5 ms transport delay.
ACTUAL_LOOP = {"g": 6 * 3915.0, "b": B_HAT, "c": 23520.0}
#: Gain margin of the Q-filter against the actual loop's model error (Eq. 15): sup |QΔ| ≤ 1/2.
Q_PEAK = 0.5
#: PID/PID's lag in 0–0.4 s (paper 4.3, Fig. 10): the one figure the protocol fits.
PID_PID_LAG = 0.1
#: Significant digits of the frozen values.
DIGITS = 3
#: The slow-pull friction share the rig must keep (paper 4.2, Fig. 8: 43 %) and its tolerance.
FRICTION_SHARE, FRICTION_TOLERANCE = 0.43, 0.03
#: The paper's PD run (section 4.4), which no row judges: its lag (FFPD's 0.06 s is "40 % less",
#: DOB+FFPD's 0.07 s "30 % less") and both fast peaks ("from 7 N to 38 N", "from 7 N to 80 N").
PD_RUN = {"lag": 0.1, "fast1_response": 7.0, "fast2_response": 7.0}
#: Largest speed dependence the validated parameter range allows (s/m).
BETA_MAX = 10.0
#: Largest viscous drag of the sheath the calibration of the ``viscous`` rig searches (N·s/m):
#: the validated range's upper end.
VISCOUS_MAX = 5000.0


def _delay() -> float:
    return nominal_params()["loop_delay"]


def _bisect(f, lo: float, hi: float, *, rel: float = 1e-4, geometric: bool = False) -> float:
    """The root of the monotone ``f`` on [lo, hi] (``f(lo)`` and ``f(hi)`` of opposite sign)."""
    f_lo = f(lo)
    if f_lo * f(hi) > 0:
        raise ValueError(f"no sign change of the calibration target on [{lo}, {hi}]")
    while hi - lo > rel * hi:
        mid = (lo * hi) ** 0.5 if geometric else 0.5 * (lo + hi)
        f_mid = f(mid)
        if f_mid * f_lo > 0:
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _round(x: float) -> float:
    return float(f"{x:.{DIGITS}g}")


def error_pole() -> float:
    """The triple error pole b̂/3 (1/s)."""
    return B_HAT / 3.0


def q_time_constant() -> float:
    """The fastest second-order Q-filter with ``sup |QΔ| = Q_PEAK`` against the actual loop (s)."""

    def excess(tau_q: float) -> float:
        check = _core.robust_stability(**ACTUAL_LOOP, delay=_delay(), tau_q=tau_q, q_order=2)
        return check["peak"] - Q_PEAK

    return _bisect(excess, 1e-3, 5e-2, geometric=True)


def pid_pid_lag(scale: float, rig: dict | None = None) -> float:
    """Broad-peak lag (s) of PID/PID with the tuned preset's outer gains times ``scale`` (on the
    nominal rig with ``rig``'s overrides)."""
    from baselines.reproduce import knee_metrics, knee_trace

    tuned = preset_settings("pid_pid")
    trace = knee_trace("pid_pid", kp=tuned["kp"] * scale, kd=tuned["kd"] * scale, rig=rig)
    return knee_metrics(trace)["lag"]


def pid_pid_scale(rig: dict | None = None, rel: float = 2e-3) -> float:
    """The outer-gain scale at which PID/PID lags by ``PID_PID_LAG`` (the lag is whole
    milliseconds, so the scale is where it first reaches the target from below)."""
    return _bisect(
        lambda s: PID_PID_LAG - pid_pid_lag(s, rig) - 5e-4, 1e-3, 1.0, rel=rel, geometric=True
    )


def _friction_rig(beta: float, viscous: float) -> dict[str, float]:
    return {"friction_speed_coeff": beta, "friction_viscous": viscous}


def friction_share(beta: float, viscous: float = 0.0) -> float:
    """Share of the motor-side tension lost at the peak of the slow P-controlled loading, on
    the rig with speed dependence β and the sheath's viscous drag c_v."""
    from baselines.reproduce import friction_loss, friction_trace

    trace = friction_trace(rig=_friction_rig(beta, viscous))
    return friction_loss(trace)["loss_at_peak"]


def ffpd_misfit(beta: float, viscous: float = 0.0) -> float:
    """Sum of squared log ratios of the FFPD experiment's figures (lag, both fast peaks) to the
    paper's (0.06 s, 38 N, 14 N) with the paper presets on the rig with speed dependence β and
    the sheath's viscous drag c_v."""
    return ffpd_misfit_on(_friction_rig(beta, viscous))


#: The paper's FFPD experiment (section 4.4): its lag and both fast peaks.
FFPD_RUN = {"lag": 0.06, "fast1_response": 38.0, "fast2_response": 14.0}


def log_misfit(metrics: dict[str, float], paper: dict[str, float]) -> float:
    """Sum of squared log ratios of a run's ``metrics`` to the paper's figures ``paper``."""
    return float(sum(np.log(metrics[k] / v) ** 2 for k, v in paper.items()))


def ffpd_misfit_on(rig: dict[str, float]) -> float:
    """:func:`ffpd_misfit` on the nominal rig with ``rig``'s overrides."""
    from baselines.reproduce import K1, knee_metrics, knee_trace

    return log_misfit(knee_metrics(knee_trace("ffpd_paper", K1, rig=rig)), FFPD_RUN)


def pd_misfit_on(rig: dict[str, float]) -> float:
    """Sum of squared log ratios of the PD run's figures (lag, both fast peaks) to the paper's
    (:data:`PD_RUN`) with the paper preset ``pd_paper`` on the nominal rig with ``rig``'s
    overrides."""
    from baselines.reproduce import K1, knee_metrics, knee_trace

    return log_misfit(knee_metrics(knee_trace("pd_paper", K1, rig=rig)), PD_RUN)


def _within_share(share, upper: float) -> float:
    """The largest value in [0, ``upper``] whose slow-pull friction share ``share(value)``
    (rising with the value) stays within 43 ± 3 %: ``upper``, or where the share reaches it."""
    limit = FRICTION_SHARE + FRICTION_TOLERANCE
    if share(upper) <= limit:
        return upper
    return _bisect(lambda v: share(v) - limit, 0.0, upper, rel=1e-3)


def speed_dependence() -> tuple[float, dict[float, float]]:
    """β of the ``paper`` rig and the misfit on a grid: the β that fits the FFPD experiment
    best among those that keep the slow-pull friction share within 43 ± 3 % (rounded down to
    two significant digits, so that the share stays inside)."""
    allowed = _within_share(friction_share, BETA_MAX)
    grid = sorted({*np.linspace(0.0, allowed, 6).round(6).tolist()})
    misfit = {b: ffpd_misfit(b) for b in grid}
    best = min(misfit, key=misfit.get)
    digits = 10 ** (np.floor(np.log10(best)) - 1) if best > 0 else 1.0
    return float(np.floor(best / digits) * digits), misfit


def viscous_drag() -> tuple[float, dict[float, float]]:
    """c_v of the ``viscous`` rig (β = 0) and the misfit where it was evaluated: the same fit of
    the FFPD experiment as β's, over the drags that keep the slow-pull friction share within
    43 ± 3 %: the best of 11 drags spread over that range, then of 11 around it at a tenth of
    the spacing, rounded to two significant digits."""
    allowed = _within_share(lambda c: friction_share(0.0, c), VISCOUS_MAX)
    misfit: dict[float, float] = {}
    grid = np.linspace(0.0, allowed, 11)
    for c in grid:
        misfit[float(c)] = ffpd_misfit(0.0, float(c))
    best = min(misfit, key=misfit.get)
    step = grid[1] - grid[0]
    for c in np.linspace(max(best - step, 0.0), min(best + step, allowed), 11):
        misfit.setdefault(float(c), ffpd_misfit(0.0, float(c)))
    best = min(misfit, key=misfit.get)
    if best == 0.0:
        return 0.0, dict(sorted(misfit.items()))
    value = float(f"{best:.2g}")
    if friction_share(0.0, value) > FRICTION_SHARE + FRICTION_TOLERANCE:
        raise ValueError(f"c_v = {value} N·s/m rounded past the friction share's bound")
    return value, dict(sorted(misfit.items()))


def calibrate() -> dict[str, dict[str, float]]:
    """The settings the protocol gives each paper preset (only those it sets)."""
    pole, tau_q = error_pole(), _round(q_time_constant())
    tuned = preset_settings("pid_pid")
    kp = _round(tuned["kp"] * pid_pid_scale())
    poles = {"pole1": pole, "pole2": pole, "pole3": pole, "pole_imag": 0.0, "tau_d": tau_q}
    return {
        "ffpd_paper": {**poles, "feedforward": 1.0},
        "pd_paper": {**poles, "feedforward": 0.0},
        "dob_ffpd_paper": {
            **poles,
            "feedforward": 1.0,
            "tau_q": tau_q,
            "q_order": 2.0,
            "slack_restart": 1.0,
        },
        "pid_pid_paper": {"kp": kp, "kd": kp * tuned["kd"] / tuned["kp"], "ki": 0.0},
    }


def mismatches(calibrated: dict[str, dict[str, float]]) -> list[str]:
    """Where the frozen presets (and the ``paper`` rig) differ from the protocol's values
    (relative 1e-9)."""
    out = []
    named = (("paper", "rig"), ("viscous", "viscous_rig"), ("stiction", "stiction_rig"))
    for name, key_of in named:
        rig = calibrated.get(key_of)
        if rig is None:
            continue
        frozen_rig = rig_params(name)
        for key, value in rig.items():
            if abs(frozen_rig.get(key, 0.0) - value) > 1e-9 * max(1.0, abs(value)):
                out.append(f"rig {name}.{key}: frozen {frozen_rig.get(key)!r}, protocol {value!r}")
    rigs = ("rig", "viscous_rig", "stiction_rig")
    calibrated = {k: v for k, v in calibrated.items() if k not in rigs}
    for preset, values in calibrated.items():
        frozen = preset_settings(preset)
        for key, value in values.items():
            if abs(frozen[key] - value) > 1e-9 * max(1.0, abs(value)):
                out.append(f"{preset}.{key}: frozen {frozen[key]!r}, protocol {value!r}")
    return out


def report(
    calibrated: dict[str, dict[str, float]],
    misfit: dict[float, float] | None = None,
    viscous_misfit: dict[float, float] | None = None,
    static: list[dict[str, Any]] | None = None,
    stiction_grid: list[dict[str, float]] | None = None,
) -> str:
    lines = [
        "# The paper's controllers as the paper ran them",
        "",
        "Produced by `python -m baselines.paper`. The `*_paper` presets take every free setting",
        "from a rule the paper states or implies; the tuned presets of `docs/baselines.md` stay",
        "beside them. Rules (see the module's docstring for the reasoning):",
        "",
        "| setting | rule | value |",
        "|---|---|---|",
        f"| FFPD/DOB+FFPD/PD error poles | triple real pole b̂/3, Eq. (26) "
        f"| {error_pole():.3f} 1/s |",
        f"| Q-filter τ_q (order 2) | fastest with sup\\|QΔ\\| = {Q_PEAK} against Eq. (27) with "
        f"{1000 * _delay():.0f} ms delay, Eq. (15) "
        f"| {1000 * calibrated['dob_ffpd_paper']['tau_q']:.2f} ms |",
        "| derivative filter τ_d | the Q-filter's τ_q | "
        f"{1000 * calibrated['ffpd_paper']['tau_d']:.2f} ms |",
        "| DOB while slack | off, restarted when taut (`slack_restart = 1`) | – |",
        "| PD | FFPD's feedback without feedforward | `feedforward = 0` |",
        f"| PID/PID outer kp, kd | tuned preset's, scaled to a {1000 * PID_PID_LAG:.0f} ms "
        f"broad-peak lag | kp = {calibrated['pid_pid_paper']['kp']:.4g}, "
        f"kd = {calibrated['pid_pid_paper']['kd']:.3g} |",
        "",
        "The paper's numbers used: b̂ = 198.1 1/s (Eq. 27), the actual loop's 5 ms delay",
        "(section 4.4) and PID/PID's 0.1 s lag (section 4.3, Fig. 10, the only figure fitted).",
        "The spring belief `spring_stiffness` is set per experiment to the spring in use, as the",
        "paper re-designed FFPD for k1 and k2.",
        "",
        "| preset | settings |",
        "|---|---|",
    ]
    for preset in ("pd_paper", "pid_pid_paper", "ffpd_paper", "dob_ffpd_paper"):
        settings = ", ".join(f"{k} = {v:.4g}" for k, v in preset_settings(preset).items())
        lines.append(f"| `{preset}` | {settings} |")
    if misfit:
        beta = calibrated["rig"]["friction_speed_coeff"]
        lines += [
            "",
            "## The `paper` rig: sheath friction that grows with speed",
            "",
            "`exo_env.rig_params('paper')` is the nominal rig with `friction_speed_coeff` β (the",
            "capstan ratio falls as 1/(1 + β|v|) with the sliding speed v, docs/model.md). β is",
            "fitted, with the paper presets, to the FFPD experiment (section 4.4, Figs. 14–16):",
            "least squares of the log ratios of its lag and fast-peak amplitudes to the paper's",
            "0.06 s, 38 N and 14 N, over the β for which slow P-controlled loading still loses",
            f"{100 * FRICTION_SHARE:.0f} ± {100 * FRICTION_TOLERANCE:.0f} % of the tension "
            "(Fig. 8). Misfit on the allowed range:",
            "",
            "| β (s/m) | misfit |",
            "|---|---|",
            *[f"| {b:.2f} | {v:.3f} |" for b, v in misfit.items()],
            "",
            f"The misfit falls all the way to the bound, so β = {beta:g} s/m is where the friction",
            "share stops it (rounded down): the speed term moves FFPD toward the paper's figures,",
            "but not far (see docs/paper_rig/reproduction.md), and more speed dependence would",
            "break the 43 % of the slow pull.",
            "",
            "**Default rig, by evidence**: with the paper presets the `paper` rig shows the",
            "paper's effect in more rows than the nominal rig (docs/paper_rig/reproduction.md",
            "against docs/reproduction.md) but in fewer rows as predictions, because its FFPD",
            "rows become calibration targets; it also does not reverse k1 against k2. So the",
            "nominal rig stays the default and `paper` ships as a named variant",
            "(`params=exo_env.rig_params('paper')`, `python -m baselines.reproduce --rig paper`).",
            "",
            "**Beyond β**: docs/rig_search.md (`make rig-search`) draws 4000 rigs over every",
            "physically grounded parameter the paper leaves open (J_e, the servo's load",
            "rejection λ, EA/L, σ₀, β, τ_max, the sheath's viscous drag c_v, the force",
            "sensor's low-pass and delay, the static friction ρ_s) and bounds what any",
            "calibration of them can predict: it names the rows and numbers that no drawn rig",
            "keeping the 43 % reaches.",
        ]
    if viscous_misfit:
        viscous = calibrated["viscous_rig"]["friction_viscous"]
        lines += [
            "",
            "## The `viscous` rig: a sheath that drags the sliding cable",
            "",
            "`exo_env.rig_params('viscous')` is the nominal rig with the sheath's viscous drag",
            "`friction_viscous` c_v: a force c_v·ẋ against the friction node's speed, independent",
            "of the tension (docs/model.md section 3), where β makes the capstan ratio itself",
            "fall with speed. c_v is fitted like β, with the paper presets, to the same FFPD",
            "experiment (lag and both fast peaks against 0.06 s, 38 N and 14 N), over the drags",
            "that keep the slow pull's friction share within "
            f"{100 * FRICTION_SHARE:.0f} ± {100 * FRICTION_TOLERANCE:.0f} % (β = 0): eleven drags",
            "over that range, then eleven around the best at a tenth of the spacing. Misfit:",
            "",
            "| c_v (N·s/m) | misfit |",
            "|---|---|",
            *[f"| {c:.1f} | {v:.3f} |" for c, v in viscous_misfit.items()],
            "",
            f"The misfit has its least inside the range, at c_v = {viscous:g} N·s/m (two",
            "significant digits): the drag, unlike β, does not run into the friction share, since",
            "it vanishes at the slow pull's speed. Its FFPD rows are calibration targets, so it",
            "predicts fewer rows than the nominal rig and stays a named variant",
            "(docs/viscous_rig/reproduction.md says what it reproduces); it is the one rig where",
            "the stiffer spring k2 tracks at least as well as k1 under DOB+FFPD, as in the paper.",
        ]
    from baselines import stiction  # it builds on this module's calibration

    if static:
        lines += stiction.static_report(static)
    if stiction_grid:
        lines += stiction.stiction_report(calibrated["stiction_rig"], stiction_grid)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.paper", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", type=Path, default=Path("docs/paper_presets.md"))
    args = parser.parse_args(argv)
    calibrated = calibrate()
    beta, misfit = speed_dependence()
    calibrated["rig"] = {"friction_speed_coeff": beta}
    viscous, viscous_misfit = viscous_drag()
    calibrated["viscous_rig"] = {"friction_viscous": viscous}
    from baselines import stiction

    calibrated["stiction_rig"], stiction_grid = stiction.stiction()
    wrong = mismatches(calibrated)
    if wrong:
        raise SystemExit(
            "the frozen paper presets differ from the protocol:\n  " + "\n  ".join(wrong)
        )
    args.out.write_text(
        report(calibrated, misfit, viscous_misfit, stiction.static_friction(), stiction_grid)
    )
    print(f"paper presets agree with the protocol; wrote {args.out}")


if __name__ == "__main__":
    main()
