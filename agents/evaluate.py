"""Evaluates a saved SB3 model (or a classical preset) on the held-out test set or the nominal rig.

    python -m agents.evaluate runs/ppo_BowdenForceResidual-v0_s0/model.zip --episodes 32
    python -m agents.evaluate baseline:dob_ffpd --env exo_env/BowdenForce-v0 --episodes 32
    python -m agents.evaluate pretrained:residual_ppo_adaptive \
        --against baseline:dob_ffpd_adaptive_robust --start 128 --episodes 1408

Episode ``i`` of the test set is a randomised knee-gait episode seeded from 2·10⁹ + i (never
used in training nor in the training's model selection; ``exo-bench``'s held-out set is the
same), so two policies evaluated with the same ``--episodes`` see the same parameters and the
same sensor noise (a paired comparison); ``--conditions nominal`` runs the nominal rig with the
same noise seeds. The episodes run in the evaluation layer's batched loop
(:func:`exo_bench.harness.run_policy`); the report gives force RMSE, max |error| and safety
terminations, mean with a 95 % Student-t interval over episodes
(:func:`exo_bench.metrics.mean_ci`: none from a single episode). ``--start K`` begins at
episode ``K`` (the benchmark's held-out set is episodes 0–127). ``--against SPEC`` runs a
second policy (a residual agent's base, say) on the same episodes and reports the paired
difference episode by episode: its mean and interval, the episodes where the model is worse
or better by more than ``--by`` N, and its worst episode. ``--rig NAME`` runs the same episodes
on a named rig of :func:`exo_env.rig_params` (as ``exo-bench --rig``): its parameters in place
of the nominal ones wherever the training ranges do not draw them.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from agents.models import ModelError
from exo_bench.harness import (
    BenchError,
    Policy,
    heldout_conditions,
    run_policy,
)
from exo_bench.metrics import (
    EPISODE_MARGIN,
    episode_differences,
    format_ci,
    mean_ci,
    nan_to_none,
)
from exo_env import rig_names
from exo_env.seeds import TEST_SEED


def load_policy(spec: str, env_id: str | None = None) -> Policy:
    """The policy of a spec as exo-bench reads it (``baseline:PRESET``, ``sb3:PATH``,
    ``pretrained:NAME`` or a model path; :func:`exo_bench.policies.load_policy`), checked
    against ``env_id`` if given; ``SystemExit`` with the reason for a bad spec or model file."""
    from exo_bench.policies import load_policy as parse

    try:
        return parse(spec, env_id)
    except (BenchError, ModelError) as err:
        raise SystemExit(f"error: {err}") from None


def summary(values: list[float]) -> dict[str, float]:
    """``{"mean", "ci95"}`` of ``values`` (:func:`exo_bench.metrics.mean_ci`)."""
    mean, half = mean_ci(values)
    return {"mean": mean, "ci95": half}


def evaluate(
    policy: Policy, episodes: int, nominal: bool = False, start: int = 0, rig: str = "nominal"
) -> dict[str, Any]:
    """``policy`` on ``episodes`` episodes of the test set from episode ``start`` (the nominal
    rig with ``nominal``; the named rig ``rig``'s parameters in place of the nominal ones, as
    ``exo-bench --rig``): RMSE and max |error| summaries, safety terminations, per-episode
    RMSE."""
    conditions = [replace(c, rig=rig) for c in heldout_conditions(episodes, nominal, start)]
    rows = run_policy(policy, conditions).rows
    rmse = [r["rmse"] for r in rows]
    return {
        "episodes": episodes,
        "start": start,
        "rmse": summary(rmse),
        "max_error": summary([r["max_error"] for r in rows]),
        "safety_terminations": sum(r["terminated"] for r in rows),
        "per_episode_rmse": rmse,
    }


def paired(result: dict[str, Any], other: dict[str, Any], by: float) -> dict[str, Any]:
    """Episode by episode, ``result``'s RMSE minus ``other``'s (the same episodes:
    :func:`exo_bench.metrics.episode_differences`), the worst episode named by its index in the
    test set and its seed."""
    c = episode_differences(result["per_episode_rmse"], other["per_episode_rmse"], by)
    episode = result["start"] + c["worst"].pop("index")
    c["worst"] = {"episode": episode, "seed": TEST_SEED + episode, **c["worst"]}
    return {**c, "per_episode_rmse": list(other["per_episode_rmse"])}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="exo-evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "model",
        help="a model .zip, sb3:PATH, rust:DIR (an export), pretrained:NAME or baseline:PRESET "
        "(as exo-bench)",
    )
    p.add_argument("--env", help="environment id (checked against the model's)")
    p.add_argument("--conditions", choices=("heldout", "nominal"), default="heldout")
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--start", type=int, default=0, help="first test episode (default 0)")
    p.add_argument(
        "--rig",
        choices=rig_names(),
        default="nominal",
        help="the test episodes on this named rig (exo_env.rig_params; default nominal)",
    )
    p.add_argument(
        "--against",
        metavar="SPEC",
        help="a second policy on the same episodes, compared episode by episode",
    )
    p.add_argument(
        "--by",
        type=float,
        default=EPISODE_MARGIN,
        help="with --against: count the episodes worse or better by more than this (N; "
        f"default {EPISODE_MARGIN:g})",
    )
    p.add_argument("--json", help="write the result here")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    if args.start < 0:
        p.error(f"--start must be at least 0, got {args.start}")
    if not (args.by >= 0.0 and np.isfinite(args.by)):
        p.error(f"--by must be a finite number of newtons ≥ 0, got {args.by}")
    try:
        policy = load_policy(args.model, args.env)
        other = load_policy(args.against) if args.against else None
    except SystemExit as err:  # a bad spec or model file: a usage error
        p.error(str(err).removeprefix("error: "))
    nominal = args.conditions == "nominal"
    result = evaluate(policy, args.episodes, nominal, args.start, args.rig)
    result.update(
        {
            "model": args.model,
            "env_id": policy.env_id,
            "conditions": args.conditions,
            "rig": args.rig,
        }
    )
    r = result
    print(
        f"{args.model} on {policy.env_id} ({args.conditions}"
        + ("" if args.rig == "nominal" else f", {args.rig} rig")
        + f", {r['episodes']} episodes): "
        f"RMSE {format_ci(r['rmse']['mean'], r['rmse']['ci95'], 3)} N, "
        f"max |error| {r['max_error']['mean']:.2f} N, "
        f"safety terminations {r['safety_terminations']}"
    )
    if other is not None:
        o = evaluate(other, args.episodes, nominal, args.start, args.rig)
        c = paired(result, o, args.by)
        w = c["worst"]
        print(
            f"against {args.against}: RMSE {format_ci(o['rmse']['mean'], o['rmse']['ci95'], 3)} "
            f"N; paired difference {format_ci(c['difference']['mean'], c['difference']['ci95'], 3)}"
            f" N; worse by more than {args.by:g} N in {c['worse']} of {args.episodes} episodes, "
            f"better in {c['better']}; worst: episode {w['episode']} (seed {w['seed']}), "
            f"{w['rmse']:.2f} against {w['rmse_other']:.2f} N"
        )
        result["against"] = {"model": args.against, **c}
        result["against"]["difference"] = {k: nan_to_none(v) for k, v in c["difference"].items()}
    if args.json:
        for key in ("rmse", "max_error"):
            result[key] = {k: nan_to_none(v) for k, v in result[key].items()}
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
