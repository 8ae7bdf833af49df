"""Safe training runs: SIGINT/SIGTERM save a checkpoint, --resume continues it, and a corrupt
checkpoint is a clear error that never replaces the last good one."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import train

ENV = "exo_env/BowdenForceResidual-v0"


def start(out: Path, algo: str, normalize: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "agents.train", "--algo", algo, "--env", ENV, "--seed", "2"]
    args += ["--timesteps", "1000000", "--n-envs", "2", "--eval-freq", "256"]
    args += ["--eval-episodes", "1", "--checkpoint-freq", "512", "--no-progress"]
    args += ["--set", f"normalize={normalize}", "--set", "batch_size=64"]
    if algo == "ppo":
        args += ["--set", "n_steps=128"]
    else:
        args += ["--set", "learning_starts=128"]
    return subprocess.Popen([*args, "--out", str(out)], stderr=subprocess.PIPE, text=True)


def _unpickle(path: Path):
    import pickle

    with path.open("rb") as f:
        return pickle.load(f)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.2)


@pytest.mark.parametrize(("algo", "sig"), [("sac", signal.SIGINT), ("ppo", signal.SIGTERM)])
def test_signal_saves_a_checkpoint_and_resume_continues(tmp_path, algo, sig):
    out = tmp_path / "run"
    proc = start(out, algo, "true")
    # Interrupt after the second evaluation, so that the log has something to continue.
    wait_for(out / "checkpoints" / "rl_model_512_steps.zip", proc)
    wait_for(out / "eval" / "evaluations.npz", proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and f"{sig.name}: stopped at" in err
    config = yaml.safe_load((out / "config.yml").read_text())
    checkpoint = Path(config["interrupted"]["checkpoint"])
    steps = config["timesteps"]
    assert checkpoint.is_file() and checkpoint.name == f"rl_model_{steps}_steps.zip"
    assert not list((out / "checkpoints").glob(".*partial*"))
    before = np.load(out / "eval" / "evaluations.npz")["timesteps"]

    from stable_baselines3 import PPO, SAC

    cls = {"sac": SAC, "ppo": PPO}[algo]
    stats = _unpickle(out / "checkpoints" / f"rl_model_vecnormalize_{steps}_steps.pkl")
    train.main(
        ["--resume", str(checkpoint), "--timesteps", str(steps + 512), "--no-progress"]
        + ["--eval-freq", "256", "--eval-episodes", "1"]
    )
    final = yaml.safe_load((out / "config.yml").read_text())
    assert "interrupted" not in final
    assert final["timesteps"] >= steps + 512 > steps
    after = np.load(out / "eval" / "evaluations.npz")["timesteps"]
    np.testing.assert_array_equal(after[: len(before)], before)  # the log continues
    assert after[-1] > before[-1]
    model = cls.load(out / "model.zip", device="cpu")
    assert model.num_timesteps == final["timesteps"]
    resumed = _unpickle(out / "vecnormalize.pkl")
    assert resumed.obs_rms.count > stats.obs_rms.count  # normaliser statistics carried on
    if algo == "sac":
        last = sorted((out / "checkpoints").glob("rl_model_replay_buffer_*"))
        assert last, "the replay buffer is checkpointed"


def usage_error(capsys, argv: list[str]) -> str:
    """The message of the usage error (exit status 2) that exo-train gives for ``argv``."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        train.main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    return err.strip().splitlines()[-1]


def test_a_corrupt_checkpoint_is_a_clear_error_and_replaces_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--algo", "ppo", "--env", ENV, "--timesteps", "512", "--n-envs", "2"]
    args += ["--set", "n_steps=128", "--set", "batch_size=64", "--checkpoint-freq", "256"]
    train.main(
        [*args, "--eval-freq", "256", "--eval-episodes", "1", "--out", str(out), "--no-progress"]
    )
    good = out / "checkpoints" / "rl_model_512_steps.zip"
    truncated = out / "checkpoints" / "rl_model_768_steps.zip"
    truncated.write_bytes(good.read_bytes()[:1000])
    companion = out / "checkpoints" / "rl_model_vecnormalize_768_steps.pkl"
    companion.write_bytes(
        (out / "checkpoints" / "rl_model_vecnormalize_512_steps.pkl").read_bytes()
    )
    snapshot = {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir()}
    message = usage_error(capsys, ["--resume", str(truncated), "--no-progress"])
    assert "the checkpoint is truncated or corrupt" in message
    assert {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir()} == snapshot
    companion.unlink()
    message = usage_error(capsys, ["--resume", str(truncated), "--no-progress"])
    assert "rl_model_vecnormalize_768_steps.pkl' is missing" in message
    missing = str(out / "checkpoints" / "rl_model_9_steps.zip")
    assert "does not exist" in usage_error(capsys, ["--resume", missing])
    message = usage_error(capsys, ["--resume", str(out / "model.zip"), "--no-progress"])
    assert "not a checkpoint" in message


def _partial_files(folder: Path) -> list[Path]:
    return list(folder.glob(".*partial*")) if folder.is_dir() else []


@pytest.mark.parametrize("second", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_second_signal_is_held_until_the_stop_checkpoint_is_written(tmp_path, second):
    """Ctrl-C, then Ctrl-C (or SIGTERM) again while the stop checkpoint is being written: the
    checkpoint is completed, the process says why it waits and exits once it is written."""
    out = tmp_path / "run"
    proc = start(out, "sac", "true")
    folder = out / "checkpoints"
    wait_for(folder / "rl_model_512_steps.zip", proc)
    while _partial_files(folder):  # not during a periodic checkpoint
        time.sleep(0.001)
    proc.send_signal(signal.SIGINT)
    # The stop checkpoint stages its files (the replay buffer first) under temporary names:
    # the second signal comes while one of them is being written.
    deadline = time.monotonic() + 60
    while not _partial_files(folder):
        assert proc.poll() is None, "exited before the stop checkpoint was seen being written"
        assert time.monotonic() < deadline, "the stop checkpoint was never seen being written"
        time.sleep(0.0005)
    proc.send_signal(second)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "Traceback" not in err and "SIGINT: stopped at" in err
    held = [line for line in err.splitlines() if "held until the checkpoint" in line]
    assert held == [
        f"{second.name}: held until the checkpoint being written is complete; exiting then"
    ], err
    config = yaml.safe_load((out / "config.yml").read_text())
    checkpoint = Path(config["interrupted"]["checkpoint"])
    steps = config["timesteps"]
    assert checkpoint.is_file()
    for side in ("replay_buffer", "vecnormalize"):
        assert (folder / f"rl_model_{side}_{steps}_steps.pkl").is_file(), side
    assert not _partial_files(folder)
    # A temporary file a kill left behind is never taken and goes when training starts again.
    stale = folder / f".rl_model_replay_buffer_{steps + 64}_steps.x1y2.partial.pkl"
    stale.write_bytes(b"half a buffer")
    train.main(
        ["--resume", str(checkpoint), "--timesteps", str(steps + 256), "--no-progress"]
        + ["--eval-freq", "256", "--eval-episodes", "1"]
    )
    assert yaml.safe_load((out / "config.yml").read_text())["timesteps"] >= steps + 256
    assert not stale.exists()


def _sac_model(out: Path):
    """A small SAC model with a few hundred transitions in its buffer."""
    from agents import config as train_config

    hyperparams = train_config.load_hyperparams("sac", ENV)
    hyperparams.update({"learning_starts": 64, "batch_size": 32, "buffer_size": 2000})
    env = train.make_env(ENV, 2, 0, hyperparams["env_kwargs"])
    model = train.build_model("sac", hyperparams, env, 0, None)
    model.learn(total_timesteps=128)
    return model


@pytest.mark.parametrize("fails_at", ["writing the model", "renaming the model"])
def test_a_save_cut_short_never_pairs_a_model_with_another_saves_buffer(
    tmp_path, monkeypatch, fails_at
):
    """A save at a step count that already has a checkpoint (the stop checkpoint at the
    periodic one's step, training after a resume from an earlier one) that dies part-way
    leaves either the old checkpoint whole or no model file at that step: never the old model
    beside the new buffer, nor a temporary file."""
    from agents import checkpoints

    folder = tmp_path / "checkpoints"
    model = _sac_model(tmp_path)
    paths = checkpoints.checkpoint_paths(folder, int(model.num_timesteps))
    checkpoints.save_checkpoint(model, folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    model.replay_buffer.rewards[:] += 1.0  # the next save's buffer differs from this one
    if fails_at == "writing the model":

        def broken_save(path, *args, **kwargs):
            Path(path).write_bytes(b"half a model")
            raise OSError("disk full")

        monkeypatch.setattr(model, "save", broken_save)
    else:
        replace = checkpoints.os.replace

        def broken_replace(src, dst):
            if Path(dst) == paths["model"]:
                raise OSError("killed")
            replace(src, dst)

        monkeypatch.setattr(checkpoints.os, "replace", broken_replace)
    with pytest.raises(OSError):
        checkpoints.save_checkpoint(model, folder)
    assert not _partial_files(folder)
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    if fails_at == "writing the model":
        assert after == before  # nothing was renamed: the old checkpoint is whole
    else:
        assert paths["model"].name not in after  # no model beside the new buffer
        assert after[paths["replay_buffer"].name] != before[paths["replay_buffer"].name]


def _episodes_stepped(monkeypatch) -> list[list[list[dict]]]:
    """Records, for every training run started after this call, the episodes each training
    environment is stepped through (each episode by its parameters), as the environments
    themselves report them."""
    from exo_env.sb3 import RustVecEnv

    runs: list[list[list[dict]]] = []
    made = train.make_env
    training: list[RustVecEnv] = []

    def make_env(env_id, n_envs, seed, env_kwargs):
        env = made(env_id, n_envs, seed, env_kwargs)
        if seed < train.EVAL_SEED:  # the training environments, not the validation ones
            training.append(env.unwrapped)
            runs.append([[] for _ in range(n_envs)])
        return env

    step_wait = RustVecEnv.step_wait

    def spy(self):
        if training and self is training[-1]:
            for i, params in enumerate(self.get_attr("params")):
                seen = runs[-1][i]
                if not seen or seen[-1] != params:
                    seen.append(params)
        return step_wait(self)

    monkeypatch.setattr(train, "make_env", make_env)
    monkeypatch.setattr(RustVecEnv, "step_wait", spy)
    return runs


def _short_episode_run(out: Path, seed: int = 1) -> list[str]:
    args = ["--algo", "ppo", "--env", ENV, "--seed", str(seed), "--timesteps", "1024"]
    args += ["--n-envs", "2", "--set", "n_steps=128", "--set", "batch_size=64"]
    args += ["--set", "env_kwargs.episode_seconds=0.1", "--checkpoint-freq", "512"]
    args += ["--eval-freq", "100000", "--eval-episodes", "1", "--no-progress"]
    return [*args, "--out", str(out)]


def test_training_environments_start_from_the_runs_seed_block(tmp_path, monkeypatch):
    from exo_env.sb3 import RustVecEnv
    from exo_env.seeds import TRAIN_SEED_STRIDE

    runs = _episodes_stepped(monkeypatch)
    train.main(_short_episode_run(tmp_path / "run", seed=3))
    config = yaml.safe_load((tmp_path / "run" / "config.yml").read_text())
    reference = RustVecEnv(
        ENV, num_envs=2, seed=3 * TRAIN_SEED_STRIDE, **config["hyperparams"]["env_kwargs"]
    )
    reference.reset()
    assert [episodes[0] for episodes in runs[0]] == reference.get_attr("params")


def test_resume_continues_the_episodes_instead_of_repeating_them(tmp_path, monkeypatch):
    """Resumed from its checkpoint at 512 steps, a run is stepped through the episodes its
    environments would have started next, not again through its first ones."""
    runs = _episodes_stepped(monkeypatch)
    out = tmp_path / "run"
    train.main(_short_episode_run(out))
    checkpoint = out / "checkpoints" / "rl_model_512_steps.zip"
    assert checkpoint.is_file()
    # The episodes each environment had started by the checkpoint (256 steps each, 100-step
    # episodes unless one ended early): counted from a rerun of the first 512 steps.
    train.main([*_short_episode_run(tmp_path / "first"), "--timesteps", "512"])
    started = [len(episodes) for episodes in runs[1]]
    assert min(started) >= 3
    train.main(["--resume", str(checkpoint), "--no-progress"])
    first, resumed = runs[0], runs[2]
    for i in range(2):
        assert runs[1][i] == first[i][: started[i]]  # the same run, stopped at 512 steps
        assert resumed[i][0] not in first[i][: started[i]], f"env {i} repeats an episode"
        # the next episode of the environment's sequence, and the ones after it
        n = min(len(resumed[i]), len(first[i]) - started[i])
        assert n >= 1 and resumed[i][:n] == first[i][started[i] : started[i] + n]
