//! The environment's configuration, declared once: [`EnvConfig`], [`Pretension`] and
//! [`Residual`] are option tables ([`crate::options_table!`]) that generate their structs,
//! defaults, validation and the specs front ends read. [`EnvConfig::validated`] checks a whole
//! configuration once into a [`ValidConfig`], the only form the environments accept.

use std::ops::Deref;
use std::sync::Arc;

use crate::control::preset;
use crate::error::{Error, Result};
use crate::observation::{LayoutOptions, ObservationLayout, FORCE_SCALE, MAX_PREVIEW};
use crate::options::{Bounds, OptionSpec, OptionValue, Settings, Value};
use crate::params::PlantParams;
use crate::randomize::Randomization;
use crate::reference::{Reference, ReferenceSpec};

crate::options_table! {
    /// Pre-tensioning at reset: the motor turns at `speed_rpm` until the measured force exceeds
    /// `force` (the rig's procedure).
    pub struct Pretension, "pretension option", "pretension." {
        /// Force to reach; the paper's 5 N.
        force: f64 = 5.0, Bounds::range(0.0, 1000.0), "N";
        /// Output-shaft speed while pre-tensioning; the paper's 0.2 r/min.
        speed_rpm: f64 = 0.2, Bounds::range(1.0e-3, 250.0), "r/min";
        /// Simulated time after which pre-tensioning gives up.
        timeout: f64 = 60.0, Bounds::range(0.0, 3600.0), "s";
        /// Whether the quasi-static part of the loading is skipped in closed form (see
        /// `Plant::preload`): up to 4 noise standard deviations below the force at which the
        /// reading can first trigger, the rest simulated.
        fast_forward: bool = true, Bounds::NONE, "";
    }
}

impl Pretension {
    /// The output-shaft speed (rad/s).
    pub fn speed(&self) -> f64 {
        self.speed_rpm * std::f64::consts::TAU / 60.0
    }
}

/// `pretension`: `True` or `None` (the rig's procedure), `False` (none), or a dict of
/// [`Pretension`]'s options.
impl OptionValue for Option<Pretension> {
    const KIND: &'static str = "bool | dict";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        match value {
            Value::None | Value::Bool(true) => Ok(Some(Pretension::default())),
            Value::Bool(false) => Ok(None),
            Value::Map(m) => Pretension::from_options(m).map(Some),
            other => Err(crate::options::wrong_type(name, "a bool or a dict", other)),
        }
    }
    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        self.as_ref().map_or(Ok(()), Pretension::check_fields)
    }
    fn to_value(&self) -> Value {
        Value::Bool(self.is_some())
    }
}

crate::options_table! {
    /// A residual environment: the servo command is `u = u_base + α ω_rated a`, where `u_base`
    /// is a controller preset computed inside the environment every control period and
    /// `a ∈ [−1, 1]` the agent's action.
    pub struct Residual, "residual option", "" {
        /// The base controller preset (`exo_env.PRESETS`).
        base: String = "dob_ffpd".into(), Bounds::NONE, "";
        /// Overrides of the base preset's settings.
        settings as "base_settings": Settings = Settings::default(), Bounds::NONE, "";
        /// α, the residual's share of the rated speed.
        scale as "residual_scale": f64 = 0.2, Bounds::range(0.0, 2.0), "-";
        /// Whether the observation ends with the base command.
        observe_base: bool = true, Bounds::NONE, "";
        /// Whether the summed command is clipped to the servo's command range [−1, 1]; without,
        /// the servo's own speed limit saturates it.
        clip as "clip_command": bool = true, Bounds::NONE, "";
        /// Weight `w` of the residual's penalty `−w a²` per agent step (0: none): it keeps the
        /// agent at its base where correcting the base does not pay.
        weight as "residual_weight": f64 = 0.0, Bounds::range(0.0, 1.0e3), "-";
        /// Force reading below which the residual is not applied (N; 0: always applied): a
        /// slack cable is left to the base to take up, so that no residual can hold it slack.
        gate as "residual_gate": f64 = 0.0, Bounds::range(0.0, 100.0), "N";
        /// Whether the gate latches (with `residual_gate` > 0; off: the gate judges each control
        /// period's reading alone): once the reading falls to the gate or below, the residual
        /// stays off until the reading is back above twice the gate, a Schmitt trigger whose
        /// band is the gate itself. A base whose disturbance observer switches off at a slack
        /// reading (`slack_force`, the gate's 2 N in the shipped agents) has been cancelling the
        /// low-frequency part of the residual as a disturbance; when a noisy reading near the
        /// gate restarts it, the residual's held release is free at once, and on a stiff spring
        /// it slackens the cable within about 10 ms. The latch leaves the base alone to
        /// take the cable back up. It only holds the residual back, so an agent may be given
        /// it without retraining.
        gate_latch as "residual_gate_latch": bool = false, Bounds::NONE, "";
        /// Deadband `δ` of the action (0: none): an action with `|a| ≤ δ` adds nothing, and a
        /// larger one adds `sign(a) (|a| − δ) / (1 − δ)` in its place, so that the whole range
        /// stays reachable. The base alone is a set of actions, not one point, and an agent
        /// whose action lies a little off zero where its base is good leaves it alone.
        deadband as "residual_deadband": f64 = 0.0, Bounds::range(0.0, 0.9), "-";
        /// Weight `λ` of the penalty on the residual's harm, `−λ max(0, r_base − r)` per agent
        /// step, where `r` is the step's tracking reward and `r_base` that of a shadow copy of
        /// the episode (same parameters, same sensor noise) driven by the base alone (0: none,
        /// and no shadow runs): errors the residual adds over its base cost `1 + λ` times
        /// as much as the ones it removes, so that a correction must pay off where it is made.
        harm as "residual_harm": f64 = 0.0, Bounds::range(0.0, 1.0e3), "-";
        /// Floor `e₀` of the supervisor (N; 0: none): the residual's share of its action is
        /// `clamp(ē/e₀ − 1, 0, 1)`, with `ē` the running RMS of the measured tracking error
        /// (reference minus reading), so that while the base tracks within `e₀` the command
        /// is the base's alone, bit for bit, and the residual comes in fully at `2 e₀`.
        error_floor as "residual_error_floor": f64 = 0.0, Bounds::range(0.0, 100.0), "N";
        /// Time constant of the supervisor's running RMS `ē` (a first-order filter of the
        /// squared error, updated every control period from zero at the episode's start).
        error_window as "residual_error_window": f64 = 1.0, Bounds::range(1.0e-3, 100.0), "s";
        /// Warm-up `T_w` of the supervisor (s; 0: none): over the first `T_w` seconds of an
        /// episode (from the end of pre-tension; on a rig, from the controller's start) the
        /// residual's share rises linearly from zero, `min(1, t/T_w)`, while the estimates the
        /// agent observes converge and the start-up transient passes; the first command is the
        /// base's alone.
        warmup as "residual_warmup": f64 = 0.0, Bounds::range(0.0, 100.0), "s";
        /// Rate `γ` of the supervisor's harm monitor (1/s; 0: none): a factor `θ ∈ [0, 1]` of
        /// the residual's share that starts at zero (the base alone) and follows the
        /// normalised gradient of the measured squared tracking error with respect to it (the
        /// MIT rule), `θ̇ = γ ρ`, with `ρ ∈ [−1, 1]` the running correlation of the measured
        /// error (reference minus reading) with the reading's sensitivity to the residual's
        /// contribution: θ rises while the residual's contribution lowers the error, falls
        /// while it raises it, and needs at least `1/γ` seconds to open fully.
        monitor_rate as "residual_monitor_rate": f64 = 0.0, Bounds::range(0.0, 100.0), "1/s";
        /// Time constant of the monitor's running correlation `ρ` (first-order filters of the
        /// products, updated every control period from zero at the episode's start).
        monitor_window as "residual_monitor_window": f64 = 0.5, Bounds::range(1.0e-3, 100.0), "s";
        /// Cut-off of the monitor's sensitivity model (Hz): the reading's response to the
        /// residual's contribution is taken as the contribution delayed by
        /// `residual_monitor_delay` and passed through a first-order low-pass, the closed
        /// loop's force response to an added command.
        monitor_cutoff as "residual_monitor_cutoff": f64 = 5.0, Bounds::range(0.01, 1.0e3), "Hz";
        /// Delay of the monitor's sensitivity model (s): the nominal rig's lag from a command to
        /// the reading it moves, 15 ms (the servo's 5 ms loop delay, its velocity loop's group
        /// delay `2ζ/ω_n` of 8.4 ms, the sensor's 1 ms delay and its 300 Hz low-pass), rounded
        /// to whole control periods.
        monitor_delay as "residual_monitor_delay": f64 = 0.015, Bounds::range(0.0, 0.25), "s";
        /// Whether the harm monitor judges the residual's pulls and its releases apart: two
        /// factors, `θ₊` for a contribution that raises the command and `θ₋` for one that
        /// lowers it, each following the MIT rule on its own part of the contribution (its
        /// own sensitivity and correlation `ρ±`), so that a residual that helps when it pulls
        /// and hurts when it releases (or the reverse) keeps the one and loses the other,
        /// instead of both following their mixture. Off: one factor for the whole.
        monitor_split as "residual_monitor_split": bool = false, Bounds::NONE, "";
    }
}

/// `residual`: `None` (the plain environment) or a dict of [`Residual`]'s options.
impl OptionValue for Option<Residual> {
    const KIND: &'static str = "dict | None";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        match value {
            Value::None => Ok(None),
            Value::Map(m) => Residual::from_options(m).map(Some),
            other => Err(crate::options::wrong_type(name, "a dict or None", other)),
        }
    }
    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        self.as_ref().map_or(Ok(()), Residual::check_fields)
    }
    fn to_value(&self) -> Value {
        Value::None
    }
}

crate::options_table! {
    /// Configuration of an environment (everything but the per-episode draws).
    pub struct EnvConfig, "environment option", "" {
        /// Base physical parameters: a dict of `exo_env.param_specs()` names to values.
        params: PlantParams = PlantParams::default(), Bounds::NONE, "";
        /// Per-episode randomisation replacing the base parameters: `False`, `True` (the
        /// training ranges, `exo_env.training_ranges()`), or a dict `name -> (low, high[,
        /// "uniform" | "log_uniform"])`.
        randomization as "randomize": Randomization = Randomization::none(), Bounds::NONE, "";
        /// The reference profile: a name (`exo_env.references.REFERENCE_NAMES`: `knee`, `hip`,
        /// `ankle`, `random_gait`, `step`, `multisine`, `constant`, `sweep`, ...) or a dict with
        /// `name` and the profile's options (docs/model.md section 7); a force profile may not
        /// fall below 0 N.
        reference: ReferenceSpec = ReferenceSpec::Fixed(Reference::knee()), Bounds::NONE, "";
        /// Control period.
        control_dt: f64 = 1.0e-3, Bounds::range(1.0e-4, 0.05), "s";
        /// Physics steps per control period; `control_dt / physics_substeps` must lie in
        /// [1e-6, 1e-3] s.
        physics_substeps: u32 = 10, Bounds::range(1.0, 1000.0), "-";
        /// Episode length, at least one control period; `None` means three gait cycles, or the
        /// profile's natural length.
        episode_seconds: Option<f64> = None, Bounds::range(1.0e-4, 1.0e5), "s";
        /// Control periods each action is held for.
        action_repeat: u32 = 1, Bounds::range(1.0, 1000.0), "-";
        /// Scale of the tracking error in the reward.
        force_scale: f64 = FORCE_SCALE, Bounds::range(1.0e-3, 1.0e5), "N";
        /// Weight of the squared normalised tracking error.
        error_weight: f64 = 1.0, Bounds::range(0.0, 1.0e6), "-";
        /// Weight of the squared change of action between steps.
        rate_weight: f64 = 0.01, Bounds::range(0.0, 1.0e6), "-";
        /// Distal force that ends the episode.
        safety_force: f64 = 300.0, Bounds::range(1.0, 1.0e5), "N";
        /// Reward subtracted on a safety termination.
        termination_penalty: f64 = 100.0, Bounds::range(0.0, 1.0e9), "-";
        /// Weight `c` of the slack potential `Φ = −c max(0, −x)` of the encoder travel `x`
        /// since the end of pre-tension (per rad; 0: none): each step adds `Φ' − Φ`, a
        /// potential-based shaping (Ng et al. 1999) that telescopes over an episode, so that it
        /// changes what pays only by rewarding the way back from a slack cable.
        slack_potential: f64 = 0.0, Bounds::range(0.0, 1.0e3), "1/rad";
        /// Most cable the motor may pay out past the end of pre-tension, as encoder travel
        /// (rad at the output shaft; `None`: no limit): while the travel is at or below
        /// `−payout_limit`, a command to pay out more is held at zero, as a rig's payout stop
        /// would hold it. A slack cable then stays within reach of the motor (an agent that has
        /// let out metres of cable sees no force, whatever it does, for seconds).
        payout_limit: Option<f64> = None, Bounds::range(0.0, 1.0e3), "rad";
        /// Horizons of the reference preview.
        preview: Vec<f64> = vec![0.01, 0.05, 0.1],
            Bounds { max_len: MAX_PREVIEW, ..Bounds::range(0.0, 10.0) }, "s";
        /// Whether the observation carries the encoder's output-shaft travel since the end of
        /// pre-tension (with the force reading it tells the episode's stiffness).
        observe_travel: bool = false, Bounds::NONE, "";
        /// Whether the observation carries an online estimate of the load path's stiffness and
        /// its standard deviation (`control::estimator`, started from the nominal spring's).
        observe_stiffness: bool = false, Bounds::NONE, "";
        /// Whether the observation carries an online estimate of the friction's hysteresis: its
        /// dead band per newton and the `μΘ` it gives with the nominal cable stiffness
        /// (`control::hysteresis`).
        observe_friction: bool = false, Bounds::NONE, "";
        /// Pre-tensioning at reset: `True` (the rig's 5 N at 0.2 r/min), `False` (a slack cable
        /// at rest), or a dict of the pretension options.
        pretension: Option<Pretension> = Some(Pretension::default()), Bounds::NONE, "";
        /// A residual on top of a base controller (the residual options), or none.
        residual: Option<Residual> = None, Bounds::NONE, "";
    }
}

/// A configuration that passed [`EnvConfig::validate`], with its observation layout;
/// environments accept only this. Cheap to clone (the environments of a batch share one, and
/// with it one layout).
#[derive(Debug, Clone)]
pub struct ValidConfig(Arc<Validated>);

#[derive(Debug)]
struct Validated {
    config: EnvConfig,
    layout: ObservationLayout,
}

impl PartialEq for ValidConfig {
    fn eq(&self, other: &Self) -> bool {
        self.0.config == other.0.config
    }
}

impl Deref for ValidConfig {
    type Target = EnvConfig;
    fn deref(&self) -> &EnvConfig {
        &self.0.config
    }
}

impl ValidConfig {
    /// Where each entry sits in the observations of environments of this configuration.
    pub fn layout(&self) -> &ObservationLayout {
        &self.0.layout
    }
}

/// What environments and batches are built from: a [`ValidConfig`] as it is, or an
/// [`EnvConfig`], validated on the way.
pub trait IntoValidConfig {
    /// The validated configuration.
    fn into_valid(self) -> Result<ValidConfig>;
}

impl IntoValidConfig for ValidConfig {
    fn into_valid(self) -> Result<ValidConfig> {
        Ok(self)
    }
}

impl IntoValidConfig for EnvConfig {
    fn into_valid(self) -> Result<ValidConfig> {
        self.validated()
    }
}

impl IntoValidConfig for &ValidConfig {
    fn into_valid(self) -> Result<ValidConfig> {
        Ok(self.clone())
    }
}

impl IntoValidConfig for &EnvConfig {
    fn into_valid(self) -> Result<ValidConfig> {
        self.clone().validated()
    }
}

/// Which table an option of [`env_specs`] belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OptionGroup {
    /// Every environment's.
    Env,
    /// The residual environment's.
    Residual,
}

/// Every keyword of the environments: the plain environment's options (all of [`EnvConfig`]
/// but `residual`) and the residual environment's ([`Residual`]'s, given flat).
pub fn env_specs() -> Vec<(OptionGroup, OptionSpec)> {
    EnvConfig::specs()
        .into_iter()
        .filter(|s| s.name != "residual")
        .map(|s| (OptionGroup::Env, s))
        .chain(
            Residual::specs()
                .into_iter()
                .map(|s| (OptionGroup::Residual, s)),
        )
        .collect()
}

impl EnvConfig {
    /// The configuration of keyword options as the environments take them: [`EnvConfig`]'s
    /// (but `residual`) and, for a residual environment, [`Residual`]'s given flat.
    pub fn from_keywords(options: &[(String, Value)], residual: bool) -> Result<ValidConfig> {
        let mut config = Self::default();
        let mut flat = Vec::new();
        for (key, value) in options {
            if residual && Residual::NAMES.contains(&key.as_str()) {
                flat.push((key.clone(), value.clone()));
            } else if key == "residual" || !Self::NAMES.contains(&key.as_str()) {
                let mut allowed: Vec<&str> = Self::NAMES
                    .iter()
                    .copied()
                    .filter(|&n| n != "residual")
                    .collect();
                if residual {
                    allowed.extend(Residual::NAMES);
                }
                return Err(Error::Unknown {
                    kind: "environment option",
                    name: key.clone(),
                    allowed: allowed.join(", "),
                });
            } else {
                config.set(key, value)?;
            }
        }
        if residual {
            config.residual = Some(Residual::from_options(&flat)?);
        }
        config.validated()
    }

    /// Checks every field, naming the first bad one, then the rules between fields.
    pub fn validate(&self) -> Result<()> {
        self.check_fields()?;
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
            // At least one control period: the bound follows control_dt, so say so.
            if crate::error::check_range("episode_seconds", s, self.control_dt, 1.0e5).is_err() {
                return Err(Error::invalid(
                    "episode_seconds",
                    format!(
                        "{s} s is outside one control period to 100000 s: allowed control_dt \
                         ({} s) <= episode_seconds <= 100000",
                        self.control_dt
                    ),
                ));
            }
        }
        if let Some(r) = &self.residual {
            preset::build(&r.base, self.control_dt, &r.settings.0)?;
            if r.gate_latch && r.gate <= 0.0 {
                return Err(Error::invalid(
                    "residual_gate_latch",
                    "latches the gate, so it needs residual_gate > 0 (N); residual_gate is 0, \
                     no gate",
                ));
            }
        }
        self.params.validate()?;
        self.randomization.check_feasible(&self.params)?;
        let names = self.observation_names();
        for (i, name) in names.iter().enumerate() {
            if names[..i].contains(name) {
                return Err(Error::invalid(
                    "preview",
                    format!(
                        "two horizons give the observation entry `{name}` (horizons are named \
                         to the microsecond): {:?}",
                        self.preview
                    ),
                ));
            }
        }
        if let Some(p) = &self.pretension {
            if p.force >= self.safety_force {
                return Err(Error::invalid(
                    "pretension.force",
                    format!(
                        "{} N must be below safety_force ({} N), or every episode would end at \
                         its first step",
                        p.force, self.safety_force
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The configuration, validated.
    pub fn validated(self) -> Result<ValidConfig> {
        self.validate()?;
        let layout = self.observation_layout();
        Ok(ValidConfig(Arc::new(Validated {
            config: self,
            layout,
        })))
    }

    /// The command fraction `fraction` after the payout limit, at encoder travel `travel` (rad
    /// since the end of pre-tension): held at zero where it would pay out cable past the limit.
    #[inline]
    pub fn limit_payout(&self, fraction: f64, travel: f64) -> f64 {
        match self.payout_limit {
            Some(limit) if travel <= -limit => fraction.max(0.0),
            _ => fraction,
        }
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

    /// Seconds of simulated time per agent step.
    pub fn step_seconds(&self) -> f64 {
        self.control_dt * self.action_repeat as f64
    }

    /// Period of the reference, or the gait period, used for the phase observation (s).
    pub fn period(&self) -> f64 {
        self.reference.period().unwrap_or(self.params.gait_period)
    }

    /// Where each entry sits in the observations of this configuration.
    pub fn observation_layout(&self) -> ObservationLayout {
        ObservationLayout::new(&self.layout_options())
    }

    fn layout_options(&self) -> LayoutOptions {
        LayoutOptions {
            preview: self.preview.clone(),
            travel: self.observe_travel,
            base: self.observes_base(),
            estimate: self.observe_stiffness,
            friction: self.observe_friction,
        }
    }

    /// Names of the observation's entries, in order.
    pub fn observation_names(&self) -> Vec<String> {
        self.observation_layout().names()
    }

    /// Scale each raw quantity is divided by in the observation.
    pub fn observation_scales(&self) -> Vec<f64> {
        self.observation_layout().scales()
    }

    /// Length of the observation vector.
    pub fn observation_dim(&self) -> usize {
        self.layout_options().dim()
    }

    pub(crate) fn observes_base(&self) -> bool {
        self.residual.as_ref().is_some_and(|r| r.observe_base)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kw(pairs: &[(&str, Value)]) -> Vec<(String, Value)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }

    #[test]
    fn keywords_build_the_validated_configuration() {
        let c = EnvConfig::from_keywords(&[], false).unwrap();
        assert_eq!(*c, EnvConfig::default());
        let c = EnvConfig::from_keywords(
            &kw(&[
                ("control_dt", Value::Float(2e-3)),
                ("residual_scale", Value::Float(1.0)),
                (
                    "pretension",
                    Value::Map(kw(&[("speed_rpm", Value::Int(1))])),
                ),
            ]),
            true,
        )
        .unwrap();
        assert_eq!(c.control_dt, 2e-3);
        assert_eq!(c.residual.as_ref().unwrap().scale, 1.0);
        assert_eq!(
            c.pretension.as_ref().unwrap().speed(),
            std::f64::consts::TAU / 60.0
        );
    }

    #[test]
    fn residual_options_belong_to_residual_environments() {
        let err = EnvConfig::from_keywords(&kw(&[("residual_scale", Value::Float(1.0))]), false)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("unknown environment option `residual_scale`; allowed: params,"),
            "{err}"
        );
        assert!(!err.contains("base_settings"), "{err}");
        let err = EnvConfig::from_keywords(&kw(&[("base", Value::Str("nope".into()))]), true)
            .unwrap_err()
            .to_string();
        assert!(err.contains("nope"), "{err}");
    }

    #[test]
    fn cross_field_rules_are_checked() {
        let err = EnvConfig::from_keywords(
            &kw(&[
                ("control_dt", Value::Float(0.05)),
                ("physics_substeps", Value::Int(1)),
            ]),
            false,
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("the physics step must lie in"),
            "{err}"
        );
        let err = EnvConfig::from_keywords(&kw(&[("episode_seconds", Value::Float(5e-4))]), false)
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "episode_seconds: 0.0005 s is outside one control period to 100000 s: allowed \
             control_dt (0.001 s) <= episode_seconds <= 100000"
        );
    }

    #[test]
    fn every_keyword_has_a_spec_with_a_doc() {
        let specs = env_specs();
        assert_eq!(
            specs.len(),
            EnvConfig::NAMES.len() - 1 + Residual::NAMES.len()
        );
        for (_, s) in specs {
            assert!(!s.doc.trim().is_empty(), "{}", s.name);
        }
    }
}
