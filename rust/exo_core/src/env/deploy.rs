//! The controller side of an environment, alone, for a real rig: what runs every control
//! period between the sensors and the servo — a classical preset, or a trained agent (its base
//! preset plus the learned residual, or the learned policy alone) with the observation it was
//! trained on.
//!
//! [`RealtimeController`] takes each period's readings ([`Sample`]: the force sensor, the
//! encoder's angle and speed, the command the servo was given) and returns the speed command
//! for the next period. It keeps what the environment keeps for its controllers: the time and
//! the reference, the gait phase, the online estimates, the base controller's state, the
//! agent's last action, held for `action_repeat` periods as in training (the base, if any,
//! still acts every period); it builds the observation with the environment's own layout. Fed
//! the readings of an environment's episode, it gives that episode's commands to the bit
//! (tested against [`ForceEnv`](super::ForceEnv) in `tests/deploy.rs`). A step allocates
//! nothing.

use super::config::ValidConfig;
use super::estimates::OnlineEstimates;
use super::residual::Supervisor;
use crate::control::{preset, Controller, Measurement};
use crate::error::{check_range, Error, Result};
use crate::learned::Mlp;
use crate::observation::{Quantities, RATED_SPEED};
use crate::reference::Reference;

/// One control period's readings on the rig.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Force sensor reading (N).
    pub force: f64,
    /// Encoder speed at the output shaft (rad/s).
    pub speed: f64,
    /// Encoder angle at the output shaft (rad).
    pub angle: f64,
    /// The speed command the servo held over the period (rad/s).
    pub command: f64,
}

impl Sample {
    fn check(&self) -> Result<()> {
        for (name, v) in [
            ("force", self.force),
            ("speed", self.speed),
            ("angle", self.angle),
            ("command", self.command),
        ] {
            if !v.is_finite() {
                return Err(Error::NotFinite {
                    name: format!("sample.{name}"),
                    value: v,
                });
            }
        }
        Ok(())
    }
}

enum Policy {
    /// A classical preset acting alone.
    Preset(Box<dyn Controller>),
    /// A trained actor, with the base it corrects in a residual configuration.
    Learned {
        mlp: Box<Mlp>,
        base: Option<Box<dyn Controller>>,
    },
}

/// A controller for a real-time loop: one [`RealtimeController::step`] per control period.
pub struct RealtimeController {
    config: ValidConfig,
    policy: Policy,
    estimates: Option<Box<OnlineEstimates>>,
    reference: Reference,
    reference_now: [f64; 4],
    period: f64,
    time: f64,
    phase: (f64, f64),
    phase_step: (f64, f64),
    travel_origin: f64,
    base_slot: Option<usize>,
    base_next: f64,
    action: f64,
    last: Sample,
    obs: Vec<f32>,
    /// The running tracking error of `residual_error_floor`.
    supervisor: Supervisor,
    started: bool,
    /// Periods since the agent last acted (its action is held for `action_repeat` of them).
    held: u32,
}

fn refuse_oracle(name: &str) -> Result<()> {
    if name.contains("_oracle") {
        return Err(Error::invalid(
            "preset",
            format!("{name} is an oracle (it needs the true plant), not a deployable controller"),
        ));
    }
    Ok(())
}

impl RealtimeController {
    /// The classical preset `name` (with `settings` overriding its defaults) at the control
    /// period of `config`, reading the observation of `config`'s layout.
    pub fn preset(name: &str, settings: &[(String, f64)], config: ValidConfig) -> Result<Self> {
        refuse_oracle(name)?;
        let controller = preset::build(name, config.control_dt, settings)?;
        Self::new(config, Policy::Preset(controller))
    }

    /// A trained actor `mlp` acting in the environment of `config` (a residual configuration
    /// adds its output to the base preset's command); the observation must be `config`'s.
    pub fn learned(mlp: Mlp, config: ValidConfig) -> Result<Self> {
        let dim = config.observation_dim();
        if mlp.inputs() != dim || mlp.outputs() != 1 {
            return Err(Error::invalid(
                "policy",
                format!(
                    "takes {} observations and gives {} actions; the environment has {dim} \
                     observations and 1 action",
                    mlp.inputs(),
                    mlp.outputs()
                ),
            ));
        }
        let base = match &config.residual {
            Some(r) => {
                refuse_oracle(&r.base)?;
                Some(preset::build(&r.base, config.control_dt, &r.settings.0)?)
            }
            None => None,
        };
        Self::new(
            config,
            Policy::Learned {
                mlp: Box::new(mlp),
                base,
            },
        )
    }

    fn new(config: ValidConfig, policy: Policy) -> Result<Self> {
        let estimates = OnlineEstimates::new(&config)?;
        let reference = config.reference.fixed().cloned().ok_or_else(|| {
            Error::invalid(
                "reference",
                "a random profile is drawn per episode; give the controller a fixed reference",
            )
        })?;
        let period = reference.period().unwrap_or(config.params.gait_period);
        let base_slot = match policy {
            Policy::Learned { base: Some(_), .. } => config.layout().index("base_command"),
            _ => None,
        };
        Ok(Self {
            obs: vec![0.0; config.observation_dim()],
            supervisor: Supervisor::new(config.residual.as_ref(), config.control_dt),
            config,
            policy,
            estimates,
            reference,
            reference_now: [0.0; 4],
            period,
            time: 0.0,
            phase: (0.0, 1.0),
            phase_step: (0.0, 1.0),
            travel_origin: 0.0,
            base_slot,
            base_next: 0.0,
            action: 0.0,
            last: Sample::default(),
            started: false,
            held: 0,
        })
    }

    /// Replaces the reference to track (and the gait period its phase runs at); takes effect
    /// at the next [`RealtimeController::start`].
    pub fn set_reference(&mut self, reference: Reference, period: f64) -> Result<()> {
        check_range("period", period, 1e-3, 1e4)?;
        self.reference = reference;
        self.period = period;
        self.started = false;
        Ok(())
    }

    /// The control period (s).
    pub fn dt(&self) -> f64 {
        self.config.control_dt
    }

    /// The observation of the last period (as the environment would have written it).
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// The reference force now (N).
    pub fn reference_force(&self) -> f64 {
        self.reference_now[0]
    }

    /// Starts an episode at the end of pre-tension (time 0, travel measured from `sample`'s
    /// angle); returns the command for the first period (rad/s).
    pub fn start(&mut self, sample: &Sample) -> Result<f64> {
        sample.check()?;
        self.time = 0.0;
        self.phase = (0.0, 1.0);
        self.phase_step = (std::f64::consts::TAU * self.config.control_dt / self.period).sin_cos();
        self.travel_origin = sample.angle;
        self.reference_now = self.reference.eval(0.0);
        self.base_next = 0.0;
        let params = self.config.params;
        if let Policy::Preset(c) | Policy::Learned { base: Some(c), .. } = &mut self.policy {
            c.set_plant(&params)?;
            c.reset();
        }
        if let Some(e) = self.estimates.as_mut() {
            e.reset();
        }
        self.supervisor.reset();
        self.last = *sample;
        self.started = true;
        self.held = 0;
        self.agent_step()
    }

    /// One control period: `sample` is what the sensors read at its end; returns the command
    /// for the next period (rad/s).
    pub fn step(&mut self, sample: &Sample) -> Result<f64> {
        if !self.started {
            return Err(Error::State(
                "start() the controller with the readings at the end of pre-tension first".into(),
            ));
        }
        sample.check()?;
        self.last = *sample;
        self.time += self.config.control_dt;
        let ((s, c), (sd, cd)) = (self.phase, self.phase_step);
        self.phase = (s * cd + c * sd, c * cd - s * sd);
        self.reference_now = self.reference.eval(self.time);
        if let Some(r) = self.config.residual.as_ref() {
            let measured = self.reference_now[0] - sample.force;
            self.supervisor.update(r, measured, self.config.control_dt);
            self.supervisor.gate(r, sample.force);
        }
        if let Some(e) = self.estimates.as_mut() {
            e.update(&Measurement {
                force: sample.force,
                reference: self.reference_now,
                speed: sample.speed,
                command: sample.command,
            });
        }
        self.held += 1;
        if self.held < self.config.action_repeat {
            // Within an agent step: the action held, the base acting on this period's readings.
            self.base_step();
            return Ok(self.command_fraction() * RATED_SPEED);
        }
        self.held = 0;
        self.agent_step()
    }

    /// The observation and the base's command of a period (within an agent step, the
    /// environment's mid-step base update; at one, what the agent then reads).
    fn base_step(&mut self) {
        self.write_obs();
        if let Policy::Learned { base: Some(b), .. } = &mut self.policy {
            let layout = self.config.layout();
            self.base_next = f64::from(b.action(&layout.decode(&self.obs)) as f32);
            if let Some(i) = self.base_slot {
                layout.set(i, self.base_next * RATED_SPEED, &mut self.obs);
            }
        }
    }

    /// The observation, the base's command and the agent's action at an agent step; the
    /// command of the next period.
    fn agent_step(&mut self) -> Result<f64> {
        self.base_step();
        self.action = match &mut self.policy {
            Policy::Preset(c) => {
                f64::from(c.action(&self.config.layout().decode(&self.obs)) as f32)
            }
            Policy::Learned { mlp, .. } => {
                let mut a = [0.0f32];
                mlp.act_batch(&self.obs, &mut a)?;
                f64::from(a[0])
            }
        };
        Ok(self.command_fraction() * RATED_SPEED)
    }

    /// The command fraction of the held action (the environment's `period_command_fraction`):
    /// the residual's contribution at full share goes into the supervisor's harm monitor.
    fn command_fraction(&mut self) -> f64 {
        let a = self.action;
        let fraction = match (&self.config.residual, &self.policy) {
            (Some(r), Policy::Learned { base: Some(_), .. }) => {
                let force = self.last.force;
                let c = self.supervisor.contribution(r, a, force);
                let fraction =
                    r.command_fraction(self.base_next, a, force, self.supervisor.share_for(r, c));
                self.supervisor.record(r, c, self.config.control_dt);
                fraction
            }
            _ => a,
        };
        self.config
            .limit_payout(fraction, self.last.angle - self.travel_origin)
    }

    fn write_obs(&mut self) {
        let (stiffness, hysteresis) = self
            .estimates
            .as_ref()
            .map_or(((0.0, 0.0), (0.0, 0.0)), |e| {
                (e.stiffness(), e.hysteresis())
            });
        let q = Quantities {
            time: self.time,
            reference: &self.reference,
            reference_now: self.reference_now,
            force_measured: self.last.force,
            speed_measured: self.last.speed,
            command: self.last.command,
            travel: self.last.angle - self.travel_origin,
            phase: self.phase,
            base_command: self.base_next * RATED_SPEED,
            stiffness,
            hysteresis,
        };
        self.config.layout().write(&q, &mut self.obs);
    }
}

impl std::fmt::Debug for RealtimeController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RealtimeController")
            .field("dt", &self.config.control_dt)
            .field("time", &self.time)
            .finish_non_exhaustive()
    }
}
