"""Type stubs of the compiled core (``rust/exo_py``)."""

from collections.abc import Mapping, Sequence
from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "RATED_SPEED",
    "BatchCore",
    "Controllers",
    "CoreEnv",
    "__version__",
    "defaults",
    "identify_velocity_loop",
    "param_specs",
    "place_poles",
    "preset_names",
    "preset_settings",
    "robust_stability",
    "stress_episodes",
    "stress_long",
    "training_ranges",
]

RATED_SPEED: float
__version__: str

@final
class CoreEnv:
    def __new__(
        cls,
        *,
        params: Mapping[str, float] | None = None,
        randomize: bool | Mapping[str, Any] | None = None,
        reference: str | Mapping[str, Any] | None = None,
        control_dt: float = 1e-3,
        physics_substeps: int = 10,
        episode_seconds: float | None = None,
        action_repeat: int = 1,
        force_scale: float = 100.0,
        error_weight: float = 1.0,
        rate_weight: float = 0.01,
        safety_force: float = 300.0,
        termination_penalty: float = 100.0,
        preview: Sequence[float] | None = None,
        observe_travel: bool = False,
        pretension: bool | Mapping[str, float] | None = None,
        residual: Mapping[str, Any] | None = None,
    ) -> CoreEnv: ...
    def reset(
        self, seed: int | None = None, params: Mapping[str, float] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
    def step(
        self, action: float
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]: ...
    def _inject_fault(self) -> None: ...
    def rollout(self, controller: str, seed: int = 0, **settings: float) -> dict[str, Any]: ...
    def reference_values(self, times: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
    def plant_state(self) -> dict[str, float]: ...
    @property
    def observation_names(self) -> list[str]: ...
    @property
    def observation_scales(self) -> list[float]: ...
    @property
    def observation_dim(self) -> int: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def step_seconds(self) -> float: ...
    @property
    def period(self) -> float: ...
    @property
    def params(self) -> dict[str, float]: ...
    @property
    def base_command(self) -> float: ...
    @property
    def steps(self) -> int: ...

def param_specs() -> list[dict[str, Any]]: ...
def training_ranges() -> dict[str, tuple[float, float, str]]: ...
def defaults() -> dict[str, Any]: ...

@final
class Controllers:
    def __new__(
        cls, preset: str, n: int = 1, dt: float = 1e-3, n_preview: int = 3, **settings: float
    ) -> Controllers: ...
    def resize(self, n: int) -> None: ...
    def reset(self, mask: npt.NDArray[np.bool_] | None = None) -> None: ...
    def act(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]: ...
    def __len__(self) -> int: ...
    @property
    def preset(self) -> str: ...
    @property
    def settings(self) -> dict[str, float]: ...

def preset_names() -> list[str]: ...
def preset_settings(preset: str, **overrides: float) -> dict[str, float]: ...
def place_poles(poles: Sequence[complex], spring_stiffness: float = 1e4) -> tuple[float, float]: ...
def robust_stability(
    g: float, b: float, c: float, delay: float = 0.0, tau_q: float = 0.005, q_order: int = 2
) -> dict[str, Any]: ...
def identify_velocity_loop(
    t: npt.NDArray[np.float64],
    command: npt.NDArray[np.float64],
    speed: npt.NDArray[np.float64],
    *,
    filter_corner: float = 150.0,
    max_delay: float = 0.02,
    settle: float = 0.2,
) -> dict[str, float]: ...

@final
class BatchCore:
    def __new__(cls, num_envs: int, template: CoreEnv) -> BatchCore: ...
    @staticmethod
    def from_templates(templates: Sequence[CoreEnv]) -> BatchCore: ...
    def reset(self, obs: npt.NDArray[np.float32], seed: int | None = None) -> None: ...
    def _inject_fault(self) -> None: ...
    def reset_one(
        self,
        index: int,
        obs_row: npt.NDArray[np.float32],
        seed: int | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None: ...
    def step(
        self,
        actions: npt.NDArray[np.float32],
        obs: npt.NDArray[np.float32],
        rewards: npt.NDArray[np.float64],
        terminated: npt.NDArray[np.bool_],
        truncated: npt.NDArray[np.bool_],
        final_obs: npt.NDArray[np.float32],
    ) -> None: ...
    INFO_FIELDS: tuple[str, str, str, str, str, str, str]
    def infos(self, out: npt.NDArray[np.float64], final: bool = False) -> None: ...
    def params(self, index: int) -> dict[str, float]: ...
    def __len__(self) -> int: ...

def stress_episodes(
    first_seed: int, episodes: int, episode_seconds: float = 1.5
) -> dict[str, Any]: ...
def stress_long(steps: int, hold_steps: int = 100_000, seed: int = 0) -> dict[str, Any]: ...
