"""Trains an SB3 agent (PPO, SAC or TD3) on a BowdenForce environment.

    python -m agents.train --algo ppo --env exo_env/BowdenForceResidual-v0 --seed 0
    exo-train --algo sac --env exo_env/BowdenForce-v0 --seed 1 --timesteps 50000
    python -m agents.train --resume runs/<run>/checkpoints/rl_model_40000_steps.zip

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` keyed by env id (``--set key=value``
overrides one, the value parsed as YAML). Training runs on a batched ``RustVecEnv`` under
``VecMonitor`` (and ``VecNormalize`` where the config asks for it). An evaluation callback
runs on held-out validation conditions — randomised episodes whose seeds (from 10⁹ up) never
occur in training (training environment ``i`` of seed ``s`` starts from ``s·10⁴ + i``) — and
keeps the best model; ``agents.evaluate`` tests on another held-out set (seeds from 2·10⁹).
Checkpoints (with replay buffer and normaliser statistics, each written to a temporary file and
renamed, so a checkpoint is complete or absent), tensorboard logs, a progress bar, and the
resolved config next to the model; ``--resume`` continues a checkpoint with its step count,
replay buffer, normaliser and evaluation log (``--timesteps`` sets a new total). SIGINT or
SIGTERM stops training at the next step, saves a checkpoint, prints the ``--resume`` command
and exits with status 128 + the signal number.

Residual-learning practice (Silver et al. 2018, "Residual Policy Learning"): with
``zero_init_actor`` the actor's last layer starts at zero, so a residual agent starts exactly at
its base controller.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from exo_env.seeds import TEST_SEED as TEST_SEED
from exo_env.seeds import TRAIN_SEED_STRIDE, VALIDATION_SEED

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")
#: First seed of the validation conditions of the evaluation callback (model selection), and
#: of the test conditions of ``agents.evaluate``; neither set occurs in training.
EVAL_SEED = VALIDATION_SEED


def load_hyperparams(algo: str, env_id: str, overrides: list[str] | None = None) -> dict[str, Any]:
    """The config of ``env_id`` in ``{algo}.yml`` with ``key=value`` overrides (YAML values)."""
    path = HYPERPARAMS / f"{algo}.yml"
    with path.open() as f:
        table = yaml.safe_load(f)
    if env_id not in table:
        raise SystemExit(
            f"error: {path} has no entry for env id {env_id!r}; entries: {sorted(table)}"
        )
    config = dict(table[env_id])
    for item in overrides or []:
        if "=" not in item:
            raise SystemExit(f"error: --set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        set_dotted(config, key, yaml.safe_load(value))
    return config


def set_dotted(config: dict[str, Any], key: str, value: Any) -> None:
    """Sets ``config[key]``; a dotted key (``env_kwargs.residual_scale``) sets a nested entry."""
    *parents, last = key.split(".")
    node = config
    for name in parents:
        child = node.get(name)
        if child is None:
            child = node[name] = {}
        if not isinstance(child, dict):
            raise SystemExit(f"error: --set {key}: {name!r} is not a mapping")
        node = child
    node[last] = value


def make_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any]):
    from stable_baselines3.common.vec_env import VecMonitor

    from exo_env.sb3 import RustVecEnv

    return VecMonitor(RustVecEnv(env_id, num_envs=n_envs, seed=seed, **env_kwargs))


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
            import copy

            held = [copy.deepcopy(m.state_dict()) for m in self._actor_modules()]
            super().train(gradient_steps, batch_size)
            for module, state in zip(self._actor_modules(), held, strict=True):
                module.load_state_dict(state)

        def _actor_modules(self):
            return [m for m in (self.actor, getattr(self, "actor_target", None)) if m is not None]

    Warmup.__name__ = cls.__name__
    return Warmup


ALGO_KEYS = {
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "zero_init_actor",
    "env_kwargs",
    "action_noise_std",
    "critic_warmup",
}


def normalize_flags(value: Any) -> tuple[bool, bool]:
    """``(norm_obs, norm_reward)`` of the ``normalize`` setting: ``true`` (both), ``"reward"``
    (returns only: the policy then needs no statistics at inference) or ``"obs"``."""
    table = {True: (True, True), "reward": (False, True), "obs": (True, False)}
    if value not in table or isinstance(value, int) and not isinstance(value, bool):
        raise SystemExit(f"error: normalize must be false, true, 'reward' or 'obs', got {value!r}")
    return table[value]


def build_model(algo: str, config: dict[str, Any], env, seed: int, tensorboard: str | None):
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    warmup = int(config.get("critic_warmup") or 0)
    if warmup:
        if algo == "ppo":
            raise SystemExit("error: critic_warmup applies to the off-policy algorithms (sac, td3)")
        cls = with_warmup(cls)
        cls.warmup_steps = warmup
    kwargs = {k: v for k, v in config.items() if k not in ALGO_KEYS}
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
    if config.get("zero_init_actor"):
        zero_init_actor(model)
    return model


def train(
    args: argparse.Namespace, argv_used: list[str] | None = None, after_eval: Any = None
) -> Path:
    """Trains as the command line says; ``after_eval`` (an SB3 callback) runs after every
    evaluation (``self.parent`` is the ``EvalCallback``). Returns the final model's path."""
    import torch
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import AtomicCheckpoint, StopOnSignal, atomic_write, save_checkpoint

    torch.set_num_threads(args.threads)
    resume = Path(args.resume) if args.resume else None
    if resume is not None:
        out = resume.parent.parent
        if not resume.is_file():
            raise SystemExit(f"error: checkpoint {str(resume)!r} does not exist")
        checkpoint_steps(resume)
        if not (out / "config.yml").is_file():
            raise SystemExit(f"error: {str(out / 'config.yml')!r} is missing: not a training run")
        saved = yaml.safe_load((out / "config.yml").read_text())
        algo, env_id, seed = saved["algo"], saved["env_id"], saved["seed"]
        config = saved["hyperparams"]
        if args.timesteps is not None:
            config["n_timesteps"] = args.timesteps
        previous_wall = float(saved.get("wall_time_s", 0.0))
    else:
        previous_wall = 0.0
        algo, env_id, seed = args.algo, args.env, args.seed
        config = load_hyperparams(algo, env_id, args.set)
        if args.timesteps is not None:
            config["n_timesteps"] = args.timesteps
        if args.n_envs is not None:
            config["n_envs"] = args.n_envs
        name = f"{algo}_{env_id.split('/')[-1]}_s{seed}"
        out = Path(args.out) if args.out else Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    n_envs = int(config["n_envs"])
    env_kwargs = dict(config.get("env_kwargs") or {})
    env = make_env(env_id, n_envs, seed * TRAIN_SEED_STRIDE, env_kwargs)
    eval_env = make_env(env_id, min(n_envs, args.eval_episodes), EVAL_SEED, env_kwargs)
    if config.get("normalize"):
        norm_obs, norm_reward = normalize_flags(config["normalize"])
        env = VecNormalize(
            env, gamma=config.get("gamma", 0.99), norm_obs=norm_obs, norm_reward=norm_reward
        )
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm_obs, norm_reward=False)
    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    if resume is not None:
        model = load_checkpoint(cls, resume, env, bool(config.get("normalize")))
        env = model.get_env()
        print(f"resuming {resume} at {model.num_timesteps} steps")
    else:
        model = build_model(algo, config, env, seed, str(out / "tensorboard"))
    total = int(config["n_timesteps"])
    every = max(args.eval_freq // n_envs, 1)
    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=every,
        best_model_save_path=str(out),
        log_path=str(out / "eval"),
        deterministic=True,
        verbose=0,
        callback_after_eval=after_eval,
    )
    if resume is not None:
        continue_evaluations(evaluation, out / "eval" / "evaluations.npz", model.num_timesteps)
    stop = StopOnSignal()
    callbacks = CallbackList(
        [
            AtomicCheckpoint(max(args.checkpoint_freq // n_envs, 1), out / "checkpoints"),
            evaluation,
            stop,
        ]
    )
    resolved = {
        "algo": algo,
        "env_id": env_id,
        "seed": seed,
        "hyperparams": config,
        "command": " ".join(["python -m agents.train", *(argv_used or [])]),
        "train_seeds": f"env i starts from seed {seed * TRAIN_SEED_STRIDE} + i",
        "eval_seeds": f"held-out: env i starts from seed {EVAL_SEED} + i",
        "versions": _versions(),
    }
    if resume is not None:  # keep the run's own command; list the resumptions after it
        resolved["resumed_with"] = [*saved.get("resumed_with", []), resolved["command"]]
        resolved["command"] = saved["command"]
    write_config(out, resolved)
    start = time.perf_counter()
    remaining = max(total - model.num_timesteps, 0)
    model.learn(
        total_timesteps=remaining,
        callback=callbacks,
        progress_bar=not args.no_progress,
        reset_num_timesteps=resume is None,
        tb_log_name=algo,
    )
    wall = time.perf_counter() - start
    resolved["wall_time_s"] = round(wall + previous_wall, 1)
    resolved["timesteps"] = int(model.num_timesteps)
    if stop.received is not None:
        checkpoint = save_checkpoint(model, out / "checkpoints")
        resolved["interrupted"] = {
            "signal": signal_name(stop.received),
            "checkpoint": str(checkpoint),
        }
        write_config(out, resolved)
        print(
            f"{signal_name(stop.received)}: stopped at {model.num_timesteps} steps; checkpoint "
            f"{checkpoint}; continue with --resume {checkpoint}",
            file=sys.stderr,
        )
        raise SystemExit(128 + stop.received)
    atomic_write(out / "model.zip", model.save)
    if config.get("normalize"):
        atomic_write(out / "vecnormalize.pkl", lambda p: env.save(str(p)))
    resolved.pop("interrupted", None)
    write_config(out, resolved)
    print(
        json.dumps(
            {
                "model": str(out / "model.zip"),
                "timesteps": model.num_timesteps,
                "wall_s": round(wall, 1),
            }
        )
    )
    return out / "model.zip"


def signal_name(signum: int) -> str:
    import signal

    return signal.Signals(signum).name


def write_config(out: Path, resolved: dict[str, Any]) -> None:
    from agents.checkpoints import atomic_write

    text = yaml.safe_dump(resolved, sort_keys=False)
    atomic_write(out / "config.yml", lambda p: p.write_text(text))


def checkpoint_steps(path: Path) -> int:
    """The step count in a checkpoint's name (``rl_model_<steps>_steps.zip``)."""
    parts = path.stem.split("_")
    if len(parts) < 4 or parts[-1] != "steps" or not parts[-2].isdigit():
        raise SystemExit(
            f"error: {str(path)!r} is not a checkpoint (expected rl_model_<steps>_steps.zip)"
        )
    return int(parts[-2])


def load_checkpoint(cls, path: Path, env, normalize: bool):
    """The model of checkpoint ``path`` on ``env`` with its replay buffer and normaliser;
    ``SystemExit`` with a clear message for a missing, truncated or foreign file."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import checkpoint_paths

    if not path.is_file():
        raise SystemExit(f"error: checkpoint {str(path)!r} does not exist")
    steps = checkpoint_steps(path)
    side = checkpoint_paths(path.parent, steps)
    try:
        if normalize:
            if not side["vecnormalize"].is_file():
                raise SystemExit(
                    f"error: {str(side['vecnormalize'])!r} is missing for {str(path)!r}"
                )
            env = VecNormalize.load(str(side["vecnormalize"]), env.venv)
        model = cls.load(path, env=env, device="cpu")
        if hasattr(model, "load_replay_buffer"):
            if not side["replay_buffer"].is_file():
                raise SystemExit(
                    f"error: {str(side['replay_buffer'])!r} is missing for {str(path)!r}"
                )
            model.load_replay_buffer(side["replay_buffer"])
    except SystemExit:
        raise
    except Exception as err:  # a truncated or foreign file: zipfile, pickle or torch errors
        raise SystemExit(
            f"error: cannot resume from {str(path)!r}: the checkpoint is truncated or corrupt "
            f"({type(err).__name__}: {err})"
        ) from None
    return model


def continue_evaluations(callback, log: Path, steps: int) -> None:
    """Starts ``callback``'s evaluation log from the run's earlier evaluations (up to ``steps``)."""
    if not log.is_file():
        return
    data = np.load(log)
    keep = data["timesteps"] <= steps
    callback.evaluations_timesteps = [int(t) for t in data["timesteps"][keep]]
    callback.evaluations_results = [list(r) for r in data["results"][keep]]
    callback.evaluations_length = [list(n) for n in data["ep_lengths"][keep]]
    if callback.evaluations_results:
        callback.best_mean_reward = float(max(np.mean(r) for r in callback.evaluations_results))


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
    p = argparse.ArgumentParser(prog="exo-train", description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--env", default="exo_env/BowdenForceResidual-v0", help="environment id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, help="override n_envs")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a hyperparameter")
    p.add_argument("--out", help="output folder (default runs/<algo>_<env>_s<seed>)")
    p.add_argument("--resume", help="checkpoint .zip to continue from")
    p.add_argument("--eval-freq", type=int, default=20_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument(
        "--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints"
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    if args.seed < 0 or args.seed * TRAIN_SEED_STRIDE >= EVAL_SEED:
        parser().error(f"--seed must be in [0, {EVAL_SEED // TRAIN_SEED_STRIDE}), got {args.seed}")
    train(args, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    main()
