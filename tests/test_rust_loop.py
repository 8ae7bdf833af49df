"""The evaluation loop inside Rust (``BowdenForceVectorEnv.run_episodes``): the same episodes,
to the bit, as stepping the vector env with the policy's ``predict`` once per step."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import make_policy
from exo_bench import load_policy
from exo_bench.grid import Grid
from exo_bench.harness import _python_loop, baseline_policy, run_policy
from exo_env import _core
from exo_env.learned import ExportedPolicy
from exo_env.vector import BowdenForceVectorEnv

EXPORTS = "agents/pretrained/{}/export"


def _conditions():
    grid = Grid(
        mu_theta=[0.2, 1.2],
        spring_stiffness=[5e3, 5e4],
        references=["knee", "multisine"],
        seeds=1,
        heldout=3,
    )
    return grid.conditions()


@pytest.mark.parametrize(
    "spec",
    [
        "baseline:pid_pid",
        "baseline:dob_ffpd_adaptive_robust",
        "baseline:dob_ffpd_oracle",
        "rust:" + EXPORTS.format("residual_ppo_adaptive"),
        "rust:" + EXPORTS.format("pure_ppo"),
    ],
)
def test_the_rust_loop_gives_the_python_loops_rows_to_the_bit(spec):
    conditions = _conditions()
    python = run_policy(load_policy(spec), conditions, rust_loop=False)
    rust = run_policy(load_policy(spec), conditions, rust_loop=True)
    assert rust.steps == python.steps
    assert rust.rows == python.rows


def test_episodes_of_different_lengths_are_recorded_up_to_their_own_end():
    conditions = [{"episode_seconds": 0.4}, {"episode_seconds": 1.0}, {"episode_seconds": 0.7}]
    record = {}
    for loop in ("python", "rust"):
        venv = BowdenForceVectorEnv(conditions=conditions)
        policy = make_policy("dob_ffpd", venv)
        obs, _ = venv.reset(seed=[5, 6, 7])
        if loop == "rust":
            run = venv.run_episodes(policy.core_policy(3), chunk=7)
            record[loop] = (run["force"], run["force_ref"], run["command"], run["length"])
        else:
            from exo_bench.harness import Policy

            wrapped = Policy("p", "baseline:dob_ffpd", "exo_env/BowdenForce-v0", {}, policy, "x")
            force, ref, command, length, _, _ = _python_loop(wrapped, venv, obs, None)
            record[loop] = (force, ref, command, length)
    for a, b in zip(record["python"], record["rust"], strict=True):
        np.testing.assert_array_equal(a, b)
    assert list(record["rust"][3]) == [400, 1000, 700]


def test_progress_counts_every_step_and_a_finished_run_takes_no_more():
    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    venv = BowdenForceVectorEnv(2, episode_seconds=0.3)
    policy = ExportedPolicy(EXPORTS.format("pure_ppo"))
    venv = BowdenForceVectorEnv(2, **{**policy.env_kwargs, "episode_seconds": 0.3})
    venv.reset(seed=0)
    bar = Bar()
    out = venv.run_episodes(policy.core_policy(2), progress=bar, chunk=64)
    assert bar.n == 300 == len(out["force"])
    run = _core.EpisodeRun(venv._batch.core, venv._batch.obs)
    assert run.advance(policy.core_policy(2), 10) == 10 and run.steps == 10


def test_the_loop_refuses_what_does_not_step_in_rust_or_does_not_fit():
    venv = BowdenForceVectorEnv(2, episode_seconds=0.2)
    venv.reset(seed=0)
    run = _core.EpisodeRun(venv._batch.core, venv._batch.obs)
    with pytest.raises(ValueError, match="MlpPolicy or Controllers"):
        run.advance(object(), 5)
    with pytest.raises(ValueError, match=r"obs must be a C-contiguous \(2, \d+\)"):
        _core.EpisodeRun(venv._batch.core, np.zeros((3, 4), np.float32))
    with pytest.raises(ValueError, match="float32"):
        _core.EpisodeRun(venv._batch.core, np.zeros(venv._batch.obs.shape))
    for steps in (0, -1, 2.5, "3"):
        with pytest.raises(ValueError, match="steps"):
            run.advance(make_policy("pd", venv).core_policy(2), steps)
    with pytest.raises(ValueError, match="chunk"):
        venv.run_episodes(make_policy("pd", venv).core_policy(2), chunk=0)
    three = make_policy("pd", venv).core_policy(3)
    with pytest.raises(ValueError, match="mask"):
        run.advance(three, 5)
    # An actor whose observation is not the environment's is refused by its own check.
    actor = ExportedPolicy(EXPORTS.format("residual_ppo_adaptive")).core_policy(2)
    with pytest.raises(ValueError, match="obs"):
        run.advance(actor, 5)


def test_a_policy_or_batch_in_another_threads_run_is_a_clear_error_not_a_panic():
    # The GIL is released while a run steps: a second run of the same policy, or a run on a
    # batch another thread is stepping, is refused by name (before, a panic: Already borrowed).
    import threading

    policy = ExportedPolicy(EXPORTS.format("pure_ppo"))

    def batch(seconds):
        venv = BowdenForceVectorEnv(256, episode_seconds=seconds, **policy.env_kwargs)
        venv.reset(seed=0)
        return venv

    busy, other = batch(5.0), batch(0.5)
    core = policy.core_policy(256)
    errors: list[str] = []

    def first():
        try:
            _core.EpisodeRun(busy._batch.core, busy._batch.obs).advance(core, 10**6)
        except RuntimeError as e:  # the main thread took the policy first
            errors.append(str(e))

    thread = threading.Thread(target=first)
    thread.start()
    second = _core.EpisodeRun(other._batch.core, other._batch.obs)
    while thread.is_alive() and len(errors) < 2:
        for attempt in (
            lambda: second.advance(core, 1),  # the same policy, another batch
            lambda: _core.EpisodeRun(busy._batch.core, busy._batch.obs),  # the same batch
        ):
            try:
                attempt()
            except RuntimeError as e:
                errors.append(str(e))
    thread.join()
    assert errors and all("is in use by another call" in e for e in errors), errors


def test_a_preset_row_does_not_depend_on_the_loop_with_its_plant_told():
    # The oracle is told the episodes' plants before the loop, whichever loop runs.
    conditions = _conditions()[:4]
    a = run_policy(baseline_policy("ffpd_oracle"), conditions, rust_loop=False)
    b = run_policy(baseline_policy("ffpd_oracle"), conditions)
    assert a.rows == b.rows


def test_the_harm_shadow_changes_no_episode_so_an_evaluation_runs_without_it():
    policy = ExportedPolicy(EXPORTS.format("residual_ppo_adaptive"))
    assert policy.env_kwargs["residual_harm"] > 0
    record = []
    for harm in (policy.env_kwargs["residual_harm"], 0.0):
        kwargs = {**policy.env_kwargs, "residual_harm": harm, "episode_seconds": 1.5}
        venv = BowdenForceVectorEnv(
            env_id=policy.env_id,
            conditions=[{"reference": "knee"}, {"reference": "hip"}] * 2,
            **kwargs,
        )
        venv.reset(seed=[11, 12, 13, 14])
        record.append(venv.run_episodes(policy.core_policy(4)))
    for key in record[0]:
        np.testing.assert_array_equal(record[0][key], record[1][key])
