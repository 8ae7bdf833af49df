//! The paper's controllers. They act through the same action as an agent: each reads only what
//! the observation carries (the force reading, the reference and its derivatives, the encoder
//! speed, the last command) plus its fixed parameters, and returns the output-shaft speed
//! command. All run at the agent's step rate.
//!
//! - [`pid`]: P, PD and PID force control, the PID speed loop around the servo, and their cascade
//!   (paper 4.2–4.3).
//! - [`dob`]: the disturbance observer of the inner loop (paper 3.1) and the robust-stability
//!   check of its Eq. (15).
//! - [`ffpd`]: feedforward-feedback PD with pole placement (paper 3.2, corrected to third order).
//! - [`batch`]: one controller per environment of a batch, as a batched policy.
//! - [`preset`]: the named, tuned presets (`p`, `pd`, `pid_pid`, `ffpd`, `dob_ffpd`).

pub mod batch;
pub mod dob;
pub mod estimator;
pub mod ffpd;
pub mod filters;
pub mod hysteresis;
pub mod pid;
pub mod preset;

use crate::error::{check_range, Result};
use crate::observation::RATED_SPEED;
use crate::params::PlantParams;

pub use crate::observation::{Measurement, ObservationLayout};
pub use pid::PForce;

/// A policy acting on a whole batch in one call.
pub trait BatchPolicy: Send {
    /// `actions[i]` (fraction of the rated speed) for observation row `i` of `obs`;
    /// `starts[i]` is true where environment `i`'s episode has just begun.
    fn act(&mut self, obs: &[f32], starts: &[bool], actions: &mut [f64]) -> Result<()>;
}

/// A force controller running at a fixed sample time.
pub trait Controller: Send + Sync {
    /// Clears internal state at the start of an episode.
    fn reset(&mut self);
    /// Output-shaft speed command (rad/s) for this period.
    fn command(&mut self, m: &Measurement) -> f64;
    /// Told the episode's true plant after a reset. Only an oracle (a reference that is not
    /// deployable: a real rig does not reveal its parameters) uses it; every other controller
    /// ignores it.
    fn set_plant(&mut self, _params: &PlantParams) -> Result<()> {
        Ok(())
    }
    /// The command as an action: a fraction of the rated speed, limited to [−1, 1].
    fn action(&mut self, m: &Measurement) -> f64 {
        (self.command(m) / RATED_SPEED).clamp(-1.0, 1.0)
    }
}

/// The nominal model the model-based controllers are designed on: the paper's Eq. (27) in the
/// output frame, `ĝ / (s² + b̂ s + ĉ)`, the sheave radius and the believed stiffness `K̂` from cable
/// travel at the motor to force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalModel {
    /// ĝ (output frame): 6 · 3915.
    pub g: f64,
    /// b̂: 198.1 1/s.
    pub b: f64,
    /// ĉ: 23520 1/s².
    pub c: f64,
    /// Sheave radius r_m (m).
    pub sheave_radius: f64,
    /// Believed stiffness K̂ (N/m) from motor-end cable travel to spring force.
    pub stiffness: f64,
}

impl NominalModel {
    /// Eq. (27) and the stiffness of the default rig's cable and spring in series.
    pub fn paper() -> Self {
        Self::for_spring(PlantParams::default().spring_stiffness)
    }

    /// Eq. (27) with K̂ for the default cable in series with a spring of `k_s` N/m.
    pub fn for_spring(spring_stiffness: f64) -> Self {
        let p = PlantParams {
            spring_stiffness,
            ..PlantParams::default()
        };
        Self {
            g: 6.0 * 3915.0,
            b: 198.1,
            c: 23520.0,
            sheave_radius: p.sheave_radius,
            stiffness: 1.0 / (1.0 / p.k1() + 1.0 / p.k2()),
        }
    }

    /// The episode's true model: its velocity loop `gain·ω_n² / (s² + 2ζω_n s + ω_n²)` (the
    /// transport delay is not part of the model) and its loading-branch stiffness
    /// `(e^{μΘ}/k_1 + 1/k_2)^{-1}` (docs/model.md), what an oracle designs on.
    pub fn true_plant(p: &PlantParams) -> Self {
        let wn = p.loop_omega_n;
        Self {
            g: p.loop_gain * wn * wn,
            b: 2.0 * p.loop_zeta * wn,
            c: wn * wn,
            sheave_radius: p.sheave_radius,
            stiffness: 1.0 / (p.mu_theta.exp() / p.k1() + 1.0 / p.k2()),
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_range("model_g", self.g, 1.0, 1e9)?;
        check_range("model_b", self.b, 1e-3, 1e6)?;
        check_range("model_c", self.c, 1e-3, 1e9)?;
        check_range("sheave_radius", self.sheave_radius, 1e-3, 0.2)?;
        check_range("stiffness", self.stiffness, 1.0, 1e8)?;
        Ok(())
    }

    /// `Ĝ2` as a transfer function.
    pub fn velocity_loop(&self) -> filters::TransferFunction {
        filters::TransferFunction {
            num: vec![self.g],
            den: vec![self.c, self.b, 1.0],
        }
    }
}

/// Runs the built-in open-loop "controller": the reference value is the speed command (rad/s),
/// as for the identification sweep.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OpenLoop;

impl Controller for OpenLoop {
    fn reset(&mut self) {}

    fn command(&mut self, m: &Measurement) -> f64 {
        m.reference[0]
    }
}
