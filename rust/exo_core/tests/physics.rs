//! Physics checks of model.md sections 2–5 on the full plant.

use approx::assert_relative_eq;
use exo_core::control::PForce;
use exo_core::env::{EnvConfig, ForceEnv, ReferenceSpec};
use exo_core::params::PlantParams;
use exo_core::plant::Plant;
use exo_core::randomize::Randomization;
use exo_core::reference::{Peak, Reference};
use exo_core::rollout::run_episode;
use exo_core::servo::{Servo, ServoGains};
use std::f64::consts::TAU;

mod common;
use common::{assert_holds, loaded_plant};

/// Gain and phase (degrees) of `y` relative to `sin(w t)` by projection on sin and cos.
fn gain_phase(t: &[f64], y: &[f64], w: f64, amplitude: f64) -> (f64, f64) {
    let (mut s, mut c) = (0.0, 0.0);
    for (&ti, &yi) in t.iter().zip(y) {
        s += yi * (w * ti).sin();
        c += yi * (w * ti).cos();
    }
    let n = t.len() as f64;
    let (s, c) = (2.0 * s / n, 2.0 * c / n);
    ((s * s + c * c).sqrt() / amplitude, c.atan2(s).to_degrees())
}

/// Eq. (27) in the output frame: 6·3915 / (s² + 198.1 s + 23520).
fn eq27(w: f64) -> (f64, f64) {
    let re = 23520.0 - w * w;
    let im = 198.1 * w;
    let mag = 6.0 * 3915.0 / (re * re + im * im).sqrt();
    (mag, -im.atan2(re).to_degrees())
}

fn servo_response(params: &PlantParams, f: f64) -> (f64, f64) {
    let gains = ServoGains::new(params);
    let dt = 1e-4;
    let w = TAU * f;
    let amplitude = 45.0 * TAU / 60.0;
    let mut plant = Plant::new(params, dt).unwrap();
    let mut servo = Servo::default();
    let settle = (1.0 / dt) as usize;
    let cycles = (10.0 * f).ceil();
    let n = (cycles / f / dt).round() as usize;
    let (mut t, mut y) = (Vec::new(), Vec::new());
    for k in 0..settle + n {
        // Commands are held over a step, so sample the sine at mid-step.
        let time = (k as f64 + 0.5) * dt;
        let u = amplitude * (w * time).sin();
        if params.loop_delay == 0.0 {
            servo.step(
                &gains,
                u,
                0.0,
                0.0,
                params.sheave_radius / params.gear_ratio,
                dt,
            );
            if k >= settle {
                t.push(k as f64 * dt + dt);
                y.push(servo.speed / params.gear_ratio);
            }
        } else {
            plant.step(u);
            if k >= settle {
                t.push(k as f64 * dt + dt);
                y.push(plant.output_speed());
            }
        }
    }
    gain_phase(&t, &y, w, amplitude)
}

#[test]
fn no_load_velocity_loop_matches_eq27() {
    let mut params = PlantParams::default();
    params.loop_delay = 0.0;
    for f in [1.0, 3.0, 5.0, 7.0] {
        let (g, ph) = servo_response(&params, f);
        let (g27, ph27) = eq27(TAU * f);
        println!("{f} Hz: gain {g:.5} vs {g27:.5}, phase {ph:.3} vs {ph27:.3}");
        assert_relative_eq!(g, g27, max_relative = 0.01);
        assert!((ph - ph27).abs() < 1.0, "{f} Hz: phase {ph} vs {ph27}");
    }
}

#[test]
fn loop_delay_adds_its_phase_lag_on_the_slack_plant() {
    let mut params = PlantParams::default();
    params.slack = 0.05;
    params.loop_delay = 5e-3;
    for f in [1.0, 3.0] {
        let (g, ph) = servo_response(&params, f);
        let (g27, ph27) = eq27(TAU * f);
        let lag = 360.0 * f * 5e-3;
        println!(
            "{f} Hz: gain {g:.5} vs {g27:.5}, phase {ph:.3} vs {:.3}",
            ph27 - lag
        );
        assert_relative_eq!(g, g27, max_relative = 0.01);
        assert!((ph - (ph27 - lag)).abs() < 1.0);
    }
}

fn slow_loading_config(mu_theta: f64) -> EnvConfig {
    let mut config = EnvConfig::default();
    config.params.mu_theta = mu_theta;
    config.params.force_noise = 0.0;
    config.reference = ReferenceSpec::Fixed(
        Reference::gait(
            8.0,
            5.0,
            vec![Peak {
                center: 4.0,
                width: 0.6,
                amplitude: 75.0,
            }],
        )
        .unwrap(),
    );
    config.episode_seconds = Some(8.0);
    config
}

#[test]
fn default_rig_loses_43_percent_under_slow_p_loading() {
    let config = slow_loading_config(0.56);
    let trace = run_episode(&config, &mut PForce::new(0.2).unwrap(), 0).unwrap();
    let (i, tp) =
        trace.tension_motor.iter().enumerate().fold(
            (0, 0.0),
            |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
        );
    let loss = 1.0 - trace.force[i] / tp;
    println!(
        "peak motor tension {tp:.1} N, distal {:.1} N, loss {loss:.3}",
        trace.force[i]
    );
    assert!((loss - 0.43).abs() <= 0.03, "loss {loss}");
}

#[test]
fn held_motor_position_holds_the_force() {
    let params = PlantParams::default();
    let mut plant = loaded_plant(&params, 50.0, 5000);
    assert_holds(&mut plant, "the default plant");
}

/// A servo that the cable's load has stalled at its torque limit lets the cable go when
/// commanded back: conditional integration unwinds the integrator that the saturated pull held.
/// (Held in both directions, the stalled motor kept its force under any command: a held-out
/// episode kept 123 N for over 2 s at the full release command.)
#[test]
fn a_servo_stalled_at_its_torque_limit_releases_when_commanded_back() {
    let params = PlantParams {
        torque_max: 7.6,
        spring_stiffness: 4e4,
        mu_theta: 0.9,
        ..PlantParams::default()
    };
    let limit = params.torque_max / params.gear_ratio;
    let mut plant = Plant::new(&params, common::DT).unwrap();
    plant.start_taut(0.0);
    for _ in 0..20_000 {
        plant.step(params.speed_max);
    }
    let stalled = plant.cable.tension_distal;
    assert_eq!(
        plant.servo.torque, limit,
        "the pull did not reach the torque limit"
    );
    // (motor frame; its rated speed is 157 rad/s)
    assert!(
        plant.servo.speed.abs() < 0.1,
        "not stalled: {} rad/s",
        plant.servo.speed
    );
    for _ in 0..1_000 {
        plant.step(-params.speed_max);
    }
    println!(
        "stalled at {stalled:.1} N; 0.1 s of full release: {:.1} N, {:.2} rad/s",
        plant.cable.tension_distal, plant.servo.speed
    );
    assert!(
        plant.cable.tension_distal < 0.1 * stalled && plant.servo.speed < 0.0,
        "0.1 s of full release left {} N of {stalled} N",
        plant.cable.tension_distal
    );
}

#[test]
fn held_motor_position_does_not_drift_under_dithering() {
    let params = PlantParams::default();
    let mut plant = loaded_plant(&params, 50.0, 5000);
    let dither = |k: usize| 0.05 * (TAU * 5.0 * k as f64 * 1e-4).sin();
    // One dithering period lets the friction settle onto its new anchor.
    for k in 0..2000 {
        plant.step(dither(k));
    }
    let after_first = plant.cable.tension_distal;
    let angle_before = plant.output_angle();
    for k in 2000..100_000 {
        plant.step(dither(k));
    }
    let drift = plant.cable.tension_distal - after_first;
    println!(
        "dithered: {after_first:.4} N, drift over 9.8 s {drift:.2e} N, angle drift {:.2e} rad",
        plant.output_angle() - angle_before
    );
    assert!(drift.abs() < 0.05, "force drifted by {drift} N");
}

/// Area of the loop traced by (motor-side, distal) tension, by the shoelace formula.
fn loop_area(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    (0..n)
        .map(|i| {
            let j = (i + 1) % n;
            x[i] * y[j] - x[j] * y[i]
        })
        .sum::<f64>()
        .abs()
        * 0.5
}

fn hysteresis_trace(mu_theta: f64) -> (Vec<f64>, Vec<f64>) {
    let config = slow_loading_config(mu_theta);
    let trace = run_episode(&config, &mut PForce::new(0.2).unwrap(), 0).unwrap();
    (trace.tension_motor, trace.force)
}

#[test]
fn zero_friction_has_no_hysteresis() {
    let (tp, td) = hysteresis_trace(0.0);
    let worst = tp
        .iter()
        .zip(&td)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "largest tension difference {worst} N");
    assert!(loop_area(&tp, &td) < 1e-6);
    let (tp, td) = hysteresis_trace(0.56);
    let area = loop_area(&tp, &td);
    println!("default rig: loop area {area:.1} N²");
    assert!(area > 1000.0);
}

#[test]
fn pretension_starts_the_episode_just_above_five_newtons() {
    let mut env = ForceEnv::new(EnvConfig::default()).unwrap();
    let mut obs = vec![0.0f32; env.config().observation_dim()];
    for seed in 0..5 {
        env.reset(Some(seed), &[], &mut obs).unwrap();
        let info = env.info();
        assert!(info.force_measured > 5.0, "{info:?}");
        assert!(info.force > 3.5 && info.force < 7.0, "{info:?}");
    }
    let mut config = EnvConfig::default();
    config.pretension = None;
    let mut env = ForceEnv::new(config).unwrap();
    env.reset(Some(0), &[], &mut obs).unwrap();
    assert_eq!(env.info().force, 0.0);
}

fn random_rollout(config: &EnvConfig, seed: u64, steps: usize) -> Vec<Vec<f32>> {
    use rand::{RngExt, SeedableRng};
    let mut env = ForceEnv::new(config.clone()).unwrap();
    let mut obs = vec![0.0f32; config.observation_dim()];
    let mut actions = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1000);
    env.reset(Some(seed), &[], &mut obs).unwrap();
    let mut out = vec![obs.clone()];
    for _ in 0..steps {
        let a: f64 = actions.random_range(-1.0..=1.0);
        let r = env.step(a, &mut obs).unwrap();
        out.push(obs.clone());
        if r.terminated || r.truncated {
            env.reset(None, &[], &mut obs).unwrap();
            out.push(obs.clone());
        }
    }
    out
}

#[test]
fn same_seed_gives_the_same_trajectory() {
    let mut config = EnvConfig::default();
    config.randomization = Randomization::training();
    config.episode_seconds = Some(0.3);
    let a = random_rollout(&config, 3, 1000);
    let b = random_rollout(&config, 3, 1000);
    assert_eq!(a, b);
    let c = random_rollout(&config, 4, 1000);
    assert_ne!(a, c);
}

#[test]
fn fast_forwarded_pretension_matches_the_simulated_one() {
    for (mu, slack, sigma_ratio, spring) in [
        (0.56, 2e-3, 1.0, 1e4),
        (1.0, 4e-3, 0.3, 3e4),
        (0.2, 0.0, 3.0, 5e3),
    ] {
        assert_fast_forward_matches(PlantParams {
            mu_theta: mu,
            slack,
            presliding_ratio: sigma_ratio,
            spring_stiffness: spring,
            ..PlantParams::default()
        });
    }
}

#[test]
fn fast_forwarded_pretension_matches_the_simulated_one_with_speed_dependent_friction() {
    // At the rig's 0.2 r/min (the fast-forward is quasi-static, so at that speed only; β|v| is
    // 1.3e-3 at β = 2 there).
    for (mu, beta) in [(0.56, 2.0), (1.0, 10.0), (0.2, 5.0)] {
        assert_fast_forward_matches(PlantParams {
            mu_theta: mu,
            friction_speed_coeff: beta,
            ..PlantParams::default()
        });
    }
}

#[test]
fn fast_forwarded_pretension_matches_the_simulated_one_at_any_load_rejection() {
    // The preload puts the load torque on the feedback's integrator, λ K_i of it.
    for rejection in [0.1, 0.5, 5.0, 50.0] {
        assert_fast_forward_matches(PlantParams {
            loop_rejection: rejection,
            ..PlantParams::default()
        });
    }
}

/// The fast-forwarded pre-tension of `params` (noise-free) starts where the simulated one ends,
/// and the two trajectories after it agree.
fn assert_fast_forward_matches(params: PlantParams) {
    use exo_core::env::Pretension;
    let run = |fast: bool| {
        let mut config = EnvConfig::default();
        config.params = PlantParams {
            force_noise: 0.0,
            ..params
        };
        config.pretension = Some(Pretension {
            fast_forward: fast,
            ..Pretension::default()
        });
        let mut env = ForceEnv::new(config.clone()).unwrap();
        let mut obs = vec![0.0f32; config.observation_dim()];
        env.reset(Some(0), &[], &mut obs).unwrap();
        let start = (*env.info(), env.plant().output_angle());
        let mut forces = Vec::new();
        for k in 0..300 {
            env.step(0.1 * (k as f64 * 0.02).sin(), &mut obs).unwrap();
            forces.push(env.info().force);
        }
        (start, forces)
    };
    let ((slow, slow_angle), slow_forces) = run(false);
    let ((fast, fast_angle), fast_forces) = run(true);
    println!(
        "μΘ {}, β {}: start force {:.4} vs {:.4} N, motor side {:.4} vs {:.4} N, angle {:.6} vs \
         {:.6}",
        params.mu_theta,
        params.friction_speed_coeff,
        slow.force,
        fast.force,
        slow.tension_motor,
        fast.tension_motor,
        slow_angle,
        fast_angle
    );
    assert!((slow.force - fast.force).abs() < 0.02);
    assert!((slow.tension_motor - fast.tension_motor).abs() < 0.05);
    assert!((slow_angle - fast_angle).abs() < 1e-4);
    let worst = slow_forces
        .iter()
        .zip(&fast_forces)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.1, "trajectories differ by {worst} N");
}
