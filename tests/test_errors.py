"""The catalogue of bad inputs: every case raises a specific exception naming what is wrong.

docs/errors.md is generated from this table with the messages the cases really raise; a test
fails when it is out of date (regenerate with ``EXO_UPDATE_DOCS=1 pytest tests/test_errors.py``).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import exo_env  # noqa: F401  (registers the environments)
from exo_env import BowdenForceEnv, BowdenForceVectorEnv, _core

ROOT = Path(__file__).resolve().parent.parent
DATA = Path("tests/data/errors")
DOC = ROOT / "docs" / "errors.md"


@dataclass(frozen=True)
class Case:
    id: str
    area: str
    what: str
    call: Callable[[], object]
    error: type[BaseException]
    match: str


def _step(action) -> None:
    env = BowdenForceEnv()
    env.reset(seed=0)
    env.step(action)


def _batch_step(actions) -> None:
    venv = BowdenForceVectorEnv(num_envs=3)
    venv.reset(seed=0)
    venv.step(actions)


def _sb3_step(actions) -> None:
    from exo_env.sb3 import RustVecEnv

    venv = RustVecEnv("exo_env/BowdenForce-v0", num_envs=2, seed=0)
    venv.reset()
    venv.step(actions)


def _concurrent_step() -> None:
    venv = BowdenForceVectorEnv(num_envs=3)
    venv.reset(seed=0)
    with venv._batch.exclusive("step"):  # as another thread's call holds it
        venv.step(np.zeros(3))


def _closed_step() -> None:
    env = BowdenForceEnv()
    env.reset(seed=0)
    env.close()
    env.step(np.zeros(1, np.float32))


def _csv(name: str) -> None:
    BowdenForceEnv(reference={"name": "csv", "path": str(DATA / name)})


def _policy(spec: str) -> None:
    from exo_bench import load_policy

    load_policy(spec)


def _grid(name: str) -> None:
    from exo_bench import Grid

    Grid.from_yaml(DATA / name)


def _grid_of(**fields) -> None:
    from exo_bench import Grid

    Grid(**fields)


def _incompatible_model() -> None:
    """A shipped model whose config was edited to another observation layout."""
    from exo_bench.grid import Grid
    from exo_bench.harness import run_policy
    from exo_bench.policies import PRETRAINED, load_policy

    folder = Path("incompatible_model")
    shutil.copytree(PRETRAINED / "pure_ppo", folder, dirs_exist_ok=True)
    config = (folder / "config.yml").read_text().replace("randomize: true", "preview: [0.01]")
    (folder / "config.yml").write_text(config)
    policy = load_policy(f"sb3:{folder / 'model.zip'}")
    run_policy(policy, Grid.from_dict({"seeds": 1, "heldout": 0}).conditions()[:1])


#: Scratch copies of a shipped model that the cases below make (removed after each case).
SCRATCH = ("incompatible_model", "mislabelled_model", "bad_config_model")


def _edited_model(folder: str, old: str, new: str) -> None:
    """The shipped pure-RL agent copied to ``folder`` with its config.yml edited, loaded as
    exo-bench and exo-evaluate load a model."""
    from exo_bench.policies import PRETRAINED

    shutil.copytree(PRETRAINED / "pure_ppo", folder, dirs_exist_ok=True)
    config = Path(folder) / "config.yml"
    config.write_text(config.read_text().replace(old, new, 1))
    _policy(f"sb3:{Path(folder) / 'model.zip'}")


def _agent_on(**env_kwargs) -> None:
    """The shipped residual agent checked against an environment made by hand."""
    import gymnasium as gym

    from agents.models import load_agent

    model, _ = load_agent("residual_ppo")
    model.check_env(gym.make("exo_env/BowdenForceResidual-v0", **env_kwargs))


def _cli(main: Callable[[list[str]], None], argv: list[str]) -> Callable[[], None]:
    return lambda: main(argv)


def _train(argv):
    from agents.train import main

    main(argv)


def _evaluate(argv):
    from agents.evaluate import main

    main(argv)


def _bench(argv):
    from exo_bench.cli import main

    main(argv)


def _sweep_grid(grid: dict) -> Callable[[], None]:
    """A sweep file's configurations checked as exo-sweep checks them before Ray starts."""

    def check() -> None:
        from agents.sweep import Sweep

        sweep = {"name": "x", "algos": ["ppo"], "env_ids": ["exo_env/BowdenForceResidual-v0"]}
        Sweep.from_dict(
            {**sweep, "seeds": [0], "timesteps": 256, "grid": grid}
        ).check_configurations("sweep.yml")

    return check


def _poisoned() -> None:
    env = BowdenForceEnv()
    env.reset(seed=0)
    env._core._inject_fault()
    with pytest.raises(RuntimeError):
        env.step(np.zeros(1, np.float32))
    env.step(np.zeros(1, np.float32))


NAN = float("nan")
CASES = [
    # Actions, single environment.
    Case(
        "action-nan",
        "action",
        "step([nan])",
        lambda: _step(np.array([NAN], np.float32)),
        ValueError,
        r"action must be finite, got NaN",
    ),
    Case(
        "action-inf",
        "action",
        "step([inf])",
        lambda: _step(np.array([np.inf], np.float32)),
        ValueError,
        r"action must be finite, got inf",
    ),
    Case(
        "action-range",
        "action",
        "step([1.5])",
        lambda: _step(np.array([1.5], np.float32)),
        ValueError,
        r"action = 1.5 is out of range: allowed -1 <= action <= 1",
    ),
    Case(
        "action-shape",
        "action",
        "step(np.zeros(2))",
        lambda: _step(np.zeros(2, np.float32)),
        ValueError,
        r"action must have shape \(1,\), got shape \(2,\)",
    ),
    Case(
        "action-type",
        "action",
        "step('fast')",
        lambda: _step("fast"),
        ValueError,
        r"action must be a real number array of shape \(1,\), got str",
    ),
    # Actions, batched.
    Case(
        "batch-shape",
        "batched action",
        "step(np.zeros((3, 2)))",
        lambda: _batch_step(np.zeros((3, 2))),
        ValueError,
        r"actions must have shape \(3, 1\), got shape \(3, 2\)",
    ),
    Case(
        "batch-nan",
        "batched action",
        "step([[0], [nan], [0]])",
        lambda: _batch_step(np.array([[0.0], [NAN], [0.0]])),
        ValueError,
        r"actions\[1\] must be finite, got NaN",
    ),
    Case(
        "batch-range",
        "batched action",
        "step([[0], [0], [-2]])",
        lambda: _batch_step(np.array([[0.0], [0.0], [-2.0]])),
        ValueError,
        r"actions\[2\] = -2 is out of range: allowed -1 <= actions\[2\] <= 1",
    ),
    Case(
        "batch-dtype",
        "batched action",
        "step([['a'], ['b'], ['c']])",
        lambda: _batch_step(np.array([["a"], ["b"], ["c"]])),
        ValueError,
        r"actions must be a real number array, got dtype <U1",
    ),
    Case(
        "sb3-shape",
        "batched action",
        "RustVecEnv(num_envs=2).step(np.zeros((3, 1)))",
        lambda: _sb3_step(np.zeros((3, 1))),
        ValueError,
        r"actions must have shape \(2, 1\), got shape \(3, 1\)",
    ),
    # Physical parameters and configuration.
    Case(
        "param-negative-stiffness",
        "parameter",
        "params={'spring_stiffness': -1}",
        lambda: BowdenForceEnv(params={"spring_stiffness": -1.0}),
        ValueError,
        r"spring_stiffness = -1 is out of range: allowed 100 <= spring_stiffness <= 1000000",
    ),
    Case(
        "param-negative-friction",
        "parameter",
        "params={'mu_theta': -0.1}",
        lambda: BowdenForceEnv(params={"mu_theta": -0.1}),
        ValueError,
        r"mu_theta = -0.1 is out of range: allowed 0 <= mu_theta <= 3",
    ),
    Case(
        "param-infinite",
        "parameter",
        "params={'cable_ea_over_l': inf}",
        lambda: BowdenForceEnv(params={"cable_ea_over_l": float("inf")}),
        ValueError,
        r"cable_ea_over_l must be finite, got inf",
    ),
    Case(
        "param-nan",
        "parameter",
        "params={'damping': nan}",
        lambda: BowdenForceEnv(params={"damping": NAN}),
        ValueError,
        r"damping must be finite, got NaN",
    ),
    Case(
        "param-not-integer",
        "parameter",
        "params={'encoder_bits': 13.5}",
        lambda: BowdenForceEnv(params={"encoder_bits": 13.5}),
        ValueError,
        r"encoder_bits",
    ),
    Case(
        "param-unknown",
        "parameter",
        "params={'friction': 0.5}",
        lambda: BowdenForceEnv(params={"friction": 0.5}),
        ValueError,
        r"unknown parameter `friction`; allowed: mu_theta, ",
    ),
    Case(
        "param-long-delay",
        "parameter",
        "params={'loop_delay': 5.0}",
        lambda: BowdenForceEnv(params={"loop_delay": 5.0}),
        ValueError,
        r"loop_delay = 5 is out of range: allowed 0 <= loop_delay <= 0.05",
    ),
    Case(
        "dt-zero",
        "configuration",
        "control_dt=0",
        lambda: BowdenForceEnv(control_dt=0.0),
        ValueError,
        r"control_dt = 0 is out of range: allowed 0.0001 <= control_dt <= 0.05",
    ),
    Case(
        "dt-negative",
        "configuration",
        "control_dt=-1e-3",
        lambda: BowdenForceEnv(control_dt=-1e-3),
        ValueError,
        r"control_dt = -0.001 is out of range",
    ),
    Case(
        "substeps-zero",
        "configuration",
        "physics_substeps=0",
        lambda: BowdenForceEnv(physics_substeps=0),
        ValueError,
        r"physics_substeps = 0 is out of range: allowed 1 <= physics_substeps <= 1000",
    ),
    Case(
        "physics-step-too-long",
        "configuration",
        "control_dt=0.05, physics_substeps=1",
        lambda: BowdenForceEnv(control_dt=0.05, physics_substeps=1),
        ValueError,
        r"physics_substeps.*the physics step must lie in \[1e-6, 1e-3\] s",
    ),
    Case(
        "keyword-unknown",
        "configuration",
        "stiffness=1e4",
        lambda: BowdenForceEnv(stiffness=1e4),
        ValueError,
        r"unknown environment option `stiffness`; allowed: params, randomize, reference",
    ),
    Case(
        "keyword-type",
        "configuration",
        "force_scale='big'",
        lambda: BowdenForceEnv(force_scale="big"),
        ValueError,
        r"force_scale must be a number, got str",
    ),
    Case(
        "randomize-inverted",
        "randomisation",
        "randomize={'mu_theta': (0.9, 0.1)}",
        lambda: BowdenForceEnv(randomize={"mu_theta": (0.9, 0.1)}),
        ValueError,
        r"randomize\[mu_theta\]: low \(0.9\) must not exceed high \(0.1\)",
    ),
    Case(
        "randomize-unknown",
        "randomisation",
        "randomize={'nope': (0, 1)}",
        lambda: BowdenForceEnv(randomize={"nope": (0.0, 1.0)}),
        ValueError,
        r"nope",
    ),
    Case(
        "randomize-distribution",
        "randomisation",
        "randomize={'mu_theta': (0.1, 0.5, 'gaussian')}",
        lambda: BowdenForceEnv(randomize={"mu_theta": (0.1, 0.5, "gaussian")}),
        ValueError,
        r"gaussian",
    ),
    Case(
        "residual-scale",
        "configuration",
        "BowdenForceResidual-v0, residual_scale=5",
        lambda: gym.make("exo_env/BowdenForceResidual-v0", residual_scale=5.0),
        ValueError,
        r"residual_scale = 5 is out of range: allowed 0 <= residual_scale <= 2",
    ),
    Case(
        "residual-latch-no-gate",
        "configuration",
        "BowdenForceResidual-v0, residual_gate_latch=True without a gate",
        lambda: gym.make("exo_env/BowdenForceResidual-v0", residual_gate_latch=True),
        ValueError,
        r"residual_gate_latch: latches the gate, so it needs residual_gate > 0",
    ),
    Case(
        "num-envs-zero",
        "configuration",
        "BowdenForceVectorEnv(num_envs=0)",
        lambda: BowdenForceVectorEnv(num_envs=0),
        ValueError,
        r"num_envs = 0 is out of range: allowed 1 <= num_envs <= 10000000",
    ),
    # reset.
    Case(
        "reset-option-unknown",
        "reset",
        "reset(options={'param': {}})",
        lambda: BowdenForceEnv().reset(options={"param": {}}),
        ValueError,
        r"unknown reset option\(s\) \['param'\]; allowed: 'params'",
    ),
    Case(
        "reset-param-range",
        "reset",
        "reset(options={'params': {'mu_theta': 9}})",
        lambda: BowdenForceEnv().reset(options={"params": {"mu_theta": 9.0}}),
        ValueError,
        r"mu_theta = 9 is out of range: allowed 0 <= mu_theta <= 3",
    ),
    Case(
        "reset-seed-negative",
        "reset",
        "reset(seed=-1)",
        lambda: BowdenForceEnv().reset(seed=-1),
        ValueError,
        r"seed = -1 is out of range: allowed 0 <= seed < 2\*\*64",
    ),
    Case(
        "reset-seed-type",
        "reset",
        "reset(seed='a')",
        lambda: BowdenForceEnv().reset(seed="a"),
        ValueError,
        r"seed must be an integer in \[0, 2\*\*64\) or None, got 'a'",
    ),
    Case(
        "batch-seed-list",
        "reset",
        "BowdenForceVectorEnv(num_envs=3).reset(seed=[1, 2])",
        lambda: BowdenForceVectorEnv(num_envs=3).reset(seed=[1, 2]),
        ValueError,
        r"seed must be an int or a list of 3 seeds, got 2",
    ),
    # References.
    Case(
        "reference-unknown",
        "reference",
        "reference='walk'",
        lambda: BowdenForceEnv(reference="walk"),
        ValueError,
        r"unknown reference `walk`; allowed: knee, hip, ankle",
    ),
    Case(
        "reference-option",
        "reference",
        "reference={'name': 'knee', 'period': -1}",
        lambda: BowdenForceEnv(reference={"name": "knee", "period": -1}),
        ValueError,
        r"period",
    ),
    Case(
        "reference-negative",
        "reference",
        "reference={'name': 'multisine', 'offset': 10, 'amplitude': 60}",
        lambda: BowdenForceEnv(reference={"name": "multisine", "offset": 10, "amplitude": 60}),
        ValueError,
        r"reference.offset: the lowest force, offset − amplitude, is -50 N; a force reference "
        r"must stay at or above 0 N \(a cable only pulls",
    ),
    Case(
        "csv-unsorted",
        "reference",
        "CSV with times 0, 0.2, 0.1",
        lambda: _csv("unsorted.csv"),
        ValueError,
        r"times must be strictly increasing, but row 2 has t = 0.1 after t = 0.2",
    ),
    Case(
        "csv-repeated",
        "reference",
        "CSV with times 0, 0.1, 0.1",
        lambda: _csv("repeated.csv"),
        ValueError,
        r"times must be strictly increasing, but row 2 has t = 0.1 after t = 0.1",
    ),
    Case(
        "csv-nan",
        "reference",
        "CSV with a NaN force",
        lambda: _csv("nan.csv"),
        ValueError,
        r"line 3: values must be finite, got time=0.1, force=nan",
    ),
    Case(
        "csv-one-row",
        "reference",
        "CSV with one row",
        lambda: _csv("one_row.csv"),
        ValueError,
        r"needs at least 2 rows, got 1",
    ),
    Case(
        "csv-columns",
        "reference",
        "CSV with columns t,f",
        lambda: _csv("no_time_column.csv"),
        ValueError,
        r"has no column 'time'; found \['t', 'f'\]",
    ),
    Case(
        "csv-missing",
        "reference",
        "CSV that does not exist",
        lambda: _csv("missing.csv"),
        ValueError,
        r"cannot be read: No such file or directory",
    ),
    # Controllers.
    Case(
        "preset-unknown",
        "controller",
        "make_policy('lqr')",
        lambda: __import__("baselines").make_policy("lqr"),
        ValueError,
        r"unknown controller preset `lqr`; allowed: p, pd, pid_pid, ffpd, dob_ffpd",
    ),
    Case(
        "setting-unknown",
        "controller",
        "make_policy('pd', kp_force=1)",
        lambda: __import__("baselines").make_policy("pd", kp_force=1.0),
        ValueError,
        r"unknown setting `kp_force` for preset `pd`; allowed: kp, kd, tau_d",
    ),
    Case(
        "slack-restart-switch",
        "controller",
        "make_policy('dob_ffpd_paper', slack_restart=0.5)",
        lambda: __import__("baselines").make_policy("dob_ffpd_paper", slack_restart=0.5),
        ValueError,
        r"slack_restart must be a whole number, got 0.5",
    ),
    Case(
        "estimator-forgetting",
        "controller",
        "make_policy('dob_ffpd_adaptive', estimator_forgetting=1.2)",
        lambda: __import__("baselines").make_policy("dob_ffpd_adaptive", estimator_forgetting=1.2),
        ValueError,
        r"estimator_forgetting = 1.2 is out of range: allowed 0.9 <= estimator_forgetting <= 1",
    ),
    Case(
        "rig-unknown",
        "configuration",
        "exo_env.rig_params('papr')",
        lambda: __import__("exo_env").rig_params("papr"),
        ValueError,
        r"unknown rig `papr`; allowed: nominal, paper",
    ),
    Case(
        "oracle-design",
        "controller",
        "rollout('dob_ffpd_oracle') on params={'loop_omega_n': 5000, 'loop_zeta': 5}",
        lambda: BowdenForceEnv(params={"loop_omega_n": 5000.0, "loop_zeta": 5.0}).rollout(
            "dob_ffpd_oracle", seed=0
        ),
        ValueError,
        r"oracle: its design on this episode's true plant \(loop b = 50000.0 1/s, c = 25000000.0 "
        r"1/s², stiffness 8791 N/m\) fails: kd = .* is out of range",
    ),
    Case(
        "gain-negative",
        "controller",
        "make_policy('pd', kp=-1)",
        lambda: __import__("baselines").make_policy("pd", kp=-1.0),
        ValueError,
        r"kp = -1 is out of range: allowed 0 <= kp <= 10000",
    ),
    Case(
        "poles-sum",
        "controller",
        "place_poles([10, 20, 30])",
        lambda: _core.place_poles([10, 20, 30]),
        ValueError,
        r"the three poles must sum to b̂ = 198.1 .* but they sum to 60",
    ),
    Case(
        "poles-unstable",
        "controller",
        "place_poles([10, -20, 208.1])",
        lambda: _core.place_poles([10, -20, 208.1]),
        ValueError,
        r"poles\[1\].real = -20 is out of range",
    ),
    # Model files.
    Case(
        "model-corrupt",
        "model file",
        "sb3:<a truncated zip>",
        lambda: _policy(f"sb3:{DATA / 'corrupt_model' / 'model.zip'}"),
        ValueError,
        r"cannot load 'tests/data/errors/corrupt_model/model.zip' as a ppo model",
    ),
    Case(
        "model-incompatible",
        "model file",
        "a model run with another observation layout",
        _incompatible_model,
        ValueError,
        r"policy 'incompatible_model' expects observations of shape \(14,\), but .* gives \(12,\)",
    ),
    Case(
        "model-algorithm",
        "model file",
        "a PPO model whose config.yml says algo: sac",
        lambda: _edited_model("mislabelled_model", "algo: ppo", "algo: sac"),
        ValueError,
        r"model 'mislabelled_model/model.zip' was saved by PPO, but "
        r"'mislabelled_model/config.yml' says algo: sac: the model's algorithm \(PPO\) "
        r"differs from the config's \(SAC\)",
    ),
    Case(
        "model-config",
        "model file",
        "a model whose config.yml says eval_episodes: 0",
        lambda: _edited_model("bad_config_model", "eval_episodes: 8", "eval_episodes: 0"),
        ValueError,
        r"'bad_config_model/config.yml': eval_episodes must be an integer of at least 1, got 0",
    ),
    Case(
        "model-deployment",
        "model file",
        "a model whose config.yml deploys it with residual_scale: 0.5",
        lambda: _edited_model(
            "bad_config_model",
            "eval_episodes: 8",
            "eval_episodes: 8\ndeployment: {residual_scale: 0.5}",
        ),
        ValueError,
        r"deployment: 'residual_scale' changes what the agent learned and can only be set for "
        r"training \(hyperparams.env_kwargs\); allowed: residual_error_floor, "
        r"residual_error_window, residual_warmup",
    ),
    Case(
        "model-missing",
        "model file",
        "sb3:no/such/model.zip",
        lambda: _policy("sb3:no/such/model.zip"),
        ValueError,
        r"model file 'no/such/model.zip' \(from 'sb3:no/such/model.zip'\) does not exist",
    ),
    # Benchmark.
    Case(
        "bench-spec",
        "benchmark",
        "policy spec 'dob_ffpd'",
        lambda: _policy("dob_ffpd"),
        ValueError,
        r"unknown policy spec 'dob_ffpd'; expected baseline:PRESET",
    ),
    Case(
        "agent-keyword",
        "agent",
        "residual_ppo on gym.make('exo_env/BowdenForceResidual-v0', observe_stiffness=True, "
        "observe_friction=True)",
        lambda: _agent_on(observe_stiffness=True, observe_friction=True),
        ValueError,
        r"trained with residual_scale=1\.0, but the environment has residual_scale=0\.2",
    ),
    Case(
        "bench-preset",
        "benchmark",
        "policy spec 'baseline:lqr'",
        lambda: _policy("baseline:lqr"),
        ValueError,
        r"unknown preset 'lqr' in baseline:lqr",
    ),
    Case(
        "grid-key",
        "benchmark",
        "grid file with key friction",
        lambda: _grid("grid_unknown_key.yml"),
        ValueError,
        r"unknown key\(s\) \['friction'\]; allowed: mu_theta, spring_stiffness",
    ),
    Case(
        "grid-rig",
        "benchmark",
        "Grid(rig='stiktion')",
        lambda: _grid_of(rig="stiktion"),
        ValueError,
        r"grid: unknown rig 'stiktion' \(did you mean 'stiction'\?\); allowed: nominal, paper",
    ),
    Case(
        "grid-yaml",
        "benchmark",
        "grid file that is not YAML",
        lambda: _grid("grid_bad_yaml.yml"),
        ValueError,
        r"is not valid YAML",
    ),
    # Command lines (argparse usage errors: exit status 2, the message on stderr).
    Case(
        "cli-train-algo",
        "command line",
        "exo-train --algo a2c",
        _cli(_train, ["--algo", "a2c"]),
        SystemExit,
        r"invalid choice: 'a2c'",
    ),
    Case(
        "cli-train-seed",
        "command line",
        "exo-train --seed -1",
        _cli(_train, ["--seed", "-1"]),
        SystemExit,
        r"--seed must be in \[0, 100000\), got -1",
    ),
    Case(
        "cli-train-n-envs",
        "command line",
        "exo-train --n-envs 0",
        _cli(_train, ["--n-envs", "0"]),
        SystemExit,
        r"--n-envs must be an integer in \[1, 10000\], got 0",
    ),
    Case(
        "cli-train-eval-episodes",
        "command line",
        "exo-train --eval-episodes 0",
        _cli(_train, ["--eval-episodes", "0"]),
        SystemExit,
        r"--eval-episodes must be an integer of at least 1, got 0",
    ),
    Case(
        "cli-train-threads",
        "command line",
        "exo-train --threads 0",
        _cli(_train, ["--threads", "0"]),
        SystemExit,
        r"--threads must be an integer of at least 1, got 0",
    ),
    Case(
        "cli-train-set-key",
        "command line",
        "exo-train --set learning_rat=1e-3 --timesteps 256",
        _cli(_train, ["--set", "learning_rat=1e-3", "--timesteps", "256"]),
        SystemExit,
        r"--set: unknown hyperparameter 'learning_rat' for ppo \(did you mean 'learning_rate'\?\)",
    ),
    Case(
        "cli-train-schedule",
        "command line",
        "exo-train --set learning_rate=lin_fast --timesteps 256",
        _cli(_train, ["--set", "learning_rate=lin_fast", "--timesteps", "256"]),
        SystemExit,
        r"hyperparams\.learning_rate must be a positive number or lin_<positive number> \(a "
        r"linear fall to 0 over training, e\.g\. lin_3e-4\), got 'lin_fast'",
    ),
    Case(
        "cli-train-range",
        "command line",
        "exo-train --set gamma=2 --timesteps 256",
        _cli(_train, ["--set", "gamma=2", "--timesteps", "256"]),
        SystemExit,
        r"hyperparams\.gamma must be a number in \(0, 1\], got 2",
    ),
    Case(
        "cli-train-activation",
        "command line",
        "exo-train --set 'policy_kwargs={activation_fn: Relu}' --timesteps 256",
        _cli(_train, ["--set", "policy_kwargs={activation_fn: Relu}", "--timesteps", "256"]),
        SystemExit,
        r"hyperparams\.policy_kwargs\.activation_fn must name a torch\.nn class, got "
        r"'Relu'; allowed: ReLU, Tanh, Identity, ",
    ),
    Case(
        "cli-train-env-key",
        "command line",
        "exo-train --set env_kwargs.residual_scal=0.5 --timesteps 256",
        _cli(_train, ["--set", "env_kwargs.residual_scal=0.5", "--timesteps", "256"]),
        SystemExit,
        r"env_kwargs\.residual_scal: exo_env/BowdenForceResidual-v0 has no keyword "
        r"'residual_scal' \(did you mean 'residual_scale'\?\)",
    ),
    Case(
        "cli-train-conf-file",
        "command line",
        "exo-train --conf-file missing.yml --timesteps 256",
        _cli(_train, ["--conf-file", "missing.yml", "--timesteps", "256"]),
        SystemExit,
        r"hyperparameter file 'missing\.yml' does not exist",
    ),
    Case(
        "sweep-grid-key",
        "command line",
        "a sweep whose grid has env_kwargs.residual_scal",
        _sweep_grid({"env_kwargs.residual_scal": [0.5]}),
        ValueError,
        r"sweep\.yml: grid: env_kwargs\.residual_scal: .* \(did you mean 'residual_scale'\?\)",
    ),
    Case(
        "cli-evaluate-episodes",
        "command line",
        "exo-evaluate baseline:pd --episodes 0",
        _cli(_evaluate, ["baseline:pd", "--episodes", "0"]),
        SystemExit,
        r"--episodes must be at least 1, got 0",
    ),
    Case(
        "cli-bench-seeds",
        "command line",
        "exo-bench --seeds many",
        _cli(_bench, ["--seeds", "many"]),
        SystemExit,
        r"argument --seeds: invalid int value",
    ),
    Case(
        "cli-bench-mu",
        "command line",
        "exo-bench --mu-theta low",
        _cli(_bench, ["--mu-theta", "low"]),
        SystemExit,
        r"--mu-theta takes numbers, got 'low'",
    ),
    # Limits that protect a run.
    Case(
        "randomisation-constraint",
        "randomisation",
        "randomize={'damping': (0, 0.012)}",
        lambda: BowdenForceEnv(randomize={"damping": (0.0, 0.012)}),
        ValueError,
        r"randomize\[damping\]\.high: 0\.012 is out of range: it must stay below "
        r"2·loop_zeta·loop_omega_n·inertia = 7\.9240e-3 N\*m\*s/rad at the randomisation's "
        r"lowest loop_zeta",
    ),
    Case(
        "pretension-above-safety",
        "configuration",
        "pretension={'force': 400}",
        lambda: BowdenForceEnv(pretension={"force": 400.0}),
        ValueError,
        r"pretension\.force: 400 N must be below safety_force \(300 N\)",
    ),
    Case(
        "preview-duplicate",
        "configuration",
        "preview=[0.0101, 0.01010001]",
        lambda: BowdenForceEnv(preview=[0.0101, 0.01010001]),
        ValueError,
        r"preview: two horizons give the observation entry `force_ref_preview_10\.1ms`",
    ),
    Case(
        "batch-budget",
        "batch",
        "10,000,000 environments with a 20 ms delay line at 1 us",
        lambda: BowdenForceVectorEnv(
            num_envs=10_000_000, params={"loop_delay": 0.02}, physics_substeps=1000
        ),
        ValueError,
        r"num_envs = 10000000 is out of range: allowed 1 <= num_envs <= \d+",
    ),
    Case(
        "batch-concurrent",
        "batch",
        "step() while another thread steps the batch",
        _concurrent_step,
        RuntimeError,
        r"step\(\) called while another thread is inside a call on this batch",
    ),
    Case(
        "env-closed",
        "reset",
        "step() after close()",
        _closed_step,
        RuntimeError,
        r"this environment is closed; make a new one",
    ),
    Case(
        "csv-encoding",
        "reference",
        "a Latin-1 CSV file",
        lambda: _csv("latin1.csv"),
        ValueError,
        r"latin1\.csv' is not UTF-8 text",
    ),
    Case(
        "csv-duplicate",
        "reference",
        "a CSV file with two force columns",
        lambda: _csv("duplicate_column.csv"),
        ValueError,
        r"has the column 'force' 2 times",
    ),
    # Internal failures.
    Case(
        "internal-error",
        "internal",
        "a step after a panic inside the core",
        _poisoned,
        RuntimeError,
        r"this environment refuses further calls: an earlier call failed inside "
        r"the simulator \(internal error: injected fault \(test hook\)\); create a new one",
    ),
]


def raised(case: Case, capsys) -> tuple[BaseException, str]:
    """The exception a case raises and its message (stderr for command lines)."""
    with pytest.raises(case.error) as info:
        case.call()
    if case.error is SystemExit:
        assert info.value.code == 2
        message = capsys.readouterr().err.strip().splitlines()[-1]
    else:
        message = str(info.value)
    return info.value, message


@pytest.fixture
def at_root(monkeypatch, tmp_path):
    """Run from the repository root (messages show paths as a user types them); scratch files
    go to a temporary copy of the working directory."""
    monkeypatch.chdir(ROOT)
    yield
    for folder in SCRATCH:
        shutil.rmtree(ROOT / folder, ignore_errors=True)


#: The cases make scratch folders at the repository root (SCRATCH): the tests that run them
#: share one pytest-xdist worker, so that no two make or remove the same folder at once.
SCRATCH_GROUP = pytest.mark.xdist_group("errors_scratch")


@SCRATCH_GROUP
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_raises_a_clear_error(case, at_root, capsys):
    _, message = raised(case, capsys)
    import re

    assert re.search(case.match, message), message


def test_catalogue_is_large_and_ids_are_unique():
    assert len(CASES) >= 25
    assert len({c.id for c in CASES}) == len(CASES)


def render(messages: dict[str, tuple[str, str]]) -> str:
    lines = [
        "# Errors",
        "",
        "Every bad input gets a specific exception whose message names the parameter, the value",
        "and what is allowed; nothing is clipped silently and no NaN is returned. This catalogue",
        "is generated from `tests/test_errors.py` with the messages the cases raise",
        "(`EXO_UPDATE_DOCS=1 pytest tests/test_errors.py`); a test fails when it is out of date.",
        "",
        "Command-line errors are argparse usage errors (exit status 2, the usage on stderr). A",
        "failure inside the simulator (a Rust panic) never reaches Python as a crash: the call",
        "raises `RuntimeError` and the environment refuses every later call, saying why.",
        "",
        "| case | area | input | exception | message |",
        "|---|---|---|---|---|",
    ]
    for c in CASES:
        kind, message = messages[c.id]
        text = " ".join(message.split()).replace("|", "\\|")
        lines.append(f"| `{c.id}` | {c.area} | `{c.what}` | `{kind}` | {text} |")
    return "\n".join(lines) + "\n"


@SCRATCH_GROUP
def test_docs_errors_md_is_the_catalogue(at_root, capsys):
    messages = {}
    for case in CASES:
        exc, message = raised(case, capsys)
        messages[case.id] = (type(exc).__name__, message)
    text = render(messages)
    if os.environ.get("EXO_UPDATE_DOCS"):
        DOC.write_text(text)
    assert DOC.read_text() == text, "docs/errors.md is out of date: EXO_UPDATE_DOCS=1 pytest"
