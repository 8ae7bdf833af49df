//! Identification of the velocity loop `ω/u = g / (s² + b s + c) · e^{−sτ}` from sweep data
//! (the paper's 1–7 Hz sweep at 45 r/min, section 4.4).
//!
//! Method: state-variable filtering. Both signals pass through `F(s) = λ² / (s + λ)²` and its
//! products with `s` and `s²` (Tustin), which turns the differential equation into the linear
//! regression `ÿ_F = −b ẏ_F − c y_F + g u_F` without differentiating noisy data; `b, c, g`
//! follow by least squares (SVD). The transport delay is found by a grid search over delays of a
//! tenth of a sample (the command is shifted by linear interpolation), keeping the fit whose
//! simulated output matches the measured speed best.

use nalgebra::{DMatrix, DVector};

use crate::control::filters::{lag_power, Iir, TransferFunction};
use crate::error::{check_range, Error, Result};

/// The identified loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identified {
    /// Gain g (1/s²).
    pub g: f64,
    /// Damping coefficient b (1/s).
    pub b: f64,
    /// Stiffness coefficient c (1/s²).
    pub c: f64,
    /// Transport delay τ (s).
    pub delay: f64,
    /// RMS of (simulated − measured speed) over the RMS of the measured speed, after the
    /// first `settle` seconds.
    pub residual: f64,
}

/// Settings of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifySettings {
    /// Corner λ of the state-variable filter (rad/s).
    pub filter_corner: f64,
    /// Largest delay searched (s).
    pub max_delay: f64,
    /// Initial time excluded from the fit (s), for the filters' and the loop's transients.
    pub settle: f64,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        Self {
            filter_corner: 150.0,
            max_delay: 0.02,
            settle: 0.2,
        }
    }
}

fn filtered(signal: &[f64], tf: &TransferFunction, dt: f64) -> Vec<f64> {
    let mut f = Iir::tustin(tf, dt);
    signal.iter().map(|&x| f.step(x)).collect()
}

/// Output of `g / (s² + b s + c)` driven by `u` (Tustin), started at rest.
fn simulate(u: &[f64], g: f64, b: f64, c: f64, dt: f64) -> Vec<f64> {
    filtered(
        u,
        &TransferFunction {
            num: vec![g],
            den: vec![c, b, 1.0],
        },
        dt,
    )
}

fn shifted(u: &[f64], samples: f64) -> Vec<f64> {
    (0..u.len())
        .map(|i| {
            let x = i as f64 - samples;
            if x <= 0.0 {
                u[0]
            } else {
                let k = x.floor() as usize;
                let s = x - k as f64;
                if k + 1 < u.len() {
                    u[k] + s * (u[k + 1] - u[k])
                } else {
                    u[u.len() - 1]
                }
            }
        })
        .collect()
}

fn fit(u: &[f64], y: &[f64], dt: f64, lambda: f64, start: usize) -> Option<(f64, f64, f64)> {
    let den = lag_power(1.0 / lambda, 2);
    let base = |num: Vec<f64>| TransferFunction {
        num,
        den: den.clone(),
    };
    let y0 = filtered(y, &base(vec![1.0]), dt);
    let y1 = filtered(y, &base(vec![0.0, 1.0]), dt);
    let y2 = filtered(y, &base(vec![0.0, 0.0, 1.0]), dt);
    let u0 = filtered(u, &base(vec![1.0]), dt);
    let rows = y.len() - start;
    let a = DMatrix::from_fn(rows, 3, |r, col| {
        let i = r + start;
        match col {
            0 => -y1[i],
            1 => -y0[i],
            _ => u0[i],
        }
    });
    let rhs = DVector::from_fn(rows, |r, _| y2[r + start]);
    let solution = a.svd(true, true).solve(&rhs, 1e-12).ok()?;
    Some((solution[0], solution[1], solution[2]))
}

/// Fits the velocity loop to samples `t` (s, uniform), `command` and `speed` (rad/s).
pub fn identify_velocity_loop(
    t: &[f64],
    command: &[f64],
    speed: &[f64],
    settings: &IdentifySettings,
) -> Result<Identified> {
    if t.len() != command.len() || t.len() != speed.len() {
        return Err(Error::invalid(
            "identify_velocity_loop",
            format!(
                "t, command and speed must have the same length, got {}, {} and {}",
                t.len(),
                command.len(),
                speed.len()
            ),
        ));
    }
    check_range("filter_corner", settings.filter_corner, 1.0, 1e5)?;
    check_range("max_delay", settings.max_delay, 0.0, 1.0)?;
    check_range("settle", settings.settle, 0.0, 1e4)?;
    if t.len() < 100 {
        return Err(Error::invalid(
            "t",
            format!("needs at least 100 samples, got {}", t.len()),
        ));
    }
    for (name, v) in [("t", t), ("command", command), ("speed", speed)] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NotFinite {
                name: format!("{name}[{i}]"),
                value: v[i],
            });
        }
    }
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if dt <= 0.0
        || t.windows(2)
            .any(|w| ((w[1] - w[0]) - dt).abs() > 1e-6 * dt.max(1e-9))
    {
        return Err(Error::invalid(
            "t",
            "samples must be uniformly spaced and increasing",
        ));
    }
    let start = ((settings.settle / dt).ceil() as usize).min(t.len() - 10);
    let measured_rms =
        (speed[start..].iter().map(|v| v * v).sum::<f64>() / (speed.len() - start) as f64).sqrt();
    if measured_rms == 0.0 {
        return Err(Error::invalid(
            "speed",
            "the measured speed is identically zero",
        ));
    }
    let steps = (settings.max_delay / dt * 10.0).round() as usize;
    let mut best: Option<Identified> = None;
    for k in 0..=steps {
        let samples = k as f64 / 10.0;
        let u = shifted(command, samples);
        let Some((b, c, g)) = fit(&u, speed, dt, settings.filter_corner, start) else {
            continue;
        };
        if !(b > 0.0 && c > 0.0 && g.is_finite()) {
            continue;
        }
        let sim = simulate(&u, g, b, c, dt);
        let err = (sim[start..]
            .iter()
            .zip(&speed[start..])
            .map(|(a, m)| (a - m) * (a - m))
            .sum::<f64>()
            / (speed.len() - start) as f64)
            .sqrt()
            / measured_rms;
        if best.is_none_or(|bst| err < bst.residual) {
            best = Some(Identified {
                g,
                b,
                c,
                delay: samples * dt,
                residual: err,
            });
        }
    }
    best.ok_or_else(|| {
        Error::invalid(
            "identify_velocity_loop",
            "no stable second-order model fits the data (is the command exciting the loop?)",
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn recovers_a_known_model_from_noisy_data() {
        let (g, b, c, delay) = (23490.0, 198.1, 23520.0, 0.004);
        let dt = 1e-3;
        let n = 6000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let tau = std::f64::consts::TAU;
        let u: Vec<f64> = t
            .iter()
            .map(|&s| 4.71 * (tau * (s + 0.5 * s * s)).sin())
            .collect();
        let clean = simulate(&shifted(&u, delay / dt), g, b, c, dt);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.05).unwrap();
        let y: Vec<f64> = clean.iter().map(|v| v + noise.sample(&mut rng)).collect();
        let id = identify_velocity_loop(&t, &u, &y, &IdentifySettings::default()).unwrap();
        for (name, got, want) in [("g", id.g, g), ("b", id.b, b), ("c", id.c, c)] {
            assert!((got / want - 1.0).abs() < 0.02, "{name}: {got} vs {want}");
        }
        assert!((id.delay - delay).abs() < 2e-4, "{id:?}");
        assert!(id.residual < 0.05, "{id:?}");
    }

    #[test]
    fn bad_inputs_are_rejected() {
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 1e-3).collect();
        let s = IdentifySettings::default();
        assert!(identify_velocity_loop(&t, &t[..100], &t, &s).is_err());
        let mut bad = t.clone();
        bad[10] = f64::NAN;
        assert!(identify_velocity_loop(&t, &bad, &t, &s)
            .unwrap_err()
            .to_string()
            .contains("command[10]"));
        let zeros = vec![0.0; 200];
        assert!(identify_velocity_loop(&t, &t, &zeros, &s).is_err());
    }
}
