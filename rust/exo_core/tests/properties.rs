//! Property tests over the validated parameter space: finite state, non-negative tensions, and
//! friction that never injects energy, also where it rises with the sliding speed.

use exo_core::env::{EnvConfig, ForceEnv, Pretension};
use exo_core::params::{PlantParams, PARAM_SPECS};
use exo_core::stress::validated_space_params;
use proptest::prelude::*;

/// A parameter set drawn over each parameter's whole validated range (see
/// [`exo_core::stress::validated_space_params`]); in half the sets the friction does not depend
/// on speed (the default), in the others its speed coefficient is drawn too.
fn params_strategy() -> impl Strategy<Value = PlantParams> {
    (
        proptest::collection::vec(0.0f64..=1.0, PARAM_SPECS.len()),
        any::<bool>(),
    )
        .prop_map(|(u, speed_dependent)| {
            let mut p = validated_space_params(&u);
            if !speed_dependent {
                p.friction_speed_coeff = 0.0;
                p.friction_viscous = 0.0;
            }
            p.validate().unwrap();
            p
        })
}

#[derive(Debug, Clone)]
enum Policy {
    Random(Vec<f64>),
    BangBang(usize),
    /// Pull, then release for a long slack phase, then pull again.
    SlackPhases(usize),
}

fn policy_strategy() -> impl Strategy<Value = Policy> {
    prop_oneof![
        proptest::collection::vec(-1.0f64..=1.0, 1..64).prop_map(Policy::Random),
        (1usize..200).prop_map(Policy::BangBang),
        (50usize..400).prop_map(Policy::SlackPhases),
    ]
}

fn action(policy: &Policy, k: usize) -> f64 {
    match policy {
        Policy::Random(v) => v[k % v.len()],
        Policy::BangBang(half) => {
            if (k / half).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            }
        }
        Policy::SlackPhases(n) => match (k / n) % 3 {
            0 => 0.6,
            1 => -1.0,
            _ => 0.0,
        },
    }
}

proptest! {
    // 256 cases by default; PROPTEST_CASES sets another count for a longer run.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256),
        ..ProptestConfig::default()
    })]

    #[test]
    fn state_stays_finite_and_friction_is_passive(
        params in params_strategy(),
        policy in policy_strategy(),
        substeps in prop_oneof![Just(1u32), Just(10u32), Just(37u32)],
        pretension in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let mut config = EnvConfig::default();
        config.params = params;
        config.physics_substeps = substeps;
        config.episode_seconds = Some(1.5);
        config.pretension = pretension.then_some(Pretension { timeout: 2.0, ..Pretension::default() });
        let mut env = ForceEnv::new(config.clone()).unwrap();
        let mut obs = vec![0.0f32; config.observation_dim()];
        env.reset(Some(seed), &[], &mut obs).unwrap();
        for k in 0..1500 {
            let out = env.step(action(&policy, k), &mut obs).unwrap();
            prop_assert!(obs.iter().all(|v| v.is_finite()), "obs {:?}", obs);
            prop_assert!(out.reward.is_finite());
            let plant = env.plant();
            let cable = &plant.cable;
            prop_assert!(cable.tension_motor >= 0.0 && cable.tension_distal >= 0.0);
            prop_assert!(cable.tension_motor.is_finite() && cable.tension_distal.is_finite());
            prop_assert!(plant.servo.speed.is_finite() && plant.servo.angle.is_finite());
            // Work done on the cable since reset is never less than what it stores, to the
            // accuracy of the work integral.
            let stored = plant.stored_energy();
            let tolerance = plant.motor_work_error_bound() + 1e-9 * (1.0 + stored + plant.motor_work().abs());
            prop_assert!(
                plant.motor_work() >= stored - tolerance,
                "work {} < stored {} (bound {}, throughput {})",
                plant.motor_work(),
                stored,
                plant.motor_work_error_bound(),
                plant.motor_work_throughput()
            );
            if out.terminated || out.truncated {
                break;
            }
        }
    }
}

/// A residual configuration with scale 1, unclipped, and the numeric options `options`.
fn unclipped_residual(options: &[(&str, f64)]) -> exo_core::env::Residual {
    use exo_core::options::Value;
    let mut all = vec![
        ("residual_scale".to_string(), Value::Float(1.0)),
        ("clip_command".to_string(), Value::Bool(false)),
    ];
    all.extend(
        options
            .iter()
            .map(|&(k, v)| (k.to_string(), Value::Float(v))),
    );
    exo_core::env::Residual::from_options(&all).unwrap()
}

/// A residual configuration with scale 1 and deadband `d`, unclipped.
fn with_deadband(d: f64) -> exo_core::env::Residual {
    unclipped_residual(&[("residual_deadband", d)])
}

proptest! {
    /// The residual's deadband: the base alone for `|a| ≤ δ`; odd, monotone and never larger
    /// than the action outside it; the whole range reached at `a = ±1`; continuous at `±δ`.
    #[test]
    fn the_residual_deadband_leaves_the_base_alone_inside_and_reaches_the_range(
        d in 0.0f64..=0.9,
        a in -1.0f64..=1.0,
        b in -1.0f64..=1.0,
        base in -1.5f64..=1.5,
    ) {
        let r = with_deadband(d);
        let past = |x: f64| r.command_fraction(base, x, 10.0, 1.0) - base;
        if a.abs() <= d {
            prop_assert_eq!(r.command_fraction(base, a, 10.0, 1.0), base);
        }
        prop_assert!((past(a) + past(-a)).abs() <= 1e-12);
        prop_assert!(past(a).abs() <= a.abs() + 1e-12);
        if a <= b {
            prop_assert!(past(a) <= past(b) + 1e-12);
        }
        prop_assert!((past(1.0) - 1.0).abs() <= 1e-12);
        prop_assert!(past(d + 1e-9).abs() <= 1e-8);
    }
}

/// The harm monitor on a linear loop: the reading follows the command's contribution through
/// a 10 ms delay and a 3 Hz low-pass (not the monitor's own sensitivity model), and the
/// residual contributes `residual(t, e_base)` for the base's error `e_base` at time `t`.
/// Returns the monitor's final factors for a pull and a release (θ₊, θ₋; the same unless
/// split) and the loop's RMS error over the last 4 s, against the base's alone.
fn monitored_loop_with(
    r: &exo_core::env::Residual,
    base_error: impl Fn(f64) -> f64,
    residual: impl Fn(f64, f64) -> f64,
) -> (f64, f64, f64, f64) {
    let dt = 1.0e-3;
    let mut s = exo_core::env::Supervisor::new(Some(r), dt);
    let mut line = std::collections::VecDeque::from(vec![0.0; 10]);
    let (mut lifted, mut sum, mut sum_base) = (0.0, 0.0, 0.0);
    let mut error = 0.0;
    for k in 0..8000 {
        let t = k as f64 * dt;
        let base = base_error(t);
        s.update(r, error, dt);
        let c = residual(t, base);
        line.push_back(s.share_for(r, c) * c);
        s.record(r, c, dt);
        lifted += (std::f64::consts::TAU * 3.0 * dt) * (line.pop_front().unwrap() * 10.0 - lifted);
        error = base - lifted;
        if k >= 4000 {
            sum += error * error;
            sum_base += base * base;
        }
    }
    (
        s.monitor_factor_for(r, 1.0),
        s.monitor_factor_for(r, -1.0),
        (sum / 4000.0).sqrt(),
        (sum_base / 4000.0).sqrt(),
    )
}

/// [`monitored_loop_with`] for a gait-like periodic base error and a residual that contributes
/// `g` times it, at monitor rate `rate`: θ, the RMS error and the base's.
fn monitored_loop(g: f64, rate: f64) -> (f64, f64, f64) {
    let r = unclipped_residual(&[("residual_monitor_rate", rate)]);
    let gait = |t: f64| {
        5.0 * (std::f64::consts::TAU * t).sin() + 2.0 * (3.0 * std::f64::consts::TAU * t).cos()
    };
    let (theta, _, rms, base) = monitored_loop_with(&r, gait, |_, e| g * e / 10.0);
    (theta, rms, base)
}

#[test]
fn the_monitor_opens_for_a_residual_that_lowers_the_error_and_not_for_one_that_raises_it() {
    // A contribution along the error lowers it: θ opens fully and the loop tracks better than
    // the base; one against the error raises it: θ stays near zero and the loop tracks as the
    // base does, within 1 %.
    let (theta, rms, base) = monitored_loop(0.5, 2.0);
    assert!(theta > 0.99, "θ = {theta}");
    assert!(rms < 0.8 * base, "{rms} against {base}");
    let (theta, rms, base) = monitored_loop(-0.5, 2.0);
    assert!(theta < 0.02, "θ = {theta}");
    assert!(rms < 1.01 * base, "{rms} against {base}");
}

#[test]
fn the_split_monitor_keeps_a_residuals_helpful_pulls_and_drops_its_harmful_releases() {
    use exo_core::options::Value;
    let config = |split: bool| {
        exo_core::env::Residual::from_options(&[
            ("residual_scale".to_string(), Value::Float(1.0)),
            ("clip_command".to_string(), Value::Bool(false)),
            ("residual_monitor_rate".to_string(), Value::Float(2.0)),
            ("residual_monitor_split".to_string(), Value::Bool(split)),
        ])
        .unwrap()
    };
    // The base lags a rising reference (a positive error on average). In the first half of
    // every second the residual pulls along the error (it helps); in the second half it
    // releases against it (it hurts).
    let lagging = |t: f64| 3.0 + 5.0 * (std::f64::consts::TAU * t).sin();
    let residual = |t: f64, e: f64| {
        if t.fract() < 0.5 {
            0.5 * e.max(0.0) / 10.0
        } else {
            -0.6 * e.max(0.0) / 10.0
        }
    };
    let (pull, release, split, base) = monitored_loop_with(&config(true), lagging, residual);
    assert!(pull > 0.99, "θ₊ = {pull}");
    assert!(release < 0.02, "θ₋ = {release}");
    let (whole, same, unsplit, _) = monitored_loop_with(&config(false), lagging, residual);
    // One factor for both follows their mixture, which helps on the whole: it lets the
    // releases in with the pulls.
    assert_eq!(whole, same);
    assert!(whole > 0.9, "θ = {whole}");
    assert!(split < 0.9 * base, "{split} against the base's {base}");
    assert!(
        split < unsplit,
        "split {split} against one factor's {unsplit} (θ = {whole})"
    );
}

proptest! {
    /// The harm monitor: the base alone at the start, a factor in [0, 1] that rises no faster
    /// than `γ` per second, a share never above the floor's alone; a reset starts it again,
    /// keeping its delay line.
    #[test]
    fn the_monitor_only_scales_the_residual_down_and_opens_no_faster_than_its_rate(
        rate in 0.01f64..=20.0,
        window in 1.0e-3f64..=2.0,
        floor in prop_oneof![Just(0.0f64), 0.1f64..=5.0],
        delay in 0.0f64..=0.05,
        split in any::<bool>(),
        steps in proptest::collection::vec((-60.0f64..=60.0, -1.0f64..=1.0), 1..600),
    ) {
        let dt = 1.0e-3;
        let mut r = unclipped_residual(&[
            ("residual_monitor_rate", rate),
            ("residual_monitor_window", window),
            ("residual_monitor_delay", delay),
            ("residual_error_floor", floor),
            ("residual_error_window", 0.2),
        ]);
        r.monitor_split = split;
        let no_monitor = with_floor(floor, 0.2);
        let mut s = exo_core::env::Supervisor::new(Some(&r), dt);
        let fresh = s.clone();
        let mut t = exo_core::env::Supervisor::default();
        prop_assert_eq!(s.share(&r), 0.0);
        for (k, (e, c)) in steps.iter().enumerate() {
            s.update(&r, *e, dt);
            t.update(&no_monitor, *e, dt);
            for sign in [1.0, -1.0] {
                let theta = s.monitor_factor_for(&r, sign);
                prop_assert!((0.0..=1.0).contains(&theta));
                prop_assert!(theta <= rate * (k + 1) as f64 * dt * (1.0 + 1e-12));
                prop_assert!(s.share_for(&r, sign) <= t.share(&no_monitor));
                prop_assert_eq!(s.share_for(&r, sign), t.share(&no_monitor) * theta);
            }
            if !split {
                prop_assert_eq!(s.monitor_factor_for(&r, 1.0), s.monitor_factor_for(&r, -1.0));
            }
            s.record(&r, *c, dt);
        }
        s.reset();
        prop_assert_eq!(&s, &fresh);
        prop_assert_eq!(s.share(&r), 0.0);
    }
}

/// A residual configuration with scale 1, supervisor floor `floor` and window `window`.
fn with_floor(floor: f64, window: f64) -> exo_core::env::Residual {
    unclipped_residual(&[
        ("residual_error_floor", floor),
        ("residual_error_window", window),
    ])
}

proptest! {
    /// The supervisor: the base alone while the running RMS error is at most the floor, the
    /// whole residual from twice the floor, the share monotone in the error in between; the
    /// running RMS never exceeds the largest error it was fed.
    #[test]
    fn the_supervisor_leaves_a_base_that_tracks_within_its_floor_alone(
        floor in 0.1f64..=20.0,
        window in 1.0e-3f64..=5.0,
        errors in proptest::collection::vec(-60.0f64..=60.0, 1..400),
        a in -1.0f64..=1.0,
        base in -1.5f64..=1.5,
    ) {
        let r = with_floor(floor, window);
        let mut s = exo_core::env::Supervisor::default();
        prop_assert_eq!(s.share(&r), 0.0);
        let mut largest = 0.0f64;
        for e in errors {
            let before = s.rms();
            s.update(&r, e, 1.0e-3);
            largest = largest.max(e.abs());
            prop_assert!(s.rms() <= largest * (1.0 + 1e-12));
            // The RMS moves towards the new error.
            prop_assert!((s.rms() - before) * (e.abs() - before) >= -1e-9);
            let share = s.share(&r);
            prop_assert!((0.0..=1.0).contains(&share));
            if s.rms() <= floor {
                prop_assert_eq!(share, 0.0);
                prop_assert_eq!(r.command_fraction(base, a, 10.0, share), base);
            }
            if s.rms() >= 2.0 * floor {
                prop_assert_eq!(share, 1.0);
                prop_assert_eq!(r.command_fraction(base, a, 10.0, share), base + a);
            }
        }
        // Without a floor the share is one whatever the errors.
        let off = with_floor(0.0, window);
        let mut s = exo_core::env::Supervisor::default();
        s.update(&off, 5.0, 1.0e-3);
        prop_assert_eq!(s.share(&off), 1.0);
        prop_assert_eq!(s.rms(), 0.0);
    }

    /// The warm-up: the base alone at the start, then the floor's share (or the whole residual
    /// without a floor) brought in linearly over `T_w` seconds whatever the errors, and in full
    /// from then on; a reset starts it again.
    #[test]
    fn the_warmup_brings_the_residual_in_over_the_start_of_an_episode(
        warmup in 1.0e-3f64..=2.0,
        floor in prop_oneof![Just(0.0f64), 0.1f64..=5.0],
        dt in prop_oneof![Just(1.0e-3f64), 2.0e-3f64..=2.0e-2],
        errors in proptest::collection::vec(-60.0f64..=60.0, 1..600),
        a in -1.0f64..=1.0,
        base in -1.5f64..=1.5,
    ) {
        let r = unclipped_residual(&[
            ("residual_error_floor", floor),
            ("residual_error_window", 0.2),
            ("residual_warmup", warmup),
        ]);
        let no_warmup = with_floor(floor, 0.2);
        let (mut s, mut t) = (exo_core::env::Supervisor::default(), exo_core::env::Supervisor::default());
        prop_assert_eq!(s.share(&r), 0.0);
        for e in &errors {
            s.update(&r, *e, dt);
            t.update(&no_warmup, *e, dt);
            prop_assert_eq!(s.rms(), t.rms());
            let share = s.share(&r);
            prop_assert!(share <= t.share(&no_warmup));
            if s.elapsed() < warmup {
                prop_assert_eq!(share, t.share(&no_warmup) * (s.elapsed() / warmup));
            } else {
                prop_assert_eq!(share, t.share(&no_warmup));
            }
        }
        s.reset();
        prop_assert_eq!(&s, &exo_core::env::Supervisor::default());
        prop_assert_eq!(s.share(&r), 0.0);
        prop_assert_eq!(r.command_fraction(base, a, 10.0, s.share(&r)), base);
    }
}

proptest! {
    /// The latched gate: off, it never latches; on, it holds the residual back (no share, no
    /// contribution) from a reading at or below the gate until a reading above twice the gate,
    /// whatever the floor and the monitor do, and a reset opens it.
    #[test]
    fn the_latched_gate_holds_the_residual_back_from_the_gate_to_twice_the_gate(
        gate in 0.5f64..=5.0,
        latch in any::<bool>(),
        rate in prop_oneof![Just(0.0f64), 0.5f64..=5.0],
        floor in prop_oneof![Just(0.0f64), 0.1f64..=2.0],
        steps in proptest::collection::vec((0.0f64..=12.0, -1.0f64..=1.0), 1..400),
    ) {
        let dt = 1.0e-3;
        let mut r = unclipped_residual(&[
            ("residual_gate", gate),
            ("residual_monitor_rate", rate),
            ("residual_error_floor", floor),
        ]);
        r.gate_latch = latch;
        let mut s = exo_core::env::Supervisor::new(Some(&r), dt);
        let mut held = false;
        for (force, a) in steps {
            s.update(&r, 5.0 - force, dt);
            s.gate(&r, force);
            if force <= gate {
                held = latch;
            } else if force > 2.0 * gate {
                held = false;
            }
            prop_assert_eq!(s.latched(), held);
            let c = s.contribution(&r, a, force);
            if held {
                prop_assert_eq!(c, 0.0);
                prop_assert_eq!(s.share_for(&r, a), 0.0);
            } else {
                prop_assert_eq!(c, r.contribution(a, force));
            }
            s.record(&r, c, dt);
        }
        s.reset();
        prop_assert!(!s.latched());
    }
}
