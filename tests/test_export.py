"""Exported agents (``agents.export``) act in Rust as their torch models do."""

from __future__ import annotations

import numpy as np
import pytest

from agents import export as exporter
from agents import train
from exo_bench import BenchError, load_policy
from exo_env.learned import ExportedPolicy, ExportError
from exo_env.vector import BowdenForceVectorEnv

SHIPPED = ["residual_ppo", "residual_ppo_adaptive", "pure_ppo"]
ENV = "exo_env/BowdenForceResidual-v0"


def episode_observations(policy, n_envs: int, steps: int) -> np.ndarray:
    """Observations of real episodes under ``policy`` (its torch model acting)."""
    kwargs = {**policy.env_kwargs, "randomize": True}
    envs = BowdenForceVectorEnv(n_envs, env_id=policy.env_id, **kwargs)
    obs, _ = envs.reset(seed=7)
    seen = []
    for _ in range(steps):
        seen.append(obs)
        obs = envs.step(policy.predict(obs, np.zeros(n_envs, bool)))[0]
    return np.concatenate(seen)


def test_the_shipped_agents_act_in_rust_as_in_torch(tmp_path):
    """Over 10⁵ observations of real episodes the Rust actions are torch's within 1e-5."""
    total = 0
    for name in SHIPPED:
        exporter.export(name, tmp_path / name)
        torch_policy = load_policy(f"pretrained:{name}")
        rust = ExportedPolicy(tmp_path / name)
        obs = episode_observations(torch_policy, 32, 1100)
        want, _ = torch_policy.predictor.predict(obs, deterministic=True)
        got, _ = rust.predict(obs)
        assert got.dtype == np.float32 and got.shape == want.shape
        assert np.max(np.abs(got - want)) <= 1e-5, name
        total += len(obs)
    assert total >= 100_000


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_sac_and_td3_actors_export(tmp_path, algo):
    args = ["--algo", algo, "--env", ENV, "--seed", "1", "--timesteps", "512", "--n-envs", "2"]
    args += ["--set", "learning_starts=128", "--set", "batch_size=64", "--eval-freq", "512"]
    args += ["--eval-episodes", "1", "--checkpoint-freq", "512", "--no-progress"]
    train.main([*args, "--out", str(tmp_path / "run")])
    manifest = exporter.export(str(tmp_path / "run" / "model.zip"), tmp_path / "export")
    assert manifest["algo"] == algo and manifest["squash"] == ("tanh" if algo == "sac" else "clip")
    torch_policy = load_policy(f"sb3:{tmp_path / 'run' / 'model.zip'}")
    rust = ExportedPolicy(tmp_path / "export")
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((4096, rust.observation_space.shape[0])).astype(np.float32)
    want, _ = torch_policy.predictor.predict(obs, deterministic=True)
    assert np.max(np.abs(rust.predict(obs)[0] - want)) <= 1e-5


@pytest.mark.parametrize(
    ("algo", "settings"),
    [
        # SAC under gSDE bounds its mean by clip_mean (a Hardtanh) before the tanh.
        ("sac", ["use_sde=true", "policy_kwargs={clip_mean: 0.5}", "learning_starts=128"]),
        # PPO under gSDE with squash_output puts its mean through a tanh.
        ("ppo", ["use_sde=true", "policy_kwargs={squash_output: true}"]),
    ],
)
def test_gsde_actors_export_with_their_bound_and_squash(tmp_path, algo, settings):
    """A trained model with large weights, so that its mean leaves the bound: the Rust
    actions and the ONNX graph's are torch's."""
    import torch

    from agents.models import algorithm_class

    args = ["--algo", algo, "--env", ENV, "--seed", "1", "--timesteps", "512", "--n-envs", "2"]
    args += [a for s in ["batch_size=64", *settings] for a in ("--set", s)]
    args += ["--eval-freq", "512", "--eval-episodes", "1", "--checkpoint-freq", "512"]
    train.main([*args, "--no-progress", "--out", str(tmp_path / "run")])
    path = tmp_path / "run" / "model.zip"
    model = algorithm_class(algo).load(path, device="cpu")
    torch.manual_seed(0)
    with torch.no_grad():  # the residual actor starts at zero: weights drawn large instead
        for p in model.policy.parameters():
            p.normal_(0.0, 1.0)
    model.save(path)
    manifest = exporter.export(str(path), tmp_path / "export", onnx=True)
    assert manifest["squash"] == "tanh"
    assert manifest["mean_clip"] == (0.5 if algo == "sac" else None)
    want_policy = load_policy(f"sb3:{path}")
    rust = ExportedPolicy(tmp_path / "export")
    obs = np.random.default_rng(0).standard_normal((4096, rust.observation_space.shape[0]))
    obs = obs.astype(np.float32)
    want, _ = want_policy.predictor.predict(obs, deterministic=True)
    assert np.max(np.abs(rust.predict(obs)[0] - want)) <= 1e-5
    if algo == "sac":  # the bound is reached: no action beyond tanh(0.5)
        assert np.max(np.abs(want)) <= np.tanh(0.5) + 1e-6
        assert np.mean(np.isclose(np.abs(want), np.tanh(0.5), atol=1e-6)) > 0.5
    else:  # the tanh, not a clip, shapes actions near the ends
        inside = (np.abs(want) > 0.5) & (np.abs(want) < 0.999)
        assert inside.mean() > 0.05
    onnxruntime = pytest.importorskip("onnxruntime")
    session = onnxruntime.InferenceSession(str(tmp_path / "export" / "actor.onnx"))
    assert np.max(np.abs(session.run(None, {"obs": obs})[0] - want)) <= 1e-5


def test_what_cannot_be_exported_is_named():
    import torch
    from stable_baselines3 import PPO

    import exo_env  # noqa: F401

    model = PPO("MlpPolicy", ENV, policy_kwargs={"activation_fn": torch.nn.GELU}, device="cpu")
    with pytest.raises(exporter.ExportError, match="cannot export GELU"):
        exporter.actor_layers(model, "ppo")
    with pytest.raises(exporter.ExportError, match="cannot export a a2c model"):
        exporter.actor_layers(model, "a2c")


def test_an_export_checks_the_environment_it_is_run_in(tmp_path):
    exporter.export("residual_ppo_adaptive", tmp_path / "e")
    rust = ExportedPolicy(tmp_path / "e")
    scale = rust.env_kwargs["residual_scale"]
    other = BowdenForceVectorEnv(2, env_id=ENV, **{**rust.env_kwargs, "residual_scale": 0.5})
    with pytest.raises(ExportError, match=rf"residual_scale={scale!r}.*residual_scale=0.5"):
        rust.check_env(other)
    rust.check_env(BowdenForceVectorEnv(2, env_id=ENV, **rust.env_kwargs))
    env = rust.make_env(randomize=True)
    assert env.unwrapped.observation_names == rust.manifest["observation_names"]
    (tmp_path / "e" / "manifest.json").write_text("{")
    with pytest.raises(BenchError, match="not valid JSON"):
        load_policy(f"rust:{tmp_path / 'e'}")
    with pytest.raises(BenchError, match="is not an export"):
        load_policy(f"rust:{tmp_path / 'nothing'}")


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_exports_are_those_of_the_shipped_models(tmp_path, name):
    import json
    from pathlib import Path

    from safetensors.numpy import load_file

    shipped = Path(__file__).resolve().parent.parent / "agents" / "pretrained" / name / "export"
    exporter.export(name, tmp_path)
    old, new = (json.loads((d / "manifest.json").read_text()) for d in (shipped, tmp_path))
    old.pop("versions"), new.pop("versions")
    assert old == new
    a, b = (
        load_file(str(shipped / "actor.safetensors")),
        load_file(str(tmp_path / "actor.safetensors")),
    )
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_the_onnx_export_acts_as_torch(tmp_path):
    onnxruntime = pytest.importorskip("onnxruntime")
    manifest = exporter.export("residual_ppo_adaptive", tmp_path, onnx=True)
    assert manifest["onnx"] == "actor.onnx"
    torch_policy = load_policy("pretrained:residual_ppo_adaptive")
    obs = episode_observations(torch_policy, 16, 400)
    session = onnxruntime.InferenceSession(str(tmp_path / "actor.onnx"))
    got = session.run(None, {"obs": obs})[0]
    want, _ = torch_policy.predictor.predict(obs, deterministic=True)
    assert np.max(np.abs(got - want)) <= 1e-5
