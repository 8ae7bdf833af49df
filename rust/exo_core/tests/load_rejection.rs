//! The velocity loop's load rejection λ (`loop_rejection`, model.md 2): at no load the command
//! response is the I-P loop's (Eq. 27) at any λ; under load the feedback, λ times the I-P
//! loop's, decides how far the motor gives way.

use exo_core::params::PlantParams;
use exo_core::servo::{Servo, ServoGains};

const DT: f64 = 1e-4;

fn params(rejection: f64) -> PlantParams {
    PlantParams {
        loop_rejection: rejection,
        ..PlantParams::default()
    }
}

/// Motor speeds and angles of the servo alone under the command `u(t)` (output frame) against a
/// motor-side tension `tension(t)` (N) with no cable stiffness.
fn run(
    p: &PlantParams,
    steps: usize,
    u: impl Fn(f64) -> f64,
    tension: impl Fn(f64) -> f64,
) -> Vec<(f64, f64)> {
    let gains = ServoGains::new(p);
    let lever = p.sheave_radius / p.gear_ratio;
    let mut servo = Servo::default();
    (0..steps)
        .map(|k| {
            let t = k as f64 * DT;
            servo.step(&gains, u(t), tension(t), 0.0, lever, DT);
            (servo.speed, servo.angle)
        })
        .collect()
}

/// A command with several frequencies and a step, within the speed limit.
fn command(t: f64) -> f64 {
    4.0 * (9.0 * t).sin() + 2.0 * (40.0 * t).sin() + if t > 0.3 { 3.0 } else { 0.0 }
}

#[test]
fn the_no_load_response_is_the_i_p_loops_at_any_load_rejection() {
    let reference = run(&params(1.0), 10_000, command, |_| 0.0);
    let scale = reference.iter().map(|s| s.0.abs()).fold(0.0, f64::max);
    for rejection in [0.05, 0.3, 3.0, 50.0] {
        let other = run(&params(rejection), 10_000, command, |_| 0.0);
        let worst = reference
            .iter()
            .zip(&other)
            .map(|(a, b)| (a.0 - b.0).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-9 * scale,
            "λ = {rejection}: speed differs by {worst} rad/s (of {scale})"
        );
    }
}

#[test]
fn a_held_load_is_carried_by_the_feedback_with_the_angle_lag_of_its_integral_gain() {
    // A constant load after 0.2 s: the integrator restores the speed, and the motor then lags
    // its unloaded self by the angle whose integral torque λ K_i ξ carries the load.
    let tension = 100.0;
    for rejection in [0.2, 1.0, 5.0] {
        let p = params(rejection);
        let gains = ServoGains::new(&p);
        let lever = p.sheave_radius / p.gear_ratio;
        let steps = 30_000;
        let free = run(&p, steps, |_| 2.0, |_| 0.0);
        let loaded = run(&p, steps, |_| 2.0, |t| if t > 0.2 { tension } else { 0.0 });
        let (speed, angle) = loaded[steps - 1];
        let lag = free[steps - 1].1 - angle;
        let expected = lever * tension / (rejection * gains.ref_ki);
        assert!(
            (speed - free[steps - 1].0).abs() < 1e-6 * free[steps - 1].0,
            "λ = {rejection}"
        );
        assert!(
            (lag - expected).abs() < 1e-3 * expected,
            "λ = {rejection}: angle lag {lag} rad, expected {expected}"
        );
    }
}

#[test]
fn a_weaker_load_rejection_gives_way_more_to_a_load_step() {
    // The deepest speed dip under a load step, for λ from strong to weak: it only grows.
    let dip = |rejection: f64| {
        let free = run(&params(rejection), 5_000, |_| 2.0, |_| 0.0);
        let loaded = run(
            &params(rejection),
            5_000,
            |_| 2.0,
            |t| {
                if t > 0.2 {
                    100.0
                } else {
                    0.0
                }
            },
        );
        free.iter()
            .zip(&loaded)
            .map(|(a, b)| a.0 - b.0)
            .fold(0.0, f64::max)
    };
    let dips: Vec<f64> = [20.0, 5.0, 1.0, 0.3, 0.1].iter().map(|&r| dip(r)).collect();
    println!("speed dips (rad/s, motor frame): {dips:?}");
    assert!(dips.windows(2).all(|w| w[1] > w[0]), "{dips:?}");
}
