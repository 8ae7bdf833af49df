"""Reset options of the BowdenForce environments, checked in one place.

``reset(options={"params": {...}})`` fixes physical parameters for the episode (after
randomisation); there is no other option. The single environment (``exo_env.envs``), the
Gymnasium vector env (``exo_env.vector``) and the stable-baselines3 VecEnv (``exo_env.sb3``)
read their options through :func:`reset_params`; the values are checked by the core.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: The reset options the environments accept.
RESET_OPTIONS = ("params",)


def reset_params(options: Any) -> dict[str, float] | None:
    """The ``params`` option of ``options`` (``None`` when absent or when ``options`` is);
    ``ValueError`` for options that are not a dict or name another option."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    extra = set(options) - set(RESET_OPTIONS)
    if extra:
        allowed = ", ".join(repr(o) for o in RESET_OPTIONS)
        raise ValueError(f"unknown reset option(s) {sorted(extra)}; allowed: {allowed}")
    return options.get("params")
