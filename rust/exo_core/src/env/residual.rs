//! The residual environment's part of [`ForceEnv`]: the base controller runs every control
//! period on the observation the environment writes, and the agent's action is added to its
//! command (see [`super::Residual`]).

use super::{ForceEnv, RATED_SPEED};

impl ForceEnv {
    /// The command fraction for the agent's action `a`: `a` itself, or in a residual
    /// environment the base command plus `α a` (clipped to [−1, 1] unless disabled; the base
    /// command alone while the force reading is below `residual_gate`).
    #[inline]
    pub(super) fn command_fraction(&self, a: f64) -> f64 {
        match &self.config.residual {
            None => a,
            Some(r) => {
                if r.gate > 0.0 && self.info.force_measured < r.gate {
                    return self.base_next;
                }
                let total = self.base_next + r.scale * a;
                if r.clip {
                    total.clamp(-1.0, 1.0)
                } else {
                    total
                }
            }
        }
    }

    /// The base controller's action for an observation, rounded to `f32` as a policy's would be.
    pub(super) fn base_action(&mut self, obs: &[f32]) -> f64 {
        let m = self.config.layout().decode(obs);
        match self.base.as_mut() {
            Some(base) => base.action(&m) as f32 as f64,
            None => 0.0,
        }
    }

    /// In a residual environment: runs the base controller on the observation just written
    /// and, when observed, writes its command into the observation.
    pub(super) fn observe_base(&mut self, obs: &mut [f32]) {
        if self.base.is_none() {
            return;
        }
        self.base_next = self.base_action(obs);
        if let Some(i) = self.base_slot {
            self.config
                .layout()
                .set(i, self.base_next * RATED_SPEED, obs);
        }
    }

    /// The base command the next control period will use (fraction of the rated speed).
    pub fn base_command(&self) -> f64 {
        self.base_next
    }
}
