//! What a step reports besides the observation.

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
    /// Residual-penalty part of the reward (residual environments with `residual_weight`).
    pub reward_residual: f64,
    /// Harm part of the reward (residual environments with `residual_harm`).
    pub reward_harm: f64,
    /// Slack-potential shaping part of the reward (`slack_potential`).
    pub reward_shaping: f64,
    /// Tracking part of the reward of the base alone on the same episode (residual
    /// environments with `residual_harm`; 0 once the base's own episode has ended).
    pub reward_tracking_base: f64,
    /// The supervisor's share of the residual in the last control period's command (residual
    /// environments: 1 without a supervisor; the floor's, warm-up's and harm monitor's
    /// factors with one; the gate aside); 0 in the plain environment.
    pub residual_share: f64,
}

/// Result of one agent step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}
