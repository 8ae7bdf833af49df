//! The online stiffness estimate against the model's loading-branch stiffness, on the knee
//! profile under FFPD, across frictions and springs.

use exo_core::control::estimator::{AdaptiveFfpd, EstimatorSettings, StiffnessEstimator};
use exo_core::control::ffpd::{place_poles, Ffpd, FfpdGains};
use exo_core::control::NominalModel;
use exo_core::env::EnvConfig;
use exo_core::params::PlantParams;
use exo_core::rollout::run_episode;
use nalgebra::Complex;

/// `(e^{μΘ}/k_1 + 1/k_2)^{-1}`: force per motor-end travel while the cable slides (docs/model.md).
fn loading_stiffness(p: &PlantParams) -> f64 {
    1.0 / (p.mu_theta.exp() / p.k1() + 1.0 / p.k2())
}

#[test]
fn the_estimate_finds_the_loading_branch_stiffness() {
    for (mu_theta, spring_stiffness, seed) in [(0.3, 6.0e3, 1), (0.8, 1.5e4, 2), (0.5, 3.5e4, 3)] {
        let params = PlantParams {
            mu_theta,
            spring_stiffness,
            ..PlantParams::default()
        };
        let config = EnvConfig {
            params,
            ..EnvConfig::default()
        };
        let model = NominalModel::for_spring(1.0e4);
        let pole = Complex::new(198.1 / 3.0, 0.0);
        let (kp, kd) = place_poles([pole; 3], &model).unwrap();
        let gains = FfpdGains {
            kp,
            kd,
            tau_d: 0.005,
            feedforward: 1.0,
        };
        let settings = EstimatorSettings {
            nominal: model.stiffness,
            ..EstimatorSettings::default()
        };
        let mut controller = AdaptiveFfpd {
            ffpd: Ffpd::new(model, gains, 1e-3).unwrap(),
            dob: None,
            estimator: StiffnessEstimator::new(settings, params.sheave_radius, 1e-3).unwrap(),
        };
        run_episode(&config, &mut controller, seed).unwrap();
        let truth = loading_stiffness(&params);
        let got = controller.estimator.stiffness();
        assert!(
            (got / truth - 1.0).abs() < 0.05,
            "μΘ {mu_theta}, k_s {spring_stiffness}: estimate {got:.0}, true {truth:.0}"
        );
        assert!(controller.estimator.updates() > 200);
    }
}

/// Control periods with a true force below 0.5 N while the reference asks for more than 10 N.
fn slack_under_load(trace: &exo_core::rollout::Trace) -> usize {
    trace
        .force
        .iter()
        .zip(&trace.force_ref)
        .filter(|(f, r)| **f < 0.5 && **r > 10.0)
        .count()
}

/// The tuned DOB+FFPD (slowest error pole 1.05 1/s) with K̂ from an estimator that converges
/// slowly (a strong prior, 0.5, and the dead band counted from the start), as the adaptive preset
/// first had it, its DOB holding or restarting after slack.
fn slow_adaptive_dob_ffpd(restart: bool) -> AdaptiveFfpd {
    use exo_core::control::dob::{Dob, DobSettings};
    let model = NominalModel::for_spring(1.0e4);
    let poles = [
        Complex::new(1.05, 0.0),
        Complex::new(98.525, 139.0),
        Complex::new(98.525, -139.0),
    ];
    let (kp, kd) = place_poles(poles, &model).unwrap();
    let gains = FfpdGains {
        kp,
        kd,
        tau_d: 0.004,
        feedforward: 1.0,
    };
    let settings = EstimatorSettings {
        nominal: model.stiffness,
        prior: 0.5,
        start_loading: false,
        ..EstimatorSettings::default()
    };
    let dob = DobSettings {
        tau_q: 0.003,
        slack_restart: restart,
        ..DobSettings::default()
    };
    AdaptiveFfpd {
        ffpd: Ffpd::new(model, gains, 1e-3).unwrap(),
        dob: Some(Dob::new(&model, dob, 1e-3).unwrap()),
        estimator: StiffnessEstimator::new(settings, model.sheave_radius, 1e-3).unwrap(),
    }
}

/// On a soft spring K̂ falls to half the nominal belief during the first loading. While it is
/// still moving the loop overshoots and unloads to slack; a DOB that holds its loaded-loop
/// estimate while the cable is slack then kept the cable slack for the rest of the episode. The
/// restarting DOB (the adaptive presets') keeps tracking, with the slow estimator and with the
/// preset's own.
#[test]
fn the_adaptive_dob_ffpd_never_locks_the_cable_slack_on_a_soft_spring() {
    use exo_core::control::preset::build;
    let config = EnvConfig {
        params: PlantParams {
            mu_theta: 0.4,
            spring_stiffness: 5.0e3,
            ..PlantParams::default()
        },
        ..EnvConfig::default()
    };
    let mut locked_with_hold = 0;
    for seed in 0..12 {
        let mut preset = build("dob_ffpd_adaptive", 1e-3, &[]).unwrap();
        let runs = [
            (
                "preset",
                run_episode(&config, preset.as_mut(), seed).unwrap(),
            ),
            (
                "slow, restart",
                run_episode(&config, &mut slow_adaptive_dob_ffpd(true), seed).unwrap(),
            ),
        ];
        for (name, trace) in runs {
            let slack = slack_under_load(&trace);
            assert!(
                slack < 50,
                "seed {seed}, {name}: {slack} periods slack under load"
            );
        }
        let trace = run_episode(&config, &mut slow_adaptive_dob_ffpd(false), seed).unwrap();
        if slack_under_load(&trace) > 500 {
            locked_with_hold += 1;
        }
    }
    assert!(
        locked_with_hold >= 2,
        "the holding DOB no longer locks up: the test lost its point"
    );
}
