//! Controllers that act through the same action as an agent: they read only what the
//! observation carries (the force reading, the reference and its derivatives, the encoder speed,
//! the last command) and return the output-shaft speed command.

use crate::env::{EnvConfig, DERIVATIVE_SCALES, FORCE_SCALE, RATED_SPEED};
use crate::error::{check_range, Result};

/// What a controller may read, in physical units, decoded from an observation vector.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Force reading (N).
    pub force: f64,
    /// Reference and its first three derivatives (N, N/s, N/s², N/s³).
    pub reference: [f64; 4],
    /// Encoder speed at the output shaft (rad/s).
    pub speed: f64,
    /// Command applied in the last control period (rad/s).
    pub command: f64,
}

impl Measurement {
    /// Decodes an observation laid out by `config` (see [`EnvConfig::observation_names`]).
    pub fn from_observation(obs: &[f32], config: &EnvConfig) -> Self {
        let i = 5 + config.preview.len();
        Self {
            force: obs[0] as f64 * FORCE_SCALE,
            reference: [
                obs[1] as f64 * FORCE_SCALE,
                obs[2] as f64 * DERIVATIVE_SCALES[0],
                obs[3] as f64 * DERIVATIVE_SCALES[1],
                obs[4] as f64 * DERIVATIVE_SCALES[2],
            ],
            speed: obs[i + 1] as f64 * RATED_SPEED,
            command: obs[i + 2] as f64 * RATED_SPEED,
        }
    }
}

/// A force controller running at the control rate.
pub trait Controller: Send {
    /// Clears internal state at the start of an episode.
    fn reset(&mut self);
    /// Output-shaft speed command (rad/s) for this control period.
    fn command(&mut self, m: &Measurement) -> f64;
    /// The command as an action: a fraction of the rated speed, limited to [−1, 1].
    fn action(&mut self, m: &Measurement) -> f64 {
        (self.command(m) / RATED_SPEED).clamp(-1.0, 1.0)
    }
}

/// Proportional force control, `u = k_p (F_d − F)` (paper 4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PForce {
    kp: f64,
}

impl PForce {
    /// `kp` in rad/s per N, positive.
    pub fn new(kp: f64) -> Result<Self> {
        check_range("kp", kp, 0.0, 1e3)?;
        Ok(Self { kp })
    }
}

impl Controller for PForce {
    fn reset(&mut self) {}

    fn command(&mut self, m: &Measurement) -> f64 {
        self.kp * (m.reference[0] - m.force)
    }
}
