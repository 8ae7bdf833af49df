//! The residual environment's part of [`ForceEnv`]: the base controller runs every control
//! period on the observation the environment writes, and the agent's action is added to its
//! command (see [`super::Residual`]).

use rand_chacha::ChaCha8Rng;

use super::{ForceEnv, RATED_SPEED};
use crate::error::Result;

/// The episode of a residual environment with `residual_harm` driven by the base alone: the
/// same parameters and the same sensor noise (it starts from a copy of the episode generator,
/// and nothing the agent does changes what the generator gives), stepped beside it.
pub(super) struct Shadow {
    env: ForceEnv,
    obs: Vec<f32>,
    /// Whether its episode is running (the base alone may end it first, at the safety force).
    live: bool,
}

impl Shadow {
    pub(super) fn new(env: ForceEnv) -> Self {
        let obs = vec![0.0; env.config.observation_dim()];
        Self {
            env,
            obs,
            live: false,
        }
    }

    /// Starts the episode the environment has just drawn from `rng` (a copy of its episode
    /// generator before the draw).
    pub(super) fn start(&mut self, rng: ChaCha8Rng, overrides: &[(usize, f64)]) -> Result<()> {
        self.env.rng = rng;
        self.env.start_episode(overrides, &mut self.obs)?;
        self.live = true;
        Ok(())
    }

    /// Steps the base alone and returns the harm reward `−λ max(0, r_base − r)` of an agent
    /// step whose tracking reward was `tracking`, with the base's own tracking reward `r_base`
    /// (no harm once the base's episode has ended).
    pub(super) fn harm(&mut self, tracking: f64) -> (f64, f64) {
        if !self.live {
            return (0.0, 0.0);
        }
        let weight = self.env.config.residual.as_ref().map_or(0.0, |r| r.harm);
        match self.env.step(0.0, &mut self.obs) {
            Ok(outcome) => {
                self.live = !(outcome.terminated || outcome.truncated);
                let base = self.env.info.reward_tracking;
                (-weight * (base - tracking).max(0.0), base)
            }
            // Unreachable (a live episode, a zero action, its own buffer); no harm is charged.
            Err(_) => {
                self.live = false;
                (0.0, 0.0)
            }
        }
    }
}

/// The supervisor of `residual_error_floor`, `residual_warmup`, `residual_monitor_rate` and
/// `residual_gate_latch`: the running mean square of the measured tracking error, the time since
/// the episode's start, the harm monitor's state and the latch, from which the residual's share
/// of its action follows
/// ([`super::config::Residual::error_floor`], [`super::config::Residual::warmup`],
/// [`super::config::Residual::monitor_rate`], [`super::config::Residual::gate_latch`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Supervisor {
    mean_square: f64,
    periods: u64,
    period: f64,
    /// The harm monitor of the whole contribution, or of its positive part (the pulls) where
    /// the monitor is split.
    monitor: Monitor,
    /// The split monitor's second factor: the contribution's negative part (the releases).
    release: Monitor,
    /// Whether the latched gate holds the residual back (`residual_gate_latch`).
    latched: bool,
}

/// The harm monitor's state: the residual's recent contributions (the sensitivity model's
/// delay line), the sensitivity of the reading to the residual (their low-pass), the running
/// moments of the error and the sensitivity, and the factor θ (zero at the episode's start).
#[derive(Debug, Clone, Default, PartialEq)]
struct Monitor {
    delayed: Vec<f64>,
    next: usize,
    sensitivity: f64,
    cross: f64,
    error_square: f64,
    sensitivity_square: f64,
    theta: f64,
}

impl Monitor {
    /// Takes in the control period's measured error: the running moments, then θ.
    #[inline]
    fn update(&mut self, residual: &super::config::Residual, error: f64, dt: f64) {
        let k = (dt / residual.monitor_window).min(1.0);
        self.cross += k * (error * self.sensitivity - self.cross);
        self.error_square += k * (error * error - self.error_square);
        self.sensitivity_square +=
            k * (self.sensitivity * self.sensitivity - self.sensitivity_square);
        // A contribution that raises the reading lowers `error`: the squared error falls
        // with θ where the two are positively correlated.
        self.theta = (self.theta + residual.monitor_rate * self.correlation() * dt).clamp(0.0, 1.0);
    }

    /// Takes in the contribution (of its part) for the sensitivity: the one of the delay ago
    /// through the low-pass.
    #[inline]
    fn record(&mut self, residual: &super::config::Residual, contribution: f64, dt: f64) {
        let delayed = match self.delayed.get_mut(self.next) {
            Some(slot) => {
                let out = std::mem::replace(slot, contribution);
                self.next = (self.next + 1) % self.delayed.len();
                out
            }
            None => contribution,
        };
        let k = (std::f64::consts::TAU * residual.monitor_cutoff * dt).min(1.0);
        self.sensitivity += k * (delayed - self.sensitivity);
    }

    /// The running correlation ρ of the error with the sensitivity (0 before either moves).
    fn correlation(&self) -> f64 {
        let scale = self.error_square * self.sensitivity_square;
        if scale > 0.0 {
            (self.cross / scale.sqrt()).clamp(-1.0, 1.0)
        } else {
            0.0
        }
    }
}

impl Supervisor {
    /// A supervisor for `residual` (if any) at control period `dt` (s), with the harm
    /// monitor's delay line allocated: nothing allocates while it runs.
    pub fn new(residual: Option<&super::config::Residual>, dt: f64) -> Self {
        let mut s = Self::default();
        if let Some(r) = residual.filter(|r| r.monitor_rate > 0.0) {
            s.monitor.delayed = vec![0.0; (r.monitor_delay / dt).round() as usize];
            if r.monitor_split {
                s.release.delayed = s.monitor.delayed.clone();
            }
        }
        s
    }

    /// Forgets the episode (the running mean square, the monitor and the time start from zero).
    #[inline]
    pub fn reset(&mut self) {
        let mut delayed = std::mem::take(&mut self.monitor.delayed);
        let mut release = std::mem::take(&mut self.release.delayed);
        delayed.fill(0.0);
        release.fill(0.0);
        *self = Self::default();
        self.monitor.delayed = delayed;
        self.release.delayed = release;
    }

    /// Takes in the measured tracking error `error` (N, reference minus reading) of a control
    /// period of `dt` seconds.
    #[inline]
    pub fn update(&mut self, residual: &super::config::Residual, error: f64, dt: f64) {
        self.periods += 1;
        self.period = dt;
        if residual.error_floor > 0.0 {
            let k = (dt / residual.error_window).min(1.0);
            self.mean_square += k * (error * error - self.mean_square);
        }
        if residual.monitor_rate > 0.0 {
            self.monitor.update(residual, error, dt);
            if residual.monitor_split {
                self.release.update(residual, error, dt);
            }
        }
    }

    /// Takes in the contribution the residual makes to a control period's command at full
    /// share (fraction of the rated speed: `α d(a)`, zero while the gate holds it back), for the
    /// monitor's sensitivity: the contribution of `residual_monitor_delay` ago (of a
    /// supervisor made by [`Supervisor::new`]; none without) through the low-pass.
    #[inline]
    pub fn record(&mut self, residual: &super::config::Residual, contribution: f64, dt: f64) {
        if residual.monitor_rate > 0.0 {
            if residual.monitor_split {
                self.monitor.record(residual, contribution.max(0.0), dt);
                self.release.record(residual, contribution.min(0.0), dt);
            } else {
                self.monitor.record(residual, contribution, dt);
            }
        }
    }

    /// Takes in a control period's force reading `force` (N) for the latched gate
    /// (`residual_gate_latch`): it closes at a reading at or below the gate and opens again
    /// above twice the gate.
    #[inline]
    pub fn gate(&mut self, residual: &super::config::Residual, force: f64) {
        if residual.gate_latch && residual.gate > 0.0 {
            if force <= residual.gate {
                self.latched = true;
            } else if force > 2.0 * residual.gate {
                self.latched = false;
            }
        }
    }

    /// Whether the latched gate holds the residual back now.
    #[inline]
    pub fn latched(&self) -> bool {
        self.latched
    }

    /// The contribution of the residual action `a` at force reading `force` at full share
    /// ([`super::config::Residual::contribution`]), zero while the latched gate holds it back.
    #[inline]
    pub fn contribution(&self, residual: &super::config::Residual, a: f64, force: f64) -> f64 {
        if self.latched {
            0.0
        } else {
            residual.contribution(a, force)
        }
    }

    /// The running RMS of the measured tracking error (N).
    #[inline]
    pub fn rms(&self) -> f64 {
        self.mean_square.sqrt()
    }

    /// The harm monitor's factor θ ∈ [0, 1] for a non-negative contribution (θ₊ where the
    /// monitor is split; zero at the episode's start; 1 without a monitor).
    #[inline]
    pub fn monitor_factor(&self, residual: &super::config::Residual) -> f64 {
        self.monitor_factor_for(residual, 0.0)
    }

    /// The harm monitor's factor for a contribution `contribution`: θ₋ for a negative one
    /// where the monitor is split, θ (θ₊) otherwise; 1 without a monitor.
    #[inline]
    pub fn monitor_factor_for(&self, residual: &super::config::Residual, contribution: f64) -> f64 {
        if residual.monitor_rate <= 0.0 {
            1.0
        } else if residual.monitor_split && contribution < 0.0 {
            self.release.theta
        } else {
            self.monitor.theta
        }
    }

    /// The time taken in since the episode's start (s): the control periods times their length.
    #[inline]
    pub fn elapsed(&self) -> f64 {
        self.periods as f64 * self.period
    }

    /// The residual's share of a non-negative contribution ([`Self::share_for`]).
    #[inline]
    pub fn share(&self, residual: &super::config::Residual) -> f64 {
        self.share_for(residual, 0.0)
    }

    /// The residual's share of its action, for a contribution `contribution` at full share
    /// ([`super::config::Residual::contribution`]): `clamp(ē/e₀ − 1, 0, 1)` (1 without a
    /// floor), times `min(1, t/T_w)` during the warm-up (`t` the time since the episode's
    /// start), times the harm monitor's factor for the contribution's sign
    /// ([`Self::monitor_factor_for`]); zero while the latched gate holds the residual back.
    #[inline]
    pub fn share_for(&self, residual: &super::config::Residual, contribution: f64) -> f64 {
        if self.latched {
            return 0.0;
        }
        let floor = residual.error_floor;
        let share = if floor > 0.0 {
            (self.rms() / floor - 1.0).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let share = share * self.monitor_factor_for(residual, contribution);
        if residual.warmup > 0.0 {
            share * (self.elapsed() / residual.warmup).min(1.0)
        } else {
            share
        }
    }
}

impl super::config::Residual {
    /// The command fraction of a residual action `a` added to the base's `base` (fractions of
    /// the rated speed) at force reading `force` (N), with `share` the supervisor's share of
    /// the action ([`Supervisor::share`]; 1 without a supervisor): `base + α s d(a)`, with `d`
    /// the deadband ([`Self::past_deadband`]), clipped to [−1, 1] unless disabled; `base` alone
    /// while the reading is below the gate or the share is zero.
    #[inline]
    pub fn command_fraction(&self, base: f64, a: f64, force: f64, share: f64) -> f64 {
        if self.gated(force) || share <= 0.0 {
            return base;
        }
        let total = base + self.scale * share * self.past_deadband(a);
        if self.clip {
            total.clamp(-1.0, 1.0)
        } else {
            total
        }
    }

    /// The contribution of a residual action `a` to the command at full share, at force
    /// reading `force` (fraction of the rated speed): `α d(a)`, zero below the gate.
    #[inline]
    pub fn contribution(&self, a: f64, force: f64) -> f64 {
        if self.gated(force) {
            0.0
        } else {
            self.scale * self.past_deadband(a)
        }
    }

    /// Whether the gate holds the residual back at force reading `force` (N).
    #[inline]
    fn gated(&self, force: f64) -> bool {
        self.gate > 0.0 && force < self.gate
    }

    /// The action past the deadband `δ`: `sign(a) max(0, |a| − δ) / (1 − δ)`, zero for
    /// `|a| ≤ δ`; `a` itself without a deadband.
    #[inline]
    pub fn past_deadband(&self, a: f64) -> f64 {
        if self.deadband > 0.0 {
            ((a.abs() - self.deadband).max(0.0) / (1.0 - self.deadband)).copysign(a)
        } else {
            a
        }
    }
}

impl ForceEnv {
    /// The command fraction for the agent's action `a`: `a` itself, or in a residual
    /// environment the base command plus `α s a` (clipped to [−1, 1] unless disabled; the base
    /// command alone while the force reading is below `residual_gate`; past the deadband
    /// `residual_deadband`; `s` the supervisor's share, `residual_error_floor`); then the
    /// payout limit.
    #[inline]
    pub(super) fn command_fraction(&self, a: f64) -> f64 {
        self.command_fraction_at(a, self.residual_share_for(a))
    }

    /// [`Self::command_fraction`] at the supervisor's share `share`.
    #[inline]
    fn command_fraction_at(&self, a: f64, share: f64) -> f64 {
        let fraction = match &self.config.residual {
            None => a,
            Some(r) => r.command_fraction(self.base_next, a, self.info.force_measured, share),
        };
        self.config.limit_payout(fraction, self.travel())
    }

    /// A control period's command fraction for the action `a` ([`Self::command_fraction`]):
    /// the share it is given goes into `info.residual_share`, and the residual's contribution
    /// at full share into the supervisor's harm monitor.
    #[inline]
    pub(super) fn period_command_fraction(&mut self, a: f64) -> f64 {
        let contribution = self.config.residual.as_ref().map(|r| {
            (
                self.supervisor.contribution(r, a, self.info.force_measured),
                r,
            )
        });
        let share = contribution.map_or(0.0, |(c, r)| self.supervisor.share_for(r, c));
        let fraction = self.command_fraction_at(a, share);
        self.info.residual_share = share;
        if let Some((c, r)) = contribution {
            self.supervisor.record(r, c, self.config.control_dt);
        }
        fraction
    }

    /// Takes the control period's measured tracking error into the supervisor.
    #[inline]
    pub(super) fn supervise(&mut self) {
        if let Some(r) = self.config.residual.as_ref() {
            let measured = self.info.force_ref - self.info.force_measured;
            self.supervisor.update(r, measured, self.config.control_dt);
            self.supervisor.gate(r, self.info.force_measured);
        }
    }

    /// The supervisor's share now of the residual action `a` (1 without a supervisor; 0 in the
    /// plain environment).
    #[inline]
    pub(super) fn residual_share_for(&self, a: f64) -> f64 {
        self.config.residual.as_ref().map_or(0.0, |r| {
            let c = self.supervisor.contribution(r, a, self.info.force_measured);
            self.supervisor.share_for(r, c)
        })
    }

    /// The supervisor's share of a non-negative contribution now (1 without a supervisor; 0 in
    /// the plain environment): the share reported at a reset.
    #[inline]
    pub(super) fn residual_share(&self) -> f64 {
        self.config
            .residual
            .as_ref()
            .map_or(0.0, |r| self.supervisor.share(r))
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

#[cfg(test)]
mod tests {
    use super::super::config::Residual;
    use super::Supervisor;

    #[test]
    fn the_latched_gate_holds_the_residual_back_from_the_gate_to_twice_the_gate() {
        for latch in [false, true] {
            let r = Residual {
                scale: 1.0,
                gate: 2.0,
                gate_latch: latch,
                ..Residual::default()
            };
            let mut s = Supervisor::new(Some(&r), 1e-3);
            let mut open = Vec::new();
            for force in [5.0, 2.0, 1.0, 3.9, 4.0, 4.05, 3.0, 2.05, 1.99, 5.0] {
                s.gate(&r, force);
                let c = s.contribution(&r, 0.5, force);
                open.push(c != 0.0);
                assert_eq!(s.latched(), latch && c == 0.0);
                assert_eq!(s.share_for(&r, c) == 0.0, s.latched());
            }
            let judged_alone = [true, true, false, true, true, true, true, true, false, true];
            let latched = [
                true, false, false, false, false, true, true, true, false, true,
            ];
            assert_eq!(open, if latch { latched } else { judged_alone });
            s.reset();
            assert!(!s.latched());
        }
    }
}
