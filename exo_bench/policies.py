"""The policy specs of the benchmark's command line, turned into the harness's policies.

The harness needs only :class:`exo_bench.harness.Policy`: a label, the environment it acts in
and a batched ``predict`` as in stable-baselines3. Specs name where a policy comes from:

- ``baseline:PRESET`` — a classical controller preset (``baseline:dob_ffpd``);
- ``sb3:PATH`` — a model zip saved by ``agents.train`` (its ``config.yml`` beside it names
  the algorithm, the environment id and its keywords);
- ``pretrained:NAME`` — a shipped agent (``agents/pretrained/NAME/``);
- ``rust:DIR`` — an agent exported by ``agents.export``, run in Rust (no torch needed);
- ``python:FILE_OR_MODULE:ATTR`` — a user's policy: ``ATTR`` of a Python file
  (``python:my_ctl.py:MyPolicy``) or of an importable module (``python:pkg.ctl:MyPolicy``),
  a class with SB3's ``predict`` (built with no arguments, or with the environment), such an
  object, or a plain function of the observation batch (see
  :func:`exo_bench.harness.user_policy`).

``LABEL=SPEC`` sets the label shown in tables and figures. Trained models are loaded by
:mod:`agents.models`, the one module that knows their files and the shipped ones.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

from agents.models import PRETRAINED, ModelError, load_model, pretrained, pretrained_names
from exo_bench.harness import BenchError, Policy, baseline_policy, user_policy
from exo_env.options import did_you_mean

__all__ = [
    "PRETRAINED",
    "REFERENCE_POLICY",
    "BenchError",
    "Policy",
    "as_policy",
    "load_policy",
]

#: The reference policy of every paired comparison.
REFERENCE_POLICY = "baseline:dob_ffpd"


#: The schemes of a policy spec.
SCHEMES = ("baseline", "sb3", "pretrained", "python", "rust")


def exported_policy(folder: str, spec: str) -> Policy:
    """An agent exported by ``agents.export``, run in Rust without torch."""
    from exo_env.learned import ExportedPolicy, ExportError

    try:
        exported = ExportedPolicy(folder)
    except ExportError as err:
        raise BenchError(f"policy spec {spec!r}: {err}") from None
    return Policy(
        label=Path(folder).name,
        spec=spec,
        env_id=exported.env_id,
        env_kwargs=exported.env_kwargs,
        predictor=exported,
        kind=exported.kind,
        info={"algo": exported.manifest["algo"], "path": folder, "runtime": "rust"},
        check_env=exported.check_env,
    )


def python_object(arg: str, spec: str) -> Any:
    """``ATTR`` of ``FILE_OR_MODULE`` (``FILE_OR_MODULE:ATTR``); :class:`BenchError` naming
    what could not be found or imported."""
    where, sep, attr = arg.rpartition(":")
    if not sep or not where or not attr:
        raise BenchError(
            f"policy spec {spec!r}: python: needs FILE_OR_MODULE:ATTR "
            "(python:my_ctl.py:MyPolicy or python:package.module:MyPolicy)"
        )
    path = Path(where)
    try:
        if where.endswith(".py") or path.is_file():
            if not path.is_file():
                raise BenchError(f"policy spec {spec!r}: no file {where!r}")
            name = f"exo_bench_user_{abs(hash(str(path.resolve())))}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            if module_spec is None or module_spec.loader is None:
                raise BenchError(f"policy spec {spec!r}: {where!r} is not a Python file")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except BenchError:
        raise
    except Exception as err:  # the user's code: any error it raises while importing
        raise BenchError(
            f"policy spec {spec!r}: importing {where!r} failed: {type(err).__name__}: {err}"
        ) from err
    if not hasattr(module, attr):
        names = [n for n in vars(module) if not n.startswith("_")]
        raise BenchError(
            f"policy spec {spec!r}: {where!r} has no attribute {attr!r}{did_you_mean(attr, names)}"
        )
    return getattr(module, attr)


def _spec_help() -> str:
    from baselines import PRESETS

    return (
        f"baseline:PRESET (PRESET one of {', '.join(PRESETS)}), sb3:PATH/TO/model.zip, or "
        f"pretrained:NAME (NAME one of {', '.join(pretrained_names()) or 'none shipped'}), "
        "rust:EXPORT_DIR, or python:FILE_OR_MODULE:ATTR, optionally preceded by LABEL="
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
        elif scheme == "rust":
            policy = exported_policy(arg, text)
        elif scheme == "python":
            obj = python_object(arg, spec)
            policy = user_policy(obj, arg.rpartition(":")[2], spec=text)
        else:
            raise BenchError(
                f"unknown policy scheme {scheme!r} in {spec!r}{did_you_mean(scheme, SCHEMES)}; "
                f"expected {_spec_help()}"
            )
    except ModelError as err:
        raise BenchError(str(err)) from None
    if env_id is not None and scheme in ("sb3", "pretrained", "rust") and policy.env_id != env_id:
        raise BenchError(f"{spec!r} was trained on {policy.env_id!r}, not on {env_id!r}")
    if label:
        policy.label = label
    return policy


def as_policy(item: Any, env_id: str | None = None) -> Policy:
    """A policy from a spec (:func:`load_policy`), a :class:`Policy`, or a user's policy object,
    class or function (:func:`exo_bench.harness.user_policy`, labelled by its name)."""
    if isinstance(item, str):
        return load_policy(item, env_id)
    if isinstance(item, Policy):
        return item
    label = getattr(item, "label", None) or getattr(item, "__name__", type(item).__name__)
    return user_policy(item, str(label), spec=f"python object {label}")
