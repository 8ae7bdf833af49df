"""Checkpoints that survive crashes, kills and interruptions.

Every file is written to a temporary name in the same folder, flushed to disk and renamed into
place (``os.replace``, atomic on POSIX), so a file is either complete or absent: a crash or a
kill mid-write never leaves a truncated file under a checkpoint's name (a temporary file left
by a kill is named ``.NAME.*.partial.EXT``, which ``--resume`` never takes, and is removed when
training next starts in that run folder).

A checkpoint is its model file (``rl_model_<steps>_steps.zip``) and the side files beside it:
replay buffer (off-policy) and normaliser statistics. The model file is what ``--resume``
takes, and it is renamed into place last, after its side files, so a model file always has
the side files of its own save; a save at a step count that already has a checkpoint (the stop
checkpoint at the periodic one's step, or training after a resume from an earlier one) first
removes that model file, so that a save cut short between its renames leaves no model beside
side files of another save.

SIGINT and SIGTERM during training stop it at the next environment step and save a checkpoint
before the process exits (:class:`StopOnSignal`); while that checkpoint is being written a
further SIGINT or SIGTERM is held (with a message) and the process exits once it is written.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from agents import episodes

PREFIX = "rl_model"
#: The infix of temporary files (``.NAME.<random>.partial.EXT``).
PARTIAL = ".partial"


def _stage(path: Path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` for a new temporary file beside ``path``, flushed to disk; returns it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=f"{PARTIAL}{path.suffix}"
    )
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        with tmp.open("rb") as f:
            os.fsync(f.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _sync_folder(folder: Path) -> None:
    """Flushes ``folder``'s entries (the renames into it) to disk."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Calls ``write(tmp)`` for a temporary file beside ``path``, then renames it to ``path``."""
    tmp = _stage(path, write)
    try:
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    _sync_folder(path.parent)
    return path


def remove_partial_files(folder: Path) -> list[Path]:
    """Removes the temporary files a killed save left in ``folder``; returns them."""
    if not folder.is_dir():
        return []
    stale = [p for p in folder.glob(f".*{PARTIAL}.*") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def checkpoint_paths(folder: Path, steps: int) -> dict[str, Path]:
    """The files of the checkpoint at ``steps``."""
    return {
        "model": folder / f"{PREFIX}_{steps}_steps.zip",
        "replay_buffer": folder / f"{PREFIX}_replay_buffer_{steps}_steps.pkl",
        "vecnormalize": folder / f"{PREFIX}_vecnormalize_{steps}_steps.pkl",
    }


def save_checkpoint(model: Any, folder: Path) -> Path:
    """Saves model, replay buffer (off-policy) and normaliser (if any), with the episode
    counts of the training environments (:mod:`agents.episodes`); returns the model path.

    Every file is staged under a temporary name first; then the model file of an earlier save
    at this step count goes, the side files are renamed into place and the model file last.
    """
    paths = checkpoint_paths(folder, int(model.num_timesteps))
    writes: dict[str, Callable[[Path], object]] = {}
    if getattr(model, "replay_buffer", None) is not None:
        writes["replay_buffer"] = model.save_replay_buffer
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        writes["vecnormalize"] = lambda p: normalizer.save(str(p))
    episodes.record(model)
    writes["model"] = model.save
    staged: dict[str, Path] = {}
    try:
        for key, write in writes.items():
            staged[key] = _stage(paths[key], write)
        paths["model"].unlink(missing_ok=True)
        for key in ("replay_buffer", "vecnormalize"):
            if key in staged:
                os.replace(staged[key], paths[key])
            else:
                paths[key].unlink(missing_ok=True)  # not part of this save
        _sync_folder(folder)
        os.replace(staged["model"], paths["model"])
        _sync_folder(folder)
    finally:
        for tmp in staged.values():
            tmp.unlink(missing_ok=True)
    return paths["model"]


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
    """Stops training at the next step after SIGINT or SIGTERM.

    Used as a context manager around training and the writes that follow it (the stop
    checkpoint, the final model): inside, SIGINT and SIGTERM only record the first signal
    (:attr:`received`), so a second Ctrl-C or a SIGTERM never cuts a checkpoint short; the
    first of those later ones prints that the checkpoint is being written, and the caller exits
    once it is (with status ``128 + received``). The handlers are installed in the main thread
    only (signals reach no other; a Ray Tune trial runs in another one) and the previous ones
    are restored on leaving.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        super().__init__()
        self.received: int | None = None
        self.held: list[int] = []
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signum
            return
        self.held.append(signum)
        if len(self.held) == 1:
            # os.write, not print: a handler may run while the main code is inside a print.
            name = signal.Signals(signum).name
            os.write(
                sys.stderr.fileno(),
                f"{name}: held until the checkpoint being written is complete; exiting "
                "then\n".encode(),
            )

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()

    def _on_step(self) -> bool:
        return self.received is None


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

    from agents.config import ALGORITHMS
    from agents.models import CONFIG_FILE, ModelError, check_algorithm

    if not path.is_file():
        raise SystemExit(f"error: checkpoint {str(path)!r} does not exist")
    steps = checkpoint_steps(path)
    side = checkpoint_paths(path.parent, steps)
    algo = next(k for k, name in ALGORITHMS.items() if name == cls.__name__)
    try:
        check_algorithm(path, algo, repr(str(path.parent.parent / CONFIG_FILE)), "checkpoint")
    except ModelError as err:
        raise SystemExit(f"error: {err}") from None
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
