//! Reference profiles (model.md 7): each gives its value and first three time derivatives
//! analytically, `[F, Ḟ, F̈, F⃛]`, so that feedforward controllers can use them.
//!
//! - [`Reference::knee`]: the paper's command shape, average knee-flexion assist force at
//!   4.5 km/h — a broad peak in 0–0.4 s and two fast peaks in 0.8–1.1 s per gait cycle. The
//!   measured curve is not published; this is a synthetic, smooth curve with that shape (sum of
//!   Gaussian bumps on the 5 N pre-tension, repeated every gait period).
//! - [`Reference::hip`], [`Reference::ankle`]: one peak per gait cycle.
//! - [`Reference::sweep`]: linear chirp, by default the paper's 1–7 Hz speed sweep at 45 r/min.
//! - [`Reference::step`]: a step with a C³ (septic smoothstep) rise.
//! - [`Reference::multisine`]: a random multisine in a band.
//! - [`Reference::random_gait`]: a random gait profile (1 to a few peaks of random timing, width
//!   and height on a random cycle), for training and testing beyond the three gait shapes.
//! - [`Reference::table`]: a user's samples, smoothed by a Gaussian kernel of width σ so that
//!   every derivative exists (features shorter than σ are attenuated).

mod random;
mod spec;

use rand::{Rng, RngExt};

pub use random::RandomGait;
pub use spec::{ReferenceSpec, REFERENCE_NAMES};

use crate::error::{check_range, Error, Result};

/// Value and its first three derivatives.
pub type Derivatives = [f64; 4];

/// One Gaussian bump `amplitude · exp(−(t − center)² / (2 width²))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Time of the peak within the cycle (s).
    pub center: f64,
    /// Standard deviation of the bump (s).
    pub width: f64,
    /// Height above the base (N).
    pub amplitude: f64,
}

/// A periodic gait profile: base plus peaks, repeated every period.
#[derive(Debug, Clone, PartialEq)]
pub struct Gait {
    pub period: f64,
    pub base: f64,
    pub peaks: Vec<Peak>,
}

impl Gait {
    /// `t − center` wrapped into [−period/2, period/2).
    #[inline]
    fn wrapped_offset(&self, t: f64, center: f64) -> f64 {
        let half = 0.5 * self.period;
        let shifted = t - center + half;
        shifted - self.period * (shifted / self.period).floor() - half
    }

    /// Value and its first three derivatives at time `t` (s).
    #[inline]
    pub fn eval(&self, t: f64) -> Derivatives {
        // Peaks are at most a twelfth of the period wide (checked by `Reference::gait`), so the
        // other repetitions of a peak contribute less than e^{-18} of it.
        let mut d = [self.base, 0.0, 0.0, 0.0];
        for p in &self.peaks {
            let offset = self.wrapped_offset(t, p.center);
            // Beyond 8 widths a bump is below e^{-32} of its height: skip the exp.
            if offset.abs() < 8.0 * p.width {
                add(&mut d, gaussian(offset, 0.0, p.width, p.amplitude));
            }
        }
        d
    }

    /// The least value near the negative peaks and where it is `(t, value)`, `t` within the
    /// cycle; `None` without negative peaks (positive peaks only raise the profile above its
    /// base). Found on a grid of a 32nd of a width within six widths of each negative peak
    /// (beyond, a peak is below e^{-18} of its height), refined by Newton steps on the slope.
    pub fn lowest_dip(&self) -> Option<(f64, f64)> {
        let mut lowest: Option<(f64, f64)> = None;
        for p in self.peaks.iter().filter(|p| p.amplitude < 0.0) {
            let h = p.width / 32.0;
            let mut best = (0.0, f64::INFINITY);
            for k in -192..=192 {
                let t = p.center + f64::from(k) * h;
                let v = self.value(t);
                if v < best.1 {
                    best = (t.rem_euclid(self.period), v);
                }
            }
            let mut t = best.0;
            for _ in 0..8 {
                let d = self.eval(t);
                if d[2] <= 0.0 {
                    break;
                }
                t -= (d[1] / d[2]).clamp(-h, h);
            }
            let refined = (t.rem_euclid(self.period), self.value(t));
            for candidate in [best, refined] {
                if lowest.is_none_or(|l| candidate.1 < l.1) {
                    lowest = Some(candidate);
                }
            }
        }
        lowest
    }

    /// Value at time `t` (s).
    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        let mut v = self.base;
        for p in &self.peaks {
            let offset = self.wrapped_offset(t, p.center);
            if offset.abs() < 8.0 * p.width {
                let z = offset / p.width;
                v += p.amplitude * (-0.5 * z * z).exp();
            }
        }
        v
    }
}

/// A linear chirp `offset + amplitude · sin φ(t)`, from `f0` to `f1` over `duration`, then at `f1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    pub f0: f64,
    pub f1: f64,
    pub duration: f64,
    pub amplitude: f64,
    pub offset: f64,
}

/// A smooth step from `base` to `base + height` starting at `time`, lasting `rise_time`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub time: f64,
    pub base: f64,
    pub height: f64,
    pub rise_time: f64,
}

/// A sum of sines `offset + Σ a_i sin(2π f_i t + φ_i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Multisine {
    pub offset: f64,
    pub components: Vec<(f64, f64, f64)>,
}

/// Samples smoothed by a Gaussian kernel: `Σ_j v_j h N(t − t_j; σ)` on a uniform grid of step
/// `h = σ/2` (linear interpolation of the user's samples, held constant beyond both ends).
///
/// The grid is shared: every environment and episode of a configuration reads one copy.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    start: f64,
    step: f64,
    sigma: f64,
    values: std::sync::Arc<[f64]>,
    end: f64,
}

/// A reference profile.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    Constant(f64),
    Gait(Gait),
    Sweep(Sweep),
    Step(Step),
    Multisine(Multisine),
    Table(Table),
}

/// Gait period of the default profiles (s), within the paper's 1.1–1.2 s.
pub const GAIT_PERIOD: f64 = 1.15;
/// Pre-tension the profiles start from (N), as on the rig.
pub const PRETENSION: f64 = 5.0;
/// The paper's sweep amplitude, 45 r/min in rad/s.
pub const SWEEP_AMPLITUDE: f64 = 45.0 * std::f64::consts::TAU / 60.0;

#[inline]
fn gaussian(t: f64, center: f64, width: f64, amplitude: f64) -> Derivatives {
    let z = (t - center) / width;
    let g = amplitude * (-0.5 * z * z).exp();
    let iw = 1.0 / width;
    [
        g,
        -z * iw * g,
        (z * z - 1.0) * iw * iw * g,
        -(z * z * z - 3.0 * z) * iw * iw * iw * g,
    ]
}

#[inline]
fn add(acc: &mut Derivatives, d: Derivatives) {
    for (a, b) in acc.iter_mut().zip(d) {
        *a += b;
    }
}

/// A force profile may not ask for less than 0 N: a cable only pulls, so a negative force can
/// be neither made nor tracked. `what` says which value falls to `lowest`.
pub(crate) fn check_pulls(name: &str, what: &str, lowest: f64) -> Result<()> {
    if lowest < 0.0 {
        let shown = format!("{lowest:.4}");
        let shown = shown.trim_end_matches('0').trim_end_matches('.');
        return Err(Error::invalid(
            name,
            format!(
                "{what} is {shown} N; a force reference must stay at or above 0 N (a cable \
                 only pulls; the `sweep` is the speed profile for `open_loop`)"
            ),
        ));
    }
    Ok(())
}

impl Reference {
    /// A periodic gait profile; each peak's width must be at most `period / 12`.
    pub fn gait(period: f64, base: f64, peaks: Vec<Peak>) -> Result<Self> {
        check_range("reference.period", period, 0.05, 100.0)?;
        check_range("reference.base", base, -1e4, 1e4)?;
        if peaks.len() > 64 {
            return Err(Error::invalid(
                "reference.peaks",
                format!("at most 64 peaks, got {}", peaks.len()),
            ));
        }
        for (i, p) in peaks.iter().enumerate() {
            check_range(
                &format!("reference.peaks[{i}].center"),
                p.center,
                0.0,
                period,
            )?;
            check_range(
                &format!("reference.peaks[{i}].width"),
                p.width,
                1e-4,
                period / 12.0,
            )?;
            check_range(
                &format!("reference.peaks[{i}].amplitude"),
                p.amplitude,
                -1e4,
                1e4,
            )?;
        }
        let gait = Gait {
            period,
            base,
            peaks,
        };
        check_pulls("reference.base", "the base", base)?;
        if let Some((t, lowest)) = gait.lowest_dip() {
            check_pulls(
                "reference.peaks",
                &format!("the profile's lowest value (at {t:.4} s into the cycle)"),
                lowest,
            )?;
        }
        Ok(Self::Gait(gait))
    }

    /// Knee flexion: a broad peak in 0–0.4 s and two fast peaks of rising frequency in 0.8–1.1 s.
    pub fn knee() -> Self {
        Self::Gait(Gait {
            period: GAIT_PERIOD,
            base: PRETENSION,
            peaks: vec![
                Peak {
                    center: 0.20,
                    width: 0.070,
                    amplitude: 45.0,
                },
                Peak {
                    center: 0.87,
                    width: 0.040,
                    amplitude: 55.0,
                },
                Peak {
                    center: 1.02,
                    width: 0.028,
                    amplitude: 85.0,
                },
            ],
        })
    }

    /// Hip: one broad peak per gait cycle.
    pub fn hip() -> Self {
        Self::Gait(Gait {
            period: GAIT_PERIOD,
            base: PRETENSION,
            peaks: vec![Peak {
                center: 0.35,
                width: 0.09,
                amplitude: 60.0,
            }],
        })
    }

    /// Ankle: one push-off peak per gait cycle.
    pub fn ankle() -> Self {
        Self::Gait(Gait {
            period: GAIT_PERIOD,
            base: PRETENSION,
            peaks: vec![Peak {
                center: 0.60,
                width: 0.05,
                amplitude: 75.0,
            }],
        })
    }

    /// The paper's identification sweep: 45 r/min, 1 → 7 Hz over 6 s (a speed, rad/s).
    pub fn sweep() -> Self {
        Self::Sweep(Sweep {
            f0: 1.0,
            f1: 7.0,
            duration: 6.0,
            amplitude: SWEEP_AMPLITUDE,
            offset: 0.0,
        })
    }

    /// A linear chirp `offset + amplitude · sin φ(t)` from `f0` to `f1` Hz over `duration` s.
    pub fn sweep_with(
        f0: f64,
        f1: f64,
        duration: f64,
        amplitude: f64,
        offset: f64,
    ) -> Result<Self> {
        check_range("reference.f0", f0, 0.0, 1e3)?;
        check_range("reference.f1", f1, 0.0, 1e3)?;
        check_range("reference.duration", duration, 1e-3, 1e5)?;
        check_range("reference.amplitude", amplitude, -1e4, 1e4)?;
        check_range("reference.offset", offset, -1e4, 1e4)?;
        Ok(Self::Sweep(Sweep {
            f0,
            f1,
            duration,
            amplitude,
            offset,
        }))
    }

    /// A step of `height` from `base` at `time`, rising smoothly over `rise_time`.
    pub fn step_with(time: f64, base: f64, height: f64, rise_time: f64) -> Result<Self> {
        check_range("reference.time", time, 0.0, 1e5)?;
        check_range("reference.base", base, -1e4, 1e4)?;
        check_range("reference.height", height, -1e4, 1e4)?;
        check_range("reference.rise_time", rise_time, 1e-4, 1e3)?;
        check_pulls("reference.base", "the base", base)?;
        check_pulls("reference.height", "base + height", base + height)?;
        Ok(Self::Step(Step {
            time,
            base,
            height,
            rise_time,
        }))
    }

    /// A 40 N step at 0.5 s from the pre-tension, rising in 20 ms.
    pub fn step() -> Self {
        Self::Step(Step {
            time: 0.5,
            base: PRETENSION,
            height: 40.0,
            rise_time: 0.02,
        })
    }

    /// A random multisine of `n` components, frequencies log-uniform in `[f_low, f_high]`,
    /// random phases, amplitudes `amplitude / n` around `offset`.
    pub fn multisine<R: Rng + ?Sized>(
        n: usize,
        f_low: f64,
        f_high: f64,
        amplitude: f64,
        offset: f64,
        rng: &mut R,
    ) -> Result<Self> {
        if n == 0 || n > 64 {
            return Err(Error::OutOfRange {
                name: "reference.components".into(),
                value: n as f64,
                min: 1.0,
                max: 64.0,
            });
        }
        check_range("reference.f_low", f_low, 1e-3, 1e3)?;
        check_range("reference.f_high", f_high, f_low, 1e3)?;
        check_range("reference.amplitude", amplitude, 0.0, 1e4)?;
        check_range("reference.offset", offset, -1e4, 1e4)?;
        // The components' amplitudes add up to `amplitude`, and their phases come as close as
        // one likes to all meeting at a trough.
        check_pulls(
            "reference.offset",
            "the lowest force, offset − amplitude,",
            offset - amplitude,
        )?;
        let (a, b) = (f_low.ln(), f_high.ln());
        let components = (0..n)
            .map(|_| {
                let f = (a + rng.random::<f64>() * (b - a)).exp();
                let phase = rng.random::<f64>() * std::f64::consts::TAU;
                (amplitude / n as f64, f, phase)
            })
            .collect();
        Ok(Self::Multisine(Multisine { offset, components }))
    }

    /// A table of samples `(t_i, v_i)` smoothed with a Gaussian of width `sigma` (s).
    ///
    /// Times must be finite and strictly increasing, values finite, at least two rows.
    pub fn table(times: &[f64], values: &[f64], sigma: f64) -> Result<Self> {
        if times.len() != values.len() {
            return Err(Error::invalid(
                "reference.table",
                format!("{} times but {} values", times.len(), values.len()),
            ));
        }
        if times.len() < 2 {
            return Err(Error::invalid(
                "reference.table",
                format!("needs at least 2 rows, got {}", times.len()),
            ));
        }
        for (i, (&t, &v)) in times.iter().zip(values).enumerate() {
            check_range(&format!("reference.table time[{i}]"), t, -1e6, 1e6)?;
            check_range(&format!("reference.table value[{i}]"), v, -1e6, 1e6)?;
            check_pulls(&format!("reference.table value[{i}]"), "the value", v)?;
            if i > 0 && t <= times[i - 1] {
                return Err(Error::invalid(
                    "reference.table",
                    format!(
                        "times must be strictly increasing, but row {i} has t = {t} after t = {}",
                        times[i - 1]
                    ),
                ));
            }
        }
        let span = times[times.len() - 1] - times[0];
        check_range("reference.smoothing", sigma, 1e-4, span.max(1e-4))?;
        let step = 0.5 * sigma;
        let margin = 12.0 * sigma;
        let start = times[0] - margin;
        let n = ((span + 2.0 * margin) / step).ceil() as usize + 1;
        if n > 5_000_000 {
            return Err(Error::invalid(
                "reference.smoothing",
                format!("{sigma} s over {span} s needs {n} kernel points; use a larger smoothing"),
            ));
        }
        let mut values_grid = Vec::with_capacity(n);
        let mut k = 0;
        for j in 0..n {
            let t = start + j as f64 * step;
            let v = if t <= times[0] {
                values[0]
            } else if t >= times[times.len() - 1] {
                values[values.len() - 1]
            } else {
                while times[k + 1] < t {
                    k += 1;
                }
                let s = (t - times[k]) / (times[k + 1] - times[k]);
                values[k] + s * (values[k + 1] - values[k])
            };
            values_grid.push(v);
        }
        Ok(Self::Table(Table {
            start,
            step,
            sigma,
            values: values_grid.into(),
            end: times[times.len() - 1],
        }))
    }

    /// Period of a periodic profile.
    pub fn period(&self) -> Option<f64> {
        match self {
            Self::Gait(g) => Some(g.period),
            _ => None,
        }
    }

    /// Natural length of one run of the profile (s): three gait cycles, the sweep's duration,
    /// the table's end; `None` for profiles without one.
    pub fn natural_duration(&self) -> Option<f64> {
        match self {
            Self::Gait(g) => Some(3.0 * g.period),
            Self::Sweep(s) => Some(s.duration),
            Self::Table(t) => Some(t.end),
            Self::Step(s) => Some(s.time + s.rise_time + 1.0),
            _ => None,
        }
    }

    /// Value at time `t` (s), cheaper than [`Reference::eval`] for gait profiles.
    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        match self {
            Self::Gait(g) => g.value(t),
            _ => self.eval(t)[0],
        }
    }

    /// Value and its first three derivatives at time `t` (s).
    #[inline]
    pub fn eval(&self, t: f64) -> Derivatives {
        match self {
            Self::Constant(v) => [*v, 0.0, 0.0, 0.0],
            Self::Gait(g) => g.eval(t),
            Self::Sweep(s) => {
                let tau = std::f64::consts::TAU;
                let (phi, w, dw) = if t <= s.duration {
                    let k = (s.f1 - s.f0) / s.duration;
                    (
                        tau * (s.f0 * t + 0.5 * k * t * t),
                        tau * (s.f0 + k * t),
                        tau * k,
                    )
                } else {
                    let phi_end = tau * 0.5 * (s.f0 + s.f1) * s.duration;
                    (phi_end + tau * s.f1 * (t - s.duration), tau * s.f1, 0.0)
                };
                let (sn, cs) = phi.sin_cos();
                let a = s.amplitude;
                [
                    s.offset + a * sn,
                    a * cs * w,
                    a * (-sn * w * w + cs * dw),
                    a * (-cs * w * w * w - 3.0 * sn * w * dw),
                ]
            }
            Self::Step(s) => {
                let x = ((t - s.time) / s.rise_time).clamp(0.0, 1.0);
                if x <= 0.0 || x >= 1.0 {
                    return [
                        s.base + if x >= 1.0 { s.height } else { 0.0 },
                        0.0,
                        0.0,
                        0.0,
                    ];
                }
                // 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷: zero first to third derivatives at both ends.
                let x2 = x * x;
                let x3 = x2 * x;
                let x4 = x3 * x;
                let h = s.height;
                let r = 1.0 / s.rise_time;
                [
                    s.base + h * x4 * (35.0 - 84.0 * x + 70.0 * x2 - 20.0 * x3),
                    h * r * x3 * (140.0 - 420.0 * x + 420.0 * x2 - 140.0 * x3),
                    h * r * r * x2 * (420.0 - 1680.0 * x + 2100.0 * x2 - 840.0 * x3),
                    h * r * r * r * x * (840.0 - 5040.0 * x + 8400.0 * x2 - 4200.0 * x3),
                ]
            }
            Self::Multisine(m) => {
                let mut d = [m.offset, 0.0, 0.0, 0.0];
                for &(a, f, phase) in &m.components {
                    let w = std::f64::consts::TAU * f;
                    let (sn, cs) = (w * t + phase).sin_cos();
                    add(
                        &mut d,
                        [a * sn, a * w * cs, -a * w * w * sn, -a * w * w * w * cs],
                    );
                }
                d
            }
            Self::Table(tb) => {
                // The grid holds the end values for 12σ beyond both ends, so clamping the time to
                // 6σ inside the grid changes the result by less than e^{-18} of the end step.
                let reach = 6.0 * tb.sigma;
                let last_c = tb.start + (tb.values.len() - 1) as f64 * tb.step;
                let (lo_t, hi_t) = (tb.start + reach, last_c - reach);
                let inside = t >= lo_t && t <= hi_t;
                let tc = t.clamp(lo_t, hi_t);
                let lo = ((tc - reach - tb.start) / tb.step).floor().max(0.0) as usize;
                let hi =
                    (((tc + reach - tb.start) / tb.step).ceil() as usize).min(tb.values.len() - 1);
                let norm = tb.step / (tb.sigma * std::f64::consts::TAU.sqrt());
                let mut d = [0.0; 4];
                for j in lo..=hi {
                    let c = tb.start + j as f64 * tb.step;
                    add(&mut d, gaussian(tc, c, tb.sigma, tb.values[j] * norm));
                }
                if !inside {
                    d[1] = 0.0;
                    d[2] = 0.0;
                    d[3] = 0.0;
                }
                d
            }
        }
    }
}
