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

import numpy as np

from exo_env import BowdenForceEnv

#: Two slow load-unload cycles of 4 s from the 5 N pre-tension to 80 N.
LOADING = {"name": "gait", "period": 4.0, "peaks": [[2.0, 0.3, 75.0]]}


def run(kp: float = 0.2, seed: int = 0) -> dict[str, np.ndarray]:
    """One P-controlled episode of two loading cycles on the nominal rig."""
    env = BowdenForceEnv(reference=LOADING, episode_seconds=8.0)
    return env.rollout("p", seed=seed, kp=kp)


def friction_loss(trace: dict[str, np.ndarray]) -> dict[str, float]:
    """Share of motor-side tension lost, at the peak of loading and by regression on loading.

    The regression fits distal on motor-side tension over the loading phases (motor-side tension
    rising and above 20 N), where the cable slides and the capstan law holds.
    """
    tp = np.asarray(trace["tension_motor"])
    td = np.asarray(trace["force"])
    peak = int(np.argmax(tp))
    rising = np.gradient(tp) > 0
    mask = rising & (tp > 20.0)
    slope = float(np.polyfit(tp[mask], td[mask], 1)[0])
    return {
        "peak_tension_motor": float(tp[peak]),
        "peak_tension_distal": float(td[peak]),
        "loss_at_peak": float(1.0 - td[peak] / tp[peak]),
        "loss_by_regression": float(1.0 - slope),
    }


def plot(trace: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trace["time"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(t, trace["force_ref"], "k--", lw=1, label="command $F_d$")
    a.plot(t, trace["tension_motor"], "C0", label="motor side $F_i$")
    a.plot(t, trace["force"], "C3", label="distal $F$")
    a.set(xlabel="time (s)", ylabel="force (N)", title="P control (cf. paper Fig. 8)")
    a.legend()
    a.grid(alpha=0.3)
    b.plot(trace["tension_motor"], trace["force"], "C3")
    top = max(np.max(trace["tension_motor"]), 1.0)
    b.plot([0, top], [0, top], "k:", lw=0.8, label="no friction")
    b.set(
        xlabel="motor-side tension $F_i$ (N)",
        ylabel="distal tension $F$ (N)",
        title="hysteresis (cf. paper Fig. 9)",
    )
    b.legend()
    b.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kp", type=float, default=0.2, help="P gain (rad/s per N)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/friction"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    trace = run(args.kp, args.seed)
    loss = friction_loss(trace)
    figure = args.out / "friction_hysteresis.png"
    plot(trace, figure)
    (args.out / "friction.json").write_text(json.dumps(loss, indent=2) + "\n")
    print("Friction experiment (paper 4.2): slow P-controlled loading of the default rig")
    print(f"  peak motor-side tension  {loss['peak_tension_motor']:7.1f} N")
    print(f"  distal tension there     {loss['peak_tension_distal']:7.1f} N")
    print(f"  share lost to friction   {100 * loss['loss_at_peak']:7.1f} %   (paper: 43 %)")
    print(f"  by regression on loading {100 * loss['loss_by_regression']:7.1f} %")
    print(f"  plot: {figure}")
    print(f"  wall time {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    main()
