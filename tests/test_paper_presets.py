"""The paper presets follow their calibration protocol (``baselines.paper``)."""

from __future__ import annotations

import pytest

from baselines import PRESETS, make_policy, paper, preset_settings


def test_the_frozen_paper_presets_are_what_the_protocol_gives():
    assert paper.mismatches(paper.calibrate()) == []


def test_the_rules_hold():
    ffpd = preset_settings("ffpd_paper")
    poles = [ffpd["pole1"], ffpd["pole2"], ffpd["pole3"]]
    assert sum(poles) == pytest.approx(paper.B_HAT, rel=1e-12)
    assert ffpd["pole_imag"] == 0.0
    dob = preset_settings("dob_ffpd_paper")
    assert {k: dob[k] for k in ffpd} == ffpd, "one pole set for FFPD and DOB + FFPD"
    assert dob["slack_restart"] == 1.0
    # PD is FFPD's feedback without the feedforward.
    assert preset_settings("pd_paper") == {**ffpd, "feedforward": 0.0}
    # The Q-filter meets Eq. (15) with the margin, and a faster one would not.
    from exo_env import _core

    def peak(tau_q):
        return _core.robust_stability(**paper.ACTUAL_LOOP, delay=0.005, tau_q=tau_q, q_order=2)[
            "peak"
        ]

    assert peak(dob["tau_q"]) <= paper.Q_PEAK + 1e-3
    assert peak(0.9 * dob["tau_q"]) > paper.Q_PEAK


def test_paper_presets_are_listed_and_serve_as_policies():
    for name in ("pd_paper", "pid_pid_paper", "ffpd_paper", "dob_ffpd_paper"):
        assert name in PRESETS
        assert make_policy(name).settings == preset_settings(name)


def test_slack_restart_is_a_switch():
    with pytest.raises(ValueError, match="slack_restart"):
        make_policy("dob_ffpd_paper", slack_restart=0.5)


def test_the_paper_rig_is_what_its_calibration_gives():
    from exo_env import rig_params

    beta, misfit = paper.speed_dependence()
    assert rig_params("paper") == {"friction_speed_coeff": beta}
    assert paper.friction_share(beta) <= paper.FRICTION_SHARE + paper.FRICTION_TOLERANCE
    values = list(misfit.values())
    assert values == sorted(values, reverse=True), "the misfit falls toward the bound"


def test_the_viscous_rig_is_what_its_calibration_gives():
    from exo_env import rig_params

    viscous, misfit = paper.viscous_drag()
    assert rig_params("viscous") == {"friction_viscous": viscous}
    assert paper.friction_share(0.0, viscous) <= paper.FRICTION_SHARE + paper.FRICTION_TOLERANCE
    # The least lies inside the range the friction share allows, not at its ends.
    best = min(misfit, key=misfit.get)
    assert 0.0 < best < max(misfit)
    assert abs(viscous / best - 1.0) < 0.05


@pytest.mark.parametrize(
    "suffix, page, rig",
    [
        ("robust", "baselines_robust.md", "nominal"),
        ("stiction", "stiction_rig/baselines.md", "stiction"),
    ],
)
def test_the_robust_presets_are_their_tuning_and_score_as_documented(suffix, page, rig):
    # The `_robust` presets, tuned over the training ranges, and the `_stiction` ones, tuned
    # from them on the same validation episodes with the `stiction` rig's parameters.
    import re
    from pathlib import Path

    from baselines import tune

    doc = (Path(__file__).resolve().parent.parent / "docs" / page).read_text()
    rows = re.findall(rf"^\| `(\w+)_{suffix}` \| (.*) \| ([\d.]+) \|$", doc, flags=re.M)
    assert len(rows) == 7
    for base, settings, score in rows:
        documented = {k: float(v) for k, v in re.findall(r"`(\w+)` = ([-\d.e+]+)", settings)}
        frozen = preset_settings(f"{base}_{suffix}")
        for key, value in documented.items():
            assert frozen[key] == pytest.approx(value, rel=1e-5), (base, key)
        trial = {k: frozen[k] for k in tune.GRIDS[base]}
        frozen_score = tune.robust_rmse(f"{base}_{suffix}", {}, rig=rig)
        assert frozen_score == pytest.approx(float(score), abs=1e-3)
        assert tune.robust_rmse(base, tune._constrained(base, trial), rig=rig) == pytest.approx(
            float(score), abs=1e-3
        )


def test_static_friction_that_keeps_the_friction_share_changes_no_row():
    # The static-friction calibration of docs/paper_presets.md: the μΘ that keep the slow
    # pull's 43 ± 3 % all lie below the onset of stick-slip, and there the paper presets'
    # experiments show the rows they show without static friction, and the numbers within
    # ±30 % in the mean of the gait cycles, but for PID/PID's lag at ρ_s = 1.25, whose cycles
    # alternate (160 and 17 ms: within in the mean, not in each cycle).
    from baselines import stiction
    from baselines.reproduce import PAPER_NUMBERS, TOLERANCE

    paper_value = {q: v for q, v, *_ in PAPER_NUMBERS}

    static = stiction.static_friction()
    plain = static[0]["nominal"]
    assert static[0]["stick_slip_from"] is None
    for e in static:
        if e["stick_slip_from"] is not None:
            assert all(mu < e["stick_slip_from"] for mu in e["kept"]), e["ratio"]
        for run in (e["nominal"], e["kept_run"]):
            if run is None or abs(run["share"] - paper.FRICTION_SHARE) > paper.FRICTION_TOLERANCE:
                continue
            assert run["rows"] == plain["rows"], e["ratio"]
            moved = [q for q, w in run["within_each"].items() if w != plain["within_each"][q]]
            assert moved == (["PID/PID lag in 0–0.4 s (s)"] if e["ratio"] == 1.25 else []), e[
                "ratio"
            ]
            for q in moved:  # within in the mean of the cycles, like the plain rig
                assert abs(run["numbers"][q] / paper_value[q] - 1.0) <= TOLERANCE
            assert run["misfit"] >= plain["misfit"] - 1e-3, e["ratio"]
    # Some static friction does stick the slow pull, and then loses more than the band allows.
    stuck = [e for e in static if e["stick_slip_from"] is not None]
    assert stuck and all(e["nominal"]["share"] > 0.46 for e in stuck if not e["kept"])


def test_the_stiction_rig_is_what_its_calibration_gives():
    from baselines import stiction
    from exo_env import rig_params

    rig, grid = stiction.stiction()
    assert rig_params("stiction") == rig
    kept = [e for e in grid if e["pd_misfit"] == e["pd_misfit"]]
    at = next(e for e in grid if all(e[k] == v for k, v in rig.items()))
    assert abs(at["share"] - paper.FRICTION_SHARE) <= paper.FRICTION_TOLERANCE
    assert at["pd_misfit"] == min(e["pd_misfit"] for e in kept)
    assert at["pd_misfit"] == pytest.approx(paper.pd_misfit_on(rig))
    # It fits the PD run better than any drag without static friction ...
    plain = [e["pd_misfit"] for e in kept if e["friction_static_ratio"] == 1.0]
    assert at["pd_misfit"] < min(plain)
    # ... and the FFPD experiment, fitted instead (the check), picks the same pair.
    assert at["ffpd_misfit"] == min(e["ffpd_misfit"] for e in kept)
