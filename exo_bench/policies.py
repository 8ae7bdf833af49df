"""The policy specs of the benchmark's command line, turned into the harness's policies.

The harness needs only :class:`exo_bench.harness.Policy`: a label, the environment it acts in
and a batched ``predict`` as in stable-baselines3. Specs name where a policy comes from:

- ``baseline:PRESET`` — a classical controller preset (``baseline:dob_ffpd``);
- ``sb3:PATH`` — a model zip saved by ``agents.train`` (its ``config.yml`` beside it names
  the algorithm, the environment id and its keywords);
- ``pretrained:NAME`` — a shipped agent (``agents/pretrained/NAME/``).

``LABEL=SPEC`` sets the label shown in tables and figures. Trained models are loaded by
:mod:`agents.models`, the one module that knows their files and the shipped ones.
"""

from __future__ import annotations

from pathlib import Path

from agents.models import PRETRAINED, ModelError, load_model, pretrained, pretrained_names
from exo_bench.harness import BenchError, Policy, baseline_policy
from exo_env.options import did_you_mean

__all__ = ["PRETRAINED", "REFERENCE_POLICY", "BenchError", "Policy", "load_policy"]

#: The reference policy of every paired comparison.
REFERENCE_POLICY = "baseline:dob_ffpd"


#: The schemes of a policy spec.
SCHEMES = ("baseline", "sb3", "pretrained")


def _spec_help() -> str:
    from baselines import PRESETS

    return (
        f"baseline:PRESET (PRESET one of {', '.join(PRESETS)}), sb3:PATH/TO/model.zip, or "
        f"pretrained:NAME (NAME one of {', '.join(pretrained_names()) or 'none shipped'}), "
        "optionally preceded by LABEL="
    )


def load_policy(spec: str, env_id: str | None = None) -> Policy:
    """The policy a spec names; :class:`BenchError` for an unknown spec or a bad model file.

    A spec without a scheme that names a ``.zip`` file is read as ``sb3:`` (a model path);
    ``env_id`` is the environment a ``baseline:`` preset runs in (``BowdenForce-v0`` unless
    given) and, for a trained model, the environment it must have been trained on.
    """
    label = None
    text = spec
    head, sep, rest = text.partition("=")
    if sep and ":" not in head and rest.partition(":")[0] in SCHEMES:
        label, text = head, rest
        if not label:
            raise BenchError(f"policy spec {spec!r} has an empty label; expected {_spec_help()}")
    scheme, sep, arg = text.partition(":")
    if scheme not in SCHEMES and text.endswith(".zip"):
        scheme, sep, arg = "sb3", ":", text
    if not sep or not arg:
        raise BenchError(f"unknown policy spec {spec!r}; expected {_spec_help()}")
    try:
        if scheme == "baseline":
            policy = baseline_policy(arg, *([env_id] if env_id else []))
        elif scheme == "sb3":
            policy = Policy.from_model(load_model(Path(arg), source=text), text)
        elif scheme == "pretrained":
            policy = Policy.from_model(load_model(pretrained(arg)), text, label=arg)
        else:
            raise BenchError(
                f"unknown policy scheme {scheme!r} in {spec!r}{did_you_mean(scheme, SCHEMES)}; "
                f"expected {_spec_help()}"
            )
    except ModelError as err:
        raise BenchError(str(err)) from None
    if env_id is not None and scheme != "baseline" and policy.env_id != env_id:
        raise BenchError(f"{spec!r} was trained on {policy.env_id!r}, not on {env_id!r}")
    if label:
        policy.label = label
    return policy
