//! Online identification of the load path's stiffness from what the rig measures.
//!
//! The estimated quantity is the **loading-branch stiffness**: force per unit of motor-end cable
//! travel while the cable is pulled and slides in the sheath, `K = dF/dx_p`. In the model
//! (docs/model.md) steady sliding gives `T_p = T_d e^{μΘ}` and `x_p = T_p/k_1 + T_d/k_2`, so
//!
//! ```text
//! K_true = (e^{μΘ}/k_1 + 1/k_2)^{-1}          (k_1 = 2EA/L, k_2 = (L/(2EA) + 1/k_s)^{-1})
//! ```
//!
//! with the speed-dependent capstan factor in place of `e^{μΘ}` where the rig has one. This is
//! the `K` of the FFPD's plant model `F = K x` on the branch the force is built on.
//!
//! Measurements: the encoder speed (its integral is the encoder angle exactly, the speed being the
//! differenced angle) times the sheave radius is the motor-end travel `x`; the force reading is
//! `F`. The travel is passed through the force sensor's nominal dynamics (its low-pass and delay)
//! so that both signals are aligned. The estimator is recursive least squares with forgetting on
//! secants over a short window, `ΔF = K Δx`:
//!
//! - **excitation**: a secant is used only while the cable has been pulled through the whole
//!   window (every step's travel positive) by at least `min_secant` metres in it;
//! - **loading branch**: only after `settle_travel` of pulling since the last reversal (the
//!   friction's dead band after a reversal has the stiffer pre-sliding slope; with
//!   `start_loading` the start counts as past it, the episode beginning at the end of the
//!   pre-tensioning pull) and with the reading above `slack_force` (frozen while the cable is
//!   slack);
//! - **bounds and safe start**: the estimate starts at the nominal value and stays within
//!   `[min_ratio, max_ratio]` times it.
//!
//! The measurement noise enters only `ΔF`, the regressand, not the regressor `Δx` (the encoder is
//! exact to its quantisation), so least squares is unbiased here.

use super::dob::Dob;
use super::ffpd::Ffpd;
use super::{Controller, Measurement};
use crate::error::{check_integer, check_range, Result};
use crate::params::{check_belief, NOMINAL};

/// Settings of the stiffness estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// The nominal stiffness the estimate starts from (N/m).
    pub nominal: f64,
    /// Forgetting factor per update.
    pub forgetting: f64,
    /// Steps per secant.
    pub window: usize,
    /// Least travel of a secant (m).
    pub min_secant: f64,
    /// Pulled travel since the last reversal before secants count (m).
    pub settle_travel: f64,
    /// Force reading below which the cable counts as slack (N).
    pub slack_force: f64,
    /// Bounds of the estimate relative to `nominal`.
    pub min_ratio: f64,
    pub max_ratio: f64,
    /// Prior standard deviation of the estimate relative to `nominal`.
    pub prior: f64,
    /// Whether the start (and every reset) counts as past the dead band, the cable already
    /// being pulled: true for an episode that begins at the end of the environment's
    /// pre-tensioning pull; a reversal before the first secant resets it as any other.
    pub start_loading: bool,
    /// Nominal force-sensor cut-off (Hz) and delay (s) the travel is aligned with.
    pub sensor_cutoff: f64,
    pub sensor_delay: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            nominal: NOMINAL.spring_stiffness,
            forgetting: 0.995,
            window: 16,
            min_secant: 1.0e-4,
            settle_travel: 5.0e-4,
            slack_force: 2.0,
            min_ratio: 0.25,
            max_ratio: 4.0,
            prior: 3.0,
            start_loading: true,
            sensor_cutoff: NOMINAL.force_cutoff,
            sensor_delay: NOMINAL.force_delay,
        }
    }
}

impl EstimatorSettings {
    /// Checks every field, naming the bad one.
    pub fn validate(&self) -> Result<()> {
        check_range("estimator_nominal", self.nominal, 1.0, 1e8)?;
        check_range("estimator_forgetting", self.forgetting, 0.9, 1.0)?;
        check_integer("estimator_window", self.window as f64, 1.0, 1000.0)?;
        check_range("estimator_min_secant", self.min_secant, 0.0, 1.0)?;
        check_range("estimator_settle_travel", self.settle_travel, 0.0, 1.0)?;
        check_range("estimator_slack_force", self.slack_force, 0.0, 1e3)?;
        check_range("estimator_min_ratio", self.min_ratio, 1e-3, 1.0)?;
        check_range("estimator_max_ratio", self.max_ratio, 1.0, 1e3)?;
        check_range("estimator_prior", self.prior, 1e-6, 10.0)?;
        check_belief(
            "estimator_sensor_cutoff",
            self.sensor_cutoff,
            "force_cutoff",
        )?;
        check_belief("estimator_sensor_delay", self.sensor_delay, "force_delay")?;
        Ok(())
    }
}

/// Travel scale of the normalised regression (m): the regressor is `Δx / TRAVEL`.
const TRAVEL: f64 = 1.0e-3;

/// The motor-end cable travel from the encoder, aligned with the force reading: the speed
/// integrated times the sheave radius, passed through the force sensor's nominal low-pass and
/// delay, so that a travel and the reading taken with it belong together. The low-pass is the
/// continuous one-pole discretised with a first-order hold (the travel is piecewise linear
/// between encoder readings), so that it lags a ramp by `1/(2π f_c)` as the sensor does; a
/// zero-order hold at the control rate would lag it by a third of that at 300 Hz and 1 kHz.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignedTravel {
    dt: f64,
    sheave_radius: f64,
    /// `y_k = pole·y_{k−1} + b0·x_k + b1·x_{k−1}`.
    pole: f64,
    b0: f64,
    b1: f64,
    travel: f64,
    filtered: f64,
    delayed: Vec<f64>,
}

impl AlignedTravel {
    /// At sample time `dt` (s), for a sheave of `sheave_radius` (m) and a sensor of nominal
    /// `cutoff` (Hz) and `delay` (s).
    pub fn new(sheave_radius: f64, cutoff: f64, delay: f64, dt: f64) -> Result<Self> {
        check_belief("sheave_radius", sheave_radius, "sheave_radius")?;
        check_range("dt", dt, 1e-5, 1.0)?;
        check_belief("estimator_sensor_cutoff", cutoff, "force_cutoff")?;
        check_belief("estimator_sensor_delay", delay, "force_delay")?;
        let a = std::f64::consts::TAU * cutoff * dt;
        let pole = (-a).exp();
        let b0 = 1.0 - (1.0 - pole) / a;
        Ok(Self {
            dt,
            sheave_radius,
            pole,
            b0,
            b1: 1.0 - pole - b0,
            travel: 0.0,
            filtered: 0.0,
            delayed: vec![0.0; (delay / dt).round() as usize + 1],
        })
    }

    /// Back to zero travel.
    pub fn reset(&mut self) {
        self.travel = 0.0;
        self.filtered = 0.0;
        self.delayed.fill(0.0);
    }

    /// Feeds one control period's encoder speed (rad/s); returns this period's travel step (m)
    /// and the aligned travel (m).
    pub fn update(&mut self, speed: f64) -> (f64, f64) {
        let step = speed * self.sheave_radius * self.dt;
        let previous = self.travel;
        self.travel += step;
        self.filtered = self.pole * self.filtered + self.b0 * self.travel + self.b1 * previous;
        self.delayed.rotate_left(1);
        let last = self.delayed.len() - 1;
        self.delayed[last] = self.filtered;
        (step, self.delayed[0])
    }
}

/// The estimator's state.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessEstimator {
    settings: EstimatorSettings,
    travel: AlignedTravel,
    /// The aligned travel and force history (newest last).
    history: Vec<(f64, f64)>,
    pulled_since_reversal: f64,
    /// Estimate relative to `nominal`, and its variance.
    theta: f64,
    variance: f64,
    updates: u64,
}

impl StiffnessEstimator {
    /// An estimator at sample time `dt` (s) for a sheave of `sheave_radius` (m).
    pub fn new(settings: EstimatorSettings, sheave_radius: f64, dt: f64) -> Result<Self> {
        settings.validate()?;
        let travel = AlignedTravel::new(
            sheave_radius,
            settings.sensor_cutoff,
            settings.sensor_delay,
            dt,
        )?;
        let mut e = Self {
            settings,
            travel,
            history: Vec::with_capacity(settings.window + 1),
            pulled_since_reversal: 0.0,
            theta: 1.0,
            variance: settings.prior * settings.prior,
            updates: 0,
        };
        e.reset();
        Ok(e)
    }

    /// Back to the nominal value, no history.
    pub fn reset(&mut self) {
        self.travel.reset();
        self.history.clear();
        self.pulled_since_reversal = if self.settings.start_loading {
            self.settings.settle_travel
        } else {
            0.0
        };
        self.theta = 1.0;
        self.variance = self.settings.prior * self.settings.prior;
        self.updates = 0;
    }

    /// The stiffness estimate (N/m).
    pub fn stiffness(&self) -> f64 {
        self.theta * self.settings.nominal
    }

    /// Standard deviation of the estimate (N/m), as the recursion tracks it.
    pub fn std(&self) -> f64 {
        self.variance.sqrt() * self.settings.nominal
    }

    /// Number of secants used so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Feeds one control period's measurement.
    pub fn update(&mut self, m: &Measurement) {
        let (step, aligned) = self.travel.update(m.speed);
        if step > 0.0 {
            self.pulled_since_reversal += step;
        } else if step < 0.0 {
            self.pulled_since_reversal = 0.0;
        }
        if self.history.len() > self.settings.window {
            self.history.remove(0);
        }
        self.history.push((aligned, m.force));
        let s = &self.settings;
        if self.history.len() <= s.window
            || m.force < s.slack_force
            || self.pulled_since_reversal < s.settle_travel
        {
            return;
        }
        let monotone = self.history.windows(2).all(|w| w[1].0 > w[0].0);
        let (x0, f0) = self.history[0];
        let dx = aligned - x0;
        if !monotone || dx < s.min_secant {
            return;
        }
        let phi = dx / TRAVEL;
        let y = (m.force - f0) / (s.nominal * TRAVEL);
        let gain = self.variance * phi / (s.forgetting + phi * phi * self.variance);
        self.theta = (self.theta + gain * (y - phi * self.theta)).clamp(s.min_ratio, s.max_ratio);
        self.variance = ((1.0 - gain * phi) * self.variance / s.forgetting).min(s.prior * s.prior);
        self.updates += 1;
    }
}

/// FFPD (with the DOB in its inner loop, if given) whose stiffness belief K̂ follows the
/// estimator while it runs: the paper's per-spring re-design, done online. The DOB does not
/// depend on K̂ (its model is the velocity loop), so its robust-stability condition (Eq. 15)
/// holds as designed.
pub struct AdaptiveFfpd {
    /// The outer loop.
    pub ffpd: Ffpd,
    /// The inner-loop observer, if any.
    pub dob: Option<Dob>,
    /// The stiffness estimator.
    pub estimator: StiffnessEstimator,
}

impl Controller for AdaptiveFfpd {
    fn reset(&mut self) {
        self.ffpd.reset();
        if let Some(dob) = &mut self.dob {
            dob.reset();
        }
        self.estimator.reset();
        self.ffpd.set_stiffness(self.estimator.stiffness());
    }

    fn command(&mut self, m: &Measurement) -> f64 {
        self.estimator.update(m);
        self.ffpd.set_stiffness(self.estimator.stiffness());
        let u = self.ffpd.command(m);
        match &mut self.dob {
            Some(dob) => dob.apply(u, m),
            None => u,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement(force: f64, speed: f64) -> Measurement {
        Measurement {
            force,
            speed,
            ..Measurement::default()
        }
    }

    /// A rig whose force follows `k` times the aligned travel on loading.
    #[test]
    fn finds_the_slope_of_a_loading_ramp() {
        let dt = 1e-3;
        let radius = 0.03;
        let k = 7000.0;
        let settings = EstimatorSettings {
            sensor_delay: 0.0,
            sensor_cutoff: 1e5,
            ..EstimatorSettings::default()
        };
        let mut e = StiffnessEstimator::new(settings, radius, dt).unwrap();
        let speed = 3.0; // rad/s at the output: 0.09 m/s of cable
        let mut x = 0.0;
        for _ in 0..300 {
            x += speed * radius * dt;
            e.update(&measurement(5.0 + k * x, speed));
        }
        assert!((e.stiffness() / k - 1.0).abs() < 0.02, "{}", e.stiffness());
        assert!(e.updates() > 100);
    }

    #[test]
    fn holds_the_estimate_while_slack_or_unloading() {
        let mut e = StiffnessEstimator::new(EstimatorSettings::default(), 0.03, 1e-3).unwrap();
        for _ in 0..200 {
            e.update(&measurement(0.5, 3.0));
            e.update(&measurement(20.0, -3.0));
        }
        assert_eq!(e.updates(), 0);
        assert_eq!(e.stiffness(), 1.0e4);
    }

    #[test]
    fn bad_settings_name_the_field() {
        let err = StiffnessEstimator::new(
            EstimatorSettings {
                forgetting: 1.5,
                ..EstimatorSettings::default()
            },
            0.03,
            1e-3,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("estimator_forgetting"), "{err}");
    }
}
