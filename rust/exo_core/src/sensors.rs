//! The force sensor and the motor encoder (model.md 4).
//!
//! Force: `F_meas = quantise(LPF(T_d(t − d_F)) + bias + N(0, σ_F²))`. The delay and the
//! first-order low-pass (exact discretisation, `α = 1 − e^{−2π f_c dt}`) run at the physics rate;
//! bias, noise and quantisation are applied when the controller samples. Encoder: the motor angle
//! quantised to `2π / 2^bits`; the controller's speed is the quantised angle differenced over one
//! control period, reported at the output shaft.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::delay::{delay_samples, DelayLine};
use crate::params::PlantParams;

/// Rounds `value` to a multiple of `step` (no rounding when `step` is 0).
#[inline]
pub fn quantise(value: f64, step: f64) -> f64 {
    if step > 0.0 {
        (value / step).round() * step
    } else {
        value
    }
}

/// One step of the first-order low-pass filter with coefficient `alpha`.
#[inline(always)]
pub(crate) fn low_pass(filtered: f64, alpha: f64, input: f64) -> f64 {
    filtered + alpha * (input - filtered)
}

/// Force sensor state.
#[derive(Debug, Clone)]
pub struct ForceSensor {
    delay: DelayLine,
    alpha: f64,
    filtered: f64,
    bias: f64,
    noise: f64,
    resolution: f64,
}

impl ForceSensor {
    /// A sensor at rest (reading zero) for physics step `dt`.
    pub fn new(p: &PlantParams, dt: f64) -> Self {
        let mut s = Self {
            delay: DelayLine::new(0, 0.0),
            alpha: 0.0,
            filtered: 0.0,
            bias: 0.0,
            noise: 0.0,
            resolution: 0.0,
        };
        s.reset(p, dt);
        s
    }

    /// Re-parameterises and empties the sensor (reuses its buffer).
    pub fn reset(&mut self, p: &PlantParams, dt: f64) {
        self.delay.reset(delay_samples(p.force_delay, dt), 0.0);
        self.alpha = 1.0 - (-std::f64::consts::TAU * p.force_cutoff * dt).exp();
        self.filtered = 0.0;
        self.bias = p.force_bias;
        self.noise = p.force_noise;
        self.resolution = p.force_resolution;
    }

    /// The state after a long ramp of the distal tension at `rate` (N/s) that reaches `now`
    /// (N) at this step, starting from zero: the delay line holds the ramp's past values and
    /// the low-pass filter its steady ramp lag.
    pub fn fill_ramp(&mut self, now: f64, rate: f64, dt: f64) {
        let n = self.delay.len();
        for k in (1..=n).rev() {
            self.delay.push((now - rate * dt * k as f64).max(0.0));
        }
        let delayed = (now - rate * dt * n as f64).max(0.0);
        let lag = if self.alpha > 0.0 {
            rate * dt * (1.0 - self.alpha) / self.alpha
        } else {
            0.0
        };
        self.filtered = (delayed - lag).max(0.0);
    }

    /// Feeds the true distal tension of one physics step.
    #[inline]
    pub fn physics_step(&mut self, tension: f64) {
        let delayed = self.delay.push(tension);
        self.filtered = low_pass(self.filtered, self.alpha, delayed);
    }

    /// The delay part of [`ForceSensor::physics_step`]: the tension that reaches the filter.
    #[inline]
    pub(crate) fn delay(&mut self, tension: f64) -> f64 {
        self.delay.push(tension)
    }

    /// Filter coefficient α and state.
    pub(crate) fn filter(&self) -> (f64, f64) {
        (self.alpha, self.filtered)
    }

    /// Sets the filter state.
    pub(crate) fn set_filtered(&mut self, filtered: f64) {
        self.filtered = filtered;
    }

    /// The reading the controller gets now (draws one normal variate).
    #[inline]
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let n: f64 = StandardNormal.sample(rng);
        quantise(self.filtered + self.bias + self.noise * n, self.resolution)
    }
}

/// Quantised motor encoder with speed by differencing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoder {
    step: f64,
    gear_ratio: f64,
    last: f64,
}

impl Encoder {
    /// An encoder of `p.encoder_bits` per motor turn, starting at motor angle `angle`.
    pub fn new(p: &PlantParams, angle: f64) -> Self {
        let step = std::f64::consts::TAU / 2f64.powi(p.encoder_bits as i32);
        Self {
            step,
            gear_ratio: p.gear_ratio,
            last: quantise(angle, step),
        }
    }

    /// Reads the motor angle; returns the output-shaft speed over the last `dt` (rad/s).
    #[inline]
    pub fn sample(&mut self, angle: f64, dt: f64) -> f64 {
        let q = quantise(angle, self.step);
        let speed = (q - self.last) / (dt * self.gear_ratio);
        self.last = q;
        speed
    }

    /// Last quantised output-shaft angle (rad).
    pub fn output_angle(&self) -> f64 {
        self.last / self.gear_ratio
    }
}
