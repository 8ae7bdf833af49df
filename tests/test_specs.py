"""Each option and each observation entry is declared once, in the core; everything Python
shows of them (signatures, docstrings, observation names, the policies' decoders) follows."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest

import exo_env
from baselines import make_policy
from exo_env import BowdenForceEnv, BowdenForceResidualEnv, env_specs, observation_specs

SPECS = env_specs()
GROUPS = {BowdenForceEnv: ("env",), BowdenForceResidualEnv: ("env", "residual")}


@pytest.mark.parametrize("cls", list(GROUPS))
def test_signatures_are_the_specs(cls):
    params = inspect.signature(cls).parameters
    expected = [s["name"] for s in SPECS if s["group"] in GROUPS[cls]]
    assert list(params) == [*expected, "render_mode"]
    for spec in SPECS:
        if spec["group"] in GROUPS[cls]:
            assert params[spec["name"]].default == spec["default"], spec["name"]
            assert params[spec["name"]].kind is inspect.Parameter.KEYWORD_ONLY
        if spec["group"] == GROUPS[cls][-1]:  # the residual env documents its own group
            assert f"``{spec['name']}``" in (cls.__doc__ or ""), spec["name"]


def test_every_spec_is_documented_and_typed():
    assert len({s["name"] for s in SPECS}) == len(SPECS)
    for spec in SPECS:
        assert spec["doc"] and spec["type"], spec
        assert spec["group"] in ("env", "residual")
        if spec["min"] is not None:
            assert spec["min"] <= spec["max"], spec


def test_passing_every_default_explicitly_changes_nothing():
    for cls, groups in GROUPS.items():
        defaults = {s["name"]: s["default"] for s in SPECS if s["group"] in groups}
        a, b = cls(), cls(**defaults)
        oa, _ = a.reset(seed=3)
        ob, _ = b.reset(seed=3)
        assert a.observation_names == b.observation_names
        np.testing.assert_array_equal(oa, ob)
        for _ in range(50):
            ra = a.step(np.array([0.1], np.float32))
            rb = b.step(np.array([0.1], np.float32))
            np.testing.assert_array_equal(ra[0], rb[0])
            assert ra[1] == rb[1]


NUMERIC = [s for s in SPECS if s["type"] in ("float", "int", "float | None") and s["max"]]


@pytest.mark.parametrize("spec", NUMERIC, ids=[s["name"] for s in NUMERIC])
def test_each_bounded_option_rejects_values_beyond_its_range(spec):
    cls = BowdenForceResidualEnv if spec["group"] == "residual" else BowdenForceEnv
    value = spec["max"] * 2 + 1
    if spec["type"] == "int":
        value = int(value)
    with pytest.raises(ValueError, match=rf"{spec['name']} = .* out of range: allowed"):
        cls(**{spec["name"]: value})


def test_a_residual_option_on_the_plain_environment_is_an_error():
    with pytest.raises(ValueError, match="unknown environment option `residual_scale`"):
        BowdenForceEnv(residual_scale=1.0)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"preview": []}, {"preview": [0.02, 0.2, 0.4, 0.8]}, {"observe_travel": True}],
    ids=["default", "no-preview", "four-previews", "travel"],
)
def test_observation_names_follow_the_declaration(kwargs):
    env = BowdenForceEnv(**kwargs)
    expected = []
    for entry in observation_specs():
        if entry["presence"] == "always":
            expected.append(entry["name"])
        elif entry["presence"] == "per_preview":
            for h in kwargs.get("preview", [0.01, 0.05, 0.1]):
                expected.append(f"{entry['name']}{round(h * 1000)}ms")
        elif entry["presence"] == "travel" and kwargs.get("observe_travel"):
            expected.append(entry["name"])
    assert env.observation_names == expected
    scales = {e["name"]: e["scale"] for e in observation_specs()}
    for name, scale in zip(env.observation_names, env.observation_scales, strict=True):
        key = "force_ref_preview_" if name.startswith("force_ref_preview_") else name
        assert scale == scales[key]


def _forces(env, policy, steps=400):
    obs, _ = env.reset(seed=11)
    out = []
    start = True
    for _ in range(steps):
        action, _ = policy.predict(obs, episode_start=start)
        start = False
        obs, _, _, _, info = env.step(action)
        out.append(info["force"])
    return np.array(out)


@pytest.mark.parametrize(
    "kwargs",
    [{"observe_travel": True}, {"preview": []}, {"preview": [0.2, 0.3, 0.4, 0.5, 0.6]}],
    ids=["travel", "no-preview", "five-previews"],
)
def test_policies_decode_every_observation_layout(kwargs):
    """What a controller reads does not depend on which other entries are observed."""
    reference = _forces(gym.make("exo_env/BowdenForce-v0"), make_policy("dob_ffpd"))
    env = gym.make("exo_env/BowdenForce-v0", **kwargs)
    np.testing.assert_array_equal(_forces(env, make_policy("dob_ffpd", env)), reference)


def test_policies_decode_the_residual_observation():
    env = gym.make("exo_env/BowdenForceResidual-v0", observe_travel=True)
    policy = make_policy("pd", env)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.observation_names[-1] == "base_command"
    action, _ = policy.predict(obs, episode_start=True)
    assert action.shape == (1,) and np.isfinite(action).all()


def test_a_layout_the_core_does_not_know_is_an_error():
    from baselines import ControllerPolicy

    with pytest.raises(ValueError, match="unknown observation entry `nope`"):
        ControllerPolicy("p", observation_names=["force_measured", "nope"])
    names = list(exo_env.CoreEnv().observation_names)
    with pytest.raises(ValueError, match="in this order"):
        ControllerPolicy("p", observation_names=names[::-1])
