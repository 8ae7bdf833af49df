//! Online identification of the friction's hysteresis from what the rig measures.
//!
//! When the motor reverses at a force peak, the far part of the cable sticks in the sheath until
//! the friction has turned round: the motor-side tension falls from `T_d e^{μΘ}` to `T_d e^{-μΘ}`
//! while the distal force `T_d` (the reading) hardly moves. The motor-end travel this takes, the
//! dead band ("equivalent backlash"), is proportional to the force at the reversal:
//!
//! ```text
//! Δx = F_r (e^{μΘ} − e^{−μΘ}) / k_1 = w F_r,      w = 2 sinh(μΘ) / k_1   (m/N)
//! ```
//!
//! `w`, the **dead band per newton**, is what the estimator identifies. At each reversal from
//! pulling to unwinding above `min_force`, it records the aligned travel ([`AlignedTravel`]) and
//! the highest reading of the dead band's plateau (the reversal force), fits the unloading
//! branch as a line in travel and speed while the reading is between `band.0` and `band.1` times
//! the reversal force (past the dead band's corner, before the trough), and takes the travel
//! between the reversal and the point where that branch, at rest, regains the reversal force as
//! the dead band. The speed term takes up a sensor slower or faster than its nominal timing,
//! which would otherwise widen or narrow the loop. The samples are combined by least squares
//! through the origin, `Δx = w F_r`, with forgetting per reversal, starting from the nominal `w`.
//!
//! **Identifiability.** The quasi-static loops the encoder and the force sensor see are fixed by
//! two numbers: `w` and the loading-branch stiffness `(e^{μΘ}/k_1 + 1/k_2)^{-1}`
//! ([`super::estimator`]). The capstan factor `e^{μΘ}` alone is not: a stiffer cable with more
//! friction gives the same two (three unknowns, `μΘ`, `k_1`, `k_s`). [`HysteresisEstimator::mu_theta`]
//! reads `μΘ` from `w` with the nominal `k_1`, so it is only as good as the belief in the cable's
//! stiffness (docs/identification.md gives both errors).

use nalgebra::{Matrix3, Vector3};

use super::estimator::AlignedTravel;
use super::Measurement;
use crate::error::{check_range, Error, Result};
use crate::params::{check_belief, NOMINAL};

/// Settings of the hysteresis estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HysteresisSettings {
    /// The nominal cable stiffness `k_1 = 2EA/L` (N/m).
    pub cable_stiffness: f64,
    /// The nominal `μΘ`, with which the estimate starts.
    pub mu_theta: f64,
    /// Least force at a reversal for it to count (N).
    pub min_force: f64,
    /// Least pulled travel before a reversal (m).
    pub min_pull: f64,
    /// The unloading band fitted, as fractions of the reversal force (lower, upper).
    pub band: (f64, f64),
    /// Least number of readings in the band.
    pub min_points: usize,
    /// Forgetting factor per reversal.
    pub forgetting: f64,
    /// Weight of the nominal value, in reversals at `min_force`.
    pub prior_weight: f64,
    /// Nominal force-sensor cut-off (Hz) and delay (s) the travel is aligned with.
    pub sensor_cutoff: f64,
    pub sensor_delay: f64,
}

impl Default for HysteresisSettings {
    fn default() -> Self {
        Self {
            cable_stiffness: NOMINAL.k1(),
            mu_theta: NOMINAL.mu_theta,
            min_force: 15.0,
            min_pull: 1.0e-3,
            band: (0.4, 0.8),
            min_points: 8,
            forgetting: 0.9,
            prior_weight: 0.1,
            sensor_cutoff: NOMINAL.force_cutoff,
            sensor_delay: NOMINAL.force_delay,
        }
    }
}

impl HysteresisSettings {
    /// Checks every field, naming the bad one.
    pub fn validate(&self) -> Result<()> {
        check_range("hysteresis_cable_stiffness", self.cable_stiffness, 1.0, 1e9)?;
        check_belief("hysteresis_mu_theta", self.mu_theta, "mu_theta")?;
        check_range("hysteresis_min_force", self.min_force, 0.1, 1e4)?;
        check_range("hysteresis_min_pull", self.min_pull, 0.0, 1.0)?;
        check_range("hysteresis_band_low", self.band.0, 0.0, 1.0)?;
        check_range("hysteresis_band_high", self.band.1, 0.0, 1.0)?;
        if self.band.0 >= self.band.1 {
            return Err(Error::invalid(
                "hysteresis_band",
                format!(
                    "the lower fraction ({}) must be below the upper ({})",
                    self.band.0, self.band.1
                ),
            ));
        }
        check_range("hysteresis_min_points", self.min_points as f64, 2.0, 1e6)?;
        check_range("hysteresis_forgetting", self.forgetting, 0.5, 1.0)?;
        check_range("hysteresis_prior_weight", self.prior_weight, 1e-6, 1e6)?;
        check_belief(
            "hysteresis_sensor_cutoff",
            self.sensor_cutoff,
            "force_cutoff",
        )?;
        check_belief("hysteresis_sensor_delay", self.sensor_delay, "force_delay")?;
        Ok(())
    }

    /// The nominal dead band per newton `2 sinh(μΘ)/k_1` (m/N).
    pub fn nominal_width(&self) -> f64 {
        2.0 * self.mu_theta.sinh() / self.cable_stiffness
    }
}

/// Least squares of the unloading branch `F = a + b x + c ẋ` through the readings of one
/// unwinding: the speed term takes up what a force sensor slower or faster than its nominal
/// timing (a delay `δ` reads `F − δ b ẋ`) would otherwise add to, or take from, the dead band.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct BranchFit {
    normal: Matrix3<f64>,
    rhs: Vector3<f64>,
    n: usize,
}

impl BranchFit {
    fn add(&mut self, x: f64, speed: f64, f: f64) {
        let phi = Vector3::new(1.0, x, speed);
        self.normal += phi * phi.transpose();
        self.rhs += phi * f;
        self.n += 1;
    }

    /// The travel at which the branch at rest reaches `force`, if its slope is positive.
    fn travel_at(&self, force: f64) -> Option<f64> {
        let theta = self.normal.lu().solve(&self.rhs)?;
        (theta[1] > 0.0).then(|| (force - theta[0]) / theta[1])
    }
}

/// Where the estimator is in the loading cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Pulling (or at rest), with the pulled travel since the last unwinding.
    Pulling { pulled: f64 },
    /// Unwinding after a reversal at aligned travel `x` and reading `force`.
    Unwinding { x: f64, force: f64, fit: BranchFit },
}

/// The estimator's state.
#[derive(Debug, Clone, PartialEq)]
pub struct HysteresisEstimator {
    settings: HysteresisSettings,
    dt: f64,
    travel: AlignedTravel,
    last: (f64, f64),
    phase: Phase,
    /// Weighted sums of `F_r Δx` and `F_r²` over the reversals.
    sum_fx: f64,
    sum_ff: f64,
    reversals: u64,
}

impl HysteresisEstimator {
    /// An estimator at sample time `dt` (s) for a sheave of `sheave_radius` (m).
    pub fn new(settings: HysteresisSettings, sheave_radius: f64, dt: f64) -> Result<Self> {
        settings.validate()?;
        let travel = AlignedTravel::new(
            sheave_radius,
            settings.sensor_cutoff,
            settings.sensor_delay,
            dt,
        )?;
        let mut e = Self {
            settings,
            dt,
            travel,
            last: (0.0, 0.0),
            phase: Phase::Pulling { pulled: 0.0 },
            sum_fx: 0.0,
            sum_ff: 0.0,
            reversals: 0,
        };
        e.reset();
        Ok(e)
    }

    /// Back to the nominal value, no history.
    pub fn reset(&mut self) {
        self.travel.reset();
        self.last = (0.0, 0.0);
        self.phase = Phase::Pulling { pulled: 0.0 };
        let s = &self.settings;
        let weight = s.prior_weight * s.min_force * s.min_force;
        self.sum_ff = weight;
        self.sum_fx = weight * s.nominal_width();
        self.reversals = 0;
    }

    /// The dead band per newton of reversal force (m/N).
    pub fn width(&self) -> f64 {
        self.sum_fx / self.sum_ff
    }

    /// `μΘ` from the width with the nominal cable stiffness (see the module's note).
    pub fn mu_theta(&self) -> f64 {
        (0.5 * self.width().max(0.0) * self.settings.cable_stiffness).asinh()
    }

    /// Number of reversals used so far.
    pub fn reversals(&self) -> u64 {
        self.reversals
    }

    /// Feeds one control period's measurement.
    pub fn update(&mut self, m: &Measurement) {
        let (_, x) = self.travel.update(m.speed);
        let (last_x, last_force) = self.last;
        self.last = (x, m.force);
        let s = self.settings;
        self.phase = match self.phase {
            Phase::Pulling { pulled } if x < last_x => {
                if pulled >= s.min_pull && last_force >= s.min_force {
                    Phase::Unwinding {
                        x: last_x,
                        force: last_force,
                        fit: BranchFit::default(),
                    }
                } else {
                    Phase::Pulling { pulled: 0.0 }
                }
            }
            Phase::Pulling { pulled } => Phase::Pulling {
                pulled: pulled + (x - last_x),
            },
            Phase::Unwinding {
                x: xr,
                force,
                mut fit,
            } => {
                if x > last_x {
                    // Pulled again before the band was through: no sample.
                    Phase::Pulling { pulled: x - last_x }
                } else if fit.n == 0 && m.force > s.band.1 * force {
                    // The plateau of the dead band: a late reading still climbs to the peak.
                    Phase::Unwinding {
                        x: xr,
                        force: force.max(m.force),
                        fit,
                    }
                } else if m.force >= s.band.0 * force {
                    if m.force <= s.band.1 * force {
                        fit.add(x, (x - last_x) / self.dt, m.force);
                    }
                    Phase::Unwinding { x: xr, force, fit }
                } else {
                    if fit.n >= s.min_points {
                        if let Some(corner) = fit.travel_at(force) {
                            self.add_sample(force, xr - corner);
                        }
                    }
                    Phase::Pulling { pulled: 0.0 }
                }
            }
        };
    }

    fn add_sample(&mut self, force: f64, dead_band: f64) {
        if !dead_band.is_finite() || dead_band < 0.0 {
            return;
        }
        let lambda = self.settings.forgetting;
        self.sum_fx = lambda * self.sum_fx + force * dead_band;
        self.sum_ff = lambda * self.sum_ff + force * force;
        self.reversals += 1;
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

    /// An ideal loop: loading at slope `k`, a dead band of `w F_r` at the peak, unloading at `k`,
    /// read by a sensor `lag` periods late (unknown to the estimator, which assumes none).
    fn ideal_loop_estimate(lag: usize) -> HysteresisEstimator {
        let (dt, radius, k, w) = (1e-3, 0.03, 1.0e4, 3.0e-6);
        let settings = HysteresisSettings {
            sensor_delay: 0.0,
            sensor_cutoff: 1e5,
            ..HysteresisSettings::default()
        };
        let mut e = HysteresisEstimator::new(settings, radius, dt).unwrap();
        let mut readings = std::collections::VecDeque::from(vec![5.0; lag]);
        let mut feed = |e: &mut HysteresisEstimator, force: f64, speed: f64| {
            readings.push_back(force);
            let read = readings.pop_front().unwrap();
            e.update(&measurement(read, speed));
        };
        let speed = 2.0; // rad/s: 0.06 m/s of cable, 0.06 mm per period
        for _ in 0..6 {
            let mut x: f64 = 0.0;
            let mut force = 5.0;
            while force < 60.0 {
                x += speed * radius * dt;
                force = 5.0 + k * x;
                feed(&mut e, force, speed);
            }
            let (peak, xr) = (force, x);
            // Unwinding faster and faster, as after a peak.
            let mut unwind = 0.2;
            while force > 5.0 {
                unwind += 0.05;
                x -= unwind * radius * dt;
                force = (peak - k * (xr - w * peak - x).max(0.0)).min(peak);
                feed(&mut e, force, -unwind);
            }
        }
        assert!(e.reversals() >= 5, "{}", e.reversals());
        e
    }

    #[test]
    fn finds_the_dead_band_of_an_ideal_loop() {
        let w = 3.0e-6;
        let e = ideal_loop_estimate(0);
        assert!((e.width() / w - 1.0).abs() < 0.05, "{}", e.width());
        // A sensor 2 ms late would add the travel of 2 ms of unwinding (0.3–0.6 µm/N here) to a
        // line fitted in travel alone; the speed term takes it up.
        let e = ideal_loop_estimate(2);
        assert!((e.width() / w - 1.0).abs() < 0.1, "{}", e.width());
    }

    #[test]
    fn bad_settings_name_the_field() {
        let err = HysteresisEstimator::new(
            HysteresisSettings {
                band: (0.8, 0.4),
                ..HysteresisSettings::default()
            },
            0.03,
            1e-3,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("hysteresis_band"), "{err}");
    }
}
