"""Chooses a residual agent's supervisor on validation conditions and records it for deployment.

    python -m agents.supervise residual_ppo                  # a shipped agent: the table only
    python -m agents.supervise residual_ppo --write          # ... and deploy the choice with it
    python -m agents.supervise runs/x/model.zip --floors 1 2 --windows 1 --warmups 0 1 --write

The supervisor (``residual_error_floor`` e₀, ``residual_error_window`` τ, ``residual_warmup``
T_w, ``residual_monitor_rate`` γ; docs/model.md) scales the residual by ``clamp(ē/e₀ − 1, 0, 1)``,
ē the running RMS of the measured tracking error, brings it in linearly over the first T_w
seconds of an episode, and multiplies it by the harm monitor's factor θ, which starts at zero
and rises (at most γ per second) only while the residual's contribution is correlated with a
falling error: the base acts alone while it tracks within e₀ or while the residual would raise
its error. It only ever scales the trained residual down, so it can be chosen after training.
This module chooses it by the benchmark's two criteria on conditions the benchmark never uses:

- **no harm**: on a validation grid (μΘ × k_s × reference, every other parameter nominal, noise
  seeds ``VALIDATION_SEED + j``; no μΘ or k_s of the benchmark's grid), the in-distribution
  cells where the agent is significantly worse than its own base under the benchmark's paired
  95 % interval (:func:`exo_bench.report.against_base`) must be none;
- **gain**: among the candidates that pass, the lowest mean RMSE on randomised knee-gait
  validation episodes (every parameter drawn from the training ranges, seeds
  ``VALIDATION_SEED + i``, like the held-out set but from the validation block).

The candidates are, for every warm-up and every monitor rate given (0: none), no floor and
every floor × window. Their monitors judge the residual's pulls and releases apart
(``residual_monitor_split``; ``--whole-monitor``: one factor for both). Each candidate runs in
Rust, through the agent's export as a rig would run it (torch where it cannot be exported).
Where none passes, the one with the fewest worse cells (then the lowest RMSE) is reported; where
the choice keeps less than half of the agent's validation gain over its base, it is reported as
such. In either case nothing is written unless ``--force`` is given. ``--write`` records the
choice as ``deployment`` in the agent's ``config.yml`` (the training keywords stay as trained),
the whole table as ``supervisor.json`` beside it, and re-exports the agent where it has an
``export/`` folder; a shipped agent's card is then refreshed with
``python -m agents.package --name NAME --refresh``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.models import Model, ModelError, load_model, pretrained, pretrained_names
from exo_bench.harness import Condition, Policy, run_policy
from exo_bench.report import Results, against_base
from exo_env.seeds import VALIDATION_SEED

#: The validation grid: values that span the training ranges (μΘ 0.2–1, k_s 5·10³–4·10⁴ N/m,
#: log-spaced) from edge to edge, the outer ones within 2 % of the range of each bound, and none
#: of the benchmark's (exo_bench.grid.Grid). A residual's harm gathers where training saw its
#: rarest rigs, at the edges of the ranges, so a no-harm choice for the whole range looks there.
MU_THETA = (0.21, 0.35, 0.6, 0.85, 0.99)
SPRING_STIFFNESS = (5.1e3, 7.7e3, 1.15e4, 1.75e4, 2.6e4, 3.9e4)
REFERENCES = ("knee", "hip", "ankle", "multisine")
SEEDS = 5
EPISODES = 64
#: The candidate floors (N) and windows (s).
FLOORS = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
WINDOWS = (1.0, 3.0)
#: The candidate warm-ups (s; 0: none). None by default: on the shipped agents a warm-up shrinks
#: the harm at an episode's start but leaves neither a harmless choice that the floors alone do
#: not give (docs/agents.md); ``--warmups 0 1 2`` tries them.
WARMUPS = (0.0,)
#: The candidate harm-monitor rates γ (1/s; 0: none; ``residual_monitor_rate``, docs/model.md).
MONITOR_RATES = (0.0, 0.5, 0.75, 1.0, 2.0)
#: Whether the candidates' monitors judge the residual's pulls and its releases apart
#: (``residual_monitor_split``, docs/model.md): a residual that helps one way and hurts the other
#: keeps only the helpful half. ``--whole-monitor`` gives them one factor for both.
MONITOR_SPLIT = True
#: Whether the candidates of an agent with a gate (``residual_gate``) latch it
#: (``residual_gate_latch``, docs/model.md): after a reading at the gate the base alone takes the
#: cable back up to twice the gate. ``--no-latch`` leaves the gate as trained.
GATE_LATCH = True
RECORD = "supervisor.json"
#: ``--write`` refuses (without ``--force``) a choice that keeps less of the agent's validation
#: gain over its base than this: a supervisor that all but switches the agent off.
MIN_GAIN_KEPT = 0.5


class SuperviseError(ValueError):
    """An agent or option the supervisor cannot be chosen for (the message says why)."""


def validation_conditions() -> list[Condition]:
    """The validation grid (every cell in distribution) and the randomised validation episodes
    (the module's :data:`MU_THETA`, :data:`SPRING_STIFFNESS`, :data:`REFERENCES`,
    :data:`SEEDS` and :data:`EPISODES`)."""
    out = [
        Condition("grid", ref, VALIDATION_SEED + j, mu, k)
        for ref in REFERENCES
        for k in SPRING_STIFFNESS
        for mu in MU_THETA
        for j in range(SEEDS)
    ]
    out.extend(Condition("heldout", "knee", VALIDATION_SEED + i) for i in range(EPISODES))
    return out


def candidates(
    floors: Sequence[float] = FLOORS,
    windows: Sequence[float] = WINDOWS,
    warmups: Sequence[float] = WARMUPS,
    rates: Sequence[float] = MONITOR_RATES,
    split: bool = MONITOR_SPLIT,
    latch: bool = False,
) -> list[dict[str, Any]]:
    """For every warm-up and every monitor rate (0: none; a monitor split by the sign of the
    contribution where ``split``): no floor, then every floor × window; each with the gate
    latched where ``latch``, after the agent as trained (no keyword)."""
    out: list[dict[str, Any]] = [{}] if latch else []
    for warmup in warmups:
        for rate in rates:
            extra: dict[str, Any] = {"residual_warmup": float(warmup)} if warmup > 0 else {}
            if latch:
                extra["residual_gate_latch"] = True
            if rate > 0:
                extra["residual_monitor_rate"] = float(rate)
                if split:
                    extra["residual_monitor_split"] = True
            out.append(dict(extra))
            for e0 in floors:
                for tau in windows:
                    floor = {
                        "residual_error_floor": float(e0),
                        "residual_error_window": float(tau),
                    }
                    out.append({**floor, **extra})
    return out


def deployed(model: Model, deployment: dict[str, Any]) -> Model:
    """``model`` with ``deployment`` as its deployment keywords."""
    config = dataclasses.replace(model.config, deployment=dict(deployment))
    return dataclasses.replace(model, config=config)


def base_of(model: Model) -> str:
    """The preset a residual agent corrects; :class:`SuperviseError` for another agent."""
    from exo_env import env_specs

    if model.kind != "residual RL":
        raise SuperviseError(
            f"{str(model.path)!r} is a {model.kind} agent: a supervisor scales a residual, so only "
            "residual agents (exo_env/BowdenForceResidual-v0) have one"
        )
    if model.config.env_kwargs.get("base_settings"):
        raise SuperviseError(
            f"{str(model.path)!r} corrects a base with changed settings (base_settings): there is "
            "no preset to compare it with"
        )
    default = next(s["default"] for s in env_specs() if s["name"] == "base")
    return str(model.config.env_kwargs.get("base", default))


def label(deployment: dict[str, Any]) -> str:
    """How the tables name a candidate: ``none``, ``e₀ N, τ s``, with its warm-up."""
    parts = []
    if "residual_error_floor" in deployment:
        parts.append(
            f"{deployment['residual_error_floor']:g} N, {deployment['residual_error_window']:g} s"
        )
    if "residual_warmup" in deployment:
        parts.append(f"warm-up {deployment['residual_warmup']:g} s")
    if "residual_monitor_rate" in deployment:
        split = "split " if deployment.get("residual_monitor_split") else ""
        parts.append(f"{split}monitor {deployment['residual_monitor_rate']:g}/s")
    if deployment.get("residual_gate_latch"):
        parts.append("latched gate")
    return "; ".join(parts) or "none"


def rust_policy(model: Model) -> Policy | None:
    """The model's deterministic actor exported (``agents.export``) and loaded in Rust, as
    exo-bench's ``rust:`` policies are, or ``None`` where it cannot be exported."""
    import tempfile

    from agents.export import ExportError, export
    from exo_bench.policies import exported_policy

    with tempfile.TemporaryDirectory() as tmp:
        try:
            export(str(model.path), Path(tmp))
        except ExportError:
            return None
        return exported_policy(tmp, "agent")


def candidate_policy(model: Model, exported: Policy | None, choice: dict[str, Any]) -> Policy:
    """The agent deployed with ``choice``: its Rust actor where it has one (``exported``, from
    :func:`rust_policy`), the whole episode stepped in Rust, else its torch policy."""
    agent = deployed(model, choice)
    if exported is None:
        return Policy.from_model(agent, "agent", label=label(choice))
    actor = copy.copy(exported.predictor)
    actor.env_kwargs = dict(agent.env_kwargs)
    return dataclasses.replace(
        exported,
        label=label(choice),
        env_kwargs=actor.env_kwargs,
        predictor=actor,
        info={**exported.info, "path": str(agent.path)},
        check_env=actor.check_env,
    )


def measure(
    model: Model,
    choices: Sequence[dict[str, Any]],
    conditions: Sequence[Condition],
    progress: bool = True,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The base on ``conditions``, then the agent with every candidate: one entry per candidate
    (its keywords, worse and better cells, validation RMSE). The agent runs in Rust, as its
    export deploys it, where it can be exported (PPO, SAC and TD3 ``MlpPolicy``), else
    through torch."""
    from exo_bench.harness import baseline_policy

    base = base_of(model)
    base_policy = baseline_policy(base)
    base_policy.label = f"baseline:{base}"
    base_rows = run_policy(base_policy, conditions).rows
    held = [r["rmse"] for r in base_rows if r["group"] == "heldout"]
    base_entry = {"policy": base_policy.label, "validation_rmse": float(np.mean(held))}
    try:
        from tqdm import tqdm

        bar = tqdm(choices, desc="supervisor candidates", disable=not progress, file=sys.stderr)
    except ImportError:  # pragma: no cover - tqdm is a dependency
        bar = choices
    exported = rust_policy(model)
    out = []
    for choice in bar:
        policy = candidate_policy(model, exported, choice)
        rows = run_policy(policy, conditions).rows
        res = Results(base_rows + rows, None)
        cells = against_base(res, policy.label, base_policy.label)
        worse = [d for d in cells if d.worse]
        out.append(
            {
                "deployment": dict(choice),
                "label": policy.label,
                "cells": len(cells),
                "worse": len(worse),
                "better": sum(d.better for d in cells),
                "worse_cells": [
                    {
                        "reference": d.reference,
                        "mu_theta": d.mu_theta,
                        "spring_stiffness": d.spring_stiffness,
                        "delta": d.mean,
                        "ci95": d.ci,
                    }
                    for d in worse
                ],
                "validation_rmse": float(
                    np.mean([r["rmse"] for r in rows if r["group"] == "heldout"])
                ),
            }
        )
    return base_entry, out


def choose(entries: Sequence[dict[str, Any]]) -> tuple[dict[str, Any], bool]:
    """The candidate with no worse cell and the lowest validation RMSE (``True``), or, where none
    has no worse cell, the one with the fewest and then the lowest RMSE (``False``)."""
    passing = [e for e in entries if e["worse"] == 0]
    if passing:
        return min(passing, key=lambda e: e["validation_rmse"]), True
    return min(entries, key=lambda e: (e["worse"], e["validation_rmse"])), False


def gain_kept(base: dict[str, Any], entries: Sequence[dict[str, Any]], entry: dict[str, Any]):
    """The share of the unsupervised agent's validation gain over its base that ``entry`` keeps
    (1: all of it; 0: none), or NaN where the unsupervised agent has no gain."""
    plain = next(e for e in entries if not e["deployment"])
    gain = base["validation_rmse"] - plain["validation_rmse"]
    if gain <= 0.0:
        return float("nan")
    return (base["validation_rmse"] - entry["validation_rmse"]) / gain


def table(base: dict[str, Any], entries: Sequence[dict[str, Any]], chosen: dict[str, Any]) -> str:
    lines = [
        f"Base {base['policy']}: validation RMSE {base['validation_rmse']:.2f} N.",
        "",
        "| supervisor (e₀, τ; warm-up; monitor γ) | validation RMSE (N) | grid cells worse / "
        "better than the base | the worse cells (reference, μΘ, k_s: Δ RMSE) |",
        "|---|---|---|---|",
    ]
    for e in entries:
        mark = " ← chosen" if e is chosen else ""
        worse = "; ".join(
            f"{c['reference']}, {c['mu_theta']:g}, {c['spring_stiffness']:g}: "
            f"{c['delta']:+.2f} ± {c['ci95']:.2f} N"
            for c in e["worse_cells"]
        )
        lines.append(
            f"| {e['label']}{mark} | {e['validation_rmse']:.2f} | "
            f"{e['worse']} / {e['better']} of {e['cells']} | {worse or '–'} |"
        )
    return "\n".join(lines)


def validation_record() -> dict[str, Any]:
    """The validation conditions as ``supervisor.json`` records them: two records with the
    same one were measured on the same conditions."""
    return {
        "mu_theta": list(MU_THETA),
        "spring_stiffness": list(SPRING_STIFFNESS),
        "references": list(REFERENCES),
        "seeds": f"{SEEDS} noise seeds from {VALIDATION_SEED}",
        "episodes": f"{EPISODES} randomised knee-gait episodes from {VALIDATION_SEED}",
    }


def write(
    model: Model, base: dict[str, Any], entries: list[dict[str, Any]], chosen, source: str
) -> None:
    """Records ``chosen`` as the agent's deployment, the table beside it, and re-exports
    (``source``: a shipped agent's name or the model's path, as ``agents.export`` takes it)."""
    from agents.models import CONFIG_FILE

    folder = model.path.parent
    config = dataclasses.replace(model.config, deployment=dict(chosen["deployment"]))
    config.validate()
    config.save(folder / CONFIG_FILE)
    record = {
        "chosen": chosen["deployment"],
        "base": base,
        "validation": validation_record(),
        "method": "no worse cell on the validation grid, then the lowest validation RMSE",
        "candidates": entries,
    }
    (folder / RECORD).write_text(json.dumps(record, indent=2) + "\n")
    export = folder / "export"
    if export.is_dir():
        from agents.export import export as write_export

        write_export(source, export, onnx=(export / "actor.onnx").is_file())


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m agents.supervise",
        description=__doc__.split("\n\n", 1)[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("agent", help="a shipped residual agent's name or a trained model's .zip")
    p.add_argument("--floors", type=float, nargs="+", default=list(FLOORS), metavar="E0")
    p.add_argument("--windows", type=float, nargs="+", default=list(WINDOWS), metavar="TAU")
    p.add_argument("--warmups", type=float, nargs="+", default=list(WARMUPS), metavar="T")
    p.add_argument("--rates", type=float, nargs="+", default=list(MONITOR_RATES), metavar="GAMMA")
    p.add_argument(
        "--whole-monitor",
        action="store_true",
        help="monitors of one factor for the whole residual (default: pulls and releases apart)",
    )
    p.add_argument(
        "--no-latch",
        action="store_true",
        help="leave an agent's gate as trained (default: latched, residual_gate_latch)",
    )
    p.add_argument("--write", action="store_true", help="deploy the choice with the agent")
    p.add_argument(
        "--force", action="store_true", help="with --write: also when no candidate passes"
    )
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> None:
    p = parser()
    args = p.parse_args(argv)
    for name, values, allowed, ok in (
        ("--floors", args.floors, "0 < E0 <= 100 (N)", lambda v: 0.0 < v <= 100.0),
        ("--windows", args.windows, "0.001 <= TAU <= 100 (s)", lambda v: 1e-3 <= v <= 100.0),
        ("--warmups", args.warmups, "0 <= T <= 100 (s; 0: none)", lambda v: 0.0 <= v <= 100.0),
        ("--rates", args.rates, "0 <= GAMMA <= 100 (1/s; 0: none)", lambda v: 0.0 <= v <= 100.0),
    ):
        for v in values:
            if not (np.isfinite(v) and ok(v)):
                p.error(f"{name}: {v:g} is out of range: allowed {allowed}")
    try:
        path = pretrained(args.agent) if args.agent in pretrained_names() else Path(args.agent)
        model = load_model(path, source=None if path == Path(args.agent) else args.agent)
        base_of(model)
    except (ModelError, SuperviseError) as err:
        p.error(str(err))
    from exo_bench.cli import _one_torch_thread

    _one_torch_thread()
    trained = deployed(model, {})
    base, entries = measure(
        trained,
        candidates(
            args.floors,
            args.windows,
            args.warmups,
            args.rates,
            split=not args.whole_monitor,
            latch=GATE_LATCH
            and not args.no_latch
            and float(model.config.env_kwargs.get("residual_gate", 0.0)) > 0.0,
        ),
        validation_conditions(),
        progress=not args.no_progress,
    )
    chosen, passed = choose(entries)
    print(table(base, entries, chosen))
    kept = gain_kept(base, entries, chosen)
    if np.isfinite(kept):
        print(
            f"\n{chosen['label']} keeps {100 * kept:.0f} % of the unsupervised agent's validation "
            "gain over its base"
        )
    if not passed:
        print(
            f"\nno candidate leaves the base alone on every validation cell; the fewest worse "
            f"cells: {chosen['label']} ({chosen['worse']})"
        )
    if args.write:
        if passed and np.isfinite(kept) and kept < MIN_GAIN_KEPT and not args.force:
            p.error(
                f"nothing written: {chosen['label']} keeps {100 * kept:.0f} % of the agent's gain "
                f"(less than {100 * MIN_GAIN_KEPT:.0f} %: the supervisor would all but switch "
                "the agent off; --force writes it)"
            )
        if not passed and not args.force:
            p.error("nothing written: no candidate passes (--force writes the fewest-worse one)")
        write(trained, base, entries, chosen, args.agent)
        print(f"\ndeployed with {chosen['label']}: {path.parent / 'config.yml'}")


if __name__ == "__main__":
    main()
