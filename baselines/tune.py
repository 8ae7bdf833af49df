"""Tunes each classical preset once on the nominal rig, by coordinate-wise grid search.

The objective is the force RMSE (true distal force against the reference) over three gait
cycles of the knee profile on the default rig, averaged over three sensor-noise seeds; DOB
settings must also satisfy the robust-stability condition of Eq. (15) against the rig's actual
loop (Eq. 27 with its 5 ms delay). Each
setting in turn is set to the best value of its grid with the others held, for a few passes.
The presets' defaults in ``rust/exo_core/src/control/preset.rs`` are the result, frozen; this
script documents how they were obtained and writes ``docs/baselines.md``.

With ``--robust`` the objective is instead the mean RMSE over 32 randomised knee episodes
(every parameter drawn from the training ranges) seeded from the validation block
(``exo_env.seeds.VALIDATION_SEED + i``, never the test block the benchmark reports on), from
the nominal tuning as the start; the results are the ``<preset>_robust`` presets, written to
``docs/baselines_robust.md``. With ``--robust --rig NAME`` the episodes have the named rig's
parameters (:func:`exo_env.rig_params`, fixed over the randomised others, as exo-bench's
``--rig``) and the search starts from the ``_robust`` tuning: what an engineer who has the rig
would deploy on it, the ``<preset>_<rig>`` presets, written to ``docs/<rig>_rig/baselines.md``.

    python -m baselines.tune [--presets p pd ...] [--passes 3] [--robust [--rig NAME]]
        [--out PATH]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from baselines import preset_settings
from exo_bench import metrics
from exo_env import BowdenForceEnv, _core, nominal_params, rig_names, rig_params
from exo_env.seeds import VALIDATION_SEED

B_HAT = 198.1
SEEDS = (0, 1, 2)


def _log(a: float, b: float, n: int) -> list[float]:
    """`n` log-spaced values from `a` to `b`, rounded to three significant digits."""
    return [float(f"{v:.3g}") for v in np.geomspace(a, b, n)]


#: Candidate values of each tuned setting.
GRIDS: dict[str, dict[str, list[float]]] = {
    "p": {"kp": _log(0.02, 2.0, 25)},
    "pd": {
        "kp": _log(0.02, 2.0, 25),
        "kd": [0.0, *_log(1e-4, 0.05, 19)],
        "tau_d": [0.001, 0.002, 0.004, 0.008, 0.016],
    },
    "pid_pid": {
        "kp": _log(0.02, 2.0, 17),
        "ki": [0.0, *_log(0.05, 20.0, 12)],
        "kd": [0.0, *_log(1e-4, 0.02, 9)],
        "inner_kp": [0.0, *_log(0.05, 5.0, 11)],
        "inner_ki": [0.0, *_log(1.0, 300.0, 11)],
    },
    "ffpd": {
        "pole1": _log(0.5, 190.0, 25),
        "pole_imag": [0.0, *_log(10.0, 600.0, 15)],
        "tau_d": [0.001, 0.002, 0.004, 0.008, 0.016],
    },
}
GRIDS["dob_ffpd"] = {
    **GRIDS["ffpd"],
    "tau_q": [0.001, 0.0015, 0.002, 0.003, 0.004, 0.005, 0.007, 0.01, 0.015, 0.02],
    "q_order": [2.0, 3.0],
}


GRIDS["ffpd_adaptive"] = GRIDS["ffpd"]
GRIDS["dob_ffpd_adaptive"] = GRIDS["dob_ffpd"]
#: The presets the nominal tuning covers (the adaptive ones take the nominal FFPD's settings).
NOMINAL_PRESETS = ("p", "pd", "pid_pid", "ffpd", "dob_ffpd")


def _constrained(preset: str, settings: dict[str, float]) -> dict[str, float]:
    """FFPD's pair of poles shares the real part left by the fixed sum b̂."""
    if preset in ("ffpd", "dob_ffpd", "ffpd_adaptive", "dob_ffpd_adaptive"):
        half = (B_HAT - settings["pole1"]) / 2.0
        settings = {**settings, "pole2": half, "pole3": half}
    return settings


def robustly_stable(settings: dict[str, float]) -> bool:
    """Eq. (15) for the Q-filter against the nominal rig's actual loop (Eq. 27 with its 5 ms
    transport delay): the DOB may only be as fast as the model error allows."""
    delay = nominal_params()["loop_delay"]
    check = _core.robust_stability(
        6 * 3915.0,
        B_HAT,
        23520.0,
        delay=delay,
        tau_q=settings["tau_q"],
        q_order=int(settings["q_order"]),
    )
    return bool(check["stable"])


def rmse(preset: str, settings: dict[str, float], env: BowdenForceEnv) -> float:
    """Mean over the noise seeds of the force RMSE; infinite if the run is unusable or, for the
    DOB, if the inner loop is not robustly stable by Eq. (15)."""
    if "tau_q" in settings and not robustly_stable(settings):
        return float("inf")
    values = []
    for seed in SEEDS:
        try:
            trace = env.rollout(preset, seed=seed, **settings)
        except ValueError:
            return float("inf")
        if trace["terminated"]:
            return float("inf")
        values.append(metrics.rmse(trace["force_ref"], trace["force"]))
    return float(np.mean(values))


#: Randomised knee episodes of the robust objective, seeded from the validation block (never
#: the test block of exo-bench and agents.evaluate).
ROBUST_EPISODES = 32


def robust_rmse(
    preset: str, settings: dict[str, float], episodes: int = ROBUST_EPISODES, rig: str = "nominal"
) -> float:
    """Mean force RMSE over ``episodes`` randomised knee episodes (every parameter drawn from
    the training ranges, the named rig ``rig``'s fixed) seeded ``VALIDATION_SEED + i``; infinite
    if a DOB setting breaks Eq. (15) or an episode ends at the safety limit."""
    from baselines import make_policy
    from exo_bench.harness import Condition, Policy, run_policy

    if "tau_q" in settings and not robustly_stable(settings):
        return float("inf")
    try:
        predictor = make_policy(preset, **settings)
    except ValueError:
        return float("inf")
    policy = Policy(
        label=preset,
        spec=f"baseline:{preset}",
        env_id="exo_env/BowdenForce-v0",
        env_kwargs={},
        predictor=predictor,
        kind="classical",
    )
    conditions = [
        Condition("heldout", "knee", VALIDATION_SEED + i, rig=rig) for i in range(episodes)
    ]
    rows = run_policy(policy, conditions).rows
    if any(r["terminated"] for r in rows):
        return float("inf")
    return float(np.mean([r["rmse"] for r in rows]))


def tune(
    preset: str,
    passes: int = 3,
    report: Callable[[str], None] = print,
    robust: bool = False,
    rig: str = "nominal",
) -> tuple[dict[str, float], float]:
    """Coordinate-wise grid search from the preset's current defaults (nominal objective), from
    its nominal tuning (``robust``: the randomised-episode objective) or, on a named ``rig``
    (``robust`` only), from its ``_robust`` tuning."""
    env = BowdenForceEnv(reference="knee")
    grid = GRIDS[preset]
    start = preset if rig == "nominal" else f"{preset}_robust"
    current = {k: preset_settings(start)[k] for k in grid}

    def objective(settings: dict[str, float]) -> float:
        if robust:
            return robust_rmse(preset, settings, rig=rig)
        return rmse(preset, settings, env)

    best = objective(_constrained(preset, current))
    for sweep in range(passes):
        improved = False
        for key, values in grid.items():
            for value in values:
                trial = {**current, key: value}
                score = objective(_constrained(preset, trial))
                if score < best - 1e-9:
                    best, current, improved = score, trial, True
        report(f"  {preset} pass {sweep + 1}: RMSE {best:.3f} N with {current}")
        if not improved:
            break
    return _constrained(preset, current), best


def write_report(results: dict[str, tuple[dict[str, float], float]], path: Path) -> None:
    lines = [
        "# Classical baselines: presets and their tuning",
        "",
        "Each preset was tuned once on the nominal rig (default parameters, knee reference,",
        "three gait cycles, sensor-noise seeds 0–2) by `python -m baselines.tune`, a",
        "coordinate-wise grid search on the force RMSE, and then frozen in",
        "`rust/exo_core/src/control/preset.rs`. FFPD's poles are `pole1` and the pair",
        "`pole2 ± j·pole_imag`, whose real part is fixed by the sum b̂ = 198.1 (Eq. 26). The",
        "DOB's Q-filter was held to the robust-stability condition of Eq. (15) against the rig's",
        "actual loop (Eq. 27 with its 5 ms delay), which rules out τ_q below 3 ms.",
        "",
        "| preset | tuned settings | RMSE on the nominal knee (N) |",
        "|---|---|---|",
    ]
    _write_table(lines, results, "", path)


def _write_table(
    lines: list[str],
    results: dict[str, tuple[dict[str, float], float]],
    suffix: str,
    path: Path,
    tail: list[str] | None = None,
) -> None:
    """Appends one row per preset (name with ``suffix``, settings, score) and ``tail``, and
    writes ``path``."""
    for name, (settings, score) in results.items():
        text = ", ".join(f"`{k}` = {v:.6g}" for k, v in settings.items())
        lines.append(f"| `{name}{suffix}` | {text} | {score:.3f} |")
    lines += [*(tail or []), ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def write_rig_report(
    results: dict[str, tuple[dict[str, float], float]], path: Path, rig: str
) -> None:
    overrides = ", ".join(f"`{k}` = {v:g}" for k, v in rig_params(rig).items())
    lines = [
        f"# Classical baselines tuned for the `{rig}` rig",
        "",
        f"`python -m baselines.tune --robust --rig {rig}`: the coordinate-wise grid search of",
        "docs/baselines_robust.md started from the `_robust` tuning, on the mean force RMSE",
        f"over {ROBUST_EPISODES} randomised knee episodes with the `{rig}` rig's parameters",
        f"({overrides}; every other parameter drawn from the training ranges) seeded from the",
        "validation block (`VALIDATION_SEED + i`; the benchmark's held-out set is the test",
        "block): what an engineer who has identified the rig would deploy on it. Frozen as the",
        f"`<preset>_{rig}` presets in `rust/exo_core/src/control/preset/tunings.rs`; their "
        "held-out",
        f"figures are in docs/{rig}_rig/benchmark/report.md (`exo-bench --rig {rig}`).",
        "",
        "| preset | tuned settings | mean RMSE on the validation episodes (N) |",
        "|---|---|---|",
    ]
    edges = [
        f"`{name}_{rig}` {key} = {value:g} (grid {min(GRIDS[name][key]):g}–"
        f"{max(GRIDS[name][key]):g})"
        for name, (settings, _) in results.items()
        for key, value in settings.items()
        if key in GRIDS[name]
        and len(GRIDS[name][key]) > 2
        and value != 0.0  # a term switched off is a choice, not a search cut short
        and value in (min(GRIDS[name][key]), max(GRIDS[name][key]))
    ]
    tail = (
        [
            "",
            "At an end of its grid, so the search may have stopped short of the best: "
            + "; ".join(edges)
            + ".",
        ]
        if edges
        else []
    )
    _write_table(lines, results, f"_{rig}", path, tail)


def write_robust_report(results: dict[str, tuple[dict[str, float], float]], path: Path) -> None:
    lines = [
        "# Classical baselines tuned for the whole range of rigs",
        "",
        "`python -m baselines.tune --robust`: the coordinate-wise grid search of",
        "docs/baselines.md started from the nominal tuning, on the mean force RMSE over",
        f"{ROBUST_EPISODES} randomised knee episodes (every parameter drawn from the training",
        "ranges) seeded from the validation block (`VALIDATION_SEED + i`; the benchmark's",
        "held-out set is the test block). Frozen as the `<preset>_robust` presets in",
        "`rust/exo_core/src/control/preset/tunings.rs`; their held-out figures are in",
        "docs/benchmark.md.",
        "",
        "| preset | robust settings | mean RMSE on the validation episodes (N) |",
        "|---|---|---|",
    ]
    _write_table(lines, results, "_robust", path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--presets", nargs="+", default=None, choices=list(GRIDS))
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument(
        "--robust",
        action="store_true",
        help="tune on randomised episodes of the validation seed block (the _robust presets)",
    )
    parser.add_argument(
        "--rig",
        default="nominal",
        choices=rig_names(),
        help="with --robust: tune on episodes with this named rig's parameters (the <preset>_<rig> "
        "presets), from the _robust tuning",
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.rig != "nominal" and not args.robust:
        parser.error("--rig needs --robust (a named rig is tuned on randomised episodes)")
    default = "docs/baselines_robust.md" if args.robust else "docs/baselines.md"
    if args.rig != "nominal":
        default = f"docs/{args.rig}_rig/baselines.md"
    out = args.out or Path(default)
    presets = args.presets or (list(GRIDS) if args.robust else list(NOMINAL_PRESETS))
    start = time.perf_counter()
    results = {}
    for name in presets:
        results[name] = tune(name, args.passes, robust=args.robust, rig=args.rig)
    if args.rig != "nominal":
        write_rig_report(results, out, args.rig)
    elif args.robust:
        write_robust_report(results, out)
    else:
        write_report(results, out)
    args.out = out
    print(f"wrote {args.out} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
