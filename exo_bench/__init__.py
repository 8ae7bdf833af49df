"""exo-bench: the learning-versus-classical force-tracking and robustness benchmark.

    from exo_bench import Grid, run_benchmark
    run_benchmark(["baseline:dob_ffpd", "pretrained:residual_ppo"], Grid(seeds=2), Path("out"))

Layers, lowest first (each imports only those below it):

- the evaluation layer, shared with ``agents`` and ``baselines``: :mod:`exo_bench.metrics`
  (every metric and interval, numpy only) and :mod:`exo_bench.harness` (conditions, the policy
  protocol :class:`~exo_bench.harness.Policy`, the batched episode loop); they import nothing
  from ``agents`` nor from the modules below;
- the benchmark: :mod:`exo_bench.grid` (the scenario grid), :mod:`exo_bench.policies` (the
  command line's specs; trained models through :mod:`agents.models`),
  :mod:`exo_bench.backends` (local or Ray), :mod:`exo_bench.report` and :mod:`exo_bench.cli`.

The names below are imported on first use, so that importing the evaluation layer does not
import the benchmark.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from exo_bench.cli import DEFAULT_POLICIES, run_benchmark
    from exo_bench.grid import Grid
    from exo_bench.harness import BenchError, Condition, Policy
    from exo_bench.policies import load_policy

_HOMES = {
    "DEFAULT_POLICIES": "exo_bench.cli",
    "run_benchmark": "exo_bench.cli",
    "Grid": "exo_bench.grid",
    "BenchError": "exo_bench.harness",
    "Condition": "exo_bench.harness",
    "Policy": "exo_bench.harness",
    "load_policy": "exo_bench.policies",
}

__all__ = [
    "DEFAULT_POLICIES",
    "BenchError",
    "Condition",
    "Grid",
    "Policy",
    "load_policy",
    "run_benchmark",
]


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'exo_bench' has no attribute {name!r}")
