"""Training, saving, reloading, resuming and evaluating SB3 agents (tiny budgets)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from agents import config as train_config
from agents import evaluate, train

ENV = "exo_env/BowdenForceResidual-v0"
#: The shipped agents (each folder of agents/pretrained/).
SHIPPED = ["residual_ppo", "residual_ppo_adaptive", "pure_ppo"]


#: Tiny budgets: a few thousand steps, small batches.
SETTINGS = {
    "ppo": ["n_steps=256", "batch_size=128"],
    "sac": ["learning_starts=256", "batch_size=128"],
    "td3": ["learning_starts=256", "batch_size=128"],
}


def run_train(tmp_path, algo):
    out = tmp_path / algo
    args = ["--algo", algo, "--env", ENV, "--seed", "1", "--timesteps", "2048", "--n-envs", "4"]
    for item in SETTINGS[algo]:
        args += ["--set", item]
    args += ["--eval-freq", "1024", "--eval-episodes", "2", "--checkpoint-freq", "1024"]
    train.main([*args, "--out", str(out), "--no-progress"])
    return out


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_each_algorithm_trains_saves_reloads_and_predicts(tmp_path, algo):
    out = run_train(tmp_path, algo)
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["algo"] == algo and config["env_id"] == ENV and config["timesteps"] >= 2048
    assert config["eval_freq"] == 1024 and config["hyperparams"]["n_envs"] == 4
    # The file is the TrainConfig the command line built, and reads back as it.
    assert train_config.TrainConfig.load(out / "config.yml").to_dict() == config
    assert (out / "best_model.zip").is_file() and (out / "checkpoints").is_dir()
    policy = evaluate.load_policy(str(out / "model.zip"))
    assert policy.env_id == ENV and policy.label == algo
    import gymnasium as gym

    dim = gym.make(ENV, **config["hyperparams"]["env_kwargs"]).observation_space.shape[0]
    obs = np.zeros((3, dim), dtype=np.float32)
    actions, _ = policy.predictor.predict(obs, deterministic=True)
    assert actions.shape == (3, 1) and np.all(np.abs(actions) <= 1)
    result = evaluate.evaluate(policy, episodes=2, nominal=True)
    assert np.isfinite(result["rmse"]["mean"])


def test_zero_initialised_actor_starts_at_the_base_controller(tmp_path):
    from stable_baselines3 import PPO

    from exo_env.sb3 import RustVecEnv

    config = train_config.load_hyperparams("ppo", ENV)
    config["batch_size"] = 512
    env = train.make_env(ENV, 2, 0, config["env_kwargs"])
    model = train.build_model("ppo", config, env, 0, None)
    assert isinstance(model, PPO)
    obs = RustVecEnv(ENV, num_envs=2, seed=3, **config["env_kwargs"]).reset()
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, 0.0)


def test_resume_continues_the_step_count(tmp_path):
    out = run_train(tmp_path, "sac")
    checkpoint = out / "checkpoints" / "rl_model_1024_steps.zip"
    assert checkpoint.is_file()
    before = dict(np.load(out / "eval" / "evaluations.npz"))
    train.main(["--resume", str(checkpoint), "--no-progress", "--eval-episodes", "2"])
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["timesteps"] == 2048  # continued from 1024, not restarted
    # The evaluation log continues too, the error arrays row for row with the returns.
    after = np.load(out / "eval" / "evaluations.npz")
    assert list(after["timesteps"]) == [1024, 2048]
    for key in ("results", "rmse", "max_error"):
        assert after[key].shape == (2, 2) and np.all(np.isfinite(after[key]))
        np.testing.assert_array_equal(after[key][0], before[key][0])


def test_a_model_for_one_env_id_given_to_another_is_a_clear_error(tmp_path):
    out = run_train(tmp_path, "ppo")
    with pytest.raises(SystemExit, match="trained on 'exo_env/BowdenForceResidual-v0'"):
        evaluate.load_policy(str(out / "model.zip"), "exo_env/BowdenForce-v0")
    with pytest.raises(SystemExit, match="does not exist"):
        evaluate.load_policy(str(tmp_path / "missing.zip"), None)


def test_bad_cli_arguments_are_usage_errors():
    res = subprocess.run(
        [sys.executable, "-m", "agents.train", "--algo", "dqn"], capture_output=True, text=True
    )
    assert res.returncode == 2 and "invalid choice" in res.stderr
    with pytest.raises(train_config.ConfigError, match="no entry for env id"):
        train_config.load_hyperparams("ppo", "CartPole-v1")


def test_critic_warmup_holds_the_residual_at_zero():
    config = train_config.load_hyperparams("td3", ENV)
    config.update({"critic_warmup": 1000, "learning_starts": 100, "batch_size": 64})
    env = train.make_env(ENV, 2, 0, config["env_kwargs"])
    model = train.build_model("td3", config, env, 0, None)
    actor = {k: v.clone() for k, v in model.actor.state_dict().items()}
    critic = {k: v.clone() for k, v in model.critic.state_dict().items()}
    model.learn(total_timesteps=600)
    assert any((v != critic[k]).any() for k, v in model.critic.state_dict().items())
    # Still within the warm-up: the buffer holds the zero actions actually applied, the critic
    # has trained since step 100, and the actor has not moved.
    assert model.replay_buffer.pos >= 300
    np.testing.assert_array_equal(model.replay_buffer.actions[: model.replay_buffer.pos], 0.0)
    for key, value in model.actor.state_dict().items():
        assert (value == actor[key]).all(), key  # the actor did not move while the critic learned
    with pytest.raises(SystemExit, match="off-policy"):
        train.build_model(
            "ppo", {**train_config.load_hyperparams("ppo", ENV), "critic_warmup": 10}, env, 0, None
        )


@pytest.mark.parametrize("name", SHIPPED)
def test_pretrained_agents_load_and_evaluate_on_the_test_set(name):
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "agents" / "pretrained" / name
    for file in ("model.zip", "config.yml", "README.md", "training_curve.png", "results.json"):
        assert (folder / file).is_file(), file
    result = evaluate.evaluate(evaluate.load_policy(str(folder / "model.zip")), episodes=4)
    assert np.isfinite(result["rmse"]["mean"]) and result["rmse"]["mean"] < 100.0


@pytest.mark.parametrize(("normalize", "stats"), [("reward", False), (True, True)])
def test_normalised_training_evaluates_with_its_statistics(tmp_path, normalize, stats):
    from exo_bench.policies import BenchError, load_policy

    out = tmp_path / "norm"
    args = ["--algo", "ppo", "--env", ENV, "--timesteps", "512", "--n-envs", "2"]
    args += ["--set", "n_steps=256", "--set", "batch_size=128", "--set", f"normalize={normalize}"]
    train.main(
        [*args, "--eval-freq", "256", "--eval-episodes", "1", "--out", str(out), "--no-progress"]
    )
    assert (out / "vecnormalize.pkl").is_file()
    result = evaluate.evaluate(evaluate.load_policy(str(out / "model.zip")), 1, nominal=True)
    assert np.isfinite(result["rmse"]["mean"])
    assert np.isnan(result["rmse"]["ci95"])  # no interval from one episode
    if stats:
        (out / "vecnormalize.pkl").unlink()
        with pytest.raises(BenchError, match="vecnormalize.pkl"):
            load_policy(f"sb3:{out / 'model.zip'}")


def test_a_linear_learning_rate_falls_during_training_and_the_model_loads(tmp_path):
    from stable_baselines3 import PPO

    out = tmp_path / "lin"
    args = ["--algo", "ppo", "--env", ENV, "--timesteps", "1024", "--n-envs", "2"]
    args += ["--set", "n_steps=128", "--set", "batch_size=128", "--set", "learning_rate=lin_1e-3"]
    train.main([*args, "--eval-freq", "512", "--eval-episodes", "1", "--out", str(out)])
    model = PPO.load(out / "model.zip", device="cpu")
    # Four updates, after 256, 512, 768 and 1024 steps: the last ran at 0 progress remaining.
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.0
    assert yaml.safe_load((out / "config.yml").read_text())["hyperparams"]["learning_rate"] == (
        "lin_1e-3"
    )


def test_bad_normalize_setting_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        train.main(["--timesteps", "256", "--set", "normalize=both", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "exo-train: error: normalize must be" in capsys.readouterr().err


@pytest.mark.parametrize(("algo", "hint"), [("ppo", " or max_grad_norm."), ("sac", ".")])
def test_a_diverging_run_stops_with_a_message_and_its_checkpoints(tmp_path, capsys, algo, hint):
    # A learning rate far too large: the first updates leave the policy's distribution with
    # NaN or a zero scale, and torch would refuse to sample from it deep inside SB3.
    out = tmp_path / "run"
    args = ["--algo", algo, "--env", "exo_env/BowdenForce-v0", "--timesteps", "4096"]
    args += ["--n-envs", "2", "--set", "learning_rate=10000", "--set", "batch_size=64"]
    args += ["--set", "n_steps=64" if algo == "ppo" else "learning_starts=100"]
    with pytest.raises(SystemExit) as info:
        train.main([*args, "--checkpoint-freq", "128", "--no-progress", "--out", str(out)])
    assert info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("exo-train: error: training diverged at step ")
    assert f"lower learning_rate (now 10000){hint}" in err and str(out / "checkpoints") in err


def test_an_activation_named_in_the_config_trains_and_exports(tmp_path):
    import torch

    from agents import export
    from agents.models import load_model

    out = tmp_path / "run"
    args = ["--algo", "ppo", "--env", ENV, "--timesteps", "256", "--n-envs", "2"]
    args += ["--set", "n_steps=64", "--set", "batch_size=64"]
    args += ["--set", "policy_kwargs={activation_fn: nn.ReLU}", "--eval-freq", "256"]
    train.main([*args, "--eval-episodes", "1", "--no-progress", "--out", str(out)])
    predictor = load_model(out / "model.zip").predictor
    model = getattr(predictor, "model", predictor)  # under VecNormalize, SB3's model inside
    assert model.policy.activation_fn is torch.nn.ReLU
    manifest = export.export(str(out / "model.zip"), tmp_path / "export")
    assert [layer["activation"] for layer in manifest["layers"]] == ["relu", "relu", "identity"]


def test_training_with_a_fixed_seed_gives_the_same_model(tmp_path):
    import torch
    from stable_baselines3 import PPO

    params = []
    for name in ("a", "b"):
        args = ["--algo", "ppo", "--env", ENV, "--seed", "3", "--timesteps", "512"]
        args += ["--n-envs", "2", "--set", "n_steps=128", "--set", "batch_size=64"]
        train.main(
            [
                *args,
                "--eval-freq",
                "256",
                "--eval-episodes",
                "1",
                "--out",
                str(tmp_path / name),
                "--no-progress",
            ]
        )
        params.append(PPO.load(tmp_path / name / "model.zip", device="cpu").policy.state_dict())
    assert params[0].keys() == params[1].keys()
    for key in params[0]:
        assert torch.equal(params[0][key], params[1][key]), key


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_test_set_figures_are_what_the_model_scores(name):
    """The model card's figures are reproduced by evaluating the shipped model."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "agents" / "pretrained" / name
    summary = json.loads((folder / "results.json").read_text())
    config = yaml.safe_load((folder / "config.yml").read_text())
    shipped = next(s for s in summary["seeds"] if s["seed"] == config["seed"])
    policy = evaluate.load_policy(str(folder / "model.zip"))
    from exo_bench.harness import forward_fingerprint

    if forward_fingerprint(policy) != summary["forward_fingerprint"]:
        # torch's float32 kernels differ between processors in the last bits, which the
        # closed loop amplifies: the figures hold where the forward pass is the recorded one.
        pytest.skip("torch computes this model's forward pass differently on this machine")
    # An agent deployed with keywords set after training (agents.supervise) has its seed's row
    # as trained and its deployed figures beside them.
    runs = [(policy, summary.get("deployed", shipped))]
    if config.get("deployment"):
        from agents.package import as_trained

        runs.append((as_trained(folder / "model.zip"), shipped))
    for run, expected in runs:
        result = evaluate.evaluate(run, summary["test_episodes"])
        for metric in ("rmse", "max_error"):
            for stat in ("mean", "ci95"):
                assert result[metric][stat] == pytest.approx(expected[metric][stat], rel=1e-9)
        assert result["safety_terminations"] == expected["safety_terminations"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_card_is_rendered_from_its_results(name):
    """README.md is the card of results.json and config.yml; its intervals are Student-t."""
    import json
    import math
    from pathlib import Path

    from agents.package import card
    from exo_bench.metrics import mean_ci

    folder = Path(__file__).resolve().parent.parent / "agents" / "pretrained" / name
    summary = json.loads((folder / "results.json").read_text())
    config = train_config.TrainConfig.load(folder / "config.yml")
    assert (folder / "README.md").read_text() == card(summary, config)
    over = mean_ci([s["rmse"]["mean"] for s in summary["seeds"]])
    assert over[0] == summary["rmse_mean_over_seeds"]
    if len(summary["seeds"]) == 1:
        assert math.isnan(summary["rmse_ci95_over_seeds"])
    else:
        assert over[1] == summary["rmse_ci95_over_seeds"]


def test_resume_keeps_the_run_command_and_lists_the_resumption(tmp_path):
    out = run_train(tmp_path, "ppo")
    first = yaml.safe_load((out / "config.yml").read_text())["command"]
    checkpoint = out / "checkpoints" / "rl_model_1024_steps.zip"
    train.main(["--resume", str(checkpoint), "--no-progress", "--eval-episodes", "2"])
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["command"] == first
    assert config["resumed_with"] == [
        f"python -m agents.train --resume {checkpoint} --no-progress --eval-episodes 2"
    ]


@pytest.mark.parametrize("name", SHIPPED)
def test_the_model_cards_snippet_runs(name):
    """The card's first code block, run as a reader runs it, completes an episode."""
    import re
    from pathlib import Path

    card = Path(__file__).resolve().parent.parent / "agents/pretrained" / name / "README.md"
    code = re.search(r"```python\n(.*?)```", card.read_text(), flags=re.S).group(1)
    scope: dict = {}
    exec(code, scope)  # noqa: S102 - the committed card's own example
    assert scope["done"] and scope["env"].unwrapped.keywords == {
        **scope["env"].unwrapped.default_keywords(),
        **scope["model"].env_kwargs,
    }


def test_an_agent_refuses_an_environment_whose_keywords_differ():
    import gymnasium as gym

    from agents.models import ModelError, load_agent
    from exo_bench.harness import BenchError, Policy, bind
    from exo_env.sb3 import RustVecEnv
    from exo_env.vector import BowdenForceVectorEnv

    model, env = load_agent("residual_ppo", randomize=False, params={"mu_theta": 0.3})
    assert env.unwrapped.keywords["residual_scale"] == 1.0
    assert env.unwrapped.params["mu_theta"] == 0.3
    model.check_env(env)
    seen = {"observe_stiffness": True, "observe_friction": True}
    # The env's default residual_scale is 0.2: named with both values.
    with pytest.raises(ModelError, match=r"residual_scale=1\.0.*residual_scale=0\.2"):
        model.check_env(gym.make(ENV, **seen))
    with pytest.raises(ModelError, match="observe_stiffness"):
        model.check_env(RustVecEnv(ENV, 2, residual_scale=1.0))
    with pytest.raises(ModelError, match="BowdenForce-v0"):
        model.check_env(gym.make("exo_env/BowdenForce-v0"))
    with pytest.raises(ModelError, match="action_repeat"):
        model.make_env(action_repeat=2)
    # The evaluation layer checks too.
    policy = Policy.from_model(model, "pretrained:residual_ppo")
    with pytest.raises(BenchError, match="base"):
        bind(policy, BowdenForceVectorEnv(2, ENV, residual_scale=1.0, base="ffpd", **seen))


@pytest.mark.parametrize("name", SHIPPED)
def test_docs_explain_every_entry_a_shipped_agent_observes(name):
    """docs/agents.md's table names each observation entry of each shipped agent."""
    from pathlib import Path

    from agents.models import load_agent

    doc = (Path(__file__).resolve().parent.parent / "docs" / "agents.md").read_text()
    _, env = load_agent(name)
    for entry in env.unwrapped.observation_names:
        stem = entry.removeprefix("force_ref_preview")
        assert f"`{entry}`" in doc or (stem != entry and f"`{stem}`" in doc), entry


def test_set_values_read_as_yaml_1_2_numbers():
    """``--set learning_rate=1e-4`` is the number 1e-4 (PyYAML alone reads YAML 1.1: a string)."""
    assert train.overrides(["learning_rate=1e-4", "n_steps=5E2", "x=abc", "y=-.5"]) == [
        ("learning_rate", 1e-4),
        ("n_steps", 500.0),
        ("x", "abc"),
        ("y", -0.5),
    ]
    assert isinstance(yaml.safe_load("1e-4"), str)  # what the loader above fixes


def test_evaluate_reads_policy_specs_as_exo_bench_does(capsys):
    """One spec parser: pretrained:NAME and sb3:PATH work in exo-evaluate; a misspelt spec is
    a usage error (exit 2) suggesting the closest name."""
    from exo_bench.policies import load_policy as bench_load

    for spec in ("pretrained:residual_ppo", "baseline:pd"):
        assert evaluate.load_policy(spec).spec == bench_load(spec).spec
    for spec, hint in (
        ("baseline:dobffpd", "did you mean 'dob_ffpd'?"),
        ("pretrained:residual_ppo_adaptiv", "did you mean 'residual_ppo_adaptive'?"),
        ("bsaeline:pd", "did you mean 'baseline'?"),
    ):
        with pytest.raises(SystemExit) as exit_:
            evaluate.main([spec, "--episodes", "1"])
        assert exit_.value.code == 2
        assert hint in capsys.readouterr().err


def test_a_fresh_run_refuses_a_folder_holding_a_run_unless_overwrite(tmp_path, capsys):
    out = run_train(tmp_path, "ppo")
    first = (out / "model.zip").read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        run_train(tmp_path, "ppo")
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert exit_.value.code == 2 and "already holds a training run" in message
    assert "--overwrite" in message and (out / "model.zip").read_bytes() == first
    # --overwrite removes the old run's files first: no checkpoint of the old run remains.
    (out / "checkpoints" / "rl_model_999999_steps.zip").write_bytes(b"old run")
    args = ["--algo", "ppo", "--env", ENV, "--seed", "1", "--timesteps", "1024", "--n-envs", "4"]
    args += ["--set", "n_steps=256", "--set", "batch_size=128", "--eval-freq", "1024"]
    args += ["--eval-episodes", "2", "--out", str(out), "--no-progress", "--overwrite"]
    train.main(args)
    assert not (out / "checkpoints" / "rl_model_999999_steps.zip").exists()
    assert (out / "model.zip").is_file()


def test_the_training_function_itself_refuses_seeds_outside_the_training_block(tmp_path):
    """Sweeps and scripts call ``train()`` directly: the seed check is there, not in the CLI."""
    config = train_config.TrainConfig.resolve(
        "ppo", ENV, train_config.SEED_LIMIT, [("n_steps", 256)], timesteps=256, n_envs=2
    )
    with pytest.raises(SystemExit, match="validation and test episodes"):
        train.train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_model_path_with_equals_signs_is_a_path_not_a_label(tmp_path):
    """Sweep trial folders are named like ``..._residual_scale=0.5_s0``: such a path is read
    as a model path, and ``LABEL=`` only ever precedes a scheme."""
    out = run_train(tmp_path, "ppo")
    odd = tmp_path / "ppo_batch_size=64_residual_scale=0.5_s0"
    out.rename(odd)
    policy = evaluate.load_policy(str(odd / "model.zip"))
    assert policy.env_id == ENV


def _usage_error(capsys, main, argv: list[str]) -> str:
    """The message of the usage error (exit status 2) that ``main`` gives for ``argv``."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--n-envs", "0", "--n-envs must be an integer in [1, 10000], got 0"),
        ("--n-envs", "10001", "--n-envs must be an integer in [1, 10000], got 10001"),
        ("--eval-episodes", "0", "--eval-episodes must be an integer of at least 1, got 0"),
        ("--eval-freq", "0", "--eval-freq must be an integer of at least 1, got 0"),
        ("--checkpoint-freq", "-5", "--checkpoint-freq must be an integer of at least 1, got -5"),
        ("--timesteps", "0", "--timesteps must be an integer of at least 1, got 0"),
        ("--threads", "0", "--threads must be an integer of at least 1, got 0"),
    ],
)
def test_out_of_range_options_are_usage_errors(tmp_path, capsys, option, value, message):
    args = ["--timesteps", "256", "--n-envs", "2", "--set", "n_steps=128", "--set"]
    args += ["batch_size=64", "--eval-freq", "256", "--out", str(tmp_path / "run")]
    assert (
        _usage_error(capsys, train.main, [*args, option, value]) == f"exo-train: error: {message}"
    )
    assert not (tmp_path / "run").exists()  # refused before anything was written


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    return run_train(tmp_path_factory.mktemp("ppo_run"), "ppo")


def _edited_copy(run, tmp_path, old: str, new: str):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(run, out)
    text = (out / "config.yml").read_text()
    assert old in text
    (out / "config.yml").write_text(text.replace(old, new, 1))
    return out


@pytest.mark.xdist_group("ppo_run")
@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("eval_episodes: 2", "eval_episodes: 0", "eval_episodes must be an integer of at least 1"),
        ("seed: 1", "seed: one", "seed must be an integer of at least 0, got 'one'"),
        ("  n_envs: 4", "  n_envs: 0", "hyperparams.n_envs must be an integer of at least 1"),
        ("algo: ppo", "algo: [ppo]", "unknown algo ['ppo']; allowed: ppo, sac, td3"),
        ("  env_kwargs:", "  env_kwargs: 5\n  unused:", "hyperparams.env_kwargs must be a mapping"),
    ],
    ids=["eval_episodes", "seed", "n_envs", "algo", "env_kwargs"],
)
def test_an_invalid_config_yml_is_a_usage_error_naming_the_key(
    ppo_run, tmp_path, capsys, old, new, message
):
    out = _edited_copy(ppo_run, tmp_path, old, new)
    checkpoint = out / "checkpoints" / "rl_model_1024_steps.zip"
    for main, argv in (
        (train.main, ["--resume", str(checkpoint), "--no-progress"]),
        (evaluate.main, [str(out / "model.zip"), "--episodes", "1"]),
    ):
        error = _usage_error(capsys, main, argv)
        assert f"{str(out / 'config.yml')!r}: {message}" in error, error


@pytest.mark.xdist_group("ppo_run")
def test_a_model_of_another_algorithm_than_its_config_says_is_named(ppo_run, tmp_path, capsys):
    out = _edited_copy(ppo_run, tmp_path, "algo: ppo", "algo: sac")
    config = repr(str(out / "config.yml"))
    checkpoint = out / "checkpoints" / "rl_model_1024_steps.zip"
    error = _usage_error(capsys, train.main, ["--resume", str(checkpoint), "--no-progress"])
    assert error == (
        f"exo-train: error: checkpoint {str(checkpoint)!r} was saved by PPO, but {config} says "
        "algo: sac: the checkpoint's algorithm (PPO) differs from the config's (SAC)"
    )
    model = out / "model.zip"
    error = _usage_error(capsys, evaluate.main, [str(model), "--episodes", "1"])
    assert error == (
        f"exo-evaluate: error: model {str(model)!r} was saved by PPO, but {config} says "
        "algo: sac: the model's algorithm (PPO) differs from the config's (SAC)"
    )


#: A tiny fresh run's command line (``--out`` added by the tests).
TINY_RUN = ["--timesteps", "256", "--n-envs", "2", "--set", "n_steps=128", "--set"]
TINY_RUN += ["batch_size=64", "--eval-freq", "256", "--eval-episodes", "1", "--no-progress"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--set", "learning_rat=1e-3"],
            "--set: unknown hyperparameter 'learning_rat' for ppo (did you mean "
            "'learning_rate'?); allowed: batch_size, clip_range,",
        ),
        (
            ["--set", "env_kwargs.residual_scal=0.5"],
            "--set: env_kwargs.residual_scal: exo_env/BowdenForceResidual-v0 has no keyword "
            "'residual_scal' (did you mean 'residual_scale'?); its keywords: params, randomize,",
        ),
        (
            ["--set", "env_kwargs={randomise: true}"],
            "--set: env_kwargs.randomise: exo_env/BowdenForceResidual-v0 has no keyword "
            "'randomise' (did you mean 'randomize'?)",
        ),
        (
            ["--set", "policy_kwargs.net_arc=[8]"],
            "--set: policy_kwargs.net_arc: ppo's MlpPolicy has no keyword 'net_arc' (did you "
            "mean 'net_arch'?); its keywords: net_arch,",
        ),
        (
            ["--env", "exo_env/BowdenForce-v0", "--set", "env_kwargs.residual_scale=0.5"],
            "--set: env_kwargs.residual_scale: 'residual_scale' is a keyword of the residual "
            "environments, not of exo_env/BowdenForce-v0; its keywords: params,",
        ),
        (["--set", "seed=3"], "--set: seed is not a hyperparameter: it is set by the run's seed"),
        (["--set", "critic_warmup=100"], "--set: critic_warmup applies to sac, td3 only"),
        (["--set", "policy=MlpPolicyy"], "unknown policy 'MlpPolicyy' for ppo (did you mean"),
        (["--algo", "sac", "--set", "n_epoch=3"], "unknown hyperparameter 'n_epoch' for sac"),
        (["--env", "exo_env/BowdenForc-v0"], "did you mean 'exo_env/BowdenForce-v0'?"),
        (["--set", "n_steps=[128"], "--set n_steps: '[128' is not a YAML value"),
        (
            ["--set", "env_kwargs.randomize=maybe"],
            "hyperparams.env_kwargs: randomize must be a bool or a dict, got str",
        ),
    ],
    ids=[
        "algorithm-key",
        "env-key",
        "env-mapping",
        "policy-key",
        "env-group",
        "set-by-training",
        "other-algorithm",
        "policy",
        "sac",
        "env-id",
        "yaml",
        "env-value",
    ],
)
def test_a_bad_hyperparameter_is_a_usage_error_and_leaves_no_run_folder(
    tmp_path, capsys, argv, message
):
    out = tmp_path / "run"
    error = _usage_error(capsys, train.main, [*TINY_RUN, *argv, "--out", str(out)])
    assert error.startswith("exo-train: error: ") and message in error, error
    assert not out.exists()


def test_the_training_function_checks_the_keys_of_a_config_it_is_given(tmp_path):
    """Scripts build a TrainConfig by hand: train() refuses a misspelt key before the folder."""
    config = train_config.TrainConfig.resolve("ppo", ENV, 0, timesteps=256, n_envs=2)
    config.hyperparams["n_step"] = 128
    with pytest.raises(train_config.ConfigError, match=r"'n_step' .*did you mean 'n_steps'"):
        train.train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def _conf_file(tmp_path, edit) -> str:
    """The shipped ppo.yml as a user's own file, its residual entry changed by ``edit``."""
    table = train_config.load_yaml((train_config.HYPERPARAMS / "ppo.yml").read_text())
    edit(table[ENV])
    path = tmp_path / "mine.yml"
    path.write_text(yaml.safe_dump(table))
    return str(path)


def test_conf_file_is_used_instead_of_the_shipped_hyperparameters(tmp_path):
    def edit(entry):
        entry.update(gamma=0.9, n_epochs=2)
        entry["env_kwargs"]["residual_scale"] = 0.3

    path = _conf_file(tmp_path, edit)
    out = tmp_path / "run"
    train.main([*TINY_RUN, "--conf-file", path, "--set", "n_epochs=3", "--out", str(out)])
    hyperparams = train_config.TrainConfig.load(out / "config.yml").hyperparams
    assert (hyperparams["gamma"], hyperparams["n_epochs"]) == (0.9, 3)  # --set still overrides
    assert hyperparams["env_kwargs"]["residual_scale"] == 0.3
    assert hyperparams["n_steps"] == 128 and (out / "model.zip").is_file()


def test_a_bad_conf_file_is_a_usage_error_naming_the_file(tmp_path, capsys):
    out = tmp_path / "run"
    missing = str(tmp_path / "absent.yml")
    cases = [
        (missing, f"hyperparameter file {missing!r} does not exist"),
        (
            _conf_file(tmp_path, lambda entry: entry.update(learnig_rate=1e-3)),
            f"{str(tmp_path / 'mine.yml')!r} ({ENV}): unknown hyperparameter 'learnig_rate' for "
            "ppo (did you mean 'learning_rate'?)",
        ),
    ]
    other = tmp_path / "other.yml"
    other.write_text("exo_env/BowdenForce-v0:\n  n_envs: 2\n")
    cases.append((str(other), f"{str(other)!r} has no entry for env id {ENV!r}"))
    broken = tmp_path / "broken.yml"
    broken.write_text(f"{ENV}: [1\n")
    cases.append((str(broken), f"hyperparameter file {str(broken)!r} is not valid YAML"))
    for path, message in cases:
        error = _usage_error(
            capsys, train.main, [*TINY_RUN, "--conf-file", path, "--out", str(out)]
        )
        assert message in error, error
        assert not out.exists()


def test_validation_logs_force_rmse_and_max_error_beside_the_reward(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    argv = ["--timesteps", "512", "--n-envs", "2", "--set", "n_steps=128", "--set"]
    argv += ["batch_size=64", "--eval-freq", "256", "--eval-episodes", "3", "--no-progress"]
    train.main([*argv, "--out", str(out)])
    data = np.load(out / "eval" / "evaluations.npz")
    assert {"timesteps", "results", "ep_lengths", "rmse", "max_error"} <= set(data.files)
    assert data["results"].shape == data["rmse"].shape == data["max_error"].shape == (2, 3)
    assert np.all(data["rmse"] > 0) and np.all(data["max_error"] >= data["rmse"])
    assert np.all(data["rmse"] < 100)  # newtons: a residual agent near its base controller
    events = EventAccumulator(str(next((out / "tensorboard").iterdir())))
    events.Reload()
    for tag, key in (("eval/rmse_N", "rmse"), ("eval/max_error_N", "max_error")):
        logged = events.Scalars(tag)
        assert [e.step for e in logged] == list(data["timesteps"])
        np.testing.assert_allclose([e.value for e in logged], data[key].mean(axis=1), rtol=1e-6)
    assert len(events.Scalars("eval/mean_reward")) == 2


@pytest.mark.xdist_group("ppo_run")
def test_packaging_the_best_validation_checkpoint_ships_it_and_says_so(ppo_run, tmp_path):
    import json

    import numpy as np

    from agents.package import package

    out = tmp_path / "card"
    summary = package([ppo_run], "mine", out, episodes=2, select="best")
    log = np.load(ppo_run / "eval" / "evaluations.npz")
    best = int(np.argmax(log["results"].mean(axis=1)))
    assert (out / "model.zip").read_bytes() == (ppo_run / "best_model.zip").read_bytes()
    assert summary["selection"] == "best"
    assert summary["seeds"][0]["selected_at"] == int(log["timesteps"][best])
    assert json.loads((out / "results.json").read_text())["selection"] == "best"
    card = (out / "README.md").read_text()
    assert "checkpoint with the best validation return" in card
    assert f"seed 1: {int(log['timesteps'][best])}" in card
    with pytest.raises(ValueError, match="select must be one of"):
        package([ppo_run], "mine", out, episodes=2, select="last")


def test_evaluate_starts_where_asked_and_compares_two_policies_episode_by_episode(tmp_path, capsys):
    """--start K runs test episodes K, K+1, ... (the same episodes as a longer run from 0);
    --against pairs a second policy on them: the differences are the two runs' own, a policy
    against itself differs by nothing, and the worst episode is named by its index and seed."""
    pd = evaluate.load_policy("baseline:pd")
    whole = evaluate.evaluate(pd, 3)["per_episode_rmse"]
    assert evaluate.evaluate(pd, 2, start=1)["per_episode_rmse"] == whole[1:]
    out = tmp_path / "pair.json"
    evaluate.main(
        ["baseline:pd", "--against", "baseline:p", "--start", "1", "--episodes", "2"]
        + ["--by", "0", "--json", str(out)]
    )
    assert "against baseline:p: RMSE" in capsys.readouterr().out
    result = json.loads(out.read_text())
    pair = result["against"]
    p = evaluate.evaluate(evaluate.load_policy("baseline:p"), 3)["per_episode_rmse"]
    assert pair["per_episode_rmse"] == p[1:]
    diffs = [a - b for a, b in zip(whole[1:], p[1:], strict=True)]
    assert pair["worse"] + pair["better"] == 2 and pair["worse"] == sum(d > 0 for d in diffs)
    worst = max(range(2), key=lambda i: diffs[i])
    assert pair["worst"]["episode"] == 1 + worst
    assert pair["worst"]["seed"] == 2_000_000_000 + 1 + worst
    assert pair["worst"]["difference"] == pytest.approx(diffs[worst], rel=1e-12)
    same = evaluate.paired(result, {"per_episode_rmse": whole[1:]}, 0.0)
    assert same["difference"]["mean"] == 0.0 and same["worse"] == same["better"] == 0
    for flag, value, message in (
        ("--start", "-1", "--start must be at least 0"),
        ("--by", "nan", "--by must be a finite number"),
        ("--rig", "stiktion", "invalid choice: 'stiktion'"),
    ):
        with pytest.raises(SystemExit) as exit_:
            evaluate.main(["baseline:pd", "--episodes", "1", flag, value])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_evaluate_on_a_named_rig_runs_the_benchmark_s_episodes_there(tmp_path):
    """--rig NAME: the test episodes with the rig's parameters, as exo-bench --rig runs them."""
    from exo_bench import Grid
    from exo_bench.harness import run_policy

    pd = evaluate.load_policy("baseline:pd")
    sticky = evaluate.evaluate(pd, 2, rig="stiction")["per_episode_rmse"]
    assert sticky != evaluate.evaluate(pd, 2)["per_episode_rmse"]
    grid = Grid(mu_theta=[0.56], spring_stiffness=[1e4], references=["knee"], seeds=1, heldout=2)
    bench = Grid(**{**grid.as_dict(), "rig": "stiction"}).conditions()[1:]
    assert [r["rmse"] for r in run_policy(pd, bench).rows] == sticky
    out = tmp_path / "r.json"
    evaluate.main(["baseline:pd", "--episodes", "2", "--rig", "stiction", "--json", str(out)])
    result = json.loads(out.read_text())
    assert result["rig"] == "stiction" and result["per_episode_rmse"] == sticky
