"""Exports a trained agent's deterministic actor for torch-free inference in Rust.

    python -m agents.export residual_ppo_adaptive --out exports/residual_ppo_adaptive
    python -m agents.export runs/my_run/model.zip --out exports/mine

Every shipped agent has its export in ``agents/pretrained/<name>/export/`` (``rust:`` that
folder runs it).

Writes ``actor.safetensors`` (each layer's weight and bias, float32) and ``manifest.json``: the
layers with their activations, how the output becomes the action, the observation
normaliser's statistics (a run trained under ``VecNormalize``), the observation's names and
scales, the environment id and every keyword the agent was trained with (so the base preset
and its settings, the residual scale and the action repeat), and the versions. The export runs
in ``exo-bench`` and ``agents.evaluate`` as the policy spec ``rust:DIR``
(``exo_env.learned.ExportedPolicy``), in Rust, without torch. With ``--onnx`` the same actor is
also written as ``actor.onnx`` (input ``obs``, output ``action``, the normaliser, squash and
clip inside the graph) for other runtimes.

Exported: PPO's Gaussian mean (clipped to the action range; squashed by a tanh under gSDE
with ``squash_output``), SAC's squashed mean (bounded by ``clip_mean`` first under gSDE) and
TD3's actor, of an ``MlpPolicy`` with a flatten feature extractor and Tanh, ReLU or no
activations; anything else is refused with an error naming what.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.models import ModelError, load_model, pretrained, pretrained_names

MANIFEST = "manifest.json"
WEIGHTS = "actor.safetensors"
ONNX = "actor.onnx"
FORMAT = 1

#: torch activation classes an export may hold, by their manifest name.
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu", "Identity": "identity"}


class ExportError(ValueError):
    """What cannot be exported, or an export that cannot be read (the message says why)."""


def _sequence(modules: Any, what: str) -> list[tuple[Any, str]]:
    """``(Linear, activation)`` pairs of a torch ``Sequential`` of Linear and activations."""
    import torch

    pairs: list[tuple[Any, str]] = []
    for module in modules:
        if isinstance(module, torch.nn.Linear):
            pairs.append((module, "identity"))
        elif type(module).__name__ in ACTIVATIONS and pairs and pairs[-1][1] == "identity":
            pairs[-1] = (pairs[-1][0], ACTIVATIONS[type(module).__name__])
        else:
            raise ExportError(
                f"{what}: cannot export {type(module).__name__} (layers: Linear with "
                f"{', '.join(ACTIVATIONS)})"
            )
    return pairs


def _mean_layers(actor: Any) -> list[Any]:
    """SAC's mean layer without the ``Hardtanh`` that gSDE's ``clip_mean`` puts after it
    (:func:`mean_clip` gives its bound)."""
    import torch

    if isinstance(actor.mu, torch.nn.Sequential):
        return [m for m in actor.mu if not isinstance(m, torch.nn.Hardtanh)]
    return [actor.mu]


def mean_clip(model: Any, algo: str) -> float | None:
    """The bound on a SAC actor's mean before its tanh (gSDE's ``clip_mean``), or ``None``."""
    import torch

    mu = getattr(getattr(model.policy, "actor", None), "mu", None)
    if algo != "sac" or not isinstance(mu, torch.nn.Sequential):
        return None
    bounds = [m for m in mu if isinstance(m, torch.nn.Hardtanh)]
    if len(bounds) != 1 or bounds[0].min_val != -bounds[0].max_val or mu[-1] is not bounds[0]:
        raise ExportError(f"cannot export a SAC mean layer {mu} (Linear, then one Hardtanh)")
    return float(bounds[0].max_val)


def actor_layers(model: Any, algo: str) -> tuple[list[tuple[Any, str]], str]:
    """The deterministic actor's layers and the output's squash (``clip`` or ``tanh``)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if type(policy).__name__ != "MlpPolicy" and not type(policy).__name__.endswith("Policy"):
        raise ExportError(f"cannot export a {type(policy).__name__}: only MlpPolicy")
    if algo == "ppo":
        if not isinstance(policy.features_extractor, FlattenExtractor):
            raise ExportError("cannot export a PPO policy with a custom features extractor")
        if getattr(policy, "use_sde", False):
            # gSDE's deterministic action is the mean too: the same network.
            pass
        layers = _sequence(policy.mlp_extractor.policy_net, "PPO policy_net")
        # Under gSDE with ``squash_output`` the mean goes through a tanh (SB3's TanhBijector).
        squash = "tanh" if policy.squash_output else "clip"
        return [*layers, (policy.action_net, "identity")], squash
    if algo == "sac":
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ExportError("cannot export a SAC actor with a custom features extractor")
        layers = _sequence(actor.latent_pi, "SAC latent_pi")
        return [*layers, *_sequence(_mean_layers(actor), "SAC mu")], "tanh"
    if algo == "td3":
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ExportError("cannot export a TD3 actor with a custom features extractor")
        return _sequence(actor.mu, "TD3 mu"), "clip"
    raise ExportError(f"cannot export a {algo} model: ppo, sac or td3")


def export(source: str, out: Path, onnx: bool = False) -> dict[str, Any]:
    """Exports the model at ``source`` (a ``.zip`` or a shipped agent's name) into ``out``
    (with ``onnx`` also as ``actor.onnx``); returns the manifest."""
    import importlib.metadata

    import gymnasium as gym
    from safetensors.numpy import save_file

    import exo_env

    path = pretrained(source) if source in pretrained_names() else Path(source)
    try:
        model = load_model(path)
    except ModelError as err:
        raise ExportError(str(err)) from None
    sb3 = getattr(model.predictor, "model", model.predictor)
    layers, squash = actor_layers(sb3, model.algo)
    space = sb3.action_space
    if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise ExportError(f"cannot export an action space other than [-1, 1], got {space}")
    tensors: dict[str, np.ndarray] = {}
    manifest_layers = []
    for i, (linear, activation) in enumerate(layers):
        tensors[f"layers.{i}.weight"] = linear.weight.detach().cpu().numpy().astype(np.float32)
        tensors[f"layers.{i}.bias"] = linear.bias.detach().cpu().numpy().astype(np.float32)
        manifest_layers.append(
            {"inputs": linear.in_features, "outputs": linear.out_features, "activation": activation}
        )
    normalizer = getattr(model.predictor, "normalizer", None)
    env = gym.make(model.env_id, **model.env_kwargs).unwrapped
    manifest: dict[str, Any] = {
        "format": FORMAT,
        "algo": model.algo,
        "kind": model.kind,
        "env_id": model.env_id,
        "env_kwargs": _jsonable(dict(model.env_kwargs)),
        "observation_names": list(env.observation_names),
        "observation_scales": [float(s) for s in env.observation_scales],
        "layers": manifest_layers,
        "squash": squash,
        "mean_clip": mean_clip(sb3, model.algo),
        "action_clip": [-1.0, 1.0],
        "normalizer": None,
        "source": f"pretrained:{source}" if source in pretrained_names() else str(source),
        "versions": {
            "exo-env": exo_env.__version__,
            "stable-baselines3": importlib.metadata.version("stable-baselines3"),
            "torch": importlib.metadata.version("torch"),
        },
    }
    if normalizer is not None:
        rms = normalizer.obs_rms
        manifest["normalizer"] = {
            "mean": [float(v) for v in np.asarray(rms.mean, np.float64)],
            "var": [float(v) for v in np.asarray(rms.var, np.float64)],
            "epsilon": float(normalizer.epsilon),
            "clip_obs": float(normalizer.clip_obs),
        }
    out.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(out / WEIGHTS))
    if onnx:
        write_onnx(layers, squash, manifest["normalizer"], out / ONNX, manifest["mean_clip"])
        manifest["onnx"] = ONNX
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def write_onnx(
    layers: list[tuple[Any, str]],
    squash: str,
    normalizer: dict[str, Any] | None,
    path: Path,
    bound: float | None = None,
) -> None:
    """The same actor as an ONNX graph ``obs (batch, n) float32 -> action (batch, m)``: the
    normaliser in float64 as SB3's, the layers, the mean's ``bound`` (SAC's ``clip_mean``), the
    squash and the clip."""
    import warnings

    import torch

    activations = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "identity": torch.nn.Identity}

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            modules: list[torch.nn.Module] = []
            for linear, activation in layers:
                copy = torch.nn.Linear(linear.in_features, linear.out_features)
                copy.load_state_dict(linear.state_dict())
                modules += [copy, activations[activation]()]
            self.net = torch.nn.Sequential(*modules)
            self.normalize = normalizer is not None
            if normalizer is not None:
                scale = np.sqrt(np.asarray(normalizer["var"]) + normalizer["epsilon"])
                self.register_buffer("mean", torch.tensor(normalizer["mean"], dtype=torch.float64))
                self.register_buffer("scale", torch.tensor(scale, dtype=torch.float64))
                self.clip = float(normalizer["clip_obs"])

        def forward(self, obs: Any) -> Any:
            if self.normalize:
                z = (obs.double() - self.mean) / self.scale
                obs = torch.clamp(z, -self.clip, self.clip).float()
            out = self.net(obs)
            if bound is not None:
                out = torch.clamp(out, -bound, bound)
            if squash == "tanh":
                out = torch.tanh(out)
            return torch.clamp(out, -1.0, 1.0)

    n = layers[0][0].in_features
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            Actor().eval(),
            (torch.zeros(1, n),),
            str(path),
            input_names=["obs"],
            output_names=["action"],
            dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
            dynamo=False,
        )


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="exo-export", description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="a model .zip (with its config.yml) or a shipped agent's name")
    p.add_argument("--out", type=Path, required=True, help="folder for the export")
    p.add_argument(
        "--onnx", action="store_true", help="also write actor.onnx (needs the onnx package)"
    )
    args = p.parse_args(argv)
    try:
        manifest = export(args.model, args.out, onnx=args.onnx)
    except ExportError as err:
        p.error(str(err))
    print(f"exported {manifest['algo']} actor ({len(manifest['layers'])} layers) to {args.out}")


if __name__ == "__main__":
    main()
