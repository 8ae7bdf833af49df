"""The training configuration: one object from the command line and the sweep, saved as the
run's config.yml and read back by the model loader (existing files included)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from agents import train
from agents.config import ALGORITHMS, ConfigError, TrainConfig, load_hyperparams
from agents.models import PRETRAINED, load_model, pretrained_names

ENV = "exo_env/BowdenForceResidual-v0"
#: The shipped agents (each folder of agents/pretrained/).
SHIPPED = ["residual_ppo", "residual_ppo_adaptive", "pure_ppo"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_configs_load_and_keep_every_entry(name):
    path = PRETRAINED / name / "config.yml"
    saved = yaml.safe_load(path.read_text())
    config = TrainConfig.load(path)
    written = config.to_dict()
    assert {k: written[k] for k in saved} == saved
    assert [k for k in written if k in saved] == list(saved)  # the file's order
    # Configs written before the evaluation settings were recorded get them on load.
    assert set(written) - set(saved) <= {"eval_freq", "eval_episodes", "checkpoint_freq"}
    assert TrainConfig.from_dict(written) == config


def test_the_command_line_and_a_sweep_trial_build_the_same_config():
    argv = ["--set", "env_kwargs.residual_scale=0.5", "--set", "n_steps=128"]
    argv += ["--set", "policy_kwargs={net_arch: [32]}"]
    from_cli = TrainConfig.resolve(
        "ppo", ENV, 3, train.overrides(train.parser().parse_args(argv).set), n_envs=2
    )
    overrides = {
        "env_kwargs.residual_scale": 0.5,
        "n_steps": 128,
        "policy_kwargs": {"net_arch": [32]},
    }
    from_sweep = TrainConfig.resolve("ppo", ENV, 3, overrides, n_envs=2)
    assert from_cli == from_sweep
    defaults = load_hyperparams("ppo", ENV)["env_kwargs"]
    assert from_cli.env_kwargs == {**defaults, "residual_scale": 0.5}
    assert from_cli.hyperparams["n_steps"] == 128 and from_cli.n_envs == 2
    assert from_cli.hyperparams["policy_kwargs"] == {"net_arch": [32]}


def test_overrides_apply_in_order():
    overrides = [("env_kwargs.residual_scale", 0.5), ("env_kwargs", {"randomize": False})]
    config = TrainConfig.resolve("ppo", ENV, overrides=overrides)
    assert config.env_kwargs == {"randomize": False}
    overrides.reverse()
    config = TrainConfig.resolve("ppo", ENV, overrides=overrides)
    assert config.env_kwargs == {"randomize": False, "residual_scale": 0.5}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("algo: a2c\nenv_id: x\n", r"unknown algo 'a2c'; allowed: ppo, sac, td3"),
        ("env_id: x\n", r"is not a training config: missing key\(s\) \['algo'\]"),
        ("algo: ppo\nenv_id: x\nlearning_rate: 1\n", r"unknown key\(s\) \['learning_rate'\]"),
        ("- 1\n", "is not a training config: not a mapping"),
        ("algo: [ppo\n", "is not a training config"),
    ],
)
def test_malformed_configs_are_clear_errors(tmp_path, text, match):
    path = tmp_path / "config.yml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        TrainConfig.load(path)


def test_normalize_setting_is_decoded_once():
    decode = {"reward": (False, True), "obs": (True, False), True: (True, True)}
    for value, flags in {**decode, False: (False, False)}.items():
        config = TrainConfig("ppo", ENV, hyperparams={"normalize": value})
        assert config.normalize == flags
    with pytest.raises(ConfigError, match="normalize must be"):
        _ = TrainConfig("ppo", ENV, hyperparams={"normalize": 1}).normalize


def test_the_algorithm_table_drives_the_command_line_and_the_loader():
    assert train.parser().parse_args(["--algo", "td3"]).algo == "td3"
    choices = next(a.choices for a in train.parser()._actions if a.dest == "algo")
    assert tuple(choices) == tuple(ALGORITHMS)
    for name in pretrained_names():
        model = load_model(PRETRAINED / name / "model.zip")
        assert type(model.predictor).__name__ in (ALGORITHMS[model.algo], "_Normalized")
        assert model.env_id == TrainConfig.load(Path(model.path).parent / "config.yml").env_id


def test_a_linear_schedule_falls_from_its_value_to_zero_over_training():
    from agents.schedules import schedule

    for name in ("learning_rate", "clip_range"):
        f = schedule(name, "lin_3e-4")
        # stable-baselines3 calls it with the progress remaining: 1 at the start, 0 at the end.
        assert [f(p) for p in (1.0, 0.5, 0.0)] == pytest.approx([3e-4, 1.5e-4, 0.0])
    assert schedule("learning_rate", 1e-4) == 1e-4  # a number stays a constant
    config = TrainConfig("ppo", ENV, hyperparams={"learning_rate": "lin_1e-3"})
    assert config.to_dict()["hyperparams"]["learning_rate"] == "lin_1e-3"  # recorded as set


@pytest.mark.parametrize("value", ["lin_", "lin_x", "lin_-1e-4", "lin_0", "3e-4", -1.0, 0, True])
@pytest.mark.parametrize("name", ["learning_rate", "clip_range"])
def test_a_bad_schedule_is_a_clear_error_naming_the_hyperparameter(name, value):
    message = rf"hyperparams\.{name} must be a positive number or lin_"
    with pytest.raises(ConfigError, match=message):
        TrainConfig("ppo", ENV, hyperparams={name: value})


@pytest.mark.parametrize(
    ("algo", "name", "value", "allowed"),
    [
        ("ppo", "gamma", 2.0, r"a number in \(0, 1\]"),
        ("ppo", "gamma", 0.0, r"a number in \(0, 1\]"),
        ("ppo", "batch_size", 1, "an integer of at least 2"),
        ("ppo", "n_steps", -3, "an integer of at least 2"),
        ("ppo", "n_steps", 2.5, "an integer of at least 2"),
        ("ppo", "n_epochs", 0, "an integer of at least 1"),
        ("ppo", "ent_coef", -0.5, "a number of at least 0"),
        ("ppo", "gae_lambda", float("nan"), r"a number in \[0, 1\]"),
        ("ppo", "target_kl", 0.0, "a number above 0 or null"),
        ("sac", "tau", 0.0, r"a number in \(0, 1\]"),
        ("sac", "buffer_size", 0, "an integer of at least 1"),
        (
            "sac",
            "ent_coef",
            "auto_x",
            "a number of at least 0 or 'auto' or 'auto_<positive number>'",
        ),
        (
            "sac",
            "ent_coef",
            "auto_-1",
            "a number of at least 0 or 'auto' or 'auto_<positive number>'",
        ),
        ("td3", "learning_starts", -1, "an integer of at least 0"),
        ("td3", "policy_delay", 0, "an integer of at least 1"),
    ],
)
def test_a_hyperparameter_out_of_its_range_is_refused_before_training(algo, name, value, allowed):
    # What stable-baselines3 would stop on with an AssertionError in its constructor, or train
    # into NaN, is a clear error naming the key and its range.
    with pytest.raises(ConfigError, match=rf"hyperparams\.{name} must be {allowed}, got"):
        TrainConfig(algo, ENV, hyperparams={name: value})


@pytest.mark.parametrize(
    ("algo", "hyperparams"),
    [
        ("ppo", {"gamma": 1.0, "batch_size": 2, "n_steps": 2, "target_kl": None, "ent_coef": 0}),
        ("sac", {"ent_coef": "auto", "batch_size": 1, "gradient_steps": -1, "tau": 1.0}),
        ("sac", {"ent_coef": "auto_0.1", "learning_starts": 0}),
        ("sac", {"ent_coef": 0.05}),
        ("td3", {"policy_delay": 1, "target_policy_noise": 0.0, "buffer_size": 1}),
    ],
)
def test_hyperparameters_at_the_ends_of_their_ranges_are_taken(algo, hyperparams):
    assert TrainConfig(algo, ENV, hyperparams=hyperparams).hyperparams == hyperparams


def test_a_policy_class_is_named_as_rl_baselines3_zoo_names_it():
    import torch

    from agents.ranges import policy_class, policy_classes

    for name in ("ReLU", "nn.ReLU", "torch.nn.ReLU", torch.nn.ReLU):
        assert policy_class("activation_fn", name) is torch.nn.ReLU
    assert policy_class("optimizer_class", "RMSprop") is torch.optim.RMSprop
    assert policy_class("optimizer_class", "th.optim.AdamW") is torch.optim.AdamW
    kwargs = {"activation_fn": "nn.ELU", "net_arch": [8]}
    assert policy_classes(kwargs) == {"activation_fn": torch.nn.ELU, "net_arch": [8]}
    config = TrainConfig("ppo", ENV, hyperparams={"policy_kwargs": {"activation_fn": "nn.Tanh"}})
    assert config.hyperparams["policy_kwargs"]["activation_fn"] == "nn.Tanh"  # as written
    bad = [
        ("activation_fn", "Relu", "activation_fn must name a torch.nn class"),
        ("activation_fn", "nn.Linear", "activation_fn must name a torch.nn class"),
        ("activation_fn", 3, "activation_fn must name a torch.nn class"),
        ("optimizer_class", "LBFGS", "optimizer_class must name a torch.optim class"),
        ("features_extractor_class", "Flatten", "takes a Python class, which a config cannot"),
    ]
    for key, value, match in bad:
        with pytest.raises(ConfigError, match=match):
            TrainConfig("ppo", ENV, hyperparams={"policy_kwargs": {key: value}})
