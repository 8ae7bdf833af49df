"""Evaluates a policy on every condition at once: one batched Rust environment per policy.

Every environment of the batch is one condition (its own reference, parameters and seed), so a
policy's whole grid advances in one call per control step; the first episode of each is kept.
Policies see the same conditions and the same noise seeds (a paired comparison).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from exo_bench.grid import GAIT_REFERENCES, Condition
from exo_bench.metrics import episode_metrics
from exo_bench.policies import Policy, bind

#: Keywords the conditions set; a policy's own values of them are dropped.
CONDITION_KEYS = ("randomize", "reference", "params")


@dataclass
class Trace:
    """One episode's signals, for figures."""

    time: np.ndarray
    ref: np.ndarray
    force: np.ndarray
    command: np.ndarray


@dataclass
class PolicyResult:
    rows: list[dict[str, Any]]
    traces: dict[int, Trace]
    wall_s: float
    steps: int


def trace_indices(conditions: Sequence[Condition]) -> list[int]:
    """Conditions whose traces are kept: the first knee-gait grid condition, the one at the
    nominal friction and stiffness first when the grid has it (the paper's Figures 10, 14, 17
    are at the nominal rig)."""
    from exo_env import param_specs

    nominal = {s["name"]: s["default"] for s in param_specs()}
    knee = [i for i, c in enumerate(conditions) if c.group == "grid" and c.reference == "knee"]
    at_nominal = [
        i
        for i in knee
        if conditions[i].mu_theta == nominal["mu_theta"]
        and conditions[i].spring_stiffness == nominal["spring_stiffness"]
    ]
    return (at_nominal or knee)[:1]


def run_policy(
    policy: Policy,
    conditions: Sequence[Condition],
    progress: Any = None,
    keep_traces: Sequence[int] = (),
) -> PolicyResult:
    """Metrics of ``policy`` on every condition (one row each) and the traces asked for.

    ``progress`` (a tqdm bar or ``None``) is advanced by one per control step of the batch.
    """
    from exo_env.vector import BowdenForceVectorEnv

    start = time.perf_counter()
    common = {k: v for k, v in dict(policy.env_kwargs).items() if k not in CONDITION_KEYS}
    venv = BowdenForceVectorEnv(
        env_id=policy.env_id, conditions=[c.env_kwargs() for c in conditions], **common
    )
    bind(policy, venv)
    n = venv.num_envs
    obs, _ = venv.reset(seed=[c.seed for c in conditions])
    params = [venv.params(i) for i in range(n)]
    forces, refs, commands = [], [], []
    done = np.zeros(n, dtype=bool)
    terminated_any = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)
    starts = np.ones(n, dtype=bool)
    steps = 0
    while not done.all():
        actions = policy.predict(obs, starts)
        starts[:] = False
        obs, _, terminated, truncated, infos = venv.step(actions)
        ended = terminated | truncated
        if ended.any():
            final = infos["final_info"]
            pick = {
                k: np.where(ended, final[k], infos[k]) for k in ("force", "force_ref", "command")
            }
        else:
            pick = infos
        # The vector env hands out fresh arrays each step: kept as they are.
        forces.append(pick["force"])
        refs.append(pick["force_ref"])
        commands.append(pick["command"])
        live = ~done
        length[live] += 1
        terminated_any |= live & terminated
        done |= ended
        starts |= ended
        steps += 1
        if progress is not None:
            progress.update(1)
    force = np.asarray(forces)
    ref = np.asarray(refs)
    command = np.asarray(commands)
    dt = float(venv.dt)
    rows = []
    traces = {}
    for i, c in enumerate(conditions):
        m = int(length[i])
        period = params[i]["gait_period"] if c.reference in GAIT_REFERENCES else None
        metrics = episode_metrics(ref[:m, i], force[:m, i], command[:m, i], dt, period)
        rows.append(
            {
                "policy": policy.label,
                "kind": policy.kind,
                "group": c.group,
                "reference": c.reference,
                "mu_theta": params[i]["mu_theta"],
                "spring_stiffness": params[i]["spring_stiffness"],
                "seed": c.seed,
                "ood": c.ood,
                "steps": m,
                "terminated": bool(terminated_any[i]),
                **metrics,
            }
        )
        if i in keep_traces:
            traces[i] = Trace(
                time=dt * np.arange(1, m + 1),
                ref=ref[:m, i].copy(),
                force=force[:m, i].copy(),
                command=command[:m, i].copy(),
            )
    return PolicyResult(rows, traces, time.perf_counter() - start, steps * n)


def nan_to_none(value: Any) -> Any:
    """``None`` for NaN floats (JSON has no NaN)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return value
