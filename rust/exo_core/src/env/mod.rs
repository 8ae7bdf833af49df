//! The force-tracking environment: one episode of the rig at the control rate.
//!
//! Each [`ForceEnv::step`] takes the agent's action `a ∈ [−1, 1]` (the servo speed command at
//! the output shaft as a fraction of the rated 250 r/min), holds it for `action_repeat` control
//! periods of `physics_substeps` physics steps each, and writes the observation.
//!
//! Seeding: [`ForceEnv::reset`] with a seed reseeds the environment's master generator
//! (ChaCha8, portable); every reset draws one `u64` from it to seed the episode's generator,
//! from which the episode's parameters, its reference (for random profiles) and all sensor noise
//! are drawn. An episode therefore depends only on the seed and the number of resets since.
//!
//! - [`config`]: the configuration tables and their validation.
//! - `info`: what a step reports besides the observation.
//! - `pretension`: the rig's pre-tensioning at reset.
//! - `residual`: the base controller of a residual environment.

pub mod config;
pub mod deploy;
mod estimates;
mod info;
mod pretension;
mod residual;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::control::{preset, Controller, Measurement};
use crate::delay::DelayLine;
use crate::error::{check_range, Error, Result};
use crate::observation::{ObservationLayout, Quantities};
use crate::params::PlantParams;
use crate::plant::Plant;
use crate::reference::Reference;
use crate::sensors::Encoder;

pub use crate::observation::{DERIVATIVE_SCALES, FORCE_SCALE, RATED_SPEED, TRAVEL_SCALE};
pub use crate::reference::ReferenceSpec;
pub use config::{
    env_specs, EnvConfig, IntoValidConfig, OptionGroup, Pretension, Residual, ValidConfig,
};
pub use info::{StepInfo, StepOutcome};
pub use residual::Supervisor;

/// One environment.
pub struct ForceEnv {
    config: ValidConfig,
    base: Option<Box<dyn Controller>>,
    /// The online estimators, with `observe_stiffness` or `observe_friction`.
    estimates: Option<Box<estimates::OnlineEstimates>>,
    base_next: f64,
    scratch: Vec<f32>,
    master: ChaCha8Rng,
    rng: ChaCha8Rng,
    plant: Plant,
    encoder: Encoder,
    latency: DelayLine,
    reference: Reference,
    period: f64,
    params: PlantParams,
    time: f64,
    steps: u64,
    max_steps: u64,
    last_action: f64,
    info: StepInfo,
    reference_now: crate::reference::Derivatives,
    progress: Progress,
    /// sin and cos of the gait phase 2πt/T, advanced by a rotation each control period.
    phase: (f64, f64),
    phase_step: (f64, f64),
    /// sin and cos of this episode's bend phase.
    bend_phase: (f64, f64),
    /// Encoder output angle at the end of pre-tension (origin of the observed travel).
    travel_origin: f64,
    /// Index of the observed base command, in a residual environment that observes it.
    base_slot: Option<usize>,
    /// The episode driven by the base alone, with `residual_harm`.
    shadow: Option<Box<residual::Shadow>>,
    /// The running tracking error of `residual_error_floor`.
    supervisor: residual::Supervisor,
    /// The slack potential after the last step (`slack_potential`).
    potential: f64,
    needs_reset: bool,
}

/// State of a step in progress (see [`ForceEnv::begin_step`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Progress {
    /// The agent's action.
    action: f64,
    /// The command fraction of the step's first period (the action in a plain environment).
    applied: f64,
    tracking: f64,
    periods: u32,
    terminated: bool,
}

impl ForceEnv {
    /// A new environment (call [`ForceEnv::reset`] before stepping); an [`EnvConfig`] is
    /// validated first.
    pub fn new(config: impl IntoValidConfig) -> Result<Self> {
        Self::shared(config.into_valid()?)
    }

    /// A new environment of a validated configuration, possibly shared with others (a batch's
    /// environments share one, so that it takes one place in the processor's caches instead of
    /// one each).
    pub fn shared(config: ValidConfig) -> Result<Self> {
        let shadow = match &config.residual {
            Some(r) if r.harm > 0.0 => Some(Box::new(residual::Shadow::new(Self::build(
                config.clone(),
                None,
            )?))),
            _ => None,
        };
        Self::build(config, shadow)
    }

    fn build(config: ValidConfig, shadow: Option<Box<residual::Shadow>>) -> Result<Self> {
        let base = match &config.residual {
            Some(r) => Some(preset::build(&r.base, config.control_dt, &r.settings.0)?),
            None => None,
        };
        let params = config.params;
        let plant = Plant::new(&params, config.physics_dt())?;
        let base_slot = config.layout().index("base_command");
        let estimates = estimates::OnlineEstimates::new(&config)?;
        // A random reference is drawn at each reset.
        let reference = config
            .reference
            .fixed()
            .cloned()
            .unwrap_or(Reference::Constant(0.0));
        Ok(Self {
            supervisor: residual::Supervisor::new(config.residual.as_ref(), config.control_dt),
            base,
            estimates,
            base_next: 0.0,
            scratch: vec![0.0; config.observation_dim()],
            encoder: Encoder::new(&params, 0.0),
            latency: DelayLine::new(0, 0.0),
            period: config.period(),
            max_steps: config.max_steps(),
            master: ChaCha8Rng::seed_from_u64(0),
            rng: ChaCha8Rng::seed_from_u64(0),
            plant,
            reference,
            params,
            config,
            time: 0.0,
            steps: 0,
            last_action: 0.0,
            info: StepInfo::default(),
            reference_now: [0.0; 4],
            progress: Progress::default(),
            phase: (0.0, 1.0),
            phase_step: (0.0, 1.0),
            bend_phase: (0.0, 1.0),
            travel_origin: 0.0,
            base_slot,
            shadow,
            potential: 0.0,
            needs_reset: true,
        })
    }

    /// The encoder's output-shaft angle (rad), as the rig's controller reads it.
    pub fn encoder_angle(&self) -> f64 {
        self.encoder.output_angle()
    }

    /// The configuration.
    pub fn config(&self) -> &ValidConfig {
        &self.config
    }

    /// Where each entry sits in this environment's observations.
    pub fn layout(&self) -> &ObservationLayout {
        self.config.layout()
    }

    /// This episode's parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// This episode's reference period, or its gait period for a profile without one (s): the
    /// period of the phase observation.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The plant (for inspection in tests and tools).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// This episode's reference.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The latest step's report.
    pub fn info(&self) -> &StepInfo {
        &self.info
    }

    /// Whether the environment has no running episode (never reset, ended, or its reset
    /// failed): `step` refuses until `reset`.
    pub fn needs_reset(&self) -> bool {
        self.needs_reset
    }

    /// Ends the running episode: `step` refuses until the next `reset`.
    pub fn abandon(&mut self) {
        self.needs_reset = true;
    }

    /// Agent steps taken in this episode.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Starts an episode. `seed` reseeds the master generator; `overrides` fix parameters
    /// (index into [`crate::params::PARAM_SPECS`], value) after randomisation.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        overrides: &[(usize, f64)],
        obs: &mut [f32],
    ) -> Result<()> {
        self.check_obs(obs)?;
        if let Some(s) = seed {
            self.master = ChaCha8Rng::seed_from_u64(s);
        }
        self.rng = ChaCha8Rng::seed_from_u64(self.master.next_u64());
        let episode = self.shadow.is_some().then(|| self.rng.clone());
        self.start_episode(overrides, obs)?;
        if let (Some(shadow), Some(rng)) = (self.shadow.as_mut(), episode) {
            shadow.start(rng, overrides)?;
        }
        Ok(())
    }

    /// Draws the episode from the episode generator `self.rng` and pre-tensions the rig.
    fn start_episode(&mut self, overrides: &[(usize, f64)], obs: &mut [f32]) -> Result<()> {
        // The draw is checked by `sample`; fixed values are checked here, each and together.
        let mut params = self
            .config
            .randomization
            .sample(&self.config.params, &mut self.rng)?;
        if !overrides.is_empty() {
            for &(index, value) in overrides {
                params.set_index(index, value)?;
            }
            params.validate()?;
        }
        self.reference = self.config.reference.instantiate(&mut self.rng)?;
        self.period = self.reference.period().unwrap_or(params.gait_period);
        self.params = params;
        self.bend_phase = params.bend_phase.sin_cos();
        let dt = self.config.physics_dt();
        self.plant.reset(&params, dt)?;
        self.latency.reset(params.command_latency as usize, 0.0);
        self.time = 0.0;
        self.phase = (0.0, 1.0);
        self.phase_step = (std::f64::consts::TAU * self.config.control_dt / self.period).sin_cos();
        self.steps = 0;
        // An interrupted pre-tensioning leaves an episode that needs a new reset.
        self.needs_reset = true;
        let command = self.pretension()?;
        self.needs_reset = false;
        self.time = 0.0;
        self.travel_origin = self.encoder.output_angle();
        self.last_action = command / RATED_SPEED;
        self.info.time = 0.0;
        self.info.reward_tracking = 0.0;
        self.info.reward_rate = 0.0;
        self.info.reward_safety = 0.0;
        self.info.reward_residual = 0.0;
        self.info.reward_harm = 0.0;
        self.info.reward_shaping = 0.0;
        self.info.reward_tracking_base = 0.0;
        self.potential = self.slack_potential();
        self.refresh_reference();
        if let Some(base) = self.base.as_mut() {
            base.set_plant(&self.params)?;
            base.reset();
        }
        if let Some(estimates) = self.estimates.as_mut() {
            estimates.reset();
        }
        self.supervisor.reset();
        self.info.residual_share = self.residual_share();
        self.write_obs(obs);
        self.observe_base(obs);
        Ok(())
    }

    /// Applies `action` (fraction of the rated speed, in [−1, 1]) and writes the observation.
    pub fn step(&mut self, action: f64, obs: &mut [f32]) -> Result<StepOutcome> {
        self.check_obs(obs)?;
        self.begin_step(action)?;
        while self.period_pending() {
            let u = self.begin_period();
            self.plant.run(u, self.config.physics_substeps);
            self.end_period();
        }
        Ok(self.finish_step(obs))
    }

    /// First phase of [`ForceEnv::step`]: checks and stores the action (the caller checks the
    /// observation buffer's length).
    ///
    /// The phases let a batch run the physics of several environments in lockstep, which
    /// overlaps their independent dependency chains; they compute exactly what `step` does.
    pub(crate) fn begin_step(&mut self, action: f64) -> Result<()> {
        if self.needs_reset {
            return Err(Error::State(
                "the episode has ended (or never started): call reset() before step()".into(),
            ));
        }
        check_range("action", action, -1.0, 1.0)?;
        self.progress = Progress {
            action,
            applied: self.command_fraction(action),
            tracking: 0.0,
            periods: 0,
            terminated: false,
        };
        Ok(())
    }

    /// Whether the current step has control periods left.
    #[inline]
    pub(crate) fn period_pending(&self) -> bool {
        !self.progress.terminated && self.progress.periods < self.config.action_repeat
    }

    /// Starts a control period; returns the command to hold over its physics steps.
    #[inline]
    pub(crate) fn begin_period(&mut self) -> f64 {
        self.set_bend();
        let fraction = self.period_command_fraction(self.progress.action);
        self.latency.push(fraction * RATED_SPEED)
    }

    /// The plant (for lockstep batches).
    #[inline]
    pub(crate) fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// Physics substeps per control period.
    #[inline]
    pub(crate) fn substeps(&self) -> u32 {
        self.config.physics_substeps
    }

    /// Ends a control period: sensors, time, reward, safety.
    #[inline]
    pub(crate) fn end_period(&mut self) {
        self.sample_sensors(self.latency_last());
        self.progress.periods += 1;
        self.time += self.config.control_dt;
        let ((s, c), (sd, cd)) = (self.phase, self.phase_step);
        self.phase = (s * cd + c * sd, c * cd - s * sd);
        self.refresh_reference();
        if let Some(estimates) = self.estimates.as_mut() {
            estimates.update(&Measurement {
                force: self.info.force_measured,
                reference: self.reference_now,
                speed: self.info.speed_measured,
                command: self.info.command,
            });
        }
        self.supervise();
        let e = (self.info.force_ref - self.info.force) / self.config.force_scale;
        self.progress.tracking -= self.config.error_weight * e * e;
        if self.info.force > self.config.safety_force {
            self.progress.terminated = true;
        }
        if self.base.is_some() && self.period_pending() {
            // The base controller runs every control period; at the step's end it reads the
            // observation itself (in `finish_step`).
            let mut scratch = std::mem::take(&mut self.scratch);
            self.write_obs(&mut scratch);
            self.base_next = self.base_action(&scratch);
            self.scratch = scratch;
        }
    }

    /// Last phase of [`ForceEnv::step`]: rewards, episode end, observation.
    pub(crate) fn finish_step(&mut self, obs: &mut [f32]) -> StepOutcome {
        let Progress {
            action: agent,
            applied: action,
            tracking,
            periods,
            terminated,
            ..
        } = self.progress;
        let tracking = tracking / periods as f64;
        let da = action - self.last_action;
        let rate = -self.config.rate_weight * da * da;
        let safety = if terminated {
            -self.config.termination_penalty
        } else {
            0.0
        };
        let residual = match &self.config.residual {
            Some(r) if r.weight > 0.0 => -r.weight * agent * agent,
            _ => 0.0,
        };
        let (harm, tracking_base) = match self.shadow.as_mut() {
            Some(shadow) => shadow.harm(tracking),
            None => (0.0, 0.0),
        };
        let potential = self.slack_potential();
        let shaping = potential - self.potential;
        self.potential = potential;
        self.last_action = action;
        self.steps += 1;
        let truncated = !terminated && self.steps >= self.max_steps;
        self.needs_reset = terminated || truncated;
        self.info.reward_tracking = tracking;
        self.info.reward_rate = rate;
        self.info.reward_safety = safety;
        self.info.reward_residual = residual;
        self.info.reward_harm = harm;
        self.info.reward_shaping = shaping;
        self.info.reward_tracking_base = tracking_base;
        self.write_obs(obs);
        self.observe_base(obs);
        StepOutcome {
            reward: tracking + rate + safety + residual + harm + shaping,
            terminated,
            truncated,
        }
    }

    /// The encoder's output-shaft travel since the end of pre-tension (rad).
    #[inline]
    pub(super) fn travel(&self) -> f64 {
        self.encoder.output_angle() - self.travel_origin
    }

    /// The slack potential `−c max(0, −x)` of the travel `x` now (0 without `slack_potential`).
    fn slack_potential(&self) -> f64 {
        let c = self.config.slack_potential;
        if c > 0.0 {
            -c * (-self.travel()).max(0.0)
        } else {
            0.0
        }
    }

    fn check_obs(&self, obs: &[f32]) -> Result<()> {
        let dim = self.config.layout().dim();
        if obs.len() != dim {
            return Err(Error::invalid(
                "observation buffer",
                format!("needs length {dim}, got {}", obs.len()),
            ));
        }
        Ok(())
    }

    /// One control period under output-shaft command `u` (at the current phase).
    fn control_period(&mut self, u: f64) {
        self.set_bend();
        let applied = self.latency.push(u);
        self.plant.run(applied, self.config.physics_substeps);
        self.sample_sensors(applied);
    }

    /// The friction factor μΘ of the sheath's bend now (the gait phase's rotation state).
    #[inline]
    fn bend_now(&self) -> f64 {
        let p = &self.params;
        if p.bend_amplitude > 0.0 {
            let (s, c) = self.phase;
            let (sp, cp) = self.bend_phase;
            p.mu_theta * (1.0 + p.bend_amplitude * (s * cp + c * sp))
        } else {
            p.mu_theta
        }
    }

    /// Applies the sheath's bend now.
    #[inline]
    fn set_bend(&mut self) {
        let mu = self.bend_now();
        self.plant.set_mu_theta(mu);
        self.info.mu_theta = mu;
    }

    /// The command the latency line released last (the one applied in this period).
    #[inline]
    fn latency_last(&self) -> f64 {
        self.plant.command()
    }

    /// Reads the sensors at the end of a control period in which `applied` was held.
    #[inline]
    fn sample_sensors(&mut self, applied: f64) {
        let info = &mut self.info;
        info.command = applied;
        info.force = self.plant.cable.tension_distal;
        info.tension_motor = self.plant.cable.tension_motor;
        info.speed = self.plant.output_speed();
        info.force_measured = self.plant.force_sensor.sample(&mut self.rng);
        info.speed_measured = self
            .encoder
            .sample(self.plant.servo.angle, self.config.control_dt);
    }

    fn refresh_reference(&mut self) {
        self.reference_now = self.reference.eval(self.time);
        self.info.time = self.time;
        self.info.force_ref = self.reference_now[0];
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let info = &self.info;
        let q = Quantities {
            time: self.time,
            reference: &self.reference,
            reference_now: self.reference_now,
            force_measured: info.force_measured,
            speed_measured: info.speed_measured,
            command: info.command,
            travel: self.travel(),
            phase: self.phase,
            base_command: self.base_next * RATED_SPEED,
            stiffness: self
                .estimates
                .as_ref()
                .map_or((0.0, 0.0), |e| e.stiffness()),
            hysteresis: self
                .estimates
                .as_ref()
                .map_or((0.0, 0.0), |e| e.hysteresis()),
        };
        self.config.layout().write(&q, obs);
    }
}

impl std::fmt::Debug for ForceEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ForceEnv")
            .field("config", &self.config)
            .field("params", &self.params)
            .field("time", &self.time)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}
