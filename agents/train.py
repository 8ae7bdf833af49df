"""Trains an SB3 agent (PPO, SAC or TD3) on a BowdenForce environment.

    python -m agents.train --algo ppo --env exo_env/BowdenForceResidual-v0 --seed 0
    exo-train --algo sac --env exo_env/BowdenForce-v0 --seed 1 --timesteps 50000
    python -m agents.train --resume runs/<run>/checkpoints/rl_model_40000_steps.zip

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` keyed by env id, or from one's own
file in that format (``--conf-file PATH``, as in rl-baselines3-zoo); ``--set key=value``
overrides one (the value parsed as YAML 1.2: ``1e-3`` is a number), a dotted key a nested entry
(``env_kwargs.residual_scale=0.5``). Before anything is created every key is checked: against
the keywords of the algorithm's stable-baselines3 class and the project's own (``n_envs``,
``n_timesteps``, ``policy``, ``normalize``, ``zero_init_actor``, ``env_kwargs``;
``critic_warmup`` for SAC and TD3, ``action_noise_std`` for TD3), an ``env_kwargs`` entry
against the environment's keywords (``exo_env.env_specs()``), a ``policy_kwargs`` entry against
the policy's, a numeric hyperparameter against its range (:mod:`agents.ranges`: ``gamma`` in
(0, 1], PPO's ``batch_size`` at least 2, ...), ``policy_kwargs.activation_fn`` and
``optimizer_class`` by name (``nn.ReLU``, ``RMSprop``, as rl-baselines3-zoo writes them); a
misspelt key, a missing file, a value out of
range, or values the environments refuse are usage
errors (exit status 2) that name the key or file and suggest the closest valid name, and no
run folder is left behind. The command line resolves them into a
:class:`agents.config.TrainConfig`, as ``agents.sweep`` does for its trials, and :func:`train`
trains that object and saves it as the run's ``config.yml``. Training runs on a batched
``RustVecEnv`` under ``VecMonitor`` (and ``VecNormalize`` where the config asks for it). An
evaluation callback runs on held-out validation conditions — randomised episodes whose seeds
(from 10⁹ up) never occur in training (training environment ``i`` of seed ``s`` starts from
``s·10⁴ + i``) — and keeps the best model; ``agents.evaluate`` tests on another held-out set
(seeds from 2·10⁹). Checkpoints (with replay buffer and normaliser statistics, each written to
a temporary file and renamed, so a checkpoint is complete or absent), tensorboard logs, a
progress bar, and the resolved config next to the model. Each evaluation logs, beside the
mean return, the episodes' force RMSE and max |error| in newtons (tensorboard ``eval/rmse_N``
and ``eval/max_error_N``; ``eval/evaluations.npz`` gains the arrays ``rmse`` and ``max_error``,
shaped like ``results``: :mod:`agents.validation`). ``--resume`` continues a checkpoint
with its step count, replay buffer, normaliser, evaluation log and saved config
(``--timesteps`` sets a new total; ``--eval-freq``, ``--eval-episodes`` and
``--checkpoint-freq`` replace the run's own), and each training environment goes on with the
episodes after those it had started (:mod:`agents.episodes`: a resumed run never repeats its
first episodes). SIGINT or SIGTERM stops training at the next
step, saves a checkpoint, prints the ``--resume`` command and exits with status 128 + the
signal number; a further SIGINT or SIGTERM while the checkpoint is being written is held (with
a message) until it is complete. A run whose update diverges (a policy distribution of NaN or zero
scale) stops with exit status 1 and a message naming the step (:mod:`agents.diverged`).

Residual-learning practice (Silver et al. 2018, "Residual Policy Learning"): with
``zero_init_actor`` the actor's last layer starts at zero, so a residual agent starts exactly at
its base controller.
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.config import (
    ALGORITHMS,
    LIMITS,
    PROJECT_KEYS,
    SEED_LIMIT,
    ConfigError,
    TrainConfig,
    check_hyperparams,
    load_yaml,
    out_of_range,
)
from agents.diverged import TrainingDiverged, diverged, divergence
from agents.models import (
    CONFIG_FILE,
    MODEL_FILE,
    NORMALIZER_FILE,
    algorithm_class,
)
from agents.ranges import policy_classes
from agents.schedules import schedule, scheduled
from exo_env.seeds import TRAIN_SEED_STRIDE, VALIDATION_SEED

#: First seed of the validation conditions of the evaluation callback (model selection); the
#: test conditions of ``agents.evaluate`` start from ``exo_env.seeds.TEST_SEED``. Neither set
#: occurs in training.
EVAL_SEED = VALIDATION_SEED


def make_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any]):
    """``n_envs`` environments, environment ``i`` seeded once from ``seed + i``
    (:class:`agents.episodes.EpisodeSequence`), under ``VecMonitor``."""
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.episodes import EpisodeSequence
    from exo_env.sb3 import RustVecEnv

    return VecMonitor(EpisodeSequence(RustVecEnv(env_id, num_envs=n_envs, **env_kwargs), seed))


def zero_init_actor(model) -> None:
    """Zeroes the actor's last layer so that the initial residual is exactly zero."""
    import torch

    policy = model.policy
    if hasattr(policy, "action_net"):  # PPO
        layer = policy.action_net
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        mu = policy.actor.mu
        layer = (
            mu
            if isinstance(mu, torch.nn.Linear)
            else [m for m in mu if isinstance(m, torch.nn.Linear)][-1]
        )
    else:
        raise ValueError(f"cannot find the actor's last layer of {type(policy).__name__}")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
    if hasattr(policy, "actor_target"):  # TD3: the target starts equal to the actor
        policy.actor_target.load_state_dict(policy.actor.state_dict())


def with_warmup(cls):
    """An off-policy algorithm whose actions are held at zero for ``warmup_steps``.

    In a residual environment a zero action is the base controller, so the critic first learns
    the values of the base controller's behaviour (it trains from ``learning_starts`` on, and the
    buffer holds the zero actions actually applied) before the residual acts.
    """

    class Warmup(cls):  # type: ignore[misc, valid-type]
        warmup_steps = 0

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            if self.num_timesteps < self.warmup_steps:
                zeros = np.zeros((n_envs, *self.action_space.shape), dtype=np.float32)
                return zeros, zeros
            return super()._sample_action(learning_starts, action_noise, n_envs)

        def train(self, gradient_steps, batch_size=64):
            if self.num_timesteps >= self.warmup_steps:
                return super().train(gradient_steps, batch_size)
            # Critic only: the actor (and its target) leave the update as they entered it.
            held = [copy.deepcopy(m.state_dict()) for m in self._actor_modules()]
            super().train(gradient_steps, batch_size)
            for module, state in zip(self._actor_modules(), held, strict=True):
                module.load_state_dict(state)

        def _actor_modules(self):
            return [m for m in (self.actor, getattr(self, "actor_target", None)) if m is not None]

    Warmup.__name__ = cls.__name__
    return Warmup


def build_model(algo: str, config: dict[str, Any], env, seed: int, tensorboard: str | None):
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    cls = algorithm_class(algo)
    warmup = int(config.get("critic_warmup") or 0)
    if warmup:
        if algo == "ppo":
            raise SystemExit("error: critic_warmup applies to the off-policy algorithms (sac, td3)")
        cls = with_warmup(cls)
        cls.warmup_steps = warmup
    # A copy: SB3 writes into policy_kwargs (SAC sets use_sde there), and the run's config
    # records what was asked for.
    kwargs = copy.deepcopy({k: v for k, v in config.items() if k not in PROJECT_KEYS})
    for name in scheduled(algo, kwargs):
        kwargs[name] = schedule(name, kwargs[name])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = policy_classes(kwargs["policy_kwargs"])
    if algo == "td3" and config.get("action_noise_std"):
        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(
            np.zeros(n), config["action_noise_std"] * np.ones(n)
        )
    model = cls(
        config["policy"],
        env,
        seed=seed,
        tensorboard_log=tensorboard,
        device="cpu",
        verbose=0,
        **kwargs,
    )
    if tensorboard is None:
        # Without a log folder SB3 would make an empty one in the temporary directory at every
        # learn(); a logger with no outputs records nothing and makes none.
        model.set_logger(Logger(folder=None, output_formats=[]))
    if config.get("zero_init_actor"):
        zero_init_actor(model)
    return model


def train(
    config: TrainConfig,
    out: Path,
    *,
    resume: Path | None = None,
    overwrite: bool = False,
    threads: int = 1,
    progress: bool = True,
    after_eval: Any = None,
) -> Path:
    """Trains the run ``config`` describes into ``out``, from scratch or continuing the
    checkpoint ``resume`` (of the run in ``out``, whose saved config ``config`` then is: see
    :func:`resume_config`). ``after_eval`` (an SB3 callback) runs after every evaluation
    (``self.parent`` is the ``EvalCallback``). Writes ``config`` as ``out/config.yml`` at the
    start and, with the outcome, at the end; returns the final model's path.

    Every caller (the command line, a sweep's trials, a user's script) passes here, so the
    checks are here: the seed must lie in the training block (its environments' seeds below
    the validation and test blocks), and a fresh run refuses a folder that holds a run unless
    ``overwrite`` (which removes that run's files first, so that no two runs mix)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from agents import episodes
    from agents.checkpoints import (
        AtomicCheckpoint,
        StopOnSignal,
        atomic_write,
        checkpoint_steps,
        load_checkpoint,
        remove_partial_files,
        save_checkpoint,
    )
    from agents.validation import ValidationCallback

    if not 0 <= config.seed < SEED_LIMIT:
        raise SystemExit(
            f"error: seed must be in [0, {SEED_LIMIT}), got {config.seed}: larger seeds would "
            "train on the validation and test episodes"
        )
    config.validate()
    missing = [k for k in ("n_envs", "n_timesteps") if k not in config.hyperparams]
    if missing:
        raise ConfigError(f"hyperparams lack {', '.join(missing)}: a run needs both")
    if config.n_envs > TRAIN_SEED_STRIDE:
        raise SystemExit(
            f"error: n_envs must be an integer in [1, {TRAIN_SEED_STRIDE}], got {config.n_envs}: "
            "a run's environments are seeded within its block of seeds"
        )
    problem = out_of_range("threads", threads, 1, None)
    if problem:
        raise SystemExit(f"error: {problem}")
    # A resumed model is loaded, not constructed: only the environment's keywords are used.
    keys = None if resume is None else [("env_kwargs", config.env_kwargs)]
    check_hyperparams(config.algo, config.env_id, config.hyperparams, keys=keys)
    if resume is not None:
        if not resume.is_file():
            raise SystemExit(f"error: checkpoint {str(resume)!r} does not exist")
        checkpoint_steps(resume)
    torch.set_num_threads(threads)
    # The environments (and a fresh run's model) are built before the run folder is touched:
    # a value they refuse leaves nothing behind.
    n_envs = config.n_envs
    norm_obs, norm_reward = config.normalize
    try:
        env = make_env(config.env_id, n_envs, config.seed * TRAIN_SEED_STRIDE, config.env_kwargs)
        eval_env = make_env(
            config.env_id, min(n_envs, config.eval_episodes), EVAL_SEED, config.env_kwargs
        )
    except ValueError as err:  # a value of env_kwargs the environment refuses
        raise ConfigError(f"hyperparams.env_kwargs: {err}") from None
    if norm_obs or norm_reward:
        gamma = config.hyperparams.get("gamma", 0.99)
        env = VecNormalize(env, gamma=gamma, norm_obs=norm_obs, norm_reward=norm_reward)
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm_obs, norm_reward=False)
    if resume is not None:
        model = load_checkpoint(algorithm_class(config.algo), resume, env, norm_obs or norm_reward)
        env = model.get_env()
        episodes.continue_run(model, env.get_attr("max_steps", [0])[0])
        print(f"resuming {resume} at {model.num_timesteps} steps")
    else:
        model = build_model(
            config.algo, config.hyperparams, env, config.seed, str(out / "tensorboard")
        )
        claim_run_folder(out, overwrite)
    previous_wall = (config.wall_time_s or 0.0) if resume is not None else 0.0
    out.mkdir(parents=True, exist_ok=True)
    for folder in (out, out / "checkpoints"):
        remove_partial_files(folder)
    every = max(config.eval_freq // n_envs, 1)
    evaluation = ValidationCallback(
        eval_env,
        n_eval_episodes=config.eval_episodes,
        eval_freq=every,
        best_model_save_path=str(out),
        log_path=str(out / "eval"),
        deterministic=True,
        verbose=0,
        callback_after_eval=after_eval,
    )
    if resume is not None:
        evaluation.continue_log(model.num_timesteps)
    stop = StopOnSignal()
    callbacks = CallbackList(
        [
            AtomicCheckpoint(max(config.checkpoint_freq // n_envs, 1), out / "checkpoints"),
            evaluation,
            stop,
        ]
    )
    config.versions = _versions()
    config.interrupted = None
    config.save(out / CONFIG_FILE)
    start = time.perf_counter()
    remaining = max(config.total_timesteps - model.num_timesteps, 0)
    # Inside, SIGINT and SIGTERM stop training and are then held until the files are written.
    with stop:
        try:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                progress_bar=progress,
                reset_num_timesteps=resume is None,
                tb_log_name=config.algo,
            )
        except ValueError as err:
            if not diverged(err):
                raise
            raise TrainingDiverged(divergence(config, model.num_timesteps, out)) from None
        wall = time.perf_counter() - start
        config.wall_time_s = round(wall + previous_wall, 1)
        config.timesteps = int(model.num_timesteps)
        if stop.received is not None:
            checkpoint = save_checkpoint(model, out / "checkpoints")
            config.interrupted = {
                "signal": signal_name(stop.received),
                "checkpoint": str(checkpoint),
            }
            config.save(out / CONFIG_FILE)
            print(
                f"{signal_name(stop.received)}: stopped at {model.num_timesteps} steps; "
                f"checkpoint {checkpoint}; continue with --resume {checkpoint}",
                file=sys.stderr,
            )
            raise SystemExit(128 + stop.received)
        atomic_write(out / MODEL_FILE, model.save)
        if norm_obs or norm_reward:
            atomic_write(out / NORMALIZER_FILE, lambda p: env.save(str(p)))
        config.save(out / CONFIG_FILE)
    print(
        json.dumps(
            {
                "model": str(out / MODEL_FILE),
                "timesteps": model.num_timesteps,
                "wall_s": round(wall, 1),
            }
        )
    )
    if stop.received is not None:  # it came while the final model was being written
        print(f"{signal_name(stop.received)}: after training had finished", file=sys.stderr)
        raise SystemExit(128 + stop.received)
    return out / MODEL_FILE


#: What a training run writes into its folder.
RUN_FILES = (CONFIG_FILE, MODEL_FILE, NORMALIZER_FILE, "best_model.zip")
RUN_FOLDERS = ("checkpoints", "eval", "tensorboard")


def claim_run_folder(out: Path, overwrite: bool) -> None:
    """Makes ``out`` ready for a fresh run: ``SystemExit`` if it holds a run's files (unless
    ``overwrite``, which removes them)."""
    found = [name for name in (*RUN_FILES, *RUN_FOLDERS) if (out / name).exists()]
    if not found:
        return
    if not overwrite:
        raise SystemExit(
            f"error: {str(out)!r} already holds a training run ({', '.join(found)}): train into "
            "another --out, continue it with --resume CHECKPOINT, or pass --overwrite to "
            "replace it"
        )
    for name in found:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


def resume_config(
    checkpoint: Path,
    command: str,
    *,
    timesteps: int | None = None,
    eval_freq: int | None = None,
    eval_episodes: int | None = None,
    checkpoint_freq: int | None = None,
) -> tuple[TrainConfig, Path]:
    """The saved config of the run ``checkpoint`` belongs to and that run's folder, to continue
    it: ``timesteps`` sets a new total, the other settings replace the saved ones where given,
    and ``command`` is listed under ``resumed_with`` (the run keeps its own command)."""
    from agents.checkpoints import checkpoint_steps

    out = checkpoint.parent.parent
    if not checkpoint.is_file():
        raise SystemExit(f"error: checkpoint {str(checkpoint)!r} does not exist")
    checkpoint_steps(checkpoint)
    if not (out / CONFIG_FILE).is_file():
        raise SystemExit(f"error: {str(out / 'config.yml')!r} is missing: not a training run")
    config = TrainConfig.load(out / CONFIG_FILE)
    if timesteps is not None:
        config.hyperparams["n_timesteps"] = timesteps
    for name, value in (
        ("eval_freq", eval_freq),
        ("eval_episodes", eval_episodes),
        ("checkpoint_freq", checkpoint_freq),
    ):
        if value is not None:
            setattr(config, name, value)
    config.resumed_with.append(command)
    return config, out


def signal_name(signum: int) -> str:
    import signal

    return signal.Signals(signum).name


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import exo_env

    versions = {
        "exo_env": exo_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }
    return {k: str(v) for k, v in versions.items()}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="exo-train",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    p.add_argument("--algo", choices=tuple(ALGORITHMS), default="ppo")
    p.add_argument("--env", default="exo_env/BowdenForceResidual-v0", help="environment id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, help="override n_envs")
    p.add_argument(
        "--conf-file",
        metavar="PATH",
        help="own hyperparameter YAML keyed by env id, in the format of "
        "agents/hyperparams/<algo>.yml (default: that file)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a hyperparameter (YAML 1.2 value; dotted keys for nested entries)",
    )
    p.add_argument("--out", help="output folder (default runs/<algo>_<env>_s<seed>)")
    p.add_argument("--resume", help="checkpoint .zip to continue from")
    p.add_argument(
        "--eval-freq",
        type=int,
        help="env steps between evaluations (default 20000; on --resume the run's own)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        help="episodes per evaluation (default 8; on --resume the run's own)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int,
        help="env steps between checkpoints (default 50000; on --resume the run's own)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace a run already in the output folder"
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def overrides(items: Sequence[str] | None) -> list[tuple[str, Any]]:
    """``--set key=value`` arguments as (key, value) pairs, each value parsed as YAML 1.2
    (``learning_rate=1e-4`` is a number)."""
    pairs = []
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"error: --set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        if not key or any(not part for part in key.split(".")):
            raise SystemExit(f"error: --set {item!r}: the key is empty or has an empty part")
        try:
            pairs.append((key, load_yaml(value)))
        except yaml.YAMLError as err:
            problem = " ".join(str(err).split())
            raise SystemExit(
                f"error: --set {key}: {value!r} is not a YAML value ({problem})"
            ) from None
    return pairs


#: The allowed ranges of the command line's integer options (those of ``config.yml``'s keys,
#: :data:`agents.config.LIMITS`, and of training: at most ``TRAIN_SEED_STRIDE`` environments).
OPTION_LIMITS = {
    "--timesteps": LIMITS["hyperparams.n_timesteps"],
    "--n-envs": (1, TRAIN_SEED_STRIDE),
    "--eval-freq": LIMITS["eval_freq"],
    "--eval-episodes": LIMITS["eval_episodes"],
    "--checkpoint-freq": LIMITS["checkpoint_freq"],
    "--threads": (1, None),
}


def main(argv: list[str] | None = None) -> None:
    p = parser()
    args = p.parse_args(argv)
    if args.seed < 0 or args.seed >= SEED_LIMIT:
        p.error(f"--seed must be in [0, {SEED_LIMIT}), got {args.seed}")
    for option, (low, high) in OPTION_LIMITS.items():
        value = getattr(args, option.removeprefix("--").replace("-", "_"))
        problem = None if value is None else out_of_range(option, value, low, high)
        if problem:
            p.error(problem)
    if args.resume and (args.set or args.conf_file):
        p.error(
            "--set and --conf-file apply to a fresh run: a resumed run keeps its config.yml "
            "(--timesteps, --eval-freq, --eval-episodes and --checkpoint-freq may change)"
        )
    command = " ".join(["python -m agents.train", *(sys.argv[1:] if argv is None else argv)])
    settings = {
        k: v
        for k, v in (
            ("eval_freq", args.eval_freq),
            ("eval_episodes", args.eval_episodes),
            ("checkpoint_freq", args.checkpoint_freq),
        )
        if v is not None
    }
    try:
        pairs = overrides(args.set)
        resume: Path | None = None
        if args.resume:
            resume = Path(args.resume)
            config, out = resume_config(resume, command, timesteps=args.timesteps, **settings)
        else:
            config = TrainConfig.resolve(
                args.algo,
                args.env,
                args.seed,
                pairs,
                timesteps=args.timesteps,
                n_envs=args.n_envs,
                hyperparams_file=Path(args.conf_file) if args.conf_file else None,
                overrides_source="--set",
                command=command,
                **settings,
            )
            name = f"{config.algo}_{config.env_id.split('/')[-1]}_s{config.seed}"
            out = Path(args.out) if args.out else Path("runs") / name
        train(
            config,
            out,
            resume=resume,
            overwrite=args.overwrite,
            threads=args.threads,
            progress=not args.no_progress,
        )
    except ConfigError as err:  # a bad --set value or a run's config.yml that cannot be used
        p.error(str(err))
    except TrainingDiverged as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    except SystemExit as err:  # a check before training began (the run folder, a checkpoint)
        if isinstance(err.code, str):
            p.error(err.code.removeprefix("error: "))
        raise


if __name__ == "__main__":
    main()
