"""Force-tracking metrics and their intervals, defined once for everything that evaluates.

The evaluation layer is this module and :mod:`exo_bench.harness`: they sit below every
evaluating command (``agents.evaluate``, ``agents.package``, ``agents.sweep``, ``exo-bench``,
``baselines.reproduce`` and ``baselines.tune``) and import nothing from ``agents`` or from the
rest of ``exo_bench``. This module needs numpy only (scipy for the lag, the peaks and the t
quantile, imported where used); docs/benchmark.md lists the benchmark's metrics with these
definitions.

Every episode metric takes one episode's signals sampled every ``dt`` seconds: the reference
``ref`` and the true distal force ``force`` (N), the applied servo command ``command``
(rad/s at the output shaft).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Window either side of a reference peak in which the response peak is looked for (s).
PEAK_WINDOW = 0.1
#: A reference peak counts when its prominence is at least this share of the reference's range.
PEAK_PROMINENCE = 0.2
#: Largest lag the cross-correlation of :func:`phase_lag` searches (s).
MAX_LAG = 0.2
#: Episodes per batched FFT of :func:`episodes_metrics`.
LAG_CHUNK = 256
#: Shifts :func:`window_lag` searches (s): the paper's range.
WINDOW_LAGS = (-0.05, 0.3)


def rmse(ref: np.ndarray, force: np.ndarray) -> float:
    """Root-mean-square tracking error (N)."""
    e = np.asarray(force, dtype=np.float64) - np.asarray(ref, dtype=np.float64)
    return float(np.sqrt(np.mean(e * e)))


def normalised_rmse(ref: np.ndarray, force: np.ndarray) -> float:
    """RMSE divided by the reference's RMS value (dimensionless)."""
    r = np.asarray(ref, dtype=np.float64)
    return rmse(r, force) / float(np.sqrt(np.mean(r * r)))


def max_abs_error(ref: np.ndarray, force: np.ndarray) -> float:
    """Largest |F − F_ref| (N)."""
    return float(np.max(np.abs(np.asarray(force, np.float64) - np.asarray(ref, np.float64))))


def phase_lag(ref: np.ndarray, force: np.ndarray, dt: float, max_lag: float = MAX_LAG) -> float:
    """Delay of the force behind the reference over a whole episode (s), by cross-correlation.

    The lag maximising the correlation coefficient between the force and the reference shifted
    by it (over the overlap of the two), searched over ``[-max_lag, max_lag]`` and refined
    between samples by a parabola through the peak and its neighbours. Positive: the force lags.
    The benchmark's ``lag_ms``; :func:`window_lag` is the paper's lag over a fixed window.
    :func:`phase_lags` computes it for many episodes at once, to the bit the same.
    """
    r = np.asarray(ref, np.float64)
    f = np.asarray(force, np.float64)
    return float(phase_lags(r[np.newaxis], f[np.newaxis], dt, max_lag)[0])


def phase_lags(
    ref: np.ndarray, force: np.ndarray, dt: float, max_lag: float = MAX_LAG
) -> np.ndarray:
    """:func:`phase_lag` of each row of ``ref`` and ``force`` (episodes × samples, one length),
    with one batched FFT: each row's lag is the one the episode alone gives, to the bit."""
    from scipy import fft

    r = np.ascontiguousarray(ref, np.float64)
    f = np.ascontiguousarray(force, np.float64)
    if r.ndim != 2 or r.shape != f.shape:
        raise ValueError(
            f"phase_lags: ref and force must be arrays of the same shape (episodes × samples), "
            f"got {r.shape} and {f.shape}"
        )
    n = r.shape[1]
    k_max = min(int(round(max_lag / dt)), n - 2)
    lags = np.arange(-k_max, k_max + 1)
    # Σ f[i + k] r[i] over the overlap, for every lag k, by FFT: scipy.signal.correlate's
    # "full" FFT correlation (the reversed reference, the next fast real length), row by row.
    size = 2 * n - 1
    fast = fft.next_fast_len(size, True)
    spectrum = fft.rfft(f, fast, axis=-1) * fft.rfft(r[:, ::-1], fast, axis=-1)
    full = fft.irfft(spectrum, fast, axis=-1)[:, :size]
    cross = full[:, lags + n - 1]
    # Overlap of lag k: f[k:n] with r[0:n-k] (k ≥ 0), f[0:n+k] with r[-k:n] (k < 0).
    f_lo, f_hi = np.maximum(lags, 0), n + np.minimum(lags, 0)
    r_lo, r_hi = np.maximum(-lags, 0), n - np.maximum(lags, 0)
    m = (n - np.abs(lags)).astype(np.float64)
    zero = np.zeros((len(r), 1))

    def sums(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c1 = np.concatenate((zero, np.cumsum(x, axis=1)), axis=1)
        c2 = np.concatenate((zero, np.cumsum(x * x, axis=1)), axis=1)
        return c1[:, hi] - c1[:, lo], c2[:, hi] - c2[:, lo]

    sf, sff = sums(f, f_lo, f_hi)
    sr, srr = sums(r, r_lo, r_hi)
    cov = cross - sf * sr / m
    var = np.maximum(sff - sf * sf / m, 0.0) * np.maximum(srr - sr * sr / m, 0.0)
    rho = np.where(var > 0.0, cov / np.sqrt(np.where(var > 0.0, var, 1.0)), -np.inf)
    out = np.empty(len(r))
    for row, rho_row in enumerate(rho):
        i = int(np.argmax(rho_row))
        shift = 0.0
        if 0 < i < len(rho_row) - 1 and np.isfinite(rho_row[i - 1 : i + 2]).all():
            a, b, c = rho_row[i - 1], rho_row[i], rho_row[i + 1]
            denom = a - 2.0 * b + c
            if denom < 0.0:
                shift = 0.5 * (a - c) / denom
        out[row] = float((lags[i] + shift) * dt)
    return out


def window_lag(
    time: np.ndarray,
    ref: np.ndarray,
    force: np.ndarray,
    window: tuple[float, float],
    lags: tuple[float, float] = WINDOW_LAGS,
) -> float:
    """Delay of the force behind the reference over a fixed window (s): the paper's lag.

    The whole-sample shift τ in ``lags`` that maximises Σ (F_ref(t) − mean)·(F(t + τ) − mean)
    over the samples with ``window[0] <= time < window[1]``: the window stays on the
    reference, the response is shifted, and the score is the unnormalised covariance. Every
    shift needs its samples: a window too close to either end of the signals for the whole
    range of shifts raises ``ValueError`` (a search cut short would return the largest shift
    left as the lag). Where :func:`phase_lag` (normalised, whole overlap, refined between
    samples) answers "how late is this episode's force", this one measures a chosen part of a
    gait cycle, as the paper does (docs/reproduction.md); each committed figure keeps the
    definition it was made with.
    """
    dt = float(time[1] - time[0])
    inside = np.flatnonzero((time >= window[0]) & (time < window[1]))
    first, last = int(lags[0] / dt), int(lags[1] / dt)
    if len(inside) == 0 or inside[0] + first < 0 or inside[-1] + last >= len(force):
        raise ValueError(
            f"window_lag: the window {window[0]:g}–{window[1]:g} s with shifts of "
            f"{lags[0]:g} to {lags[1]:g} s needs samples from {window[0] + lags[0]:g} to "
            f"{window[1] + lags[1]:g} s; the signals cover {time[0]:g}–{time[-1]:g} s"
        )
    c = ref[inside] - ref[inside].mean()
    best, best_lag = -np.inf, 0.0
    for shift in range(first, last + 1):
        idx = inside + shift
        r = force[idx] - force[idx].mean()
        score = float(np.dot(c, r))
        if score > best:
            best, best_lag = score, shift * dt
    return best_lag


def reference_peaks(ref: np.ndarray) -> np.ndarray:
    """Sample indices of the reference's peaks (prominence ≥ 20 % of its range)."""
    from scipy import signal

    r = np.asarray(ref, np.float64)
    span = float(np.ptp(r))
    if span <= 0.0:
        return np.zeros(0, dtype=np.int64)
    peaks, _ = signal.find_peaks(r, prominence=PEAK_PROMINENCE * span)
    return peaks.astype(np.int64)


def peak_responses(
    ref: np.ndarray,
    force: np.ndarray,
    dt: float,
    period: float | None = None,
    window: float = PEAK_WINDOW,
) -> dict[str, float]:
    """Response amplitude and overshoot at the reference's peaks.

    For each reference peak, the response peak is the largest force within ``window`` of it
    (never past the midpoint to a neighbouring peak). Its amplitude relative to the command is
    ``(F_peak − min F_ref) / (F_ref,peak − min F_ref)`` (1: the peak is reached), its overshoot
    ``max(0, F_peak − F_ref,peak) / (F_ref,peak − min F_ref)``.

    Returns ``peak_ratio`` (mean over peaks), ``overshoot`` (largest, %), and with a gait
    ``period`` ``peak<k>_ratio`` for the k-th peak of each cycle (mean over cycles).
    """
    r = np.asarray(ref, np.float64)
    f = np.asarray(force, np.float64)
    peaks = reference_peaks(r)
    out: dict[str, float] = {"peak_ratio": math.nan, "overshoot": math.nan}
    if len(peaks) == 0:
        return out
    base = float(np.min(r))
    half = int(round(window / dt))
    ratios, overshoots = [], []
    for j, p in enumerate(peaks):
        lo = p - half if j == 0 else max(p - half, (peaks[j - 1] + p) // 2)
        hi = p + half if j == len(peaks) - 1 else min(p + half, (p + peaks[j + 1]) // 2)
        lo, hi = max(lo, 0), min(hi + 1, len(f))
        response = float(np.max(f[lo:hi]))
        height = r[p] - base
        ratios.append((response - base) / height)
        overshoots.append(max(0.0, response - r[p]) / height * 100.0)
    out["peak_ratio"] = float(np.mean(ratios))
    out["overshoot"] = float(np.max(overshoots))
    if period is not None:
        cycle = np.floor(peaks * dt / period).astype(np.int64)
        rank = np.zeros(len(peaks), dtype=np.int64)
        for c in np.unique(cycle):
            members = np.flatnonzero(cycle == c)
            rank[members] = np.arange(len(members))
        for k in np.unique(rank):
            out[f"peak{k + 1}_ratio"] = float(np.mean(np.asarray(ratios)[rank == k]))
    return out


def command_effort(command: np.ndarray) -> dict[str, float]:
    """Mean |u| and mean |Δu| per control step of the servo command (rad/s)."""
    u = np.asarray(command, np.float64)
    du = np.diff(u)
    return {
        "mean_abs_command": float(np.mean(np.abs(u))),
        "mean_abs_dcommand": float(np.mean(np.abs(du))) if len(du) else 0.0,
    }


def episode_metrics(
    ref: np.ndarray,
    force: np.ndarray,
    command: np.ndarray,
    dt: float,
    period: float | None = None,
) -> dict[str, float]:
    """Every metric of one episode."""
    return episodes_metrics([ref], [force], [command], dt, [period])[0]


def episodes_metrics(
    refs: Sequence[np.ndarray],
    forces: Sequence[np.ndarray],
    commands: Sequence[np.ndarray],
    dt: float,
    periods: Sequence[float | None],
) -> list[dict[str, float]]:
    """:func:`episode_metrics` of each episode (the k-th of each sequence), the lags of the
    episodes of one length in one batch (:func:`phase_lags`): the same figures, to the bit."""
    count = len(refs)
    if not len(forces) == len(commands) == len(periods) == count:
        raise ValueError(
            "episodes_metrics: refs, forces, commands and periods must be of one length, got "
            f"{count}, {len(forces)}, {len(commands)} and {len(periods)}"
        )
    lags = np.empty(count)
    by_length: dict[int, list[int]] = {}
    for k, r in enumerate(refs):
        by_length.setdefault(len(r), []).append(k)
    for same_length in by_length.values():
        # In chunks, so that the spectra stay a few tens of MB at any batch size.
        for at in range(0, len(same_length), LAG_CHUNK):
            members = same_length[at : at + LAG_CHUNK]
            lags[members] = phase_lags(
                np.array([refs[k] for k in members], np.float64),
                np.array([forces[k] for k in members], np.float64),
                dt,
            )
    out = []
    for k in range(count):
        ref, force = refs[k], forces[k]
        metrics = {
            "rmse": rmse(ref, force),
            "nrmse": normalised_rmse(ref, force),
            "max_error": max_abs_error(ref, force),
            "lag_ms": 1e3 * float(lags[k]),
        }
        metrics.update(peak_responses(ref, force, dt, periods[k]))
        metrics.update(command_effort(commands[k]))
        out.append(metrics)
    return out


def mean_ci(values: Sequence[float] | np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its ``level`` confidence interval, by Student's t.

    NaN entries are dropped first (a metric undefined for an episode, such as the peak ratio of
    a reference without peaks, is no sample). Of the ``n`` values left, the half-width is
    ``t((1 + level) / 2, n − 1) · s / √n`` with ``s`` the sample standard deviation (n − 1 in
    its denominator). One value gives ``(value, NaN)``: no interval from one sample, never a
    zero width; no value gives ``(NaN, NaN)``. The one interval of every table, model card and
    sweep summary of the project.
    """
    x = np.asarray(values, np.float64)
    x = x[~np.isnan(x)]
    if len(x) == 0:
        return math.nan, math.nan
    mean = float(np.mean(x))
    if len(x) == 1:
        return mean, math.nan
    from scipy import stats

    sem = float(np.std(x, ddof=1)) / math.sqrt(len(x))
    return mean, float(stats.t.ppf(0.5 + level / 2.0, len(x) - 1)) * sem


def format_ci(mean: float, half: float, digits: int = 2) -> str:
    """``mean ± half`` to ``digits`` decimals; the mean alone without an interval (NaN
    half-width), ``–`` without a mean."""
    if math.isnan(mean):
        return "–"
    if math.isnan(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def nan_to_none(value: object) -> object:
    """``None`` for NaN floats (JSON has no NaN)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


#: An episode counts as worse (better) than another policy's when its RMSE is above (below)
#: by more than this (N): exo-evaluate's ``--by`` default and the benchmark's held-out table.
EPISODE_MARGIN = 0.1


def episode_differences(
    rmse: Sequence[float] | np.ndarray, other: Sequence[float] | np.ndarray, by: float
) -> dict[str, Any]:
    """Episode by episode, ``rmse − other`` (the same episodes, in order): the mean difference
    and its 95 % half-width (:func:`mean_ci`), how many episodes are worse (better) by more
    than ``by``, and the worst one (its index, difference and both RMSEs)."""
    a = np.asarray(rmse, np.float64)
    b = np.asarray(other, np.float64)
    if a.shape != b.shape or a.ndim != 1 or len(a) == 0:
        raise ValueError(f"need two equal, non-empty lists of RMSEs, got {a.shape} and {b.shape}")
    d = a - b
    mean, half = mean_ci(d)
    worst = int(np.argmax(d))
    return {
        "difference": {"mean": mean, "ci95": half},
        "by": by,
        "worse": int((d > by).sum()),
        "better": int((d < -by).sum()),
        "worst": {
            "index": worst,
            "difference": float(d[worst]),
            "rmse": float(a[worst]),
            "rmse_other": float(b[worst]),
        },
    }
