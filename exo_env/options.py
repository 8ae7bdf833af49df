"""Reset options of the BowdenForce environments, checked in one place.

``reset(options={"params": {...}})`` fixes physical parameters for the episode (after
randomisation); there is no other option. The single environment (``exo_env.envs``), the
Gymnasium vector env (``exo_env.vector``) and the stable-baselines3 VecEnv (``exo_env.sb3``)
read their options through :func:`reset_params`; the values are checked by the core.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any

#: The reset options the environments accept.
RESET_OPTIONS = ("params",)

#: The agent keywords that may be set after training, for deployment (``config.yml``'s
#: ``deployment``): the residual supervisor, which only ever scales the trained residual
#: towards zero (where the base tracks well, during a warm-up at the episode's start, and
#: where the harm monitor finds the residual raising the error; docs/model.md), so an agent may
#: be given one without retraining.
DEPLOYMENT_KEYWORDS = (
    "residual_error_floor",
    "residual_error_window",
    "residual_warmup",
    "residual_monitor_rate",
    "residual_monitor_window",
    "residual_monitor_cutoff",
    "residual_monitor_delay",
    "residual_monitor_split",
    "residual_gate_latch",
)

#: The environment keywords that change what an agent observes or what its action does: an
#: agent acts as trained only with its training values of these, and its deployment values of
#: :data:`DEPLOYMENT_KEYWORDS` (the others — parameters, randomisation, reference, episode
#: length, reward weights, pre-tensioning — set the conditions it is evaluated on).
AGENT_KEYWORDS = (
    "control_dt",
    "action_repeat",
    "preview",
    "observe_travel",
    "observe_stiffness",
    "observe_friction",
    "payout_limit",
    "base",
    "base_settings",
    "residual_scale",
    "residual_gate",
    "residual_deadband",
    *DEPLOYMENT_KEYWORDS,
    "observe_base",
    "clip_command",
)


def did_you_mean(word: str, choices: Sequence[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices`` to a misspelt ``word``, or
    nothing: the hint every name lookup of the project's command lines gives."""
    close = difflib.get_close_matches(word, choices, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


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


def env_id_of(env: Any) -> str | None:
    """The registered id of an environment, a vector of them or a ``RustVecEnv`` (if known)."""
    spec = getattr(getattr(env, "unwrapped", env), "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return spec.id
    return getattr(env, "env_id", None)


def keywords_of(env: Any) -> Mapping[str, Any] | None:
    """The keywords an environment (a vector of them, a ``RustVecEnv``) was made with."""
    for candidate in (getattr(env, "unwrapped", None), env):
        keywords = getattr(candidate, "keywords", None)
        if isinstance(keywords, Mapping):
            return keywords
    return None


def keyword_value(value: Any) -> Any:
    """A keyword's value as the environment reads it, for comparing a trained agent's values
    with an environment's (a tuple as a list, 1 as 1.0)."""
    if isinstance(value, (list, tuple)):
        return [keyword_value(v) for v in value]
    if isinstance(value, Mapping):
        return {k: keyword_value(v) for k, v in value.items()}
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value
