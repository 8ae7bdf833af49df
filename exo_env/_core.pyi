"""Type stubs of the compiled core (``rust/exo_py``)."""

from collections.abc import Mapping, Sequence
from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = ["RATED_SPEED", "CoreEnv", "__version__", "defaults", "param_specs", "training_ranges"]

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
        pretension: bool | Mapping[str, float] | None = None,
    ) -> CoreEnv: ...
    def reset(
        self, seed: int | None = None, params: Mapping[str, float] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
    def step(
        self, action: float
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]: ...
    def rollout(self, controller: str, seed: int = 0, **gains: float) -> dict[str, Any]: ...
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
    def steps(self) -> int: ...

def param_specs() -> list[dict[str, Any]]: ...
def training_ranges() -> dict[str, tuple[float, float, str]]: ...
def defaults() -> dict[str, Any]: ...
