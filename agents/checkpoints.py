"""Checkpoints that survive crashes and interruptions.

Every file is written to a temporary name in the same folder and renamed into place
(``os.replace``, atomic on POSIX), so a checkpoint is either complete or absent: a crash or a
kill mid-write never leaves a truncated file under a checkpoint's name, and never overwrites
the last good one. SIGINT and SIGTERM during training stop it at the next environment step and
save a checkpoint (model, replay buffer, normaliser statistics) before the process exits.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

PREFIX = "rl_model"


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Calls ``write(tmp)`` for a temporary file beside ``path``, then renames it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        write(tmp)
        with tmp.open("rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def checkpoint_paths(folder: Path, steps: int) -> dict[str, Path]:
    """The files of the checkpoint at ``steps``."""
    return {
        "model": folder / f"{PREFIX}_{steps}_steps.zip",
        "replay_buffer": folder / f"{PREFIX}_replay_buffer_{steps}_steps.pkl",
        "vecnormalize": folder / f"{PREFIX}_vecnormalize_{steps}_steps.pkl",
    }


def save_checkpoint(model: Any, folder: Path) -> Path:
    """Saves model, replay buffer (off-policy) and normaliser (if any); returns the model path.

    The side files are written first, so a model file always has its companions.
    """
    paths = checkpoint_paths(folder, int(model.num_timesteps))
    if getattr(model, "replay_buffer", None) is not None:
        atomic_write(paths["replay_buffer"], model.save_replay_buffer)
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        atomic_write(paths["vecnormalize"], lambda p: normalizer.save(str(p)))
    return atomic_write(paths["model"], model.save)


class AtomicCheckpoint(BaseCallback):
    """Saves a checkpoint every ``every`` calls (one call per vectorised step)."""

    def __init__(self, every: int, folder: Path) -> None:
        super().__init__()
        self.every = max(int(every), 1)
        self.folder = folder

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            save_checkpoint(self.model, self.folder)
        return True


class StopOnSignal(BaseCallback):
    """Stops training at the next step after SIGINT or SIGTERM (handlers installed while
    training runs in the main thread; the previous ones are restored after)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        super().__init__()
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.received = signum

    def _on_training_start(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signals reach the main thread only (a Ray Tune trial runs in another one)
        for s in self.SIGNALS:
            self._previous[s] = signal.signal(s, self._handler)

    def _on_training_end(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()

    def _on_step(self) -> bool:
        return self.received is None
