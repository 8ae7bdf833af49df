"""Where the benchmark's batches run: in this process, or spread over Ray workers.

The work is cut the same way for both: every policy's conditions in chunks of ``chunk``
conditions (all of them by default), each chunk one batched Rust environment. A chunk's
results do not depend on where it runs, so both backends give the same CSV.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from exo_bench.harness import BenchError, Condition, Policy, PolicyResult, Trace, run_policy
from exo_bench.policies import load_policy

BACKENDS = ("local", "ray")


def chunks(n: int, size: int | None) -> list[tuple[int, int]]:
    """``[start, stop)`` of each chunk of ``n`` conditions."""
    size = n if size is None else size
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def _local_keep(keep: Sequence[int], a: int, b: int) -> list[int]:
    return [k - a for k in keep if a <= k < b]


def _run_chunk(
    spec: str, conditions: Sequence[Condition], keep: Sequence[int], threads: int = 1
) -> PolicyResult:
    """One chunk in a Ray worker: the policy is loaded there from its spec."""
    import torch

    torch.set_num_threads(threads)
    return run_policy(load_policy(spec), conditions, keep_traces=keep)


def evaluate(
    specs: Sequence[str],
    policies: Sequence[Policy],
    conditions: Sequence[Condition],
    keep: Sequence[int],
    backend: str = "local",
    chunk: int | None = None,
    address: str | None = None,
    bar: Any = None,
    horizon: int = 0,
) -> tuple[list[dict[str, Any]], dict[str, dict[int, Trace]], dict[str, float]]:
    """Rows (policy by policy, conditions in order), traces of ``keep`` and wall time per
    policy (summed over its chunks)."""
    if backend not in BACKENDS:
        raise BenchError(f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    if chunk is not None and chunk < 1:
        raise BenchError(f"chunk must be at least 1 condition, got {chunk}")
    parts = chunks(len(conditions), chunk)
    results: dict[tuple[int, int], PolicyResult] = {}
    if backend == "local":
        for i, policy in enumerate(policies):
            if bar is not None:
                bar.set_postfix_str(policy.label)
            for j, (a, b) in enumerate(parts):
                results[i, j] = run_policy(
                    policy, conditions[a:b], progress=bar, keep_traces=_local_keep(keep, a, b)
                )
    else:
        results = _ray(specs, conditions, keep, parts, address, bar, horizon)
    rows: list[dict[str, Any]] = []
    traces: dict[str, dict[int, Trace]] = {}
    timing: dict[str, float] = {}
    for i, policy in enumerate(policies):
        traces[policy.label] = {}
        timing[policy.label] = 0.0
        for j, (a, _) in enumerate(parts):
            r = results[i, j]
            rows.extend(r.rows)
            timing[policy.label] += r.wall_s
            traces[policy.label].update({a + k: t for k, t in r.traces.items()})
        timing[policy.label] = round(timing[policy.label], 2)
    return rows, traces, timing


def _ray(specs, conditions, keep, parts, address, bar, horizon):
    try:
        import ray
    except ImportError:
        raise BenchError(
            "--backend ray needs Ray: install the `sweep` extra (pip install 'exo-env[sweep]')"
        ) from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(_run_chunk)
        pending = {}
        for i, spec in enumerate(specs):
            for j, (a, b) in enumerate(parts):
                ref = task.remote(spec, list(conditions[a:b]), _local_keep(keep, a, b))
                pending[ref] = (i, j)
        results = {}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                results[pending.pop(ref)] = ray.get(ref)
                if bar is not None:
                    bar.update(horizon)
        return results
    finally:
        if started:
            ray.shutdown()
