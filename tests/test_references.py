"""Reference profiles: shapes, analytic derivatives, and user CSV files."""

from __future__ import annotations

import numpy as np
import pytest

from exo_env import BowdenForceEnv


def profile(reference, times, seed=0):
    env = BowdenForceEnv(reference=reference, pretension=False)
    env.reset(seed=seed)
    return env.reference_values(np.asarray(times, dtype=np.float64))


@pytest.mark.parametrize(
    "reference",
    [
        "knee",
        "hip",
        "ankle",
        "sweep",
        "step",
        "multisine",
        "random_gait",
        {"name": "knee", "period": 1.1, "scale": 0.8},
        {"name": "sweep", "f0": 0.5, "f1": 3.0, "duration": 4.0, "amplitude": 20.0, "offset": 40.0},
        {"name": "table", "times": [0.0, 0.3, 0.6, 1.0], "values": [5.0, 50.0, 20.0, 5.0]},
    ],
)
def test_derivatives_are_consistent_with_finite_differences(reference):
    t = np.linspace(0.05, 2.0, 20001)
    d = profile(reference, t)
    h = t[1] - t[0]
    for k in range(3):
        numeric = np.gradient(d[:, k], h)
        scale = np.abs(d[:, k + 1]).max() + 1e-9
        inner = np.zeros(len(t), dtype=bool)
        inner[5:-5] = True
        if reference == "step":
            # The septic rise is C³; its fourth derivative jumps at the ends of the rise, where
            # a central difference of the second derivative is only first-order accurate.
            for edge in (0.5, 0.52):
                inner &= np.abs(t - edge) > 3 * h
        err = np.abs(numeric[inner] - d[inner, k + 1]).max() / scale
        assert err < 2e-3, f"derivative {k + 1}: relative error {err}"


def test_knee_has_three_peaks_of_rising_frequency_on_the_pretension():
    t = np.arange(0.0, 1.15, 1e-4)
    f = profile("knee", t)[:, 0]
    peaks = [i for i in range(1, len(f) - 1) if f[i] > f[i - 1] and f[i] >= f[i + 1] and f[i] > 20]
    times = t[peaks]
    assert len(times) == 3
    assert 0.0 < times[0] < 0.4 and 0.8 < times[1] < 1.1 and 0.8 < times[2] < 1.1
    assert f.min() == pytest.approx(5.0, abs=0.5)
    assert 40.0 <= f.max() <= 95.0
    # Periodic with the gait period, smoothly across the wrap.
    np.testing.assert_allclose(profile("knee", t + 1.15), profile("knee", t), atol=1e-9)


@pytest.mark.parametrize("reference", ["multisine", "random_gait"])
def test_random_profiles_are_redrawn_each_episode_but_seeded(reference):
    env = BowdenForceEnv(reference=reference, pretension=False)
    t = np.linspace(0, 2, 50)
    env.reset(seed=5)
    a = env.reference_values(t)
    env.reset()
    b = env.reference_values(t)
    env.reset(seed=5)
    c = env.reference_values(t)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(a, c)


def test_a_mixture_gives_each_episode_one_of_its_profiles():
    t = np.linspace(0.0, 2.0, 50)
    knee = profile("knee", t)
    env = BowdenForceEnv(
        reference={"name": "mixture", "of": ["knee", "multisine"]}, pretension=False
    )
    kinds = []
    for seed in range(30):
        env.reset(seed=seed)
        d = env.reference_values(t)
        kinds.append(np.array_equal(d, knee))
        if not kinds[-1]:  # a multisine: redrawn each episode, about its 40 N offset
            assert abs(d[:, 0].mean() - 40.0) < 25.0
    assert 5 < sum(kinds) < 25
    env.reset(seed=3)
    first = env.reference_values(t)
    env.reset(seed=3)
    np.testing.assert_array_equal(env.reference_values(t), first)
    with pytest.raises(ValueError, match=r"unknown reference `kne`"):
        BowdenForceEnv(reference={"name": "mixture", "of": ["knee", "kne"]})


def test_random_gaits_are_periodic_gait_profiles_on_the_pretension():
    env = BowdenForceEnv(
        reference={"name": "random_gait", "peaks": 2, "amplitude_high": 60.0},
        pretension=False,
    )
    for seed in range(20):
        env.reset(seed=seed)
        period = env.unwrapped._core.period
        assert 0.95 <= period <= 1.35
        t = np.arange(0.0, period, 1e-4)
        f = env.reference_values(t)[:, 0]
        np.testing.assert_allclose(env.reference_values(t + period)[:, 0], f, atol=1e-9)
        assert f.min() >= 5.0 - 1e-9 and f.max() <= 5.0 + 60.0 * (1 + 1e-3)
        peaks = [i for i in range(1, len(f) - 1) if f[i] > f[i - 1] and f[i] >= f[i + 1]]
        assert 1 <= len(peaks) <= 2


def test_csv_profile_is_loaded_and_smoothed(tmp_path):
    path = tmp_path / "profile.csv"
    t = np.linspace(0.0, 2.0, 201)
    f = 5.0 + 40.0 * np.sin(np.pi * t / 2.0) ** 2
    path.write_text("time,force\n" + "\n".join(f"{a},{b}" for a, b in zip(t, f, strict=False)))
    d = profile({"name": "csv", "path": str(path), "smoothing": 0.005}, t[10:-10])
    np.testing.assert_allclose(d[:, 0], f[10:-10], atol=0.05)
    # The derivative of the smoothed profile is the derivative of the curve.
    expected = 40.0 * np.pi / 2.0 * np.sin(np.pi * t[10:-10])
    np.testing.assert_allclose(d[:, 1], expected, atol=0.2)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("t,force\n0,5\n1,6\n", "no column 'time'"),
        ("time,force\n0,5\n", "at least 2 rows"),
        ("time,force\n0,5\n1,abc\n", "line 3"),
        ("time,force\n0,5\n1,nan\n", "finite"),
        ("time,force\n0,5\n1,6\n1,7\n", "strictly increasing"),
        ("time,force\n0,5\n2,6\n1,7\n", "strictly increasing"),
        ("time,force\n0,5\n1,-0.5\n", r"value\[1\]: the value is -0.5 N; .* only pulls"),
    ],
)
def test_malformed_csv_profiles_give_clear_errors(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        BowdenForceEnv(reference={"name": "csv", "path": str(path)})


def test_missing_csv_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="cannot be read"):
        BowdenForceEnv(reference={"name": "csv", "path": str(tmp_path / "none.csv")})


def test_a_reference_of_the_wrong_type_is_refused_with_every_name_the_core_knows():
    from exo_env.references import load_reference

    with pytest.raises(ValueError, match="reference must be a name or a dict, got int") as err:
        load_reference(5)  # type: ignore[arg-type]
    names = str(err.value).split("names: ")[1].split(", ")
    # The core's own list (its error for an unknown name), and the CSV file read in Python.
    with pytest.raises(ValueError, match="unknown reference `walk`; allowed: ") as core:
        BowdenForceEnv(reference="walk")
    assert names == [*str(core.value).split("allowed: ")[1].split(", "), "csv"]
    assert "mixture" in names
