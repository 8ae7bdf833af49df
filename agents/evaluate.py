"""Evaluates a saved SB3 model (or a classical preset) on held-out or nominal conditions.

    python -m agents.evaluate runs/ppo_BowdenForceResidual-v0_s0/model.zip --episodes 32
    python -m agents.evaluate baseline:dob_ffpd --env exo_env/BowdenForce-v0 --episodes 32

Every condition is one episode of a batched environment seeded from 2·10⁹ (never used in
training nor in the training's model selection), so two policies evaluated with the same
``--episodes`` see the same parameters and the same sensor noise (a paired comparison).
Reports force RMSE, max |error| and safety terminations, mean with a 95 % confidence interval
over episodes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.train import TEST_SEED


def load_policy(spec: str, env_id: str | None) -> tuple[Any, str, dict[str, Any]]:
    """(policy with ``predict``, env id, env kwargs) for ``baseline:NAME`` or a model path."""
    if spec.startswith("baseline:"):
        from baselines import make_policy

        env_id = env_id or "exo_env/BowdenForce-v0"
        return make_policy(spec.split(":", 1)[1]), env_id, {"randomize": True}
    from exo_bench.policies import BenchError
    from exo_bench.policies import load_policy as load_bench_policy

    try:
        policy = load_bench_policy(f"sb3:{spec}")
    except BenchError as err:
        raise SystemExit(f"error: {err}") from None
    if env_id is not None and env_id != policy.env_id:
        raise SystemExit(f"error: the model was trained on {policy.env_id!r}, not on {env_id!r}")
    return policy.predictor, policy.env_id, dict(policy.env_kwargs)


def evaluate(
    policy: Any, env_id: str, env_kwargs: dict[str, Any], episodes: int, nominal: bool
) -> dict[str, Any]:
    from exo_env.vector import BowdenForceVectorEnv

    kwargs = dict(env_kwargs)
    if nominal:
        kwargs["randomize"] = False
    venv = BowdenForceVectorEnv(num_envs=episodes, env_id=env_id, **kwargs)
    obs, infos = venv.reset(seed=TEST_SEED)
    sq = np.zeros(episodes)
    worst = np.zeros(episodes)
    count = np.zeros(episodes)
    done = np.zeros(episodes, dtype=bool)
    terminated_any = np.zeros(episodes, dtype=bool)
    starts = np.ones(episodes, dtype=bool)
    while not done.all():
        actions, _ = policy.predict(obs, episode_start=starts, deterministic=True)
        starts = np.zeros(episodes, dtype=bool)
        obs, _, terminated, truncated, infos = venv.step(
            np.asarray(actions, dtype=np.float32).reshape(episodes, 1)
        )
        ended = terminated | truncated
        source = np.where(
            ended, infos["final_info"]["force"] if ended.any() else 0.0, infos["force"]
        )
        ref = np.where(
            ended, infos["final_info"]["force_ref"] if ended.any() else 0.0, infos["force_ref"]
        )
        live = ~done
        err = np.abs(source - ref)
        sq[live] += err[live] ** 2
        worst[live] = np.maximum(worst[live], err[live])
        count[live] += 1
        terminated_any |= live & terminated
        done |= ended
    rmse = np.sqrt(sq / np.maximum(count, 1))
    return {
        "episodes": episodes,
        "rmse": _summary(rmse),
        "max_error": _summary(worst),
        "safety_terminations": int(terminated_any.sum()),
        "per_episode_rmse": rmse.tolist(),
    }


def _summary(x: np.ndarray) -> dict[str, float]:
    mean = float(np.mean(x))
    half = 1.96 * float(np.std(x, ddof=1)) / math.sqrt(len(x)) if len(x) > 1 else 0.0
    return {"mean": mean, "ci95": half}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="exo-evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="path to a model .zip, or baseline:PRESET")
    p.add_argument("--env", help="environment id (checked against the model's)")
    p.add_argument("--conditions", choices=("heldout", "nominal"), default="heldout")
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--json", help="write the result here")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    policy, env_id, env_kwargs = load_policy(args.model, args.env)
    result = evaluate(policy, env_id, env_kwargs, args.episodes, args.conditions == "nominal")
    result.update({"model": args.model, "env_id": env_id, "conditions": args.conditions})
    r = result
    print(
        f"{args.model} on {env_id} ({args.conditions}, {r['episodes']} episodes): "
        f"RMSE {r['rmse']['mean']:.3f} ± {r['rmse']['ci95']:.3f} N, "
        f"max |error| {r['max_error']['mean']:.2f} N, "
        f"safety terminations {r['safety_terminations']}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
