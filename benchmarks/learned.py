"""Forward pass of a shipped agent through torch and through its Rust export, side by side.

    python -m benchmarks.learned [--agent residual_ppo_adaptive] [--seconds 2]

Actions per second of SB3's deterministic ``predict`` (torch, one thread) and of
``exo_env.learned.ExportedPolicy.predict`` (Rust) at batch sizes 1, 64 and 608 (the benchmark's
batch of one policy's conditions), on observations of real episodes, and the largest action
difference between the two; one run on this machine, so the ratio is what to read.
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
    args = p.parse_args(argv)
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
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "learned.json").write_text(
        json.dumps({"agent": args.agent, "rows": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
