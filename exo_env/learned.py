"""Exported agents run in Rust, without torch: the deterministic actor of a trained
stable-baselines3 policy as ``agents.export`` writes it (``manifest.json`` and
``actor.safetensors``), behind SB3's ``predict``.

    from exo_env.learned import ExportedPolicy
    policy = ExportedPolicy("exports/residual_ppo_adaptive")
    env = policy.make_env(randomize=True)          # its training environment
    actions, _ = policy.predict(obs_batch)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from exo_env import _core
from exo_env.options import AGENT_KEYWORDS, env_id_of, keyword_value, keywords_of

#: The export format this module reads.
FORMAT = 1


class ExportError(ValueError):
    """An export that cannot be read or does not fit an environment (the message says why)."""


class ExportedPolicy:
    """An exported actor: ``predict`` runs its forward pass in Rust (float32, as torch's).

    Attributes:
        manifest: the export's ``manifest.json``.
        env_id, env_kwargs: the environment it was trained on and its keywords.
        observation_space: that environment's.
    """

    def __init__(self, folder: str | Path) -> None:
        from safetensors.numpy import load_file

        folder = Path(folder)
        manifest_path, weights_path = folder / "manifest.json", folder / "actor.safetensors"
        for p in (manifest_path, weights_path):
            if not p.is_file():
                raise ExportError(f"{str(folder)!r} is not an export: {p.name} is missing")
        try:
            self.manifest: dict[str, Any] = json.loads(manifest_path.read_text())
        except ValueError as err:
            raise ExportError(f"{str(manifest_path)!r} is not valid JSON: {err}") from None
        if self.manifest.get("format") != FORMAT:
            raise ExportError(
                f"{str(manifest_path)!r} is format {self.manifest.get('format')!r}; this version "
                f"reads format {FORMAT}"
            )
        tensors = load_file(str(weights_path))
        layers = []
        for i, layer in enumerate(self.manifest["layers"]):
            try:
                w, b = tensors[f"layers.{i}.weight"], tensors[f"layers.{i}.bias"]
            except KeyError as err:
                raise ExportError(f"{str(weights_path)!r} has no {err.args[0]}") from None
            layers.append(
                (np.ascontiguousarray(w, np.float32), b.astype(np.float32), layer["activation"])
            )
        norm = self.manifest.get("normalizer")
        self._mlp = _core.MlpPolicy(
            layers,
            obs_mean=None if norm is None else norm["mean"],
            obs_var=None if norm is None else norm["var"],
            epsilon=1e-8 if norm is None else norm["epsilon"],
            clip_obs=10.0 if norm is None else norm["clip_obs"],
            squash=self.manifest["squash"],
            mean_clip=self.manifest.get("mean_clip"),
        )
        self.folder = folder
        self.env_id: str = self.manifest["env_id"]
        self.env_kwargs: dict[str, Any] = dict(self.manifest["env_kwargs"])
        self.kind: str = self.manifest.get("kind", "learned")
        from gymnasium import spaces

        n = self._mlp.inputs
        self.observation_space = spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.ascontiguousarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        actions = self._mlp.predict(obs.reshape(1, -1) if single else obs)
        return (actions[0] if single else actions), state

    def core_policy(self, n: int) -> Any:
        """The Rust actor (``exo_env._core.MlpPolicy``), for
        :meth:`exo_env.vector.BowdenForceVectorEnv.run_episodes` (any batch size ``n``)."""
        return self._mlp

    def check_env(self, env: Any) -> None:
        """:class:`ExportError` naming the first manifest field the environment contradicts:
        its id, a keyword of :data:`exo_env.options.AGENT_KEYWORDS`, or the observation."""
        env_id = env_id_of(env)
        if env_id is not None and env_id != self.env_id:
            raise ExportError(
                f"{self.folder.name!r} was trained on {self.env_id!r}, not {env_id!r}"
            )
        here = keywords_of(env) or {}
        for key in AGENT_KEYWORDS:
            if key not in here or key not in self.env_kwargs:
                continue
            if keyword_value(here[key]) != keyword_value(self.env_kwargs[key]):
                raise ExportError(
                    f"{self.folder.name!r} was trained with {key}={self.env_kwargs[key]!r}, but "
                    f"the environment has {key}={here[key]!r} (manifest field env_kwargs.{key})"
                )
        unwrapped = getattr(env, "unwrapped", env)
        names = getattr(env, "observation_names", None) or getattr(
            unwrapped, "observation_names", None
        )
        if names is not None and list(names) != self.manifest["observation_names"]:
            raise ExportError(
                f"{self.folder.name!r} observes {self.manifest['observation_names']}, the "
                f"environment gives {list(names)} (manifest field observation_names)"
            )

    def make_env(self, **conditions: Any) -> Any:
        """Its training environment (``gym.make`` of its id and keywords, ``conditions``
        updating the others)."""
        import gymnasium as gym

        for key in conditions:
            if key in AGENT_KEYWORDS and key in self.env_kwargs:
                if keyword_value(conditions[key]) != keyword_value(self.env_kwargs[key]):
                    raise ExportError(f"{key} is fixed by the export: {self.env_kwargs[key]!r}")
        return gym.make(self.env_id, **{**self.env_kwargs, **conditions})
