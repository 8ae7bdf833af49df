"""Training that diverged: an update that left the policy unusable stops the run with a message
that says when and what to change, instead of torch's traceback from deep inside SB3."""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Any


class TrainingDiverged(RuntimeError):
    """Training stopped because an update left the policy unusable (the message says when)."""


def diverged(err: BaseException) -> bool:
    """Whether ``err`` is torch's refusal to build a distribution from invalid parameters (a
    ``ValueError`` raised inside ``torch.distributions``): what a diverged update leads to."""
    frames = traceback.extract_tb(err.__traceback__)
    return isinstance(err, ValueError) and any(
        "torch/distributions/" in Path(f.filename).as_posix() for f in frames
    )


def divergence(config: Any, step: int, out: Path) -> str:
    """The message for a run of ``config`` (a :class:`agents.config.TrainConfig`) that diverged
    at ``step``, its folder ``out``."""
    rate = config.hyperparams.get("learning_rate", "the default")
    clip = " or max_grad_norm" if config.algo == "ppo" else ""
    return (
        f"training diverged at step {step}: after an update the policy's action distribution "
        f"has invalid parameters (NaN, or a standard deviation of 0); lower learning_rate (now "
        f"{rate!r}){clip}. Checkpoints up to then are in {out / 'checkpoints'}"
    )
