"""Why a row of the paper's claims disagrees with the simulation: the reproduction report's
last section (:func:`baselines.reproduce_report.report`), from the model's mechanisms and the runs'
own numbers."""

from __future__ import annotations

import numpy as np

from baselines.reproduce import Runs


def explanations(runs: Runs) -> dict[str, str]:
    """Why a row of the paper set disagrees, from the model's mechanisms and the runs' numbers."""
    m = runs.metrics
    tp = m["friction"]["peak_tension_motor"]
    pd, pid, ff, k1, k2 = (m[k] for k in ("pd", "pid_pid", "ffpd", "dob_ffpd_k1", "dob_ffpd_k2"))
    trace = runs.traces["pid_pid"]
    tension = float(np.max(trace["tension_motor"]))
    fast = max(pid["fast1_response"], pid["fast2_response"])
    return {
        "P control: share of motor-side tension lost to friction": (
            f"The peak motor-side tension was {tp:.0f} N."
        ),
        "PID/PID: phase lag in 0–0.4 s; amplitude; response to the fast peaks": (
            f"With its outer gain lowered to lag by 0.1 s, PID/PID also loses amplitude on the "
            f"broad peak and still reaches {fast:.0f} N on a fast peak (motor-side tension up to "
            f"{tension:.0f} N): in the simulation a slow loop is slow everywhere, while the "
            "paper's "
            "PID/PID kept the broad peak's amplitude and lost the fast ones, a sign of friction or "
            "loop limits on the real rig that grow with speed more than the model's."
        ),
        "FFPD: phase lag in 0–0.4 s, against PD": (
            f"FFPD lags {1000 * ff['lag']:.0f} ms against PD's {1000 * pd['lag']:.0f} ms."
        ),
        "FFPD: fast peaks' response amplitude": (
            f"FFPD reaches {ff['fast1_response']:.0f} N and {ff['fast2_response']:.0f} N: the "
            "simulated inner loop without the DOB stays close enough to Ĝ2 on the fast peaks for "
            "the feedforward to work, while the paper's Fig. 15 shows a real inner loop that fell "
            "far behind its command."
        ),
        "DOB + FFPD: phase lag in 0–0.4 s, against PD": (
            f"DOB + FFPD lags {1000 * k1['lag']:.0f} ms against PD's {1000 * pd['lag']:.0f} ms."
        ),
        "DOB + FFPD: second fast peak": (
            f"With the DOB the second fast peak reaches {k1['fast2_response']:.0f} N against "
            f"FFPD's {ff['fast2_response']:.0f} N: FFPD alone already gets a good part of the "
            "way, so the ratio the row asks for is not reached although the DOB's peak is close "
            "to the paper's."
        ),
        "DOB + FFPD, k1 against k2": (
            f"Overshoot {k1['overshoot']:.1f} N (k1) against {k2['overshoot']:.1f} N (k2), lag "
            f"{1000 * k1['lag']:.0f} against {1000 * k2['lag']:.0f} ms, RMSE {k1['rmse']:.1f} "
            f"against {k2['rmse']:.1f} N. With K̂ matched to each spring the designed error "
            "dynamics are the same, but K̂ leaves out the friction's e^{μΘ}, which costs the "
            "stiffer spring more, and the servo gives way under the cable's load, a larger share "
            "of k2's smaller travel; with both gone the two springs track alike, and neither "
            "ever favours k2 (docs/rig_search.md takes it apart). Sheath friction that grows "
            "with the cable's speed costs k1, which needs more travel and speed for the same "
            "force, more than k2: as a capstan ratio that falls with speed (the `paper` rig) not "
            "enough to reverse the order at any speed dependence the slow-pull friction share "
            "allows; as the sheath's viscous drag on the sliding cable (the `viscous` rig, "
            "docs/viscous_rig/reproduction.md), which vanishes at the slow pull's speed, enough "
            "for k2 to track at least as well as k1 and to lead it in phase, though the "
            "overshoot window (the fall after the second fast peak) still sees more excess "
            "force with k2 there; with the sheath's static friction as well (the `stiction` "
            "rig, docs/stiction_rig/reproduction.md) k1 also overshoots more, as in the paper. "
            "The paper's own "
            "explanation, an inner-loop model error that grows with the required bandwidth "
            "(its Figs. 18–19), is not in the model."
        ),
    }
