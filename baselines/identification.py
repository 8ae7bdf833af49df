"""How well the online estimates know the episode's plant: the load path's stiffness after one
gait cycle, the friction's dead band per newton (and the μΘ read from it) at the episode's end.

On the held-out randomised knee episodes (every parameter drawn from the training ranges,
seeds ``TEST_SEED + i``, as exo-bench's held-out set), under a controller, the environment's
``observe_stiffness`` and ``observe_friction`` estimates (docs/controllers.md) are compared
with the model's values for the episode's parameters:

- the loading-branch stiffness ``(e^{μΘ}/k_1 + 1/k_2)^{-1}``, at the end of the first gait cycle;
- the dead band per newton of reversal force ``2 sinh(μΘ)/k_1`` and ``μΘ`` itself, at the end
  of the episode (three gait cycles: the dead band is seen once per force peak).

    python -m baselines.identification [--episodes 128] [--preset dob_ffpd_adaptive_robust]
        [--rig nominal] [--out docs/identification.md]

``--rig`` fixes a named rig's parameters (:func:`exo_env.rig_params`) over the randomised
others, as exo-bench's ``--rig``; the model's values compared with stay the capstan law's.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import exo_env  # noqa: F401  (registers the environments)
from baselines import make_policy
from exo_env.seeds import TEST_SEED


def loading_stiffness(p: dict[str, float]) -> float:
    """The model's force per motor-end cable travel while the cable slides (N/m)."""
    k1 = 2.0 * p["cable_ea_over_l"]
    k2 = 1.0 / (1.0 / k1 + 1.0 / p["spring_stiffness"])
    return 1.0 / (math.exp(p["mu_theta"]) / k1 + 1.0 / k2)


def dead_band_width(p: dict[str, float]) -> float:
    """The model's dead band per newton of force at a reversal, ``2 sinh(μΘ)/k_1`` (m/N)."""
    return 2.0 * math.sinh(p["mu_theta"]) / (2.0 * p["cable_ea_over_l"])


@dataclass
class Errors:
    """Relative errors per episode."""

    stiffness: np.ndarray
    width: np.ndarray
    mu_theta: np.ndarray


def estimate_errors(preset: str, episodes: int, rig: str = "nominal") -> Errors:
    """Relative errors of the estimates, per episode (stiffness after the first gait cycle, the
    friction's at the episode's end), on the named rig ``rig`` (:func:`exo_env.rig_params`: its
    parameters fixed over the randomised others, as exo-bench's ``--rig``)."""
    stiffness, width, mu_theta = [], [], []
    for i in range(episodes):
        env = gym.make(
            "exo_env/BowdenForce-v0",
            observe_stiffness=True,
            observe_friction=True,
            randomize=True,
            params=exo_env.rig_params(rig),
        )
        names = env.unwrapped.observation_names
        scales = env.unwrapped.observation_scales
        read = {n: (names.index(n), scales[names.index(n)]) for n in names}
        obs, info = env.reset(seed=TEST_SEED + i)
        params = info["params"]
        policy = make_policy(preset, env)
        cycle = int(round(params["gait_period"] / env.unwrapped.dt))
        start, step, done = True, 0, False
        while not done:
            action, _ = policy.predict(obs, episode_start=start)
            start = False
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            step += 1
            if step == cycle:
                k, scale = read["stiffness_estimate"]
                stiffness.append(float(obs[k]) * scale / loading_stiffness(params) - 1.0)
        k, scale = read["hysteresis_width"]
        width.append(float(obs[k]) * scale / dead_band_width(params) - 1.0)
        k, scale = read["mu_theta_estimate"]
        mu_theta.append(float(obs[k]) * scale / params["mu_theta"] - 1.0)
    return Errors(np.asarray(stiffness), np.asarray(width), np.asarray(mu_theta))


def _row(label: str, errors: np.ndarray) -> str:
    e = np.abs(errors)
    return (
        f"| {label} | {100 * np.mean(e < 0.1):.1f} % | {100 * np.mean(e < 0.25):.1f} % | "
        f"{100 * np.median(e):.1f} % | {100 * np.percentile(e, 95):.1f} % | "
        f"{100 * e.max():.1f} % | {100 * np.mean(errors):+.1f} % |"
    )


def report(preset: str, errors: Errors, rig: str = "nominal") -> str:
    where = "" if rig == "nominal" else f" on the `{rig}` rig's parameters"
    return "\n".join(
        [
            "# Online identification on the held-out episodes",
            "",
            "Produced by `python -m baselines.identification`: the estimates of",
            "`observe_stiffness` and `observe_friction` (the estimators of",
            "`rust/exo_core/src/control/estimator.rs` and `hysteresis.rs`, docs/controllers.md)",
            f"on {len(errors.stiffness)} held-out randomised knee episodes{where} under "
            f"`{preset}`,",
            "against the model's values for each episode's parameters: the loading-branch",
            "stiffness `(e^{μΘ}/k_1 + 1/k_2)^{-1}` at the end of the first gait cycle; the",
            "friction's dead band per newton of reversal force `2 sinh(μΘ)/k_1`, and `μΘ` read",
            "from it with the nominal `k_1`, at the end of the episode (three gait cycles).",
            "",
            "| estimate | within 10 % | within 25 % | median \\|error\\| "
            "| 95th percentile \\|error\\| | largest \\|error\\| | mean signed error |",
            "|---|---|---|---|---|---|---|",
            _row("stiffness, after one gait cycle", errors.stiffness),
            _row("dead band per newton, after three", errors.width),
            _row("μΘ with the nominal k_1, after three", errors.mu_theta),
            "",
            "The dead band is what the encoder and the force sensor can tell about the friction;",
            "μΘ alone is not identifiable from them: the quasi-static loops they see are fixed by",
            "the dead band `2 sinh(μΘ)/k_1` and the loading stiffness, and a stiffer cable with",
            "more friction gives the same two. Read with the nominal `k_1`, μΘ inherits the",
            "spread of the cable's stiffness (EA/L is drawn log-uniformly over a factor of 5).",
            "",
        ]
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=128)
    parser.add_argument("--preset", default="dob_ffpd_adaptive_robust")
    parser.add_argument("--rig", default="nominal", choices=exo_env.rig_names())
    parser.add_argument("--out", type=Path, default=Path("docs/identification.md"))
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    text = report(args.preset, estimate_errors(args.preset, args.episodes, args.rig), args.rig)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
