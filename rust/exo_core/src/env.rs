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

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::control::{preset, Controller, ObservationLayout};
use crate::delay::DelayLine;
use crate::error::{check_integer, check_range, Error, Result};
use crate::params::{check_param, PlantParams};
use crate::plant::Plant;
use crate::randomize::Randomization;
use crate::reference::Reference;
use crate::sensors::Encoder;

/// Rated output speed, the action scale: 250 r/min (paper 4.1), rad/s.
pub const RATED_SPEED: f64 = 250.0 * std::f64::consts::TAU / 60.0;
/// Observation scale of forces (N).
pub const FORCE_SCALE: f64 = 100.0;
/// Observation scales of the reference's first three derivatives (N/s, N/s², N/s³), about the
/// largest values of the default knee profile.
pub const DERIVATIVE_SCALES: [f64; 3] = [2.0e3, 1.0e5, 5.0e6];

/// Scale of the observed cable travel (output-shaft radians since the end of pre-tension).
pub const TRAVEL_SCALE: f64 = 1.0;

/// How the reference of an episode is obtained.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// The same profile every episode.
    Fixed(Reference),
    /// A new random multisine every episode, drawn from the episode's generator.
    Multisine {
        components: usize,
        f_low: f64,
        f_high: f64,
        amplitude: f64,
        offset: f64,
    },
}

impl ReferenceSpec {
    fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Reference> {
        match self {
            Self::Fixed(r) => Ok(r.clone()),
            Self::Multisine {
                components,
                f_low,
                f_high,
                amplitude,
                offset,
            } => Reference::multisine(*components, *f_low, *f_high, *amplitude, *offset, rng),
        }
    }

    /// Checks the profile's settings (a random profile is drawn once with a fixed seed).
    pub fn validate(&self) -> Result<()> {
        self.instantiate(&mut ChaCha8Rng::seed_from_u64(0))
            .map(|_| ())
    }

    /// Period of the profile, if it has one.
    pub fn period(&self) -> Option<f64> {
        match self {
            Self::Fixed(r) => r.period(),
            Self::Multisine { .. } => None,
        }
    }

    fn natural_duration(&self) -> Option<f64> {
        match self {
            Self::Fixed(r) => r.natural_duration(),
            Self::Multisine { .. } => None,
        }
    }
}

/// Pre-tensioning at reset: the motor turns at `speed` until the measured force exceeds `force`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pretension {
    /// Force to reach (N); the paper's 5 N.
    pub force: f64,
    /// Output-shaft speed (rad/s); the paper's 0.2 r/min.
    pub speed: f64,
    /// Simulated time after which pre-tensioning gives up (s).
    pub timeout: f64,
    /// Whether to skip the quasi-static part of the loading in closed form (see
    /// [`crate::plant::Plant::preload`]): up to 4 noise standard deviations below the force
    /// at which the reading can first trigger, the rest simulated.
    pub fast_forward: bool,
}

impl Default for Pretension {
    fn default() -> Self {
        Self {
            force: 5.0,
            speed: 0.2 * std::f64::consts::TAU / 60.0,
            timeout: 60.0,
            fast_forward: true,
        }
    }
}

/// A residual environment: the servo command is `u = u_base + α ω_rated a`, where `u_base` is a
/// controller preset computed inside the environment every control period and `a ∈ [−1, 1]`
/// the agent's action.
#[derive(Debug, Clone, PartialEq)]
pub struct Residual {
    /// The base controller preset (see [`crate::control::preset`]).
    pub base: String,
    /// Overrides of the preset's settings.
    pub settings: Vec<(String, f64)>,
    /// α, the residual's share of the rated speed.
    pub scale: f64,
    /// Whether the observation ends with the base command (fraction of the rated speed).
    pub observe_base: bool,
    /// Whether the summed command is clipped to the servo's command range [−1, 1]; without,
    /// the servo's own speed limit saturates it.
    pub clip: bool,
}

impl Default for Residual {
    fn default() -> Self {
        Self {
            base: "dob_ffpd".into(),
            settings: Vec::new(),
            scale: 0.2,
            observe_base: true,
            clip: true,
        }
    }
}

/// Configuration of an environment (everything but the per-episode draws).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// Control period (s).
    pub control_dt: f64,
    /// Physics steps per control period.
    pub physics_substeps: u32,
    /// Episode length (s); `None` means three gait cycles, or the profile's natural length.
    pub episode_seconds: Option<f64>,
    /// Control periods each action is held for.
    pub action_repeat: u32,
    /// Scale of the tracking error in the reward (N).
    pub force_scale: f64,
    /// Weight of the squared normalised tracking error.
    pub error_weight: f64,
    /// Weight of the squared change of action between steps.
    pub rate_weight: f64,
    /// Distal force that ends the episode (N).
    pub safety_force: f64,
    /// Reward subtracted on a safety termination.
    pub termination_penalty: f64,
    /// Horizons of the reference preview (s).
    pub preview: Vec<f64>,
    /// Whether the observation carries the encoder's output-shaft travel since the end of
    /// pre-tension (with the force reading it tells the episode's stiffness).
    pub observe_travel: bool,
    /// Pre-tensioning at reset, or none.
    pub pretension: Option<Pretension>,
    /// The reference profile.
    pub reference: ReferenceSpec,
    /// Base physical parameters.
    pub params: PlantParams,
    /// Per-episode randomisation around (replacing) the base parameters.
    pub randomization: Randomization,
    /// A residual on top of a base controller, or none (the plain environment).
    pub residual: Option<Residual>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            control_dt: 1.0e-3,
            physics_substeps: 10,
            episode_seconds: None,
            action_repeat: 1,
            force_scale: FORCE_SCALE,
            error_weight: 1.0,
            rate_weight: 0.01,
            safety_force: 300.0,
            termination_penalty: 100.0,
            preview: vec![0.01, 0.05, 0.1],
            observe_travel: false,
            pretension: Some(Pretension::default()),
            reference: ReferenceSpec::Fixed(Reference::knee()),
            params: PlantParams::default(),
            randomization: Randomization::none(),
            residual: None,
        }
    }
}

impl EnvConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        check_range("control_dt", self.control_dt, 1.0e-4, 0.05)?;
        check_integer(
            "physics_substeps",
            self.physics_substeps as f64,
            1.0,
            1000.0,
        )?;
        let physics_dt = self.physics_dt();
        if !(1.0e-6..=1.0e-3).contains(&physics_dt) {
            return Err(Error::invalid(
                "physics_substeps",
                format!(
                    "control_dt / physics_substeps = {physics_dt} s; the physics step must lie in [1e-6, 1e-3] s"
                ),
            ));
        }
        if let Some(s) = self.episode_seconds {
            check_range("episode_seconds", s, self.control_dt, 1.0e5)?;
        }
        check_integer("action_repeat", self.action_repeat as f64, 1.0, 1000.0)?;
        check_range("force_scale", self.force_scale, 1e-3, 1e5)?;
        check_range("error_weight", self.error_weight, 0.0, 1e6)?;
        check_range("rate_weight", self.rate_weight, 0.0, 1e6)?;
        check_range("safety_force", self.safety_force, 1.0, 1e5)?;
        check_range("termination_penalty", self.termination_penalty, 0.0, 1e9)?;
        if self.preview.len() > 32 {
            return Err(Error::invalid(
                "preview",
                format!("at most 32 horizons, got {}", self.preview.len()),
            ));
        }
        for (i, &h) in self.preview.iter().enumerate() {
            check_range(&format!("preview[{i}]"), h, 0.0, 10.0)?;
        }
        self.reference.validate()?;
        if let Some(r) = &self.residual {
            check_range("residual_scale", r.scale, 0.0, 2.0)?;
            crate::control::preset::build(&r.base, self.control_dt, &r.settings)?;
        }
        if let Some(p) = &self.pretension {
            check_range("pretension.force", p.force, 0.0, 1000.0)?;
            check_range("pretension.speed", p.speed, 1e-4, RATED_SPEED)?;
            check_range("pretension.timeout", p.timeout, 0.0, 3600.0)?;
        }
        self.params.validate()
    }

    /// Physics step (s).
    pub fn physics_dt(&self) -> f64 {
        self.control_dt / self.physics_substeps as f64
    }

    /// Episode length (s).
    pub fn episode_length(&self) -> f64 {
        self.episode_seconds.unwrap_or_else(|| {
            self.reference
                .natural_duration()
                .unwrap_or(3.0 * self.params.gait_period)
        })
    }

    /// Agent steps per episode.
    pub fn max_steps(&self) -> u64 {
        let steps = self.episode_length() / (self.control_dt * self.action_repeat as f64);
        (steps.round() as u64).max(1)
    }

    /// Names of the observation's entries, in order.
    pub fn observation_names(&self) -> Vec<String> {
        let mut names: Vec<String> = [
            "force_measured",
            "force_ref",
            "force_ref_d1",
            "force_ref_d2",
            "force_ref_d3",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        names.extend(
            self.preview
                .iter()
                .map(|h| format!("force_ref_preview_{}ms", (h * 1000.0).round() as i64)),
        );
        names.extend(
            ["tracking_error", "speed_measured", "command"]
                .iter()
                .map(|s| s.to_string()),
        );
        if self.observe_travel {
            names.push("travel".into());
        }
        names.extend(["phase_sin".to_string(), "phase_cos".to_string()]);
        if self.observes_base() {
            names.push("base_command".into());
        }
        names
    }

    /// Scale each raw quantity is divided by in the observation (phase entries: 1).
    pub fn observation_scales(&self) -> Vec<f64> {
        let mut s = vec![
            FORCE_SCALE,
            FORCE_SCALE,
            DERIVATIVE_SCALES[0],
            DERIVATIVE_SCALES[1],
            DERIVATIVE_SCALES[2],
        ];
        s.extend(self.preview.iter().map(|_| FORCE_SCALE));
        s.extend([FORCE_SCALE, RATED_SPEED, RATED_SPEED]);
        if self.observe_travel {
            s.push(TRAVEL_SCALE);
        }
        s.extend([1.0, 1.0]);
        if self.observes_base() {
            s.push(RATED_SPEED);
        }
        s
    }

    /// Length of the observation vector.
    pub fn observation_dim(&self) -> usize {
        self.plain_observation_dim() + usize::from(self.observes_base())
    }

    /// Length of the plain environment's part of the observation.
    pub fn plain_observation_dim(&self) -> usize {
        10 + self.preview.len() + usize::from(self.observe_travel)
    }

    fn observes_base(&self) -> bool {
        self.residual.as_ref().is_some_and(|r| r.observe_base)
    }
}

/// What a step reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Time since the episode started (s).
    pub time: f64,
    /// True distal tension (N).
    pub force: f64,
    /// Force sensor reading (N).
    pub force_measured: f64,
    /// Reference force (N).
    pub force_ref: f64,
    /// Motor-side tension (N).
    pub tension_motor: f64,
    /// True output-shaft speed (rad/s).
    pub speed: f64,
    /// Encoder speed at the output shaft (rad/s).
    pub speed_measured: f64,
    /// Command sent to the servo in the last control period, after the command latency (rad/s).
    pub command: f64,
    /// Friction factor μΘ in the last control period.
    pub mu_theta: f64,
    /// Tracking part of the reward.
    pub reward_tracking: f64,
    /// Command-rate part of the reward.
    pub reward_rate: f64,
    /// Safety part of the reward.
    pub reward_safety: f64,
}

/// Result of one agent step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// One environment.
pub struct ForceEnv {
    config: Arc<EnvConfig>,
    base: Option<Box<dyn Controller>>,
    base_next: f64,
    scratch: Vec<f32>,
    layout: ObservationLayout,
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
    /// A new environment (call [`ForceEnv::reset`] before stepping).
    pub fn new(config: EnvConfig) -> Result<Self> {
        Self::shared(Arc::new(config))
    }

    /// A new environment of a configuration shared with others (a batch's environments share
    /// one, so that it takes one place in the processor's caches instead of one each).
    pub fn shared(config: Arc<EnvConfig>) -> Result<Self> {
        config.validate()?;
        let base = match &config.residual {
            Some(r) => Some(preset::build(&r.base, config.control_dt, &r.settings)?),
            None => None,
        };
        let params = config.params;
        let plant = Plant::new(&params, config.physics_dt())?;
        let reference = match &config.reference {
            ReferenceSpec::Fixed(r) => r.clone(),
            ReferenceSpec::Multisine { .. } => Reference::Constant(0.0),
        };
        Ok(Self {
            base,
            base_next: 0.0,
            scratch: vec![0.0; config.plain_observation_dim()],
            layout: ObservationLayout::new(&config),
            encoder: Encoder::new(&params, 0.0),
            latency: DelayLine::new(0, 0.0),
            period: params.gait_period,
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
            needs_reset: true,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// This episode's parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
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
        let mut params = self
            .config
            .randomization
            .sample(&self.config.params, &mut self.rng)?;
        for &(index, value) in overrides {
            params.set_index(index, check_param(index, value)?)?;
        }
        params.validate()?;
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
        self.needs_reset = false;

        let mut command = 0.0;
        if let Some(pt) = self.config.pretension {
            command = pt.speed;
            self.plant.start_taut(pt.speed);
            // The reading can trigger once bias, noise and quantisation can lift it above
            // the threshold; up to 4σ below that the loading is quasi-static.
            let jump = pt.force
                - params.force_bias
                - 4.0 * params.force_noise
                - params.force_resolution
                - 0.1;
            if pt.fast_forward && jump > 0.0 {
                self.plant.set_mu_theta(self.bend_now());
                self.plant.preload(pt.speed, jump);
            }
            self.latency
                .reset(params.command_latency as usize, pt.speed);
            self.encoder = Encoder::new(&params, self.plant.servo.angle);
            // At least one period, so that the sensors have been read once.
            let periods = ((pt.timeout / self.config.control_dt).ceil() as u64).max(1);
            for _ in 0..periods {
                self.control_period(pt.speed);
                if self.info.force_measured > pt.force {
                    break;
                }
            }
        } else {
            self.encoder = Encoder::new(&params, self.plant.servo.angle);
            self.control_period(0.0);
        }
        self.time = 0.0;
        self.travel_origin = self.encoder.output_angle();
        self.last_action = command / RATED_SPEED;
        self.info.time = 0.0;
        self.info.reward_tracking = 0.0;
        self.info.reward_rate = 0.0;
        self.info.reward_safety = 0.0;
        self.refresh_reference();
        if let Some(base) = self.base.as_mut() {
            base.reset();
        }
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
        let fraction = self.command_fraction(self.progress.action);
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

    /// The command fraction for the agent's action `a`: `a` itself, or in a residual
    /// environment the base command plus `α a` (clipped to [−1, 1] unless disabled).
    #[inline]
    fn command_fraction(&self, a: f64) -> f64 {
        match &self.config.residual {
            None => a,
            Some(r) => {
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
    fn base_action(&mut self, obs: &[f32]) -> f64 {
        let m = self.layout.decode(obs);
        match self.base.as_mut() {
            Some(base) => base.action(&m) as f32 as f64,
            None => 0.0,
        }
    }

    /// In a residual environment: runs the base controller on the observation just written
    /// and, when observed, appends its command.
    fn observe_base(&mut self, obs: &mut [f32]) {
        if self.base.is_none() {
            return;
        }
        self.base_next = self.base_action(obs);
        if self.config.observes_base() {
            obs[self.config.plain_observation_dim()] = self.base_next as f32;
        }
    }

    /// The base command the next control period will use (fraction of the rated speed).
    pub fn base_command(&self) -> f64 {
        self.base_next
    }

    /// Last phase of [`ForceEnv::step`]: rewards, episode end, observation.
    pub(crate) fn finish_step(&mut self, obs: &mut [f32]) -> StepOutcome {
        let Progress {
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
        self.last_action = action;
        self.steps += 1;
        let truncated = !terminated && self.steps >= self.max_steps;
        self.needs_reset = terminated || truncated;
        self.info.reward_tracking = tracking;
        self.info.reward_rate = rate;
        self.info.reward_safety = safety;
        self.write_obs(obs);
        self.observe_base(obs);
        StepOutcome {
            reward: tracking + rate + safety,
            terminated,
            truncated,
        }
    }

    fn check_obs(&self, obs: &[f32]) -> Result<()> {
        let dim = self.config.observation_dim();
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
        let d = self.reference_now;
        let info = &self.info;
        obs[0] = (info.force_measured / FORCE_SCALE) as f32;
        obs[1] = (d[0] / FORCE_SCALE) as f32;
        for k in 0..3 {
            obs[2 + k] = (d[k + 1] / DERIVATIVE_SCALES[k]) as f32;
        }
        let mut i = 5;
        for &h in &self.config.preview {
            obs[i] = (self.reference.value(self.time + h) / FORCE_SCALE) as f32;
            i += 1;
        }
        let (phase_sin, phase_cos) = self.phase;
        obs[i] = ((d[0] - info.force_measured) / FORCE_SCALE) as f32;
        obs[i + 1] = (info.speed_measured / RATED_SPEED) as f32;
        obs[i + 2] = (info.command / RATED_SPEED) as f32;
        i += 3;
        if self.config.observe_travel {
            obs[i] = ((self.encoder.output_angle() - self.travel_origin) / TRAVEL_SCALE) as f32;
            i += 1;
        }
        obs[i] = phase_sin as f32;
        obs[i + 1] = phase_cos as f32;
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
