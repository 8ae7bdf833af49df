"""exo-bench: the learning-versus-classical force-tracking and robustness benchmark.

    from exo_bench import Grid, run_benchmark
    run_benchmark(["baseline:dob_ffpd", "pretrained:residual_ppo"], Grid(seeds=2), Path("out"))

The harness (:mod:`exo_bench.harness`) runs anything satisfying the policy protocol
(:class:`exo_bench.policies.Policy`); :func:`exo_bench.policies.load_policy` turns the command
line's specs into policies.
"""

from exo_bench.cli import DEFAULT_POLICIES, run_benchmark
from exo_bench.grid import Condition, Grid
from exo_bench.policies import BenchError, Policy, load_policy

__all__ = [
    "DEFAULT_POLICIES",
    "BenchError",
    "Condition",
    "Grid",
    "Policy",
    "load_policy",
    "run_benchmark",
]
