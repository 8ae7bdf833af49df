//! Identification of the velocity loop `ω/u = g / (s² + b s + c) · e^{−sτ}` from sweep data
//! (the paper's 1–7 Hz sweep at 45 r/min, section 4.4).
//!
//! Method: state-variable filtering. Both signals pass through `F(s) = λ² / (s + λ)²` and its
//! products with `s` and `s²` (Tustin), which turns the differential equation into the linear
//! regression `ÿ_F = −b ẏ_F − c y_F + g u_F` without differentiating noisy data. Least squares
//! alone is biased when the speed is noisy (the regressors `ẏ_F, y_F` carry the noise: on the
//! 1–7 Hz sweep with output noise of 1 % of the amplitude, `g, b, c` come out about 2 % low), so
//! the least-squares fit only starts an output-error fit: Gauss–Newton (with Levenberg damping)
//! on the error between the measured speed and the model's simulated response to the command,
//! the maximum-likelihood estimate under white output noise, whose regressors — the output's
//! sensitivities to `g, b, c`, simulated too — carry no measurement noise. The transport delay
//! is found first, by a grid search over delays of a tenth of a sample (the command is shifted
//! by linear interpolation), keeping the least-squares fit whose simulated output matches the
//! measured speed best; the output-error fit then runs at that delay.
//!
//! What a record can tell: on a band well below ω_n, as the paper's 1–7 Hz sweep is, a longer
//! delay and proportionally larger `g, b, c` explain the data almost equally well, so with noise
//! a single record scatters along that direction (by about 1 % in `g, b, c` with the delay
//! known, more with it searched) while `g/c` and the in-band response stay tight; a sweep that
//! reaches past ω_n separates them.

use nalgebra::{DMatrix, DVector};

use crate::control::filters::{lag_power, Iir, TransferFunction};
use crate::error::{check_range, Error, Result};
use crate::interrupt::Poll;

/// Most samples a fit takes (10 s at 1 MHz; the fit's matrices need about 100 bytes each).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Most delays tried by the grid search: a tenth of a sample apart up to this many, spread
/// evenly over `[0, max_delay]` beyond (so that the work does not grow with the sample rate).
pub const MAX_DELAY_GRID: usize = 2000;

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

/// Samples filtered between two looks at the interruption poll (a record may hold millions).
const POLL_CHUNK: usize = 1 << 14;

fn filtered(signal: &[f64], tf: &TransferFunction, dt: f64, poll: &mut Poll) -> Result<Vec<f64>> {
    let mut f = Iir::tustin(tf, dt);
    let mut out = Vec::with_capacity(signal.len());
    for chunk in signal.chunks(POLL_CHUNK) {
        poll.check()?;
        out.extend(chunk.iter().map(|&x| f.step(x)));
    }
    Ok(out)
}

/// Output of `g / (s² + b s + c)` driven by `u` (Tustin), started at rest.
fn simulate(u: &[f64], g: f64, b: f64, c: f64, dt: f64, poll: &mut Poll) -> Result<Vec<f64>> {
    filtered(
        u,
        &TransferFunction {
            num: vec![g],
            den: vec![c, b, 1.0],
        },
        dt,
        poll,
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

/// The measured speed through the state-variable filter and its products with `s` and `s²`
/// (the same for every delay tried).
struct FilteredSpeed {
    y0: Vec<f64>,
    y1: Vec<f64>,
    y2: Vec<f64>,
}

fn state_variable_filter(lambda: f64, num: Vec<f64>) -> TransferFunction {
    TransferFunction {
        num,
        den: lag_power(1.0 / lambda, 2),
    }
}

impl FilteredSpeed {
    fn new(y: &[f64], dt: f64, lambda: f64, poll: &mut Poll) -> Result<Self> {
        let base = |num| state_variable_filter(lambda, num);
        Ok(Self {
            y0: filtered(y, &base(vec![1.0]), dt, poll)?,
            y1: filtered(y, &base(vec![0.0, 1.0]), dt, poll)?,
            y2: filtered(y, &base(vec![0.0, 0.0, 1.0]), dt, poll)?,
        })
    }
}

/// The least-squares fit of the filtered regression for command `u`; `Ok(None)` where it has
/// no solution.
fn fit(
    u: &[f64],
    y: &FilteredSpeed,
    dt: f64,
    lambda: f64,
    start: usize,
    poll: &mut Poll,
) -> Result<Option<(f64, f64, f64)>> {
    let u0 = filtered(u, &state_variable_filter(lambda, vec![1.0]), dt, poll)?;
    let rows = u.len() - start;
    let a = DMatrix::from_fn(rows, 3, |r, col| {
        let i = r + start;
        match col {
            0 => -y.y1[i],
            1 => -y.y0[i],
            _ => u0[i],
        }
    });
    let rhs = DVector::from_fn(rows, |r, _| y.y2[r + start]);
    poll.check()?;
    let Ok(solution) = a.svd(true, true).solve(&rhs, 1e-12) else {
        return Ok(None);
    };
    Ok(Some((solution[0], solution[1], solution[2])))
}

/// Output-error iterations after the least-squares start.
const OE_ITERATIONS: usize = 20;

/// Sum of squared output errors after `start`.
fn output_error(
    u: &[f64],
    y: &[f64],
    (b, c, g): (f64, f64, f64),
    dt: f64,
    start: usize,
    poll: &mut Poll,
) -> Result<f64> {
    Ok(simulate(u, g, b, c, dt, poll)?[start..]
        .iter()
        .zip(&y[start..])
        .map(|(s, m)| (m - s) * (m - s))
        .sum())
}

/// Refines `(b, c, g)` by Gauss–Newton on the output error (Levenberg-damped, each step kept
/// only if it lowers the error).
fn refine_output_error(
    u: &[f64],
    y: &[f64],
    mut theta: (f64, f64, f64),
    dt: f64,
    start: usize,
    poll: &mut Poll,
) -> Result<(f64, f64, f64)> {
    let mut cost = output_error(u, y, theta, dt, start, poll)?;
    let mut damping = 1e-6;
    for _ in 0..OE_ITERATIONS {
        poll.check()?;
        let (b, c, g) = theta;
        let den = vec![c, b, 1.0];
        let sim = simulate(u, g, b, c, dt, poll)?;
        // Sensitivities of y = g/(s² + bs + c)·u: ∂y/∂b = −s y/D, ∂y/∂c = −y/D, ∂y/∂g = y/g.
        let mut per_den = |num: Vec<f64>| {
            filtered(
                &sim,
                &TransferFunction {
                    num,
                    den: den.clone(),
                },
                dt,
                poll,
            )
        };
        let db = per_den(vec![0.0, -1.0])?;
        let dc = per_den(vec![-1.0])?;
        let rows = y.len() - start;
        let j = DMatrix::from_fn(rows, 3, |r, col| {
            let i = r + start;
            match col {
                0 => db[i],
                1 => dc[i],
                _ => sim[i] / g,
            }
        });
        let e = DVector::from_fn(rows, |r, _| y[r + start] - sim[r + start]);
        let jtj = j.transpose() * &j;
        let jte = j.transpose() * e;
        let mut improved = false;
        while damping < 1e6 {
            let mut h = jtj.clone();
            for k in 0..3 {
                h[(k, k)] *= 1.0 + damping;
            }
            let Some(step) = h.lu().solve(&jte) else {
                damping *= 10.0;
                continue;
            };
            let next = (b + step[0], c + step[1], g + step[2]);
            let next_cost = if next.0 > 0.0 && next.1 > 0.0 && next.2.is_finite() {
                output_error(u, y, next, dt, start, poll)?
            } else {
                f64::INFINITY
            };
            if next_cost < cost {
                let converged = (cost - next_cost) <= 1e-12 * cost;
                theta = next;
                cost = next_cost;
                damping = (damping / 10.0).max(1e-9);
                improved = !converged;
                break;
            }
            damping *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Ok(theta)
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
    if t.len() < 100 || t.len() > MAX_SAMPLES {
        return Err(Error::invalid(
            "t",
            format!(
                "needs 100 to {MAX_SAMPLES} samples (the fit holds several copies of them), \
                 got {}",
                t.len()
            ),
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
    let residual = |u: &[f64], (b, c, g): (f64, f64, f64), poll: &mut Poll| -> Result<f64> {
        Ok(
            (output_error(u, speed, (b, c, g), dt, start, poll)? / (speed.len() - start) as f64)
                .sqrt()
                / measured_rms,
        )
    };
    // The delay by least squares over the grid (the biased fit still places the delay well),
    // then the output-error fit at that delay.
    let fine = (settings.max_delay / dt * 10.0).round();
    let (steps, spacing) = if fine <= MAX_DELAY_GRID as f64 {
        (fine as usize, 0.1)
    } else {
        let span = settings.max_delay / dt;
        (MAX_DELAY_GRID, span / MAX_DELAY_GRID as f64)
    };
    let mut poll = Poll::every(1);
    let filtered_speed = FilteredSpeed::new(speed, dt, settings.filter_corner, &mut poll)?;
    let mut best: Option<(f64, (f64, f64, f64), f64)> = None;
    for k in 0..=steps {
        poll.check()?;
        let samples = if spacing == 0.1 {
            k as f64 / 10.0
        } else {
            k as f64 * spacing
        };
        let u = shifted(command, samples);
        let Some(theta) = fit(
            &u,
            &filtered_speed,
            dt,
            settings.filter_corner,
            start,
            &mut poll,
        )?
        else {
            continue;
        };
        if !(theta.0 > 0.0 && theta.1 > 0.0 && theta.2.is_finite()) {
            continue;
        }
        let err = residual(&u, theta, &mut poll)?;
        if best.is_none_or(|(_, _, e)| err < e) {
            best = Some((samples, theta, err));
        }
    }
    let Some((samples, theta, _)) = best else {
        return Err(Error::invalid(
            "identify_velocity_loop",
            "no stable second-order model fits the data (is the command exciting the loop?)",
        ));
    };
    let u = shifted(command, samples);
    let (b, c, g) = refine_output_error(&u, speed, theta, dt, start, &mut poll)?;
    Ok(Identified {
        g,
        b,
        c,
        delay: samples * dt,
        residual: residual(&u, (b, c, g), &mut poll)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn recovers_a_known_model_and_its_delay_from_a_wide_noisy_sweep() {
        // 1–40 Hz, past ω_n = 24 Hz, so that the delay and the resonance are told apart.
        let (g, b, c, delay) = (23490.0, 198.1, 23520.0, 0.004);
        let dt = 1e-3;
        let t: Vec<f64> = (0..6000).map(|i| i as f64 * dt).collect();
        let tau = std::f64::consts::TAU;
        let u: Vec<f64> = t
            .iter()
            .map(|&s| 4.71 * (tau * (s + 3.25 * s * s)).sin())
            .collect();
        let clean = simulate(&shifted(&u, delay / dt), g, b, c, dt, &mut Poll::new()).unwrap();
        let noise = Normal::new(0.0, 0.05).unwrap();
        for seed in 0..4 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let y: Vec<f64> = clean.iter().map(|v| v + noise.sample(&mut rng)).collect();
            let id = identify_velocity_loop(&t, &u, &y, &IdentifySettings::default()).unwrap();
            assert!((id.delay - delay).abs() < 1.5e-4, "seed {seed}: {id:?}");
            assert!(id.residual < 0.05, "{id:?}");
            for (got, want) in [(id.g, g), (id.b, b), (id.c, c)] {
                assert!((got / want - 1.0).abs() < 0.015, "seed {seed}: {id:?}");
            }
        }
    }

    /// The paper's 1–7 Hz sweep at 45 r/min through Eq. (27), sampled at 1 kHz.
    fn sweep(delay: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let dt = 1e-3;
        let t: Vec<f64> = (0..6000).map(|i| i as f64 * dt).collect();
        let tau = std::f64::consts::TAU;
        let u: Vec<f64> = t
            .iter()
            .map(|&s| 4.71 * (tau * (s + 0.5 * s * s)).sin())
            .collect();
        let y = simulate(
            &shifted(&u, delay / dt),
            23490.0,
            198.1,
            23520.0,
            dt,
            &mut Poll::new(),
        )
        .unwrap();
        (t, u, y)
    }

    #[test]
    fn noisy_speed_does_not_bias_the_estimate() {
        let (t, u, clean) = sweep(0.0);
        let settings = IdentifySettings {
            max_delay: 0.0,
            ..IdentifySettings::default()
        };
        let truth = [23490.0, 198.1, 23520.0];
        let exact = identify_velocity_loop(&t, &u, &clean, &settings).unwrap();
        for (got, want) in [exact.g, exact.b, exact.c].into_iter().zip(truth) {
            assert!((got / want - 1.0).abs() < 2e-3, "noise-free: {exact:?}");
        }
        // Output noise of 1 % of the amplitude, twelve records. One record scatters by about 1 %
        // along g, b, c together (the band 1–7 Hz lies well below ω_n, so their common scale is
        // weakly determined) while g/c is fixed to 0.1 %; the mean shows the bias: least squares
        // alone comes out about 2 % low on all three, the output-error fit within 0.5 %.
        let noise = Normal::new(0.0, 0.0471).unwrap();
        let seeds = 12;
        let start = (settings.settle / 1e-3) as usize;
        let (mut mean, mut mean_ls) = ([0.0; 3], [0.0; 3]);
        for seed in 0..seeds {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let y: Vec<f64> = clean.iter().map(|v| v + noise.sample(&mut rng)).collect();
            let id = identify_velocity_loop(&t, &u, &y, &settings).unwrap();
            let mut poll = Poll::new();
            let speed = FilteredSpeed::new(&y, 1e-3, settings.filter_corner, &mut poll).unwrap();
            let (b, c, g) = fit(&u, &speed, 1e-3, settings.filter_corner, start, &mut poll)
                .unwrap()
                .unwrap();
            for k in 0..3 {
                mean[k] += [id.g, id.b, id.c][k] / truth[k] / seeds as f64;
                mean_ls[k] += [g, b, c][k] / truth[k] / seeds as f64;
            }
            assert!(
                ((id.g / id.c) / (truth[0] / truth[2]) - 1.0).abs() < 1e-3,
                "{id:?}"
            );
            for (got, want) in [id.g, id.b, id.c].into_iter().zip(truth) {
                assert!((got / want - 1.0).abs() < 0.03, "seed {seed}: {id:?}");
            }
        }
        for k in 0..3 {
            assert!(
                (mean[k] - 1.0).abs() < 5e-3,
                "output error, mean/truth {mean:?}"
            );
            assert!(
                mean_ls[k] < 0.99,
                "least squares alone, mean/truth {mean_ls:?}"
            );
        }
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
