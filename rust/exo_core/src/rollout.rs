//! Closed-loop runs of a [`Controller`] on a [`ForceEnv`], recording a trace.

use crate::control::Controller;
use crate::env::{ForceEnv, IntoValidConfig, StepInfo};
use crate::error::Result;

/// Per-step record of one episode (one entry per agent step, plus the reset state first).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub time: Vec<f64>,
    pub force: Vec<f64>,
    pub force_measured: Vec<f64>,
    pub force_ref: Vec<f64>,
    pub tension_motor: Vec<f64>,
    pub speed: Vec<f64>,
    pub speed_measured: Vec<f64>,
    pub command: Vec<f64>,
    pub motor_angle: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
}

impl Trace {
    fn push(&mut self, info: &StepInfo, angle: f64) {
        self.time.push(info.time);
        self.force.push(info.force);
        self.force_measured.push(info.force_measured);
        self.force_ref.push(info.force_ref);
        self.tension_motor.push(info.tension_motor);
        self.speed.push(info.speed);
        self.speed_measured.push(info.speed_measured);
        self.command.push(info.command);
        self.motor_angle.push(angle);
    }
}

/// Runs one full episode of `config` under `controller` from reset with `seed` (interruptible,
/// see [`crate::interrupt`]).
pub fn run_episode(
    config: impl IntoValidConfig,
    controller: &mut dyn Controller,
    seed: u64,
) -> Result<Trace> {
    let mut env = ForceEnv::new(config)?;
    let mut obs = vec![0.0f32; env.layout().dim()];
    env.reset(Some(seed), &[], &mut obs)?;
    controller.set_plant(env.params())?;
    controller.reset();
    let mut trace = Trace::default();
    trace.push(env.info(), env.plant().output_angle());
    let mut poll = crate::interrupt::Poll::new();
    loop {
        poll.check()?;
        let m = env.layout().decode(&obs);
        let action = controller.action(&m);
        let out = env.step(action, &mut obs)?;
        trace.reward += out.reward;
        trace.push(env.info(), env.plant().output_angle());
        if out.terminated || out.truncated {
            trace.terminated = out.terminated;
            return Ok(trace);
        }
    }
}
