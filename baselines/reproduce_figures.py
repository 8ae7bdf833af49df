"""The figures of ``docs/reproduction.md`` in the paper's layout (Figs. 8–19)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Gait period of the knee reference (s).
PERIOD = 1.15


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3})
    return plt


#: The gait cycle the knee figures draw (zero-based: the second).
FIGURE_CYCLE = 1


def _cycle(trace, k=FIGURE_CYCLE):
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


def _next_cycle(ax, trace, color: str, label: str) -> None:
    """The force of the cycle after :data:`FIGURE_CYCLE` (the metrics' other one), dotted: a
    run that does not repeat from cycle to cycle shows it."""
    inside, t = _cycle(trace, FIGURE_CYCLE + 1)
    ax.plot(t, trace["force"][inside], color, ls=":", lw=1, label=label)


def figure_knee(trace, title: str, path: Path, extra=None) -> None:
    """Force response, speed response and speed integral (the paper's Figs. 10–12 layout)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    inside, t = _cycle(trace)
    a, b, c = axes
    a.plot(t, trace["force_ref"][inside], "k--", lw=1, label="command $F_d$")
    a.plot(t, trace["force"][inside], "C3", label=f"response $F$, cycle {FIGURE_CYCLE + 1}")
    _next_cycle(a, trace, "C3", f"cycle {FIGURE_CYCLE + 2}")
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


def figure_sweep(nominal, actual, band: tuple[float, float], path: Path) -> None:
    """Fig. 13: both loops' speed over the times ``band`` (s) of the sweep."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.4))
    t = nominal["time"]
    window = (t >= band[0]) & (t <= band[1])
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
    a.plot(t, k1["force"][inside], "C3", label=f"response, k1, cycle {FIGURE_CYCLE + 1}")
    a.plot(t, k2["force"][inside], "C0", label=f"response, k2, cycle {FIGURE_CYCLE + 1}")
    _next_cycle(a, k1, "C3", f"k1, cycle {FIGURE_CYCLE + 2}")
    _next_cycle(a, k2, "C0", f"k2, cycle {FIGURE_CYCLE + 2}")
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
