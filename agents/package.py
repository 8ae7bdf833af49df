"""Packages trained runs as shipped agents: test-set evaluation, training curves, model card.

    python -m agents.package --name residual_ppo runs/ppo_BowdenForceResidual-v0_s0 \\
        runs/ppo_BowdenForceResidual-v0_s1 runs/ppo_BowdenForceResidual-v0_s2
    python -m agents.package --name pure_ppo runs/ppo_BowdenForce-v0_s0
    python -m agents.package --name residual_ppo --refresh
    python -m agents.package --name mine runs/my_run --out runs/my_run/card   # your own run

Every run's final model is evaluated on the held-out test conditions (seeds from 2·10⁹,
never seen in training or model selection) beside DOB+FFPD on the same conditions; the run
with the best validation score is copied to ``agents/pretrained/<name>/`` with its config, a
training-curve PNG and a model card
(``README.md``, rendered from ``results.json``). The validation score is the one of what
is deployed: where every run carries a supervisor chosen for it (``agents.supervise RUN
--write``: its ``deployment`` and ``supervisor.json``), the lowest validation RMSE of the run
as deployed, on the supervisor's validation episodes; otherwise the evaluation callback's
final validation return. A run's row on the card is its trained weights alone either way.
``--refresh`` evaluates a shipped agent and
DOB+FFPD again and rewrites their figures in its card; the other seeds' figures stay as they
were (their runs are not shipped). Intervals are the evaluation layer's 95 % Student-t
intervals (:func:`exo_bench.metrics.mean_ci`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import TrainConfig
from agents.evaluate import evaluate, load_policy
from agents.models import CONFIG_FILE, MODEL_FILE, NORMALIZER_FILE, PRETRAINED
from agents.supervise import RECORD as SUPERVISOR_FILE
from agents.supervise import validation_record
from exo_bench.harness import PRESET_LABELS, baseline_policy, forward_fingerprint
from exo_bench.metrics import format_ci, mean_ci

#: The classical controller every agent is compared with.
REFERENCE = "dob_ffpd"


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


def evaluate_reference(
    config: TrainConfig, episodes: int, preset: str = REFERENCE
) -> dict[str, Any]:
    """A classical preset (DOB+FFPD by default) on the test set, in the agent's environment
    keywords but for the residual's and the other controller keywords
    (:data:`exo_env.options.AGENT_KEYWORDS`: the preset runs as in the benchmark, without the
    agent's payout limit or action repeat)."""
    from exo_env import BowdenForceEnv
    from exo_env.options import AGENT_KEYWORDS

    plain = BowdenForceEnv.default_keywords()
    kwargs = {k: v for k, v in config.env_kwargs.items() if k in plain and k not in AGENT_KEYWORDS}
    policy = dataclasses.replace(baseline_policy(preset), env_kwargs=kwargs)
    return evaluate(policy, episodes)


def own_base(config: TrainConfig) -> str | None:
    """The preset a residual agent corrects, if it is not DOB+FFPD (``None`` otherwise)."""
    if "Residual" not in config.env_id:
        return None
    from exo_env import env_specs

    default = next(s["default"] for s in env_specs() if s["name"] == "base")
    base = config.env_kwargs.get("base", default)
    return None if base == REFERENCE else str(base)


def seed_entry(config: TrainConfig, test: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """A seed's row of ``results.json``: its test figures and the paired difference to the
    reference on the same episodes."""
    difference = np.array(test["per_episode_rmse"]) - np.array(base["per_episode_rmse"])
    return {
        "seed": config.seed,
        "rmse": test["rmse"],
        "max_error": test["max_error"],
        "safety_terminations": test["safety_terminations"],
        "wall_time_s": config.wall_time_s,
        "timesteps": config.timesteps,
        "paired_rmse_difference_to_dob_ffpd": float(np.mean(difference)),
    }


def over_seeds(summary: dict[str, Any]) -> None:
    """Sets the summary's mean over seeds, its interval and the change to the reference."""
    mean, ci = mean_ci([s["rmse"]["mean"] for s in summary["seeds"]])
    summary["rmse_mean_over_seeds"] = mean
    summary["rmse_ci95_over_seeds"] = ci
    summary["relative_change_to_dob_ffpd"] = mean / summary["dob_ffpd"]["rmse"]["mean"] - 1.0


def reference_entry(base: dict[str, Any]) -> dict[str, Any]:
    return {k: base[k] for k in ("rmse", "max_error", "safety_terminations")}


#: Which model of a run is evaluated and shipped: the final one, or the validation callback's
#: best (``best_model.zip``, the checkpoint with the best validation return).
SELECTIONS = ("final", "best")
BEST_MODEL_FILE = "best_model.zip"


def selected(run: Path, select: str) -> tuple[Path, float, int]:
    """The model of ``run`` that ``select`` picks, its validation return and the environment
    steps at which it was saved."""
    log = np.load(run / "eval" / "evaluations.npz")
    returns = log["results"].mean(axis=1)
    i = int(np.argmax(returns)) if select == "best" else len(returns) - 1
    model = run / (BEST_MODEL_FILE if select == "best" else MODEL_FILE)
    return model, float(returns[i]), int(log["timesteps"][i])


def package(
    runs: list[Path], name: str, out: Path, episodes: int = 64, select: str = "final"
) -> dict:
    """Evaluates ``runs`` (seeds of one configuration) on the test set beside DOB+FFPD and
    writes the best one by validation return to ``out`` with its model card; returns the
    summary (also in ``out/results.json``). ``select`` is ``"final"`` (each run's final
    model) or ``"best"`` (each run's checkpoint with the best validation return)."""
    if select not in SELECTIONS:
        raise ValueError(f"select must be one of {SELECTIONS}, got {select!r}")
    rows = []
    for run in runs:
        model, validation, steps = selected(run, select)
        config = TrainConfig.load(run / CONFIG_FILE)
        deployed = deployed_validation(run, config)  # a broken record fails before evaluating
        policy = as_trained(model) if config.deployment else load_policy(str(model))
        rows.append(
            {
                "run": run,
                "model": model,
                "config": config,
                "test": evaluate(policy, episodes),
                "validation": validation,
                "deployed_validation": deployed,
                "selected_at": steps,
            }
        )
    base = evaluate_reference(rows[0]["config"], episodes)
    best, by_deployment = shipped(rows)
    corrected = own_base(best["config"])
    out.mkdir(parents=True, exist_ok=True)
    run = best["run"]
    shutil.copy(best["model"], out / MODEL_FILE)
    shutil.copy(run / CONFIG_FILE, out / CONFIG_FILE)
    for extra in (NORMALIZER_FILE, SUPERVISOR_FILE):
        if (run / extra).is_file():
            shutil.copy(run / extra, out / extra)
    curve(run, out / "training_curve.png", f"{name}: {run.name}")
    summary: dict[str, Any] = {
        "name": name,
        "env_id": best["config"].env_id,
        "algo": best["config"].algo,
        "shipped_run": run.name,
        "test_episodes": episodes,
        "dob_ffpd": reference_entry(base),
        "seeds": [
            {**seed_entry(r["config"], r["test"], base), "selected_at": r["selected_at"]}
            for r in rows
        ],
        "selection": select,
        "shipped_by": "deployed validation RMSE" if by_deployment else "validation return",
    }
    if by_deployment:
        for entry, r in zip(summary["seeds"], rows, strict=True):
            entry["deployed_validation_rmse"] = r["deployed_validation"]
    if corrected is not None:
        theirs = evaluate_reference(best["config"], episodes, corrected)
        summary["own_base"] = {"preset": corrected, **reference_entry(theirs)}
    over_seeds(summary)
    summary["forward_fingerprint"] = fingerprint(out / MODEL_FILE)
    write_card(summary, best["config"], out)
    return summary


def shipped(rows: list[dict[str, Any]]) -> tuple[dict[str, Any], bool]:
    """The row to ship: where every row has a ``deployed_validation`` RMSE, the lowest
    (``True``); otherwise the highest final validation return ``validation`` (``False``)."""
    if all(r["deployed_validation"] is not None for r in rows):
        return min(rows, key=lambda r: r["deployed_validation"]), True
    return max(rows, key=lambda r: r["validation"]), False


def deployed_validation(run: Path, config: TrainConfig) -> float | None:
    """The validation RMSE (N) of ``run`` as deployed: its chosen supervisor's, from the
    record ``agents.supervise --write`` left beside it; None without a deployment or record,
    where the record is of another deployment, or where it was measured on other validation
    conditions than the present ones (the seeds are then not compared on the same)."""
    record = run / SUPERVISOR_FILE
    if not config.deployment or not record.is_file():
        return None
    try:
        data = json.loads(record.read_text())
        if data.get("chosen") != dict(config.deployment):
            return None
        if data.get("validation") != validation_record():
            return None
        chosen = next((c for c in data["candidates"] if c["deployment"] == data["chosen"]), None)
        return None if chosen is None else float(chosen["validation_rmse"])
    except (ValueError, TypeError, KeyError, AttributeError) as err:
        raise ValueError(
            f"{record} is not a supervisor record of agents.supervise --write ({err}); "
            "write it again with python -m agents.supervise RUN/model.zip --write"
        ) from None


def fingerprint(model: Path) -> str | None:
    """The model's forward fingerprint (:func:`exo_bench.harness.forward_fingerprint`): its
    test figures are reproduced bit for bit where torch computes the same one."""
    return forward_fingerprint(load_policy(str(model)))


def refresh(folder: Path) -> dict[str, Any]:
    """Evaluates the agent shipped in ``folder`` and DOB+FFPD again on the card's test
    episodes and rewrites their figures in ``results.json`` and ``README.md``. An agent with
    deployment keywords (``agents.supervise``) is evaluated twice: as trained (its seed's row)
    and as deployed (``deployed``)."""
    summary = json.loads((folder / "results.json").read_text())
    config = TrainConfig.load(folder / CONFIG_FILE)
    episodes = summary["test_episodes"]
    deployed_policy = load_policy(str(folder / MODEL_FILE))
    base = evaluate_reference(config, episodes)
    summary["dob_ffpd"] = reference_entry(base)
    shipped = next(i for i, s in enumerate(summary["seeds"]) if s["seed"] == config.seed)
    # The seed's record beyond its figures (the step its checkpoint was selected at) stays.
    record = summary["seeds"][shipped]
    summary.pop("deployed", None)
    if config.deployment:
        test = evaluate(as_trained(folder / MODEL_FILE), episodes)
        summary["seeds"][shipped] = {**record, **seed_entry(config, test, base)}
        deployed = evaluate(deployed_policy, episodes)
        entry = seed_entry(config, deployed, base)
        summary["deployed"] = {"deployment": dict(config.deployment), **entry}
    else:
        test = evaluate(deployed_policy, episodes)
        summary["seeds"][shipped] = {**record, **seed_entry(config, test, base)}
    over_seeds(summary)
    summary["forward_fingerprint"] = fingerprint(folder / MODEL_FILE)
    write_card(summary, config, folder)
    return summary


def as_trained(model: Path) -> Any:
    """The policy of the model at ``model`` without its deployment keywords."""
    from agents.models import load_model
    from agents.supervise import deployed
    from exo_bench.harness import Policy

    return Policy.from_model(deployed(load_model(model), {}), f"sb3:{model}")


def write_card(summary: dict[str, Any], config: TrainConfig, out: Path) -> None:
    (out / "results.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "README.md").write_text(card(summary, config))


def observation_names(config: TrainConfig) -> list[str]:
    """The observation entries of the environment ``config`` trained on."""
    import gymnasium as gym

    import exo_env  # noqa: F401  (registers the environments)

    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        return list(env.unwrapped.observation_names)
    finally:
        env.close()


def model_selection(summary: dict[str, Any], config: TrainConfig) -> str:
    """The card's line on how the shipped model was chosen."""
    if summary.get("shipped_by") == "deployed validation RMSE":
        scores = ", ".join(
            f"seed {s['seed']}: {s['deployed_validation_rmse']:.3f} N" for s in summary["seeds"]
        )
        return (
            "- **Model selection**: each seed deployed with its own supervisor "
            "(`python -m agents.supervise RUN/model.zip --write`), and the shipped seed the one "
            f"with the lowest validation RMSE as deployed ({scores}; the supervisor's "
            "validation episodes, seeds from 10⁹); the test episodes took no part."
        )
    if summary.get("selection", "final") == "final":
        return (
            "- **Model selection**: none beyond the run itself; the shipped seed is the one with "
            "the best final validation return (validation seeds from 10⁹)."
        )
    steps = ", ".join(f"seed {s['seed']}: {s['selected_at']}" for s in summary["seeds"])
    return (
        "- **Model selection**: each seed's checkpoint with the best validation return "
        f"(`best_model.zip`: {config.eval_episodes} validation episodes, seeds from 10⁹, every "
        f"{config.eval_freq} steps; saved at {steps} environment steps), and the shipped seed "
        "the one whose checkpoint scored best; the test episodes took no part."
    )


def card(summary: dict[str, Any], config: TrainConfig) -> str:
    """The model card of ``summary`` (``results.json``) for the shipped run's ``config``."""
    name, episodes = summary["name"], summary["test_episodes"]
    base = summary["dob_ffpd"]
    lines = [
        f"# Model card: `{name}`",
        "",
        "## Use",
        "",
        "```python",
        "from agents.models import load_agent",
        "",
        f'model, env = load_agent("{name}")  # the agent and the environment it was trained for',
        "obs, info = env.reset(seed=0)",
        "done = False",
        "while not done:",
        "    action, _ = model.predict(obs)",
        "    obs, reward, terminated, truncated, info = env.step(action)",
        "    done = terminated or truncated",
        "```",
        "",
        "`load_agent(name, randomize=False, params={...})` sets the conditions; a keyword that",
        "changes what the agent observes or does (`residual_scale`, `base`, the observation",
        "options, `action_repeat`: `exo_env.options.AGENT_KEYWORDS`) must keep its training value,",
        "and the project's loaders (`Model.check_env`, exo-bench, `agents.evaluate`) refuse an",
        "environment where it differs, naming the keyword and both values.",
        "",
        f"Without torch, the export in `export/` runs in Rust: `exo-bench --policy "
        f"rust:agents/pretrained/{name}/export`, or `exo_env.learned.ExportedPolicy` in Python "
        "(`python -m agents.export` writes it; [docs/deployment.md](../../../docs/deployment.md)).",
        "",
        "## Training and evaluation",
        "",
        f"- **What**: {config.algo.upper()} on `{config.env_id}` "
        f"(`{json.dumps(config.env_kwargs)}`), run `{summary['shipped_run']}`.",
        f"- **Observes**: {', '.join(f'`{n}`' for n in observation_names(config))} "
        "(what each entry is: [docs/agents.md](../../../docs/agents.md)).",
        f"- **Trained with**: `{config.command}` — {config.timesteps} "
        f"environment steps in {config.wall_time_s} s on this project's 2-core "
        "machine; hyperparameters in `config.yml`.",
        "- **Training data**: randomised episodes of the knee profile, every physical parameter "
        "drawn per episode from the training ranges of `docs/model.md`; training environment "
        f"`i` of seed `s` starts from seed {summary.get('training_seeds', '`s·10⁴ + i`')}.",
        model_selection(summary, config),
        *deployment_lines(summary, config),
        f"- **Evaluation**: {episodes} held-out test episodes (seeds from 2·10⁹), the same "
        "conditions for every policy (`python -m agents.evaluate MODEL --episodes "
        f"{episodes}`).",
        "",
        "| policy | force RMSE (N) | max \\|error\\| (N) | safety terminations | training time |",
        "|---|---|---|---|---|",
        _row(PRESET_LABELS[REFERENCE], base),
    ]
    own = summary.get("own_base")
    if own is not None:
        lines.append(_row(f"{PRESET_LABELS.get(own['preset'], own['preset'])} (its base)", own))
    for s in summary["seeds"]:
        lines.append(_row(f"seed {s['seed']}", s, f"{s['wall_time_s']} s"))
    if len(summary["seeds"]) > 1:
        interval = format_ci(summary["rmse_mean_over_seeds"], summary["rmse_ci95_over_seeds"])
        lines.append(
            f"| mean over {len(summary['seeds'])} seeds | {interval} (95 % CI over seeds) | | | |"
        )
    deployed = summary.get("deployed")
    if deployed is not None:
        label = f"**seed {deployed['seed']} as deployed** (supervisor "
        lines.append(_row(f"{label}{_supervisor(deployed['deployment'])})", deployed))
    lines += [
        "",
        f"Relative to DOB+FFPD: {100 * summary['relative_change_to_dob_ffpd']:+.1f} % force RMSE"
        + (
            f"; relative to its base: "
            f"{100 * (summary['rmse_mean_over_seeds'] / own['rmse']['mean'] - 1.0):+.1f} %"
            if own is not None
            else ""
        )
        + " (± columns within a row: 95 % Student-t interval over test episodes)"
        + (
            f"; as deployed: {100 * (deployed['rmse']['mean'] / base['rmse']['mean'] - 1.0):+.1f} "
            "% relative to DOB+FFPD"
            + (
                f", {100 * (deployed['rmse']['mean'] / own['rmse']['mean'] - 1.0):+.1f} % "
                "relative to its base"
                if own is not None
                else ""
            )
            if deployed is not None
            else ""
        )
        + ".",
        "",
        "![training curve](training_curve.png)",
        "",
    ]
    return "\n".join(lines)


def _row(label: str, entry: dict[str, Any], time: str = "–") -> str:
    """A row of the card's table: a policy's test figures (``entry``) and its training time."""
    rmse = format_ci(entry["rmse"]["mean"], entry["rmse"]["ci95"])
    return (
        f"| {label} | {rmse} | {entry['max_error']['mean']:.1f} | "
        f"{entry['safety_terminations']} | {time} |"
    )


def _supervisor(deployment: dict[str, Any]) -> str:
    """The supervisor's settings in words: ``e₀ = 2 N, τ = 3 s, warm-up 1 s, monitor γ = 1/s``."""
    parts = []
    if "residual_error_floor" in deployment:
        parts.append(f"e₀ = {deployment['residual_error_floor']:g} N")
        parts.append(f"τ = {deployment.get('residual_error_window', 1.0):g} s")
    if "residual_warmup" in deployment:
        parts.append(f"warm-up {deployment['residual_warmup']:g} s")
    if "residual_monitor_rate" in deployment:
        split = "split " if deployment.get("residual_monitor_split") else ""
        parts.append(f"{split}harm monitor γ = {deployment['residual_monitor_rate']:g}/s")
    if deployment.get("residual_gate_latch"):
        parts.append("latched gate")
    return ", ".join(parts)


def _supervisor_effects(deployment: dict[str, Any]) -> str:
    """What each part of the supervisor does, in words."""
    parts = []
    if "residual_error_floor" in deployment:
        parts.append("the base acts alone while its measured error stays within e₀")
    if "residual_warmup" in deployment:
        parts.append("the residual comes in over the warm-up")
    if "residual_monitor_rate" in deployment:
        parts.append(
            "the residual starts switched off and is let in only while its contribution "
            "lowers the measured error"
            + (
                ", its pulls and its releases judged apart"
                if deployment.get("residual_monitor_split")
                else ""
            )
        )
    if deployment.get("residual_gate_latch"):
        parts.append(
            "after a reading at the gate the residual stays off until the base alone has taken "
            "the cable back above twice the gate"
        )
    return ", and ".join(parts)


def deployment_lines(summary: dict[str, Any], config: TrainConfig) -> list[str]:
    """The card's line on the keywords the agent is deployed with, if any."""
    if not config.deployment:
        return []
    return [
        f"- **Deployed with** the residual supervisor ({_supervisor(config.deployment)}: "
        f"{_supervisor_effects(config.deployment)}; docs/model.md), "
        "`deployment` in `config.yml`, chosen after training by "
        f"`python -m agents.supervise {summary['name']} --write` on validation conditions "
        "(no harm on a validation grid, then the lowest validation RMSE; `supervisor.json` "
        "has every candidate). `load_agent`, the export and exo-bench run it so; the seeds' "
        "rows below are the trained weights without it."
    ]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", type=Path, help="run folders of exo-train (seeds)")
    p.add_argument("--name", required=True, help="the agent's name")
    p.add_argument(
        "--out",
        type=Path,
        help="where the card goes (default: agents/pretrained/NAME, the shipped agents)",
    )
    p.add_argument("--episodes", type=int, default=64, help="test episodes (at least 1)")
    p.add_argument(
        "--select",
        choices=SELECTIONS,
        default="final",
        help="each run's final model, or its checkpoint with the best validation return",
    )
    p.add_argument(
        "--refresh", action="store_true", help="evaluate the agent in the folder again (no runs)"
    )
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    folder = args.out or PRETRAINED / args.name
    for run in args.runs:
        if not (run / MODEL_FILE).is_file() or not (run / CONFIG_FILE).is_file():
            p.error(f"{run} is not a run folder of exo-train (no {MODEL_FILE} and {CONFIG_FILE})")
    if args.refresh:
        if args.runs:
            p.error("--refresh takes no runs: it evaluates the shipped agent again")
        if not (folder / "results.json").is_file():
            p.error(f"no packaged agent in {folder} (no results.json)")
        refresh(folder)
    else:
        if not args.runs:
            p.error("name the runs to package (or --refresh a shipped agent)")
        if args.select == "best":
            for run in args.runs:
                if not (run / BEST_MODEL_FILE).is_file():
                    p.error(f"{run} has no {BEST_MODEL_FILE} (--select best)")
        try:
            package(args.runs, args.name, folder, args.episodes, args.select)
        except ValueError as err:
            p.error(str(err))
    print((folder / "README.md").read_text())


if __name__ == "__main__":
    main()
