"""The figures of a benchmark run: robustness curves, the heatmap of the change against the
best deployable classical policy, and knee-gait traces (matplotlib, Agg)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from exo_bench.grid import in_training_range
from exo_bench.harness import Trace
from exo_bench.report import Results


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Line style, marker and width of each kind of policy in the figures; the learned agents'
#: lines are the boldest, and take the strongest colours first.
KIND_STYLES = {
    "residual RL": ("--", "^", 2.0),
    "pure RL": ("-.", "v", 2.0),
    "classical": ("-", "o", 1.1),
    "oracle": (":", "s", 1.1),
}
#: The style of any other kind (a user's policy, ``kind = "user"`` by default).
OTHER_STYLE = ("-", "D", 2.0)


def policy_styles(res: Results) -> dict[str, dict[str, Any]]:
    """Matplotlib keywords of each policy's line: a colour of its own (tab20's ten strong
    shades, then its ten light ones: a user's policies first, then in the order of
    :data:`KIND_STYLES`'s kinds, the best deployable classical policy first of its kind) and its
    kind's line style, marker and width."""
    import matplotlib

    tab20 = matplotlib.colormaps["tab20"].colors
    colours = tab20[0::2] + tab20[1::2]
    kinds = {p: res.select(p)[0]["kind"] for p in res.policies}
    rank = {kind: float(i) for i, kind in enumerate(KIND_STYLES)}
    # Other kinds (a user's policy) first: the policy a user brings is the one to see; the best
    # deployable classical policy, the learned agents' yardstick, first of the classical ones.
    order = sorted(
        res.policies,
        key=lambda p: rank["classical"] - 0.5 if p == res.best_label else rank.get(kinds[p], -1.0),
    )
    out = {}
    for j, p in enumerate(order):
        style, marker, width = KIND_STYLES.get(kinds[p], OTHER_STYLE)
        out[p] = {
            "color": colours[j % len(colours)],
            "linestyle": style,
            "marker": marker,
            "lw": width,
        }
    return out


def figure_robustness(res: Results, path: Path, reference: str = "knee") -> None:
    """RMSE versus μΘ per policy with 95 % bands, one panel per stiffness, the legend beside
    the panels."""
    plt = _plt()
    ks = res.values("spring_stiffness", group="grid", reference=reference)
    if not ks:
        return
    from exo_env import training_ranges

    mu_hi = training_ranges()["mu_theta"][1]
    styles = policy_styles(res)
    fig, axes = plt.subplots(
        1,
        len(ks),
        figsize=(3.6 * len(ks) + 2.4, 3.8),
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    for ax, k in zip(axes[0], ks, strict=True):
        mus = sorted(res.values("mu_theta", group="grid", reference=reference, spring_stiffness=k))
        for p in res.policies:
            stats = [res.cell(p, reference=reference, spring_stiffness=k, mu_theta=m) for m in mus]
            mean = np.array([s[0] for s in stats])
            ci = np.nan_to_num(np.array([s[1] for s in stats]))
            ax.plot(mus, mean, label=p, ms=3, **styles[p])
            ax.fill_between(mus, mean - ci, mean + ci, color=styles[p]["color"], alpha=0.2, lw=0)
        if max(mus) > mu_hi:
            ax.axvspan(mu_hi, max(mus) + 0.05, color="0.9", zorder=0)
        title = f"k_s = {k:g} N/m" + ("" if in_training_range("spring_stiffness", k) else " (OOD)")
        ax.set(title=title, xlabel="μΘ", yscale="log")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel(f"force RMSE (N), {reference}")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=7)
    fig.suptitle("Robustness to friction (grey: μΘ beyond the training range)", fontsize=10)
    fig.savefig(path, dpi=130)
    plt.close(fig)


#: The heatmap's colour scale spans RMSE ratios from 2^-N to 2^N (−75 % to +300 %; beyond, the
#: cell's number says how far).
HEATMAP_OCTAVES = 2


def change_colour(change: np.ndarray) -> np.ndarray:
    """The heatmap's colour value of an RMSE change in %: log2 of the RMSE ratio, so that
    halving (−50 %) and doubling (+100 %) are equally strong."""
    return np.log2(np.maximum(1.0 + np.asarray(change, np.float64) / 100.0, 1e-9))


def figure_heatmap(res: Results, path: Path) -> None:
    """RMSE change relative to the best deployable classical policy (else the reference
    policy) across μΘ × k_s (mean over references)."""
    base_label = res.best_label or res.reference_label
    if base_label is None:
        return
    others = [p for p in res.policies if p != base_label]
    if not others:
        return
    plt = _plt()
    mus = sorted(res.values("mu_theta", group="grid"))
    ks = sorted(res.values("spring_stiffness", group="grid"))
    if not mus:
        return
    ncol = min(3, len(others))
    nrow = math.ceil(len(others) / ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(4.4 * ncol, 3.4 * nrow), squeeze=False, layout="constrained"
    )
    base = {
        (m, k): res.cell(base_label, mu_theta=m, spring_stiffness=k)[0] for m in mus for k in ks
    }
    image = None
    for ax, p in zip(axes.flat, others, strict=False):
        grid = np.full((len(ks), len(mus)), np.nan)
        for a, k in enumerate(ks):
            for b, m in enumerate(mus):
                mine = res.cell(p, mu_theta=m, spring_stiffness=k)[0]
                grid[a, b] = 100.0 * (mine / base[(m, k)] - 1.0)
        ratio = change_colour(grid)
        image = ax.imshow(
            ratio,
            origin="lower",
            cmap="RdBu_r",
            vmin=-HEATMAP_OCTAVES,
            vmax=HEATMAP_OCTAVES,
            aspect="auto",
        )
        for a, k in enumerate(ks):
            for b, m in enumerate(mus):
                ood = res.select(p, group="grid", mu_theta=m, spring_stiffness=k)[0]["ood"]
                # White on the dark ends of the colour scale, black elsewhere.
                ax.text(
                    b,
                    a,
                    f"{grid[a, b]:+.0f}" + ("†" if ood else ""),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if abs(ratio[a, b]) > 0.55 * HEATMAP_OCTAVES else "black",
                )
        ax.set_xticks(range(len(mus)), [f"{m:g}" for m in mus])
        ax.set_yticks(range(len(ks)), [f"{k:g}" for k in ks])
        ax.set(title=p, xlabel="μΘ", ylabel="k_s (N/m)")
    for ax in list(axes.flat)[len(others) :]:
        ax.axis("off")
    if image is not None:
        ticks = np.arange(-HEATMAP_OCTAVES, HEATMAP_OCTAVES + 1)
        bar = fig.colorbar(image, ax=axes, shrink=0.8, ticks=ticks)
        bar.ax.set_yticklabels([f"{100.0 * (2.0**t - 1.0):+.0f}" for t in ticks])
        bar.set_label(f"RMSE vs {base_label} (%, log scale of the ratio)")
    fig.suptitle(
        f"Force RMSE relative to {base_label}, mean over references and seeds "
        "(† out of distribution)",
        fontsize=10,
    )
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure_traces(traces: dict[str, Trace], path: Path, title: str) -> None:
    """Knee-gait tracking per policy, in the style of the paper's Figures 10, 14 and 17."""
    if not traces:
        return
    plt = _plt()
    n = len(traces)
    fig, axes = plt.subplots(
        n,
        2,
        figsize=(10, 1.9 * n),
        sharex=True,
        squeeze=False,
        gridspec_kw={"width_ratios": [3, 1.3]},
        layout="constrained",
    )
    for row, (label, tr) in zip(axes, traces.items(), strict=True):
        row[0].plot(tr.time, tr.ref, "k--", lw=1, label="reference")
        row[0].plot(tr.time, tr.force, "C3", lw=1, label="force")
        row[0].set_ylabel(f"{label}\nF (N)", fontsize=8)
        row[0].grid(alpha=0.3)
        row[1].plot(tr.time, tr.force - tr.ref, "C0", lw=0.8)
        row[1].set_ylabel("error (N)", fontsize=8)
        row[1].grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper right", ncols=2, fontsize=7)
    axes[-1][0].set_xlabel("time (s)")
    axes[-1][1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
