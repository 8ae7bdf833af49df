//! Closed-loop checks of the controllers on the simulated plant.

use exo_core::control::dob::{Dob, DobSettings, WithDob};
use exo_core::control::ffpd::{place_poles, Ffpd, FfpdGains};
use exo_core::control::filters::Iir;
use exo_core::control::{Controller, Measurement, NominalModel, OpenLoop};
use exo_core::env::{EnvConfig, ReferenceSpec};
use exo_core::params::PlantParams;
use exo_core::plant::Plant;
use exo_core::reference::Reference;
use exo_core::rollout::run_episode;
use nalgebra::Complex;
use std::f64::consts::TAU;

/// Slowest decay rate of `e(t)`, by a straight-line fit of ln|e| over [t0, t1].
fn decay_rate(t: &[f64], e: &[f64], t0: f64, t1: f64) -> f64 {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(e)
        .filter(|(&ti, _)| ti >= t0 && ti <= t1)
        .map(|(&ti, &ei)| (ti, ei.abs().ln()))
        .collect();
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (num, den) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    -num / den
}

/// FFPD closed around its design model: `θ̇ = Ĝ2 u` (Tustin, 10 kHz), `F = K̂ r_m θ`.
fn ffpd_on_design_model(
    ffpd: &mut Ffpd,
    model: &NominalModel,
    target: f64,
    seconds: f64,
) -> (Vec<f64>, Vec<f64>) {
    let dt = 1e-4;
    let mut loop_tf = Iir::tustin(&model.velocity_loop(), dt);
    let (mut angle, mut speed) = (0.0, 0.0);
    let start_force = 5.0;
    let (mut t, mut e) = (Vec::new(), Vec::new());
    for k in 0..(seconds / dt) as usize {
        let force = start_force + model.stiffness * model.sheave_radius * angle;
        t.push(k as f64 * dt);
        e.push(force - target);
        let m = Measurement {
            force,
            reference: [target, 0.0, 0.0, 0.0],
            speed,
            command: 0.0,
        };
        let u = ffpd.command(&m);
        let new_speed = loop_tf.step(u);
        angle += 0.5 * (speed + new_speed) * dt;
        speed = new_speed;
    }
    (t, e)
}

#[test]
fn ffpd_gives_the_requested_closed_loop_poles() {
    let model = NominalModel::paper();
    for (slow, others) in [(20.0, [80.0, 98.1]), (35.0, [70.0, 93.1])] {
        let poles = [slow, others[0], others[1]].map(|x| Complex::new(x, 0.0));
        let (kp, kd) = place_poles(poles, &model).unwrap();
        let gains = FfpdGains {
            kp,
            kd,
            tau_d: 0.0,
            feedforward: 1.0,
        };
        let mut ffpd = Ffpd::new(model, gains, 1e-4).unwrap();
        let (t, e) = ffpd_on_design_model(&mut ffpd, &model, 40.0, 0.5);
        let rate = decay_rate(&t, &e, 4.0 / others[0], 7.0 / slow);
        println!(
            "poles {slow}, {}, {}: fitted slowest decay {rate:.3} 1/s",
            others[0], others[1]
        );
        assert!(
            (rate / slow - 1.0).abs() < 0.05,
            "decay {rate} vs pole {slow}"
        );
    }
}

/// Speed response of the servo (no load) to a sine command of `f` Hz through `controller`.
fn inner_loop_response(
    params: &PlantParams,
    controller: &mut dyn Controller,
    f: f64,
) -> Complex<f64> {
    let mut config = EnvConfig::default();
    config.params = PlantParams {
        slack: 0.05,
        force_noise: 0.0,
        ..*params
    };
    config.pretension = None;
    let amplitude = 1.0;
    config.reference =
        ReferenceSpec::Fixed(Reference::sweep_with(f, f, 100.0, amplitude, 0.0).unwrap());
    config.episode_seconds = Some(1.0 + 5.0 / f);
    let trace = run_episode(&config, controller, 0).unwrap();
    let w = TAU * f;
    let (mut s, mut c, mut n) = (0.0, 0.0, 0.0);
    for (&t, &y) in trace.time.iter().zip(&trace.speed) {
        if t >= 1.0 {
            s += y * (w * t).sin();
            c += y * (w * t).cos();
            n += 1.0;
        }
    }
    Complex::new(2.0 * s / n, 2.0 * c / n) / amplitude
}

#[test]
fn dob_keeps_the_perturbed_inner_loop_close_to_the_nominal_model() {
    let model = NominalModel::paper();
    let nominal = model.velocity_loop();
    let settings = DobSettings {
        tau_q: 0.003,
        slack_force: 0.0,
        ..DobSettings::default()
    };
    let base = PlantParams {
        loop_delay: 0.0,
        ..PlantParams::default()
    };
    for (wn, zeta) in [(0.8, 0.8), (1.2, 1.2), (0.8, 1.2), (1.2, 0.8)] {
        let params = PlantParams {
            loop_omega_n: base.loop_omega_n * wn,
            loop_zeta: base.loop_zeta * zeta,
            ..base
        };
        let (mut with_dob, mut without) = (0.0f64, 0.0f64);
        for f in [1.0, 3.0, 5.0, 7.0] {
            // The command is held over each 1 ms control period: half a period of delay.
            let w = TAU * f;
            let target = nominal.response(w) * Complex::new(0.0, -w * 0.5e-3).exp();
            let mut plain = OpenLoop;
            let mut observed = WithDob {
                outer: OpenLoop,
                dob: Dob::new(&model, settings, 1e-3).unwrap(),
            };
            let g_plain = inner_loop_response(&params, &mut plain, f);
            let g_dob = inner_loop_response(&params, &mut observed, f);
            without = without.max((g_plain - target).norm() / target.norm());
            with_dob = with_dob.max((g_dob - target).norm() / target.norm());
        }
        println!("ω_n ×{wn}, ζ ×{zeta}: worst error to Ĝ2 over 1–7 Hz {without:.4} without, {with_dob:.4} with DOB");
        assert!(with_dob < without, "DOB {with_dob} vs plain {without}");
    }
}

#[test]
fn dob_removes_the_speed_error_of_a_constant_load_torque() {
    let params = PlantParams {
        loop_delay: 0.0,
        slack: 0.05,
        ..PlantParams::default()
    };
    let model = NominalModel::paper();
    let settings = DobSettings {
        tau_q: 0.003,
        slack_force: 0.0,
        ..DobSettings::default()
    };
    let dt_control = 1e-3;
    // Position lag behind a constant 3 rad/s command after a constant 120 N (0.6 N·m at the
    // motor) load appears, with and without the observer.
    let run = |use_dob: bool| -> f64 {
        let mut plant = Plant::new(&params, 1e-4).unwrap();
        let mut dob = Dob::new(&model, settings, dt_control).unwrap();
        let command = 3.0;
        let mut ideal = 0.0;
        let mut applied = command;
        let mut last_angle = 0.0;
        for k in 0..2000 {
            let load = if k >= 500 { 120.0 } else { 0.0 };
            for _ in 0..10 {
                let lever = params.sheave_radius / params.gear_ratio;
                plant.servo.step(
                    &exo_core::servo::ServoGains::new(&params),
                    applied,
                    load,
                    0.0,
                    lever,
                    1e-4,
                );
            }
            let angle = plant.output_angle();
            let speed = (angle - last_angle) / dt_control;
            last_angle = angle;
            ideal += command * params.loop_gain * dt_control;
            let m = Measurement {
                force: 0.0,
                reference: [command, 0.0, 0.0, 0.0],
                speed,
                command: applied,
            };
            applied = if use_dob {
                dob.apply(command, &m)
            } else {
                command
            };
        }
        ideal - plant.output_angle()
    };
    let (with_dob, without) = (run(true), run(false));
    println!("position lag after the load: {without:.4} rad without, {with_dob:.4} rad with DOB");
    assert!(
        with_dob.abs() < 0.2 * without.abs(),
        "{with_dob} vs {without}"
    );
}

#[test]
fn presets_track_the_nominal_knee_in_the_papers_order() {
    let config = EnvConfig::default();
    let rmse = |name: &str| {
        let mut c = exo_core::control::preset::build(name, 1e-3, &[]).unwrap();
        let t = run_episode(&config, c.as_mut(), 0).unwrap();
        let n = t.force.len() as f64;
        (t.force
            .iter()
            .zip(&t.force_ref)
            .map(|(f, r)| (f - r).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    let (pd, ffpd, dob_ffpd) = (rmse("pd"), rmse("ffpd"), rmse("dob_ffpd"));
    println!("RMSE: PD {pd:.2} N, FFPD {ffpd:.2} N, DOB+FFPD {dob_ffpd:.2} N");
    assert!(dob_ffpd < ffpd && ffpd < pd);
}

#[test]
fn zero_residual_reproduces_the_base_policy_bit_for_bit() {
    use exo_core::env::{ForceEnv, Residual};
    use exo_core::randomize::Randomization;
    let mut plain = EnvConfig::default();
    plain.randomization = Randomization::training();
    plain.episode_seconds = Some(0.4);
    let residual = EnvConfig {
        residual: Some(Residual::default()),
        ..plain.clone()
    };
    let mut a = ForceEnv::new(plain.clone()).unwrap();
    let mut b = ForceEnv::new(residual.clone()).unwrap();
    let mut policy = exo_core::control::preset::build("dob_ffpd", plain.control_dt, &[]).unwrap();
    let layout = plain.observation_layout();
    let (mut oa, mut ob) = (
        vec![0.0f32; plain.observation_dim()],
        vec![0.0f32; residual.observation_dim()],
    );
    a.reset(Some(5), &[], &mut oa).unwrap();
    b.reset(Some(5), &[], &mut ob).unwrap();
    policy.reset();
    let dim = plain.observation_dim();
    for step in 0..2000 {
        assert_eq!(&oa[..], &ob[..dim], "step {step}");
        let action = policy.action(&layout.decode(&oa)) as f32 as f64;
        assert_eq!(ob[dim] as f64, action, "observed base command, step {step}");
        let ra = a.step(action, &mut oa).unwrap();
        let rb = b.step(0.0, &mut ob).unwrap();
        assert_eq!(ra, rb, "step {step}");
        if ra.terminated || ra.truncated {
            a.reset(None, &[], &mut oa).unwrap();
            b.reset(None, &[], &mut ob).unwrap();
            policy.reset();
        }
    }
}
