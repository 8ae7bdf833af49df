"""Stress run: randomised episodes over the whole validated parameter space and one very long
episode, every step checked (finite state, non-negative tensions, friction never injecting
energy; a panic counts as a failure).

    python -m benchmarks.stress                       # 100,000 episodes + one 10^7-step episode
    python -m benchmarks.stress --episodes 2000 --long-steps 100000   # the reduced CI run

Episodes draw every physical parameter over its whole validated range, a physics rate of 1, 10
or 37 substeps, pre-tension or a slack start, and a policy: random actions, bang-bang at the
limits, or pull / long slack / rest phases. The long episode runs the nominal rig without reset
under a random command that keeps the cable loaded, then holds the command at zero and reports
how far the force drifts. Writes ``results/stress/stress.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from exo_env import _core

#: Seeds of the stress episodes (disjoint from training, validation, test and grid seeds).
STRESS_SEED = 4_000_000_000


def run(episodes: int, long_steps: int, episode_seconds: float, chunk: int, progress: bool):
    from tqdm.auto import tqdm

    totals: dict[str, Any] = {"episodes": 0, "steps": 0, "failures": 0, "examples": []}
    totals.update(random=0, bang_bang=0, slack_phases=0, max_force=0.0)
    totals["min_energy_margin"] = float("inf")
    start = time.perf_counter()
    with tqdm(total=episodes, desc="stress episodes", unit="ep", disable=not progress) as bar:
        for first in range(0, episodes, chunk):
            n = min(chunk, episodes - first)
            r = _core.stress_episodes(STRESS_SEED + first, n, episode_seconds)
            for key in ("episodes", "steps", "failures", "random", "bang_bang", "slack_phases"):
                totals[key] += r[key]
            totals["examples"] += r["examples"][: 20 - len(totals["examples"])]
            totals["max_force"] = max(totals["max_force"], r["max_force"])
            totals["min_energy_margin"] = min(totals["min_energy_margin"], r["min_energy_margin"])
            bar.update(n)
            bar.set_postfix(failures=totals["failures"])
    totals["wall_s"] = round(time.perf_counter() - start, 2)
    start = time.perf_counter()
    long = _core.stress_long(long_steps, min(100_000, long_steps // 2), 0)
    long["wall_s"] = round(time.perf_counter() - start, 2)
    return totals, long


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=100_000)
    p.add_argument("--episode-seconds", type=float, default=1.5)
    p.add_argument("--long-steps", type=int, default=10_000_000)
    p.add_argument(
        "--chunk",
        type=int,
        default=200,
        help="episodes per call into the core (Ctrl-C lands between calls, each about 0.2 s)",
    )
    p.add_argument("--out", type=Path, default=Path("results/stress"))
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.long_steps < 2 or args.chunk < 1:
        p.error("--episodes and --chunk must be at least 1, --long-steps at least 2")
    episodes, long = run(
        args.episodes, args.long_steps, args.episode_seconds, args.chunk, not args.no_progress
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "stress.json").write_text(
        json.dumps({"episodes": episodes, "long": long}, indent=2) + "\n"
    )
    failures = episodes["failures"] + (long["failure"] is not None)
    print(
        f"{episodes['episodes']:,} episodes, {episodes['steps']:,} control steps "
        f"({episodes['random']:,} random, {episodes['bang_bang']:,} bang-bang, "
        f"{episodes['slack_phases']:,} slack-phase policies) in {episodes['wall_s']:.1f} s: "
        f"{episodes['failures']} failures; largest force {episodes['max_force']:.0f} N; "
        f"smallest energy margin {episodes['min_energy_margin']:.3g} (≥ 0 passes)"
    )
    print(
        f"long episode: {long['steps']:,} control steps without reset in {long['wall_s']:.1f} s, "
        f"failure: {long['failure']}; force held at zero command for {long['hold_steps']:,} "
        f"steps drifted {long['held_drift']:.3g} N from {long['held_force']:.2f} N"
    )
    for f in episodes["examples"]:
        print(f"  failure: seed {f['seed']} step {f['step']}: {f['message']}")
    print(f"written {args.out / 'stress.json'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
