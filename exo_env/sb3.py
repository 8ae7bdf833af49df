"""A stable-baselines3 ``VecEnv`` whose environments are stepped in Rust.

    from exo_env.sb3 import RustVecEnv
    venv = RustVecEnv("exo_env/BowdenForce-v0", num_envs=64, seed=0, randomize=True)

SB3's same-step reset semantics: when environment ``i`` ends, ``step_wait`` returns the first
observation of its next episode and puts the last one in ``infos[i]["terminal_observation"]``,
with ``infos[i]["TimeLimit.truncated"]`` set when it was cut by the time limit. Every
``infos[i]`` carries the step's ``INFO_KEYS`` (time, true force, reading, reference,
motor-side tension, speed, command; for an environment that ended, those of its last step).
Works under ``VecMonitor`` and ``VecNormalize``. Seed scheme: environment ``i`` gets ``seed + i``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from exo_env.envs import check_seed
from exo_env.options import reset_params
from exo_env.vector import ENV_CLASSES, INFO_KEYS, RustBatch

#: Attributes that are the same for every environment of the batch.
SHARED_ATTRIBUTES = (
    "dt",
    "observation_names",
    "observation_scales",
    "max_steps",
    "render_mode",
    "metadata",
    "observation_space",
    "action_space",
    "spec",
)


class RustVecEnv(VecEnv):
    """``num_envs`` environments of ``env_id`` in one Rust batch.

    Args:
        env_id: a registered exo-env id with a batched implementation.
        num_envs: number of environments.
        seed: seed of the first reset (environment ``i`` gets ``seed + i``); ``None`` draws one.
        info_keys: the per-step quantities each ``infos[i]`` carries (by default every one of
            ``exo_env.vector.INFO_KEYS``; ``()`` for none, which makes a step of a large batch
            about three times faster).
        **env_kwargs: keywords of the environment (see ``exo_env.BowdenForceEnv``).
    """

    def __init__(
        self,
        env_id: str = "exo_env/BowdenForce-v0",
        num_envs: int = 1,
        seed: int | None = None,
        info_keys: Sequence[str] = INFO_KEYS,
        **env_kwargs: Any,
    ) -> None:
        unknown = [k for k in info_keys if k not in INFO_KEYS]
        if isinstance(info_keys, str) or unknown:
            raise ValueError(f"info_keys must name some of {list(INFO_KEYS)}, got {info_keys!r}")
        self._info_rows = [INFO_KEYS.index(k) for k in info_keys]
        self._info_keys = tuple(info_keys)
        if env_id not in ENV_CLASSES:
            raise ValueError(
                f"unknown environment id {env_id!r}; batched ids: {sorted(ENV_CLASSES)}"
            )
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("render_mode is not supported by the batched environment")
        env_kwargs.pop("render_mode", None)
        self.env_id = env_id
        self._template = ENV_CLASSES[env_id](**env_kwargs)
        #: The environments' keywords (``BowdenForceEnv.keywords``).
        self.keywords = self._template.keywords
        self._batch = RustBatch(num_envs, self._template)
        self._user_attrs: list[dict[str, Any]] = [{} for _ in range(self._batch.num_envs)]
        super().__init__(
            self._batch.num_envs, self._template.observation_space, self._template.action_space
        )
        self._actions: np.ndarray | None = None
        if seed is not None:
            self.seed(seed)

    # --- VecEnv API -----------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        params = [reset_params(options) for options in self._options]
        if any(p != params[0] for p in params):
            for i in range(self.num_envs):
                seed = None if seeds is None else seeds[i]
                self._batch.core.reset_one(i, self._batch.obs[i], seed=seed, params=params[i])
        else:
            self._batch.reset(seeds, params[0])
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self._batch.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        b = self._batch
        b.step(self._actions)
        self._actions = None
        # Fresh dicts each step (a caller, a wrapper or a callback may keep or fill them) with
        # the step's INFO_KEYS; an environment that ended reports its episode's last step.
        dones = b.terminated | b.truncated
        ended = np.flatnonzero(dones).tolist()
        if self._info_keys:
            table = np.empty((len(INFO_KEYS), self.num_envs))
            b.core.infos(table)
            if ended:
                final = np.empty_like(table)
                b.core.infos(final, final=True)
                table[:, ended] = final[:, ended]
            rows = table[self._info_rows].T.tolist()
            keys = self._info_keys
            infos: list[dict[str, Any]] = [dict(zip(keys, row, strict=True)) for row in rows]
        else:
            infos = [{} for _ in range(self.num_envs)]
        for k in ended:
            infos[k]["terminal_observation"] = b.final_obs[k].copy()
            infos[k]["TimeLimit.truncated"] = bool(b.truncated[k] and not b.terminated[k])
        return b.obs.copy(), b.rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        out = []
        for i in self._get_indices(indices):
            if attr_name in self._user_attrs[i]:
                out.append(self._user_attrs[i][attr_name])
            elif attr_name == "params":
                out.append(self._batch.params(i))
            elif attr_name in SHARED_ATTRIBUTES:
                out.append(getattr(self._template, attr_name))
            else:
                raise AttributeError(
                    f"environment has no attribute {attr_name!r}; readable: params, "
                    + ", ".join(SHARED_ATTRIBUTES)
                    + ", or one set with set_attr"
                )
        return out

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if attr_name in SHARED_ATTRIBUTES or attr_name == "params":
            raise AttributeError(
                f"{attr_name!r} is fixed by the batch's configuration; pass parameters through "
                "reset options ({'params': ...}) or the constructor's keywords"
            )
        for i in self._get_indices(indices):
            self._user_attrs[i][attr_name] = value

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        if method_name != "reset":
            raise AttributeError(
                f"batched environments support env_method('reset', seed=..., options=...) "
                f"only, got {method_name!r}"
            )
        if method_args:
            raise ValueError("reset takes keyword arguments only (seed, options)")
        unknown = sorted(set(method_kwargs) - {"seed", "options"})
        if unknown:
            raise ValueError(f"reset takes seed and options, got {unknown}")
        seed = method_kwargs.get("seed")
        check_seed(seed)
        params = reset_params(method_kwargs.get("options"))
        results = []
        for i in self._get_indices(indices):
            self._batch.core.reset_one(i, self._batch.obs[i], seed=seed, params=params)
            results.append((self._batch.obs[i].copy(), {"params": self._batch.params(i)}))
        return results

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        check_seed(seed)
        return super().seed(None if seed is None else int(seed))

    def _get_indices(self, indices: VecEnvIndices) -> list[int]:
        chosen = list(super()._get_indices(indices))
        for i in chosen:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
                raise ValueError(f"indices must be integers, got {i!r}")
            if not 0 <= i < self.num_envs:
                raise ValueError(
                    f"indices: {i} is out of range: allowed 0 <= index <= {self.num_envs - 1}"
                )
        return [int(i) for i in chosen]
