"""Packages trained runs as shipped agents: test-set evaluation, training curves, model card.

    python -m agents.package --name residual_ppo runs/ppo_BowdenForceResidual-v0_s0 \\
        runs/ppo_BowdenForceResidual-v0_s1 runs/ppo_BowdenForceResidual-v0_s2
    python -m agents.package --name pure_ppo runs/ppo_BowdenForce-v0_s0

Every run's final model is evaluated on the held-out test conditions (seeds from 2·10⁹,
never seen in training or model selection) beside DOB+FFPD on the same conditions; the run
with the best final validation score (the evaluation callback's, not the test set's) is copied
to ``agents/pretrained/<name>/`` with its config, a training-curve PNG and a model card.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path

import numpy as np
import yaml

from agents.evaluate import evaluate, load_policy

PRETRAINED = Path(__file__).resolve().parent / "pretrained"


def _mean_ci(values: list[float]) -> tuple[float, float]:
    x = np.asarray(values)
    if len(x) < 2:
        return float(x.mean()), float("nan")
    from scipy import stats

    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return float(x.mean()), half


def curve(run: Path, path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    data = np.load(run / "eval" / "evaluations.npz")
    ax.plot(data["timesteps"], data["results"].mean(axis=1), "C0")
    ax.set(xlabel="environment steps", ylabel="validation return", title=label)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def package(runs: list[Path], name: str, out: Path, episodes: int = 64) -> dict:
    """Evaluates ``runs`` (seeds of one configuration) on the test set beside DOB+FFPD and
    writes the best one by final validation return to ``out`` with its model card; returns the
    summary (also in ``out/results.json``)."""
    rows = []
    for run in runs:
        policy, env_id, kwargs = load_policy(str(run / "model.zip"), None)
        result = evaluate(policy, env_id, kwargs, episodes, nominal=False)
        config = yaml.safe_load((run / "config.yml").read_text())
        validation = float(np.load(run / "eval" / "evaluations.npz")["results"][-1].mean())
        rows.append({"run": str(run), "config": config, "test": result, "validation": validation})
    base_policy, _, _ = load_policy("baseline:dob_ffpd", "exo_env/BowdenForce-v0")
    base_kwargs = {k: v for k, v in rows[0]["config"]["hyperparams"]["env_kwargs"].items()}
    base_kwargs.pop("residual_scale", None)
    base = evaluate(base_policy, "exo_env/BowdenForce-v0", base_kwargs, episodes, False)
    best = max(rows, key=lambda r: r["validation"])
    out.mkdir(parents=True, exist_ok=True)
    run = Path(best["run"])
    shutil.copy(run / "model.zip", out / "model.zip")
    shutil.copy(run / "config.yml", out / "config.yml")
    if (run / "vecnormalize.pkl").is_file():
        shutil.copy(run / "vecnormalize.pkl", out / "vecnormalize.pkl")
    curve(run, out / "training_curve.png", f"{name}: {run.name}")
    rmse = [r["test"]["rmse"]["mean"] for r in rows]
    mean, ci = _mean_ci(rmse)
    paired = [
        float(np.mean(np.array(r["test"]["per_episode_rmse"]) - np.array(base["per_episode_rmse"])))
        for r in rows
    ]
    summary = {
        "name": name,
        "env_id": best["config"]["env_id"],
        "algo": best["config"]["algo"],
        "shipped_run": run.name,
        "test_episodes": episodes,
        "dob_ffpd": {
            "rmse": base["rmse"],
            "max_error": base["max_error"],
            "safety_terminations": base["safety_terminations"],
        },
        "seeds": [
            {
                "seed": r["config"]["seed"],
                "rmse": r["test"]["rmse"],
                "max_error": r["test"]["max_error"],
                "safety_terminations": r["test"]["safety_terminations"],
                "wall_time_s": r["config"].get("wall_time_s"),
                "timesteps": r["config"].get("timesteps"),
                "paired_rmse_difference_to_dob_ffpd": paired[i],
            }
            for i, r in enumerate(rows)
        ],
        "rmse_mean_over_seeds": mean,
        "rmse_ci95_over_seeds": ci,
        "relative_change_to_dob_ffpd": mean / base["rmse"]["mean"] - 1.0,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=2) + "\n")
    lines = [
        f"# Model card: `{name}`",
        "",
        f"- **What**: {best['config']['algo'].upper()} on `{best['config']['env_id']}` "
        f"(`{json.dumps(best['config']['hyperparams']['env_kwargs'])}`), run `{run.name}`.",
        f"- **Trained with**: `{best['config']['command']}` — {best['config'].get('timesteps')} "
        f"environment steps in {best['config'].get('wall_time_s')} s on this project's 2-core "
        "machine; hyperparameters in `config.yml`.",
        "- **Training data**: randomised episodes of the knee profile, every physical parameter "
        "drawn per episode from the training ranges of `docs/model.md`; training environment "
        "`i` of seed `s` starts from seed `s·10⁴ + i`.",
        "- **Model selection**: none beyond the run itself; the shipped seed is the one with the "
        "best final validation return (validation seeds from 10⁹).",
        f"- **Evaluation**: {episodes} held-out test episodes (seeds from 2·10⁹), the same "
        "conditions for every policy (`python -m agents.evaluate MODEL --episodes "
        f"{episodes}`).",
        "",
        "| policy | force RMSE (N) | max \\|error\\| (N) | safety terminations | training time |",
        "|---|---|---|---|---|",
        f"| DOB+FFPD | {base['rmse']['mean']:.2f} ± {base['rmse']['ci95']:.2f} | "
        f"{base['max_error']['mean']:.1f} | {base['safety_terminations']} | – |",
    ]
    for s in summary["seeds"]:
        lines.append(
            f"| seed {s['seed']} | {s['rmse']['mean']:.2f} ± {s['rmse']['ci95']:.2f} | "
            f"{s['max_error']['mean']:.1f} | {s['safety_terminations']} | {s['wall_time_s']} s |"
        )
    if len(rows) > 1:
        lines.append(
            f"| mean over {len(rows)} seeds | {mean:.2f} ± {ci:.2f} (95 % CI over seeds) | | | |"
        )
    lines += [
        "",
        f"Relative to DOB+FFPD: {100 * summary['relative_change_to_dob_ffpd']:+.1f} % force RMSE "
        "(± columns within a row: 95 % interval over test episodes).",
        "",
        "![training curve](training_curve.png)",
        "",
    ]
    (out / "README.md").write_text("\n".join(lines))
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--name", required=True)
    p.add_argument("--episodes", type=int, default=64)
    args = p.parse_args(argv)
    package(args.runs, args.name, PRETRAINED / args.name, args.episodes)
    print((PRETRAINED / args.name / "README.md").read_text())


if __name__ == "__main__":
    main()
