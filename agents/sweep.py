"""Sweeps on Ray Tune: algorithms × environments × hyperparameter grids or search spaces × seeds.

    python -m agents.sweep agents/sweeps/residual_scale.yml         # embedded local Ray
    exo-sweep my_sweep.yml --address ray://head:10001 --cpus-per-trial 2
    exo-sweep my_sweep.yml --resume                                  # continue a killed sweep

Each trial trains (``agents.train.train``) the :class:`agents.config.TrainConfig` of its
algorithm, environment, overrides and seed, reports every validation evaluation to Ray Tune as
it goes, then evaluates the final model on the held-out test set (``agents.evaluate``; through
its export in Rust, ``run/export``, for a policy ``exo-export`` takes) and reports that; a
trial's ``config.yml`` records it as started by ``exo-sweep``. Results land in
``<out>/<name>/``: ``trials.csv`` (one row per trial), ``results.csv`` and ``results.md`` (one
row per configuration: mean and 95 % Student-t interval over seeds), each trial's run folder
under ``runs/`` and, per configuration, the best seed (by final validation return, never by the
test set) exported as in ``agents/pretrained/`` under ``best/``.

A sweep file::

    name: residual-scale
    algos: [ppo]
    env_ids: [exo_env/BowdenForceResidual-v0]
    seeds: [0, 1, 2]
    timesteps: 3000000            # per-trial budget (environment steps)
    grid:                         # every combination is one configuration
      env_kwargs.residual_scale: [0.5, 1.0]
    search:                       # or sampled: uniform, loguniform, choice
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
    num_samples: 1                # draws of the search space per grid point
    n_envs: 16
    eval_freq: 20000
    eval_episodes: 8
    test_episodes: 64

Before Ray starts, every configuration is resolved as its trials will resolve it: each key of
``grid`` and ``search`` is checked as ``exo-train --set`` checks one (the algorithm's keywords,
the project's, the environment's for ``env_kwargs.*``, the policy's for ``policy_kwargs.*``)
and one environment is built per configuration (a search-space entry at either bound and at
each choice), so a misspelt key, a value out of its range (``agents.ranges``) or a value the
environment refuses is a usage error (exit
status 2) naming the sweep file and the key, with the closest valid name. A sweep in which a
trial failed exits with status 1 (the errors are in ``trials.csv``'s ``status`` column;
``--resume`` reruns those trials), one with unfinished trials with status 130.

Ray runs embedded by default (started and stopped by the command, with the machine's CPU
count, no dashboard); ``--address`` joins an existing cluster, whose workers must see the
output folder (a shared filesystem). A killed sweep resumes from Ray Tune's experiment state
with ``--resume``; trials that were running restart from their own last checkpoint.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.config import ALGORITHMS, SEED_LIMIT, load_yaml
from agents.models import CONFIG_FILE, MODEL_FILE
from exo_bench.metrics import format_ci, mean_ci
from exo_env.seeds import TRAIN_SEED_STRIDE

SEARCH_KINDS = ("uniform", "loguniform", "choice")


class SweepError(ValueError):
    """A malformed sweep file (the message names the key and what is allowed)."""


@dataclass
class Sweep:
    name: str
    algos: list[str]
    env_ids: list[str]
    seeds: list[int]
    timesteps: int
    grid: dict[str, list[Any]] = field(default_factory=dict)
    search: dict[str, dict[str, Any]] = field(default_factory=dict)
    num_samples: int = 1
    n_envs: int | None = None
    eval_freq: int = 20_000
    eval_episodes: int = 8
    test_episodes: int = 64

    @classmethod
    def from_yaml(cls, path: Path) -> Sweep:
        if not path.is_file():
            raise SweepError(f"sweep file {str(path)!r} does not exist")
        try:
            data = load_yaml(path.read_text())
        except yaml.YAMLError as err:
            raise SweepError(f"sweep file {str(path)!r} is not valid YAML: {err}") from None
        if not isinstance(data, dict):
            raise SweepError(f"sweep file {str(path)!r} must hold a mapping")
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "sweep") -> Sweep:
        allowed = list(cls.__dataclass_fields__)
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise SweepError(f"{source}: unknown key(s) {unknown}; allowed: {', '.join(allowed)}")
        required = ["name", "algos", "env_ids", "seeds", "timesteps"]
        missing = [k for k in required if k not in data]
        if missing:
            raise SweepError(f"{source}: missing key(s) {missing}")
        sweep = cls(**data)
        sweep.validate(source)
        return sweep

    def validate(self, source: str) -> None:
        from exo_env.vector import ENV_CLASSES

        def integer(name: str, value: Any, low: int) -> None:
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise SweepError(f"{source}: {name} must be an integer ≥ {low}, got {value!r}")

        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise SweepError(f"{source}: name must be a non-empty string without '/'")
        for key, allowed in (("algos", tuple(ALGORITHMS)), ("env_ids", tuple(ENV_CLASSES))):
            values = getattr(self, key)
            if not isinstance(values, list) or not values:
                raise SweepError(f"{source}: {key} must be a non-empty list")
            for v in values:
                if v not in allowed:
                    raise SweepError(f"{source}: {key} has {v!r}; allowed: {', '.join(allowed)}")
        if not isinstance(self.seeds, list) or not self.seeds:
            raise SweepError(f"{source}: seeds must be a non-empty list of integers")
        for s in self.seeds:
            integer("seeds[]", s, 0)
        integer("timesteps", self.timesteps, 1)
        integer("num_samples", self.num_samples, 1)
        integer("eval_freq", self.eval_freq, 1)
        integer("eval_episodes", self.eval_episodes, 1)
        integer("test_episodes", self.test_episodes, 1)
        for s in self.seeds:
            if s >= SEED_LIMIT:
                raise SweepError(
                    f"{source}: seeds must be below {SEED_LIMIT}, got {s}: larger seeds would "
                    "train on the validation and test episodes"
                )
        if self.n_envs is not None:
            integer("n_envs", self.n_envs, 1)
            if self.n_envs > TRAIN_SEED_STRIDE:
                raise SweepError(
                    f"{source}: n_envs must be at most {TRAIN_SEED_STRIDE}, got {self.n_envs}: "
                    "a run's environments are seeded within its block of seeds"
                )
        if not isinstance(self.grid, dict):
            raise SweepError(f"{source}: grid must map hyperparameters to lists of values")
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise SweepError(f"{source}: grid.{k} must be a non-empty list, got {v!r}")
        if not isinstance(self.search, dict):
            raise SweepError(f"{source}: search must map hyperparameters to distributions")
        for k, spec in self.search.items():
            if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in SEARCH_KINDS:
                raise SweepError(
                    f"{source}: search.{k} must be one of "
                    + ", ".join(f"{{{kind}: ...}}" for kind in SEARCH_KINDS)
                    + f", got {spec!r}"
                )
            kind, args = next(iter(spec.items()))
            if kind != "choice" and (
                not isinstance(args, list)
                or len(args) != 2
                or not all(isinstance(a, (int, float)) for a in args)
                or not args[0] < args[1]
                or (kind == "loguniform" and args[0] <= 0)
            ):
                raise SweepError(
                    f"{source}: search.{k}: {kind} takes [low, high] with low < high"
                    + (" and low > 0" if kind == "loguniform" else "")
                    + f", got {args!r}"
                )
            if kind == "choice" and (not isinstance(args, list) or not args):
                raise SweepError(f"{source}: search.{k}: choice takes a non-empty list")

    def check_configurations(self, source: str) -> int:
        """Every configuration (algorithm × environment × grid point) resolved as its trials
        resolve it, each hyperparameter key of the grid and of the search space checked
        (:func:`agents.config.check_hyperparams`) and one environment built per distinct set
        of environment keywords (the search space at its lower bounds or first choices, and each
        entry at its upper bound or other choices), so that a misspelt key, a value out of its
        range or one the environment refuses is a :class:`SweepError` before any trial starts;
        returns the number of configurations."""
        from agents.config import (
            ConfigError,
            TrainConfig,
            check_environment,
            check_hyperparams,
            set_dotted,
        )

        # The search space at its lower bounds (first choices), then each entry at its other
        # end (each other choice) in turn.
        ends = {key: next(iter(spec.values())) for key, spec in self.search.items()}
        first = {key: args[0] for key, args in ends.items()}
        variants = [first] + [
            {**first, key: value} for key, args in ends.items() for value in args[1:]
        ]
        built: set[str] = set()
        points = self.grid_points()
        for algo, env_id, point, search in itertools.product(
            self.algos, self.env_ids, points, variants
        ):
            name = label(algo, env_id, {**point, **search})
            try:
                config = TrainConfig.resolve(
                    algo, env_id, self.seeds[0], point, timesteps=self.timesteps,
                    n_envs=self.n_envs, overrides_source=f"{source}: grid",
                    eval_freq=self.eval_freq, eval_episodes=self.eval_episodes,
                )  # fmt: skip
                for key, value in search.items():
                    set_dotted(config.hyperparams, key, value)
                check_hyperparams(
                    algo, env_id, config.hyperparams, f"{source}: search", search.items()
                )
                try:
                    config.validate()
                except ConfigError as err:
                    raise ConfigError(f"{source}: configuration {name}: {err}") from None
                kwargs = config.env_kwargs
                key = json.dumps([env_id, kwargs], sort_keys=True, default=repr)
                if key not in built:
                    check_environment(env_id, kwargs, f"{source}: configuration {name}")
                    built.add(key)
            except ConfigError as err:
                raise SweepError(str(err)) from None
        return len(self.algos) * len(self.env_ids) * len(points)

    def grid_points(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        return [
            dict(zip(keys, values, strict=True))
            for values in itertools.product(*(self.grid[k] for k in keys))
        ]

    def param_space(self) -> dict[str, Any]:
        from ray import tune

        space: dict[str, Any] = {
            "algo": tune.grid_search(self.algos),
            "env_id": tune.grid_search(self.env_ids),
            "seed": tune.grid_search(self.seeds),
            "grid": tune.grid_search(self.grid_points()),
        }
        search = {}
        for key, spec in self.search.items():
            kind, args = next(iter(spec.items()))
            search[key] = {
                "uniform": lambda a: tune.uniform(*a),
                "loguniform": lambda a: tune.loguniform(*a),
                "choice": tune.choice,
            }[kind](args)
        space["search"] = search
        return space


def label(algo: str, env_id: str, overrides: dict[str, Any]) -> str:
    """A configuration's name: algorithm, environment and its overrides (not the seed)."""
    parts = [algo, env_id.split("/")[-1]]
    parts += [f"{k.split('.')[-1]}={_short(v)}" for k, v in sorted(overrides.items())]
    return "_".join(parts)


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _plain(value: Any) -> Any:
    """A sampled value as the plain Python number YAML writes (Ray may hand out numpy ones)."""
    return value.item() if isinstance(value, np.generic) else value


def run_trial(config: dict[str, Any]) -> None:
    """One trial (runs in a Ray worker): train, report evaluations, test, report the result."""
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    from agents import evaluate, train
    from agents.config import TrainConfig

    overrides = {k: _plain(v) for k, v in {**config["grid"], **config["search"]}.items()}
    name = label(config["algo"], config["env_id"], overrides)
    out = Path(config["out"]) / "runs" / f"{name}_s{config['seed']}"
    trial = f"sweep {Path(config['out']).name!r}, trial {out.name}"

    class Report(BaseCallback):
        def _on_step(self) -> bool:
            tune.report(
                {
                    "timesteps": int(self.num_timesteps),
                    "validation_return": float(self.parent.last_mean_reward),
                    "best_validation_return": float(self.parent.best_mean_reward),
                }
            )
            return True

    evaluation = {"eval_freq": config["eval_freq"], "eval_episodes": config["eval_episodes"]}
    checkpoints = sorted(
        (out / "checkpoints").glob("rl_model_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[-2]),
    )
    common = {"threads": config["threads"], "progress": False, "after_eval": Report()}
    if (out / MODEL_FILE).is_file() and (out / CONFIG_FILE).is_file():
        pass  # finished before the sweep was interrupted: only the test remains
    elif checkpoints:  # a trial restarted after a kill continues its own last checkpoint
        resumed, _ = train.resume_config(
            checkpoints[-1],
            f"exo-sweep --resume ({trial})",
            timesteps=config["timesteps"],
            **evaluation,
        )
        train.train(resumed, out, resume=checkpoints[-1], **common)
    else:
        run = TrainConfig.resolve(
            config["algo"],
            config["env_id"],
            config["seed"],
            overrides,
            timesteps=config["timesteps"],
            n_envs=config.get("n_envs") or None,
            command=f"exo-sweep ({trial})",
            **evaluation,
        )
        # A trial killed before its first checkpoint starts again: its folder is its own.
        train.train(run, out, overwrite=True, **common)
    policy, runtime = test_policy(out)
    result = evaluate.evaluate(policy, config["test_episodes"])
    saved = TrainConfig.load(out / CONFIG_FILE)
    tune.report(
        {
            "test_runtime": runtime,
            "timesteps": saved.timesteps,
            "test_rmse": result["rmse"]["mean"],
            "test_max_error": result["max_error"]["mean"],
            "test_terminations": result["safety_terminations"],
            "wall_time_s": saved.wall_time_s,
            "run": str(out),
            "configuration": name,
        }
    )


def test_policy(run: Path) -> tuple[Any, str]:
    """The policy a trial's test evaluates and where it runs: the trained model exported into
    ``run/export`` and stepped in Rust (``rust``; the episodes run inside Rust, without torch),
    or through torch (``torch``) for a model the export refuses (another policy class)."""
    from agents import evaluate, export

    try:
        export.export(str(run / MODEL_FILE), run / "export")
    except export.ExportError:
        return evaluate.load_policy(str(run / MODEL_FILE)), "torch"
    return evaluate.load_policy(f"rust:{run / 'export'}"), "rust"


def summarise(trials: list[dict[str, Any]], out: Path) -> list[dict[str, Any]]:
    """Writes ``trials.csv``, ``results.csv`` and ``results.md``; returns the result rows."""
    keys = ["configuration", "algo", "env_id", "seed", "overrides", "timesteps", "test_rmse",
            "test_max_error", "test_terminations", "test_runtime", "wall_time_s",
            "best_validation_return", "status", "run"]  # fmt: skip
    with (out / "trials.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, lineterminator="\n", extrasaction="ignore")
        w.writeheader()
        for t in sorted(trials, key=lambda t: (t["configuration"], t["seed"])):
            w.writerow(t)
    rows = []
    for name in sorted({t["configuration"] for t in trials}):
        done = [t for t in trials if t["configuration"] == name and t["status"] == "ok"]
        rmse = mean_ci([t["test_rmse"] for t in done])
        worst = mean_ci([t["test_max_error"] for t in done])
        wall = mean_ci([t["wall_time_s"] for t in done])
        rows.append(
            {
                "configuration": name,
                "seeds": len(done),
                "failed": sum(
                    1 for t in trials if t["configuration"] == name and t["status"].startswith("e")
                ),
                "unfinished": sum(
                    1 for t in trials if t["configuration"] == name and t["status"] == "unfinished"
                ),
                "test_rmse_mean": rmse[0],
                "test_rmse_ci95": rmse[1],
                "test_max_error_mean": worst[0],
                "test_terminations": sum(t["test_terminations"] for t in done),
                "wall_time_s_mean": wall[0],
            }
        )
    with (out / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(
            f, fieldnames=list(rows[0]) if rows else ["configuration"], lineterminator="\n"
        )
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| configuration | seeds | test RMSE (N), mean ± 95 % CI over seeds | max \\|error\\| "
        "(N) | safety terminations | training time per seed (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        failed = f" ({r['failed']} failed)" if r["failed"] else ""
        failed += f" ({r['unfinished']} unfinished)" if r["unfinished"] else ""
        lines.append(
            f"| `{r['configuration']}` | {r['seeds']}{failed} | "
            f"{format_ci(r['test_rmse_mean'], r['test_rmse_ci95'])} | "
            f"{r['test_max_error_mean']:.1f} | {r['test_terminations']} | "
            f"{r['wall_time_s_mean']:.0f} |"
        )
    (out / "results.md").write_text("\n".join(lines) + "\n")
    return rows


def export_best(trials: list[dict[str, Any]], out: Path, episodes: int) -> None:
    """Per configuration, the best seed in the format of ``agents/pretrained/``."""
    from agents.package import package

    for name in sorted({t["configuration"] for t in trials}):
        runs = [
            Path(t["run"]) for t in trials if t["configuration"] == name and t["status"] == "ok"
        ]
        if runs:
            package(runs, name, out / "best" / name, episodes)


def collect(result_grid: Any) -> list[dict[str, Any]]:
    trials = []
    for result in result_grid:
        config = result.config
        metrics = result.metrics or {}
        overrides = {**config["grid"], **config["search"]}
        ok = result.error is None and "test_rmse" in metrics
        status = (
            "ok" if ok else ("unfinished" if result.error is None else f"error: {result.error}")
        )
        trials.append(
            {
                "configuration": label(config["algo"], config["env_id"], overrides),
                "algo": config["algo"],
                "env_id": config["env_id"],
                "seed": config["seed"],
                "overrides": json.dumps(overrides, sort_keys=True),
                "timesteps": metrics.get("timesteps"),
                "test_rmse": metrics.get("test_rmse", np.nan),
                "test_max_error": metrics.get("test_max_error", np.nan),
                "test_terminations": metrics.get("test_terminations", 0),
                "test_runtime": metrics.get("test_runtime", ""),
                "wall_time_s": metrics.get("wall_time_s", np.nan),
                "best_validation_return": _best_validation(result),
                "status": status,
                "run": metrics.get("run", ""),
            }
        )
    return trials


def _best_validation(result: Any) -> float:
    frame = result.metrics_dataframe
    if frame is None or "best_validation_return" not in frame:
        return float("nan")
    return float(frame["best_validation_return"].max())


def run_sweep(
    sweep: Sweep,
    out: Path,
    address: str | None = None,
    cpus: int | None = None,
    cpus_per_trial: float = 1.0,
    threads: int = 1,
    resume: bool = False,
    verbose: int = 1,
    source: str | None = None,
) -> list[dict[str, Any]]:
    """Runs ``sweep`` into ``out/<name>/`` and returns its result rows; every configuration is
    checked first (:meth:`Sweep.check_configurations`, messages starting with ``source``,
    by default the sweep's name), before Ray starts."""
    from exo_bench.harness import BenchError
    from exo_bench.preflight import ray_address

    sweep.check_configurations(source or f"sweep {sweep.name!r}")
    if address:  # Ray's own connection attempts retry for minutes
        try:
            ray_address(address)
        except BenchError as err:
            raise SweepError(str(err)) from None
    import ray
    from ray import tune

    out = out.resolve() / sweep.name
    out.mkdir(parents=True, exist_ok=True)
    storage = out / "ray"
    started = time.perf_counter()
    if address:
        ray.init(address=address, log_to_driver=verbose > 1)
    else:
        ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False,
                 log_to_driver=verbose > 1)  # fmt: skip
    try:
        trainable = tune.with_resources(run_trial, {"cpu": cpus_per_trial})
        experiment = storage / sweep.name
        if resume:
            if not tune.Tuner.can_restore(str(experiment)):
                raise SweepError(f"nothing to resume in {experiment}: run the sweep first")
            tuner = tune.Tuner.restore(str(experiment), trainable, resume_errored=True)
        else:
            space = sweep.param_space()
            space.update(
                out=str(out), timesteps=sweep.timesteps, eval_freq=sweep.eval_freq,
                eval_episodes=sweep.eval_episodes, test_episodes=sweep.test_episodes,
                n_envs=sweep.n_envs, threads=threads,
            )  # fmt: skip
            tuner = tune.Tuner(
                trainable,
                param_space=space,
                tune_config=tune.TuneConfig(num_samples=sweep.num_samples),
                run_config=tune.RunConfig(
                    name=sweep.name, storage_path=str(storage), verbose=verbose
                ),
            )
        results = tuner.fit()
        trials = collect(results)
    finally:
        ray.shutdown()
    rows = summarise(trials, out)
    export_best(trials, out, sweep.test_episodes)
    meta = {"sweep": sweep.__dict__, "wall_time_s": round(time.perf_counter() - started, 1),
            "trials": len(trials), "address": address or "local"}  # fmt: skip
    (out / "sweep.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="exo-sweep",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    p.add_argument("config", type=Path, help="sweep YAML")
    p.add_argument("--out", type=Path, default=Path("results/sweeps"))
    p.add_argument("--address", help="an existing Ray cluster (default: embedded local Ray)")
    p.add_argument("--cpus", type=int, help="CPUs of the embedded Ray (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--threads", type=int, default=1, help="torch threads per trial")
    p.add_argument("--resume", action="store_true", help="continue the sweep from its state")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.cpus_per_trial <= 0 or args.threads < 1 or (args.cpus is not None and args.cpus < 1):
        p.error("--cpus-per-trial must be > 0, --threads and --cpus at least 1")
    try:
        sweep = Sweep.from_yaml(args.config)
        rows = run_sweep(sweep, args.out, args.address, args.cpus, args.cpus_per_trial,
                         args.threads, args.resume, 0 if args.quiet else 1,
                         str(args.config))  # fmt: skip
    except SweepError as err:
        p.error(str(err))
    except ImportError as err:
        p.error(f"{err}: the sweep needs the `sweep` extra (pip install 'exo-env[sweep]')")
    out = args.out / sweep.name
    print((out / "results.md").read_text())
    print(f"{len(rows)} configurations; tables in {out}/results.md, best models in {out}/best/")
    failed = sum(r["failed"] for r in rows)
    unfinished = sum(r["unfinished"] for r in rows)
    if failed:
        print(
            f"exo-sweep: {failed} trials failed (their errors are in the status column of "
            f"{out}/trials.csv); rerun them with exo-sweep {args.config} --resume",
            file=sys.stderr,
        )
    if unfinished:
        print(f"{unfinished} trials unfinished: continue with exo-sweep {args.config} --resume")
    if failed:
        raise SystemExit(1)
    if unfinished:
        raise SystemExit(130)


if __name__ == "__main__":
    main()
