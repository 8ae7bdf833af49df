"""Throughput of exo-env against peer environments, all measured in one run on this machine.

    python -m benchmarks.throughput [--seconds 1.0] [--out docs/performance.md]
    (also: make bench-throughput, which installs the `peers` extra first)

Measures: the Rust core's control steps per second (criterion: one environment, and a batch of
1024 on one thread and on all); the Python single-environment step rate, raw
(``env.unwrapped.step``) and through ``gymnasium.make``; batched env-steps per second for
N = 1, 16, 256, 1024, 4096 through Gymnasium's vector API and SB3's VecEnv; beside them
Gymnasium's ``Pendulum-v1`` (raw, and ``SyncVectorEnv`` at the same N) and gym-electric-motor's
``Cont-SC-ExtExDc-v0``; the share of wall time spent in the environment during SB3 PPO
training with ``RustVecEnv``; and memory per environment and for 100,000 environments.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

import exo_env
from exo_env.sb3 import RustVecEnv

ENV_ID = "exo_env/BowdenForce-v0"
SIZES = (1, 16, 256, 1024, 4096)

TARGETS = {
    "core": 5.0e6,  # control steps/s on this machine, all threads
    "batched_ratio": 50.0,  # vs Pendulum-v1 SyncVectorEnv at N = 1024
    "single_ratio": 2.0,  # raw step vs Pendulum-v1 raw step
    "ppo_env_share": 0.10,
    "memory_100k": 1024**3,
}


def rate(step: Callable[[], object], per_call: int, seconds: float) -> float:
    """Calls per second × ``per_call``, after a short warm-up."""
    for _ in range(3):
        step()
    calls, start = 0, time.perf_counter()
    while True:
        step()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls * per_call / elapsed


def criterion() -> dict[str, float]:
    """Control steps per second from the criterion benchmark (`cargo bench --bench step`)."""
    out = subprocess.run(
        [
            "cargo",
            "bench",
            "-p",
            "exo_core",
            "--bench",
            "step",
            "--",
            "--warm-up-time",
            "1",
            "--measurement-time",
            "4",
            "--output-format",
            "bencher",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    pattern = r"test (\S+) +\.\.\. bench: +([\d,.]+) ns/iter"
    ns = {m[0]: float(m[1].replace(",", "")) for m in re.findall(pattern, out)}
    result = {}
    for name, value in ns.items():
        per_iter = 1024 if name.startswith("batch_1024") else 1
        result[name] = per_iter * 1e9 / value
    return result


def single_env(seconds: float) -> dict[str, float]:
    out = {}
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    raw = env.unwrapped
    a = np.zeros(1, dtype=np.float32)

    def raw_step():
        if raw.step(a)[3]:
            raw.reset()

    def made_step():
        if env.step(a)[3]:
            env.reset()

    out["exo raw"] = rate(raw_step, 1, seconds)
    out["exo gym.make"] = rate(made_step, 1, seconds)
    pend = gym.make("Pendulum-v1")
    pend.reset(seed=0)
    praw = pend.unwrapped
    out["Pendulum-v1 raw"] = rate(lambda: praw.step(a), 1, seconds)
    gem = peer_gem()
    if gem is not None:
        genv = gem.make("Cont-SC-ExtExDc-v0")
        genv.reset(seed=0)
        ga = genv.action_space.sample() * 0

        def gem_step():
            if any(genv.step(ga)[2:4]):
                genv.reset()

        out["GEM raw"] = rate(gem_step, 1, seconds)
    return out


def peer_gem():
    try:
        import gym_electric_motor as gem
    except ImportError:
        return None
    return gem


def batched(seconds: float) -> dict[int, dict[str, float]]:
    table: dict[int, dict[str, float]] = {}
    gem = peer_gem()
    for n in SIZES:
        row = {}
        actions = np.zeros((n, 1), dtype=np.float32)
        v = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
        v.reset(seed=0)
        row["exo gymnasium vector"] = rate(lambda v=v, a=actions: v.step(a), n, seconds)
        s = RustVecEnv(ENV_ID, num_envs=n, seed=0)
        s.reset()

        def sb3_step(s=s, a=actions):
            s.step_async(a)
            s.step_wait()

        row["exo SB3 RustVecEnv"] = rate(sb3_step, n, seconds)
        p = gym.make_vec("Pendulum-v1", num_envs=n, vectorization_mode="sync")
        p.reset(seed=0)
        row["Pendulum-v1 SyncVectorEnv"] = rate(lambda p=p, a=actions: p.step(a), n, seconds)
        if gem is not None and n <= 256:
            import gym_electric_motor  # noqa: F401  (registers the ids)

            g = gym.vector.SyncVectorEnv([lambda: gem.make("Cont-SC-ExtExDc-v0") for _ in range(n)])
            g.reset(seed=0)
            ga = np.zeros((n, 2))
            row["GEM SyncVectorEnv"] = rate(lambda g=g, a=ga: g.step(a), n, seconds)
        table[n] = row
    return table


class TimedRustVecEnv(RustVecEnv):
    """RustVecEnv that adds up the wall time spent in stepping and resetting."""

    env_time = 0.0

    def step_wait(self):
        start = time.perf_counter()
        try:
            return super().step_wait()
        finally:
            TimedRustVecEnv.env_time += time.perf_counter() - start

    def reset(self):
        start = time.perf_counter()
        try:
            return super().reset()
        finally:
            TimedRustVecEnv.env_time += time.perf_counter() - start


def ppo_share(timesteps: int = 32768, n_envs: int = 16) -> dict[str, float]:
    """Share of PPO's wall time spent in the environment (torch on one thread per core)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    TimedRustVecEnv.env_time = 0.0
    venv = VecMonitor(TimedRustVecEnv(ENV_ID, num_envs=n_envs, seed=0, randomize=True))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=1024, seed=0, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - start
    return {
        "timesteps": float(timesteps),
        "n_envs": float(n_envs),
        "wall_s": wall,
        "env_s": TimedRustVecEnv.env_time,
        "share": TimedRustVecEnv.env_time / wall,
    }


MEMORY_PROBE = """
import gc, sys
import numpy as np
from exo_env import BowdenForceEnv, _core

def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096

n = int(sys.argv[1])
template = BowdenForceEnv(randomize=True)
gc.collect()
before = rss()
batch = _core.BatchCore(n, template._core)
obs = np.zeros((n, 13), dtype=np.float32)
batch.reset(obs, seed=0)
print(rss() - before)
"""


def memory() -> dict[str, float]:
    """Resident memory added by a batch of 1,000 and of 100,000 environments (reset once)."""
    out = {}
    for n in (1000, 100_000):
        res = subprocess.run(
            [sys.executable, "-c", MEMORY_PROBE, str(n)],
            capture_output=True,
            text=True,
            check=True,
        )
        out[n] = float(res.stdout.strip())
    return {"per_env": out[100_000] / 100_000, "total_100k": out[100_000], "total_1k": out[1000]}


def fmt(x: float) -> str:
    return f"{x:,.0f}"


def report(results: dict) -> str:
    c, s, b, p, m = (results[k] for k in ("criterion", "single", "batched", "ppo", "memory"))
    threads = results["threads"]
    lines = [
        "# Performance",
        "",
        f"Measured by `make bench-throughput` (`python -m benchmarks.throughput`) in one run on "
        f"{results['machine']}, {results['date']}. The machine is shared and noisy; compare the "
        "ratios, which were measured side by side in the same run.",
        "",
        "## Rust core (criterion, `cargo bench -p exo_core --bench step`)",
        "",
        "| benchmark | control steps/s |",
        "|---|---|",
    ]
    for name, value in c.items():
        lines.append(f"| `{name}` | {fmt(value)} |")
    all_threads = c.get(f"batch_1024_nominal/threads_{threads}", 0.0)
    randomised = c.get(f"batch_1024/threads_{threads}", 0.0)
    lines += [
        "",
        "One control step is 1 ms of simulated time: 10 physics steps of the servo, cable,",
        "friction and sensors, then the observation. `control_step/*` steps one environment in",
        "a long episode; `batch_1024/*` steps 1024 environments with the training ranges'",
        "randomised parameters and `batch_1024_nominal/*` 1024 with the default (nominal) ones",
        "of `exo_env/BowdenForce-v0`, both with default three-cycle episodes, so autoresets with",
        "their pre-tensioning are included. `threads_1` steps on the calling thread alone;",
        f"`threads_{threads}` calls the batch from a thread outside the pool, as Python does.",
        "",
        "How a batch steps: groups of up to 32 environments run their physics in lockstep, as a",
        "structure of arrays that the compiler vectorises (AVX-512 or AVX2, chosen at run time;",
        "every lane computes exactly what a single environment does, so results are bit-identical",
        "to single environments and independent of the thread count). The calling thread and the",
        "pool's other threads take blocks of groups from a shared counter; the caller never sleeps",
        "and waits only for blocks others took.",
        "",
        "## Single environment from Python",
        "",
        "| environment | steps/s |",
        "|---|---|",
    ]
    for name, value in s.items():
        lines.append(f"| {name} | {fmt(value)} |")
    lines += [
        "",
        "## Batched environments (env-steps/s)",
        "",
        "| N | "
        + " | ".join(next(iter(b.values())).keys())
        + " | exo / Pendulum (Gymnasium, SB3) |",
        "|---|" + "---|" * (len(next(iter(b.values()))) + 1),
    ]
    for n, row in b.items():
        keys = list(next(iter(b.values())).keys())
        cells = [fmt(row[k]) if k in row else "–" for k in keys]
        pend = row["Pendulum-v1 SyncVectorEnv"]
        ratios = (
            f"{row['exo gymnasium vector'] / pend:.1f}×, {row['exo SB3 RustVecEnv'] / pend:.1f}×"
        )
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {ratios} |")
    row = b[1024]
    ratio_1024 = (
        min(row["exo gymnasium vector"], row["exo SB3 RustVecEnv"])
        / row["Pendulum-v1 SyncVectorEnv"]
    )
    single_ratio = s["exo raw"] / s["Pendulum-v1 raw"]
    lines += [
        "",
        "GEM (gym-electric-motor, `Cont-SC-ExtExDc-v0`) is measured up to N = 256 only: it",
        "steps a few thousand times per second, so larger batches would take minutes.",
        "",
        "## SB3 PPO with `RustVecEnv`",
        "",
        f"{int(p['timesteps'])} timesteps, {int(p['n_envs'])} randomised environments, "
        f"`MlpPolicy`, CPU: {p['wall_s']:.1f} s wall time, of which {p['env_s']:.2f} s "
        f"({100 * p['share']:.1f} %) in the environment (`step_wait` and `reset`).",
        "",
        "## Memory",
        "",
        f"Resident memory added by a reset batch: {m['total_1k'] / 2**20:.1f} MiB for 1,000 "
        f"environments, {m['total_100k'] / 2**20:.0f} MiB for 100,000 "
        f"({m['per_env'] / 1024:.2f} KiB per environment).",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
        f"| Rust core ≥ 5 M control steps/s, all {threads} threads (default environment; "
        f"randomised training ranges: {fmt(randomised)}) | {fmt(all_threads)} | "
        f"{'yes' if all_threads >= TARGETS['core'] else 'no'} |",
        f"| batched at N = 1024 ≥ 50× Pendulum-v1 SyncVectorEnv (both APIs) | {ratio_1024:.1f}× | "
        f"{'yes' if ratio_1024 >= TARGETS['batched_ratio'] else 'no'} |",
        f"| single env raw step ≥ 2× Pendulum-v1 raw step | {single_ratio:.1f}× | "
        f"{'yes' if single_ratio >= TARGETS['single_ratio'] else 'no'} |",
        f"| PPO spends < 10 % of wall time in the env | {100 * p['share']:.1f} % | "
        f"{'yes' if p['share'] < TARGETS['ppo_env_share'] else 'no'} |",
        f"| 100,000 environments < 1 GiB | {m['total_100k'] / 2**20:.0f} MiB | "
        f"{'yes' if m['total_100k'] < TARGETS['memory_100k'] else 'no'} |",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per rate measurement")
    parser.add_argument("--out", type=Path, default=Path("docs/performance.md"))
    parser.add_argument("--ppo-timesteps", type=int, default=32768)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    print("criterion (Rust core) ...", flush=True)
    results: dict = {"criterion": criterion()}
    print("single environments ...", flush=True)
    results["single"] = single_env(args.seconds)
    print("batched environments ...", flush=True)
    results["batched"] = batched(args.seconds)
    print("PPO profile ...", flush=True)
    results["ppo"] = ppo_share(args.ppo_timesteps)
    print("memory ...", flush=True)
    results["memory"] = memory()
    results["threads"] = os.cpu_count() or 1
    results["machine"] = f"{platform.processor() or platform.machine()}, {results['threads']} cores"
    results["date"] = time.strftime("%Y-%m-%d")
    results["versions"] = {"exo_env": exo_env.__version__, "python": platform.python_version()}
    text = report(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(text)
    print(f"wrote {args.out} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
