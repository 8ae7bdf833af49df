"""Hyperparameters that change over training: a number (a constant) or ``"lin_<value>"``, a
linear fall from ``value`` at the first update to 0 at the last (rl-baselines3-zoo's notation;
stable-baselines3's ``LinearSchedule``, which it calls with the progress remaining: 1 at the
start, 0 at the end). The run's ``config.yml`` records the setting as written; training turns it
into what stable-baselines3 takes (:func:`schedule`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from agents.config import ALGORITHMS, ConfigError

#: The hyperparameters that take a schedule, with the algorithms whose constructors take them.
SCHEDULES: dict[str, tuple[str, ...]] = {
    "learning_rate": tuple(ALGORITHMS),
    "clip_range": ("ppo",),
}
#: The prefix of a linear schedule.
LINEAR = "lin_"


def schedule_start(name: str, value: Any) -> float:
    """The value at the start of training of the schedule ``value`` of the hyperparameter
    ``name`` (a positive number or ``"lin_<positive number>"``); :class:`ConfigError` naming
    ``name`` and what it takes for anything else."""
    number = value
    if isinstance(value, str) and value.startswith(LINEAR):
        try:
            number = float(value.removeprefix(LINEAR))
        except ValueError:
            number = None
    ok = isinstance(number, (int, float)) and not isinstance(number, bool)
    if not ok or not math.isfinite(number) or number <= 0:
        raise ConfigError(
            f"hyperparams.{name} must be a positive number or {LINEAR}<positive number> (a "
            f"linear fall to 0 over training, e.g. {LINEAR}3e-4), got {value!r}"
        )
    return float(number)


def schedule(name: str, value: Any) -> Any:
    """What stable-baselines3 takes for the hyperparameter ``name`` set to ``value``: the number
    itself, or for ``"lin_<v>"`` its ``LinearSchedule`` from ``v`` at the first update to 0 at
    the last (:func:`schedule_start` checks the value)."""
    start = schedule_start(name, value)
    if not isinstance(value, str):
        return value
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(start, 0.0, 1.0)


def check_schedules(algo: str, hyperparams: Mapping[str, Any]) -> None:
    """:class:`ConfigError` for the first scheduled hyperparameter of ``hyperparams`` (a run of
    ``algo``) whose value is not a positive number or ``lin_<positive number>``."""
    for name in scheduled(algo, hyperparams):
        schedule_start(name, hyperparams[name])


def scheduled(algo: str, hyperparams: Mapping[str, Any]) -> list[str]:
    """The entries of ``hyperparams`` that are schedules for a run of ``algo``."""
    return [name for name, algos in SCHEDULES.items() if name in hyperparams and algo in algos]
