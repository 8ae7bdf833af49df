"""The paper's friction experiment (section 4.2, Figures 8-9) in simulation.

Slow P-controlled loading of the default rig: the share of the motor-side tension lost to the
sheath friction, and the hysteresis loop of distal versus motor-side tension.

    python -m benchmarks.friction [--kp 0.2] [--out results/friction]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from baselines.reproduce import FRICTION_KP, figure_friction, friction_loss, friction_trace


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kp", type=float, default=FRICTION_KP, help="P gain (rad/s per N)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/friction"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    trace = friction_trace(args.kp, args.seed)
    loss = friction_loss(trace)
    args.out.mkdir(parents=True, exist_ok=True)
    figure = args.out / "friction_hysteresis.png"
    figure_friction(trace, figure)
    (args.out / "friction.json").write_text(json.dumps(loss, indent=2) + "\n")
    print("Friction experiment (paper 4.2): slow P-controlled loading of the default rig")
    print(f"  peak motor-side tension  {loss['peak_tension_motor']:7.1f} N")
    print(f"  distal tension there     {loss['peak_tension_distal']:7.1f} N")
    print(f"  share lost to friction   {100 * loss['loss_at_peak']:7.1f} %   (paper: 43 %)")
    print(f"  plot: {figure}")
    print(f"  wall time {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    main()
