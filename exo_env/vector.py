"""Batched environments stepped in Rust, for Gymnasium's vector API and stable-baselines3.

Both step every environment in one call into the core with the GIL released, reading the
actions from and writing into preallocated numpy arrays, with same-step autoreset inside Rust:
an environment that ends is reset at once and its final observation handed back separately.
Seed scheme: seeding the batch with ``s`` seeds environment ``i`` with ``s + i``, so
environment ``i`` is bit-identical to a single ``BowdenForceEnv`` reset with ``s + i``.

    envs = gymnasium.make_vec("exo_env/BowdenForce-v0", num_envs=1024,
                              vectorization_mode="vector_entry_point", randomize=True)
    venv = exo_env.sb3.RustVecEnv("exo_env/BowdenForce-v0", num_envs=1024, seed=0)
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from exo_env import _core
from exo_env.envs import BowdenForceEnv, BowdenForceResidualEnv, check_seed
from exo_env.options import reset_params

#: Per-environment quantities reported in the Gymnasium vector env's ``infos``.
INFO_KEYS = _core.BatchCore.INFO_FIELDS

ENV_CLASSES: dict[str, type[BowdenForceEnv]] = {
    "exo_env/BowdenForce-v0": BowdenForceEnv,
    "exo_env/BowdenForceResidual-v0": BowdenForceResidualEnv,
}


class RustBatch:
    """The core batch and its preallocated buffers (shared by both vector front ends)."""

    def __init__(
        self,
        num_envs: int,
        template: BowdenForceEnv,
        each: Sequence[BowdenForceEnv] | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an integer, got {num_envs!r}")
        self.template = template
        if each is not None:  # one configuration per environment
            self.core = _core.BatchCore.from_templates([e._core for e in each])
        else:  # the core checks the range (at least 1, within the batch memory budget)
            self.core = _core.BatchCore(int(num_envs), template._core)
        self.num_envs = len(self.core)
        dim = len(template.observation_names)
        self.obs = np.zeros((self.num_envs, dim), dtype=np.float32)
        self.final_obs = np.zeros_like(self.obs)
        self.rewards = np.zeros(self.num_envs, dtype=np.float64)
        self.terminated = np.zeros(self.num_envs, dtype=bool)
        self.truncated = np.zeros(self.num_envs, dtype=bool)
        self._stepping = threading.Lock()

    def reset(
        self,
        seeds: Sequence[int | None] | None = None,
        params: dict[str, float] | None = None,
    ) -> None:
        """Resets every environment; ``seeds[i]`` for environment ``i`` (``None``: continue)."""
        with self.exclusive("reset"):
            if params is None and seeds is not None and _consecutive(seeds):
                self.core.reset(self.obs, seed=int(seeds[0]))  # type: ignore[arg-type]
                return
            if params is None and seeds is None:
                self.core.reset(self.obs)
                return
            for i in range(self.num_envs):
                seed = None if seeds is None else seeds[i]
                seed = None if seed is None else int(seed)
                self.core.reset_one(i, self.obs[i], seed=seed, params=params)

    def step(self, actions: Any) -> None:
        """Steps every environment; the actions are checked as float64, like a single env's.

        One step at a time: a second thread's step while one runs is a ``RuntimeError`` (the
        buffers are the batch's own, so concurrent steps could only mix results).
        """
        a = np.asarray(actions)
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1), got shape {a.shape}")
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise ValueError(f"actions must be a real number array, got dtype {a.dtype}")
        a = np.ascontiguousarray(a.reshape(self.num_envs), dtype=np.float64)
        with self.exclusive("step"):
            out = (self.obs, self.rewards, self.terminated, self.truncated, self.final_obs)
            self.core.step(a, *out)

    @contextmanager
    def exclusive(self, what: str) -> Iterator[None]:
        """Holds the batch for one call; a concurrent call raises ``RuntimeError``."""
        if not self._stepping.acquire(blocking=False):
            raise RuntimeError(
                f"{what}() called while another thread is inside a call on this batch: "
                "a batch runs one call at a time (give each thread its own environments)"
            )
        try:
            yield
        finally:
            self._stepping.release()

    def params(self, index: int) -> dict[str, float]:
        return dict(self.core.params(index))


def _consecutive(seeds: Sequence[int | None]) -> bool:
    if any(s is None for s in seeds):
        return False
    first = int(seeds[0])  # type: ignore[arg-type]
    return all(int(s) == first + i for i, s in enumerate(seeds))  # type: ignore[arg-type]


def _autoreset_mode(mode: Any, allowed: Sequence[AutoresetMode]) -> AutoresetMode:
    """``mode`` as an ``AutoresetMode`` (or its string value), one of ``allowed``."""
    try:
        parsed = AutoresetMode(mode)
    except ValueError:
        parsed = None
    if parsed is None or parsed not in allowed:
        names = ", ".join(f"AutoresetMode.{m.name} ({m.value!r})" for m in allowed)
        raise ValueError(f"autoreset_mode must be one of {names}, got {mode!r}")
    return parsed


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None] | None:
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        check_seed(seed)
        return [(int(seed) + i) % 2**64 for i in range(n)]
    if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
        raise ValueError(f"seed must be an int, a list of {n} seeds or None, got {seed!r}")
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed must be an int or a list of {n} seeds, got {len(seeds)}")
    for i, s in enumerate(seeds):
        check_seed(s, f"seed[{i}]")
    return seeds


class BowdenForceVectorEnv(VectorEnv):
    """``num_envs`` BowdenForce environments stepped in Rust (Gymnasium vector API).

    Autoreset is same-step by default (``metadata["autoreset_mode"]``): when environment ``i``
    ends, the returned observation is the first of its next episode, ``infos["final_obs"][i]``
    holds the last one (``infos["_final_obs"]`` marks which). ``infos`` also carries
    per-environment arrays of ``INFO_KEYS`` (true force, reading, reference, motor-side tension,
    speed, command; after an autoreset, those of the new episode's start, the last step's being
    in ``infos["final_info"]``).

    ``autoreset_mode=AutoresetMode.NEXT_STEP`` (Gymnasium's default, which its observation
    wrappers such as ``NormalizeObservation`` require; also its string value ``"NextStep"``)
    returns the last observation in the step that ends an episode, and resets the environment
    in the next step instead of stepping it: that step ignores its action and returns the new
    episode's first observation, reward 0, neither terminated nor truncated, with that reset's
    ``INFO_KEYS``; there are no ``final_obs`` or ``final_info``. Both modes draw the same
    episodes from the same seeds. ``gymnasium.make_vec(..., vectorization_mode=
    "vector_entry_point", autoreset_mode=...)`` passes it on.

    Keywords are those of :class:`exo_env.BowdenForceEnv`. With ``conditions`` (a list of
    keyword dicts, one per environment, each updating ``kwargs``) every environment has its own
    configuration (reference, parameters, ...) and ``num_envs`` is ``len(conditions)``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    #: The autoreset modes the batch steps.
    AUTORESET_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)

    def __init__(
        self,
        num_envs: int = 1,
        env_id: str = "exo_env/BowdenForce-v0",
        *,
        conditions: Sequence[Mapping[str, Any]] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        **kwargs: Any,
    ):
        mode = _autoreset_mode(autoreset_mode, self.AUTORESET_MODES)
        if kwargs.get("render_mode") is not None:
            raise ValueError("render_mode is not supported by the batched environment")
        kwargs.pop("render_mode", None)
        if env_id not in ENV_CLASSES:
            raise ValueError(
                f"unknown environment id {env_id!r}; batched ids: {sorted(ENV_CLASSES)}"
            )
        cls = ENV_CLASSES[env_id]
        if conditions is None:
            template = cls(**kwargs)
            self._batch = RustBatch(num_envs, template)
        else:
            if len(conditions) == 0:
                raise ValueError("conditions must name at least one environment's keywords")
            envs = [cls(**{**kwargs, **dict(c)}) for c in conditions]
            template = envs[0]
            for i, e in enumerate(envs):
                if e.observation_names != template.observation_names:
                    raise ValueError(
                        f"conditions[{i}] gives observations {e.observation_names}, "
                        f"conditions[0] {template.observation_names}: they must agree"
                    )
            self._batch = RustBatch(len(envs), template, envs)
        self._batch.core.next_step = mode == AutoresetMode.NEXT_STEP
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.num_envs = self._batch.num_envs
        self.single_observation_space = template.observation_space
        self.single_action_space = template.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_names = template.observation_names
        self.dt = template.dt
        #: The first environment's keywords (``BowdenForceEnv.keywords``).
        self.keywords = template.keywords
        self.render_mode = None
        self.spec = None

    def _infos(self) -> dict[str, Any]:
        # Fresh arrays each step, one per key (the caller may keep or edit them), the table
        # filled in one pass in Rust.
        table = np.empty((len(INFO_KEYS), self.num_envs))
        self._batch.core.infos(table)
        infos: dict[str, Any] = dict(zip(INFO_KEYS, table, strict=True))
        for key in INFO_KEYS:
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return infos

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=None)
        params = reset_params(options)
        self._batch.reset(_seeds(seed, self.num_envs), params)
        return self._batch.obs.copy(), self._infos()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        b = self._batch
        b.step(actions)
        infos = self._infos()
        done = b.terminated | b.truncated
        if done.any() and self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final[i] = b.final_obs[i].copy()
            infos["final_obs"] = final
            infos["_final_obs"] = done.copy()
            table = np.empty((len(INFO_KEYS), self.num_envs))
            self._batch.core.infos(table, final=True)
            infos["final_info"] = {}
            for key, values in zip(INFO_KEYS, table, strict=True):
                infos["final_info"][key] = np.where(done, values, 0.0)
                infos["final_info"][f"_{key}"] = done.copy()
            infos["_final_info"] = done.copy()
        return b.obs.copy(), b.rewards.copy(), b.terminated.copy(), b.truncated.copy(), infos

    def params(self, index: int) -> dict[str, float]:
        """Physical parameters of environment ``index``'s current episode."""
        return self._batch.params(index)

    def run_episodes(
        self, policy: Any, progress: Any = None, chunk: int = 200
    ) -> dict[str, np.ndarray]:
        """One episode of every environment, from the observations of the last ``reset``, under
        ``policy``, stepped entirely in Rust (no call into Python per step).

        ``policy`` is a policy's Rust object: an exported actor's ``exo_env._core.MlpPolicy``
        (``ExportedPolicy.core_policy``) or a preset's ``exo_env._core.Controllers``
        (``baselines.ControllerPolicy.core_policy``). The loop is that of stepping this env
        with the policy's ``predict`` (told each new episode), step for step and to the bit; an
        environment that has ended goes on into its next episode unrecorded, as under
        same-step autoreset. ``progress`` (a tqdm bar) is advanced by the steps taken, every
        ``chunk`` steps.

        Returns ``force``, ``force_ref`` and ``command`` (``(steps, num_envs)``, of the step that
        ended an episode its last report), ``length`` (each episode's steps) and
        ``terminated`` (per environment).
        """
        if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
            raise ValueError(f"chunk must be a whole number of steps >= 1, got {chunk!r}")
        b = self._batch
        with b.exclusive("run_episodes"):
            run = _core.EpisodeRun(b.core, b.obs)
            while not run.finished:
                taken = run.advance(policy, chunk)
                if progress is not None:
                    progress.update(taken)
        force, force_ref, command = run.record()
        return {
            "force": force,
            "force_ref": force_ref,
            "command": command,
            "length": run.lengths().astype(np.int64),
            "terminated": run.terminated(),
        }


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> BowdenForceVectorEnv:
    """The ``vector_entry_point`` of ``exo_env/BowdenForce-v0``."""
    return BowdenForceVectorEnv(num_envs=num_envs, **kwargs)


def make_residual_vector_env(num_envs: int = 1, **kwargs: Any) -> BowdenForceVectorEnv:
    """The ``vector_entry_point`` of ``exo_env/BowdenForceResidual-v0``."""
    env_id = "exo_env/BowdenForceResidual-v0"
    return BowdenForceVectorEnv(num_envs=num_envs, env_id=env_id, **kwargs)
