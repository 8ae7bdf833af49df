"""The training environments' episodes: which seeds start them, and continuing them on resume.

Training run ``k`` seeds environment ``i`` once, at the run's first reset, with
``k · TRAIN_SEED_STRIDE + i`` (:mod:`exo_env.seeds`); every later episode of that environment
comes from its own sequence (an episode of an exo-env environment depends only on the seed and
the number of resets since). :class:`EpisodeSequence` owns that scheme (for the validation
environments too, from ``VALIDATION_SEED``): it counts the
episodes each environment has started, a checkpoint records the counts, and a resumed run
advances every environment past the episodes it has already seen, so that training after a
resume sees new episodes, never the run's first ones again, from the same seeds (the seed
blocks stay as they are).

stable-baselines3 seeds an algorithm's environment with the algorithm's own seed when it
builds or loads a model (environment ``i`` would get ``seed + i``, and every run's
environments would overlap with the next run's); here that call leaves the scheme's seeds in
place.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

#: The model attribute (saved inside a checkpoint's model file) with the episodes each training
#: environment had started when the checkpoint was written.
RECORD = "training_episodes"


class EpisodeSequence(VecEnvWrapper):
    """Environments seeded once from ``base_seed`` (environment ``i`` from ``base_seed + i``,
    at the first reset), each continuing its own episode sequence after that.

    Attributes:
        started: episodes each environment has started (its resets, the autoresets included).
    """

    def __init__(self, venv: VecEnv, base_seed: int) -> None:
        super().__init__(venv)
        self.base_seed = int(base_seed)
        self.started = np.zeros(self.num_envs, dtype=np.int64)
        self._skip: np.ndarray | None = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """The scheme's seeds: stable-baselines3's model seed does not reseed the episodes."""
        return [self.base_seed + i for i in range(self.num_envs)]

    def continue_after(self, started: Sequence[int]) -> None:
        """Makes the next reset start, in environment ``i``, the episode after the first
        ``started[i]`` of its sequence (a resumed run continues where its checkpoint was)."""
        counts = np.asarray(started, dtype=np.int64)
        if counts.shape != (self.num_envs,) or np.any(counts < 0):
            raise ValueError(
                f"episode counts must be {self.num_envs} non-negative integers, got {started!r}"
            )
        self._skip = counts

    def reset(self) -> Any:
        first = not self.started.any()
        if first:
            self.venv.seed(self.base_seed)
        obs = self.venv.reset()
        self.started += 1
        if first and self._skip is not None:
            obs = self._advance(obs, self._skip)
            self._skip = None
        return obs

    def _advance(self, obs: Any, skip: np.ndarray) -> np.ndarray:
        """Resets every environment ``i`` ``skip[i]`` more times (all together while they can)."""
        for _ in range(int(skip.min())):
            obs = self.venv.reset()
        self.started += skip.min()
        out = np.array(obs, copy=True)
        for i in np.flatnonzero(skip > skip.min()).tolist():
            for _ in range(int(skip[i] - skip.min())):
                out[i] = self.venv.env_method("reset", indices=[i])[0][0]
            self.started[i] += skip[i] - skip.min()
        return out

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        self.started += dones.astype(np.int64)  # an ended episode was reset in the same step
        return obs, rewards, dones, infos


def find(env: Any) -> EpisodeSequence | None:
    """The :class:`EpisodeSequence` in the wrapper chain of ``env``, if any."""
    while env is not None:
        if isinstance(env, EpisodeSequence):
            return env
        env = getattr(env, "venv", None)
    return None


def record(model: Any) -> None:
    """Stores the episode counts of ``model``'s training environments on the model (saved with
    it as :data:`RECORD`)."""
    episodes = find(model.get_env())
    if episodes is not None:
        setattr(model, RECORD, [int(n) for n in episodes.started])


def continue_run(model: Any, steps_per_episode: int) -> None:
    """Makes ``model``'s training environments continue after the episodes its checkpoint
    recorded. A checkpoint written before the counts were recorded continues after the
    episodes its step count allows (every episode taken as full length: a lower bound)."""
    episodes = find(model.get_env())
    if episodes is None:
        return
    counts = getattr(model, RECORD, None)
    if counts is None:
        done = int(model.num_timesteps) // (episodes.num_envs * max(int(steps_per_episode), 1))
        counts = [done + 1] * episodes.num_envs
    episodes.continue_after(counts)
