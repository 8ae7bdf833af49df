"""A shipped agent through torch and through its Rust export, side by side.

    python -m benchmarks.learned [--agent residual_ppo_adaptive] [--seconds 2] [--rows]

Actions per second of SB3's deterministic ``predict`` (torch, one thread) and of
``exo_env.learned.ExportedPolicy.predict`` (Rust) at batch sizes 1, 64 and 608 (the benchmark's
batch of one policy's conditions), on observations of real episodes, and the largest action
difference between the two; one run on this machine, so the ratio is what to read.

With ``--rows``, also the wall time of each shipped agent's rows of ``make bench`` (its 608
conditions of the default grid, as ``exo_bench.harness.run_policy`` runs them): through torch
(``pretrained:NAME``, one ``predict`` per step, torch on its default threads), through the
export (``rust:DIR``, the whole loop in Rust), and the floor both share, the same environments
stepped in the same Rust loop by an actor that computes nothing (one zero layer), with the RMSE
differences of the two paths.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def rate(predict, obs: np.ndarray, seconds: float) -> float:
    predict(obs)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        predict(obs)
        calls += 1
    return calls * len(obs) / (time.perf_counter() - start)


class _ZeroActor:
    """An actor of one zero layer: the environments' own cost in the Rust loop."""

    def __init__(self, inputs: int) -> None:
        from exo_env import _core

        layer = (np.zeros((1, inputs), np.float32), np.zeros(1, np.float32), "identity")
        self._mlp = _core.MlpPolicy([layer])

    def core_policy(self, n: int):
        return self._mlp

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 1), np.float32), state


def bench_rows(agents=("residual_ppo_adaptive", "residual_ppo", "pure_ppo")) -> list[dict]:
    """Wall time of each agent's rows of the default benchmark through torch, through Rust, and
    of the environments alone (seconds, one run each, in this order)."""
    from dataclasses import replace

    from exo_bench import load_policy
    from exo_bench.grid import Grid
    from exo_bench.harness import run_policy

    conditions = Grid().conditions()
    out = []
    for name in agents:
        torch_policy = load_policy(f"pretrained:{name}")
        rust_policy = load_policy(f"rust:agents/pretrained/{name}/export")
        floor_policy = replace(
            rust_policy, predictor=_ZeroActor(rust_policy.predictor.observation_space.shape[0])
        )
        torch_run = run_policy(torch_policy, conditions)
        rust_run = run_policy(rust_policy, conditions)
        floor_run = run_policy(floor_policy, conditions)
        rel = np.array(
            [
                abs(a["rmse"] - b["rmse"]) / a["rmse"]
                for a, b in zip(torch_run.rows, rust_run.rows, strict=True)
            ]
        )
        row = {
            "agent": name,
            "conditions": len(conditions),
            "torch_s": torch_run.wall_s,
            "rust_s": rust_run.wall_s,
            "environments_s": floor_run.wall_s,
            "ratio": torch_run.wall_s / rust_run.wall_s,
            "bound": torch_run.wall_s / floor_run.wall_s,
            "rmse_rel_diff_median": float(np.median(rel)),
            "rmse_rel_diff_max": float(rel.max()),
            "mean_rmse_torch": float(np.mean([r["rmse"] for r in torch_run.rows])),
            "mean_rmse_rust": float(np.mean([r["rmse"] for r in rust_run.rows])),
        }
        out.append(row)
        print(
            f"{name:22s} rows: torch {row['torch_s']:5.2f} s  rust {row['rust_s']:5.2f} s  "
            f"×{row['ratio']:4.1f}  (environments alone {row['environments_s']:5.2f} s: "
            f"at most ×{row['bound']:4.1f})  RMSE rel. diff median "
            f"{row['rmse_rel_diff_median']:.1e}"
            f" max {row['rmse_rel_diff_max']:.1e}; mean RMSE {row['mean_rmse_torch']:.4f} / "
            f"{row['mean_rmse_rust']:.4f} N"
        )
    return out


def main(argv: list[str] | None = None) -> None:
    import torch

    from agents import export
    from exo_bench import load_policy
    from exo_env.learned import ExportedPolicy
    from exo_env.vector import BowdenForceVectorEnv

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--agent", default="residual_ppo_adaptive")
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--out", type=Path, default=Path("results/learned"))
    p.add_argument("--rows", action="store_true", help="also time the agents' make bench rows")
    args = p.parse_args(argv)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    policy = load_policy(f"pretrained:{args.agent}")
    with tempfile.TemporaryDirectory() as folder:
        export.export(args.agent, Path(folder))
        rust = ExportedPolicy(folder)
    envs = BowdenForceVectorEnv(
        608, env_id=policy.env_id, **{**policy.env_kwargs, "randomize": True}
    )
    obs, _ = envs.reset(seed=3)
    for _ in range(200):
        obs = envs.step(policy.predict(obs, np.zeros(608, bool)))[0]
    rows = []
    for n in (1, 64, 608):
        batch = np.ascontiguousarray(obs[:n])
        t = rate(lambda o: policy.predictor.predict(o, deterministic=True), batch, args.seconds)
        r = rate(rust.predict, batch, args.seconds)
        diff = float(
            np.max(
                np.abs(
                    rust.predict(batch)[0] - policy.predictor.predict(batch, deterministic=True)[0]
                )
            )
        )
        rows.append(
            {"batch": n, "torch_per_s": t, "rust_per_s": r, "ratio": r / t, "max_abs_diff": diff}
        )
        print(
            f"batch {n:4d}: torch {t:12,.0f}/s  rust {r:12,.0f}/s  "
            f"×{r / t:6.1f}  max |Δa| {diff:.1e}"
        )
    out = {"agent": args.agent, "rows": rows}
    if args.rows:
        torch.set_num_threads(threads)  # as make bench runs it
        out["bench_rows"] = bench_rows()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "learned.json").write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
