//! One episode of every environment of a batch under a batched policy, stepped entirely in
//! Rust: the loop an evaluation runs, without a call back into Python per step.
//!
//! The loop is the one `exo_bench.harness.run_policy` runs through the vector environment, step
//! for step: every environment is stepped every step (one that has finished goes on into its
//! next episode, unrecorded, so the batch the policy sees keeps its size), the policy is told
//! which episodes have just started, and each step records the force, the reference and the
//! command of every environment (of the step that ended an episode, its last one). The actions
//! are what the Python loop hands the environment, so both give the same episodes to the bit.

use super::{BatchEnv, StepBuffers};
use crate::control::BatchPolicy;
use crate::env::StepInfo;
use crate::error::{Error, Result};

/// The state and the record of a batch's run of one episode each.
#[derive(Debug, Clone)]
pub struct EpisodeRun {
    n: usize,
    dim: usize,
    starts: Vec<bool>,
    done: Vec<bool>,
    length: Vec<u64>,
    episode_terminated: Vec<bool>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    step_terminated: Vec<bool>,
    step_truncated: Vec<bool>,
    final_obs: Vec<f32>,
    /// Per step and environment (`steps × n`, row-major): the force (N), its reference (N) and
    /// the applied command (rad/s).
    pub force: Vec<f64>,
    pub force_ref: Vec<f64>,
    pub command: Vec<f64>,
    steps: usize,
}

impl EpisodeRun {
    /// A run of `n` environments with observations of length `dim`, every episode just started.
    pub fn new(n: usize, dim: usize) -> Self {
        Self {
            n,
            dim,
            starts: vec![true; n],
            done: vec![false; n],
            length: vec![0; n],
            episode_terminated: vec![false; n],
            actions: vec![0.0; n],
            rewards: vec![0.0; n],
            step_terminated: vec![false; n],
            step_truncated: vec![false; n],
            final_obs: vec![0.0; n * dim],
            force: Vec::new(),
            force_ref: Vec::new(),
            command: Vec::new(),
            steps: 0,
        }
    }

    /// Whether every environment has ended its episode.
    pub fn finished(&self) -> bool {
        self.done.iter().all(|&d| d)
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Each environment's episode length (agent steps).
    pub fn lengths(&self) -> &[u64] {
        &self.length
    }

    /// Whether each environment's episode terminated (rather than being truncated).
    pub fn terminated(&self) -> &[bool] {
        &self.episode_terminated
    }

    /// Up to `max_steps` steps of `batch` under `policy`, from the observations `obs` (updated),
    /// stopping early when every episode has ended; returns the steps taken.
    pub fn advance(
        &mut self,
        batch: &mut BatchEnv,
        policy: &mut dyn BatchPolicy,
        obs: &mut [f32],
        max_steps: usize,
    ) -> Result<usize> {
        if batch.len() != self.n || batch.observation_dim() != self.dim {
            return Err(Error::invalid(
                "batch",
                format!(
                    "the run is of {} environments with observations of {}, the batch has {} \
                     of {}",
                    self.n,
                    self.dim,
                    batch.len(),
                    batch.observation_dim()
                ),
            ));
        }
        if let Some(i) = (0..self.n).position(|i| batch.awaits_reset(i)) {
            return Err(Error::State(format!(
                "environment {i} waits for its next-step reset: a run starts from a reset batch"
            )));
        }
        // The run's record is of same-step autoreset whatever the batch's own mode.
        let mode = batch.autoreset();
        batch.set_autoreset(super::Autoreset::SameStep);
        let out = self.steps_of(batch, policy, obs, max_steps);
        batch.set_autoreset(mode);
        out
    }

    /// The steps of [`EpisodeRun::advance`], its checks passed, under same-step autoreset.
    fn steps_of(
        &mut self,
        batch: &mut BatchEnv,
        policy: &mut dyn BatchPolicy,
        obs: &mut [f32],
        max_steps: usize,
    ) -> Result<usize> {
        let mut taken = 0;
        while taken < max_steps && !self.finished() {
            for v in [&mut self.force, &mut self.force_ref, &mut self.command] {
                v.try_reserve(self.n).map_err(|_| Error::OutOfMemory {
                    what: "episode record".into(),
                    bytes: 3 * 8 * self.n * (self.steps + 1),
                })?;
            }
            policy.act(obs, &self.starts, &mut self.actions)?;
            self.starts.fill(false);
            batch.step(
                &self.actions,
                StepBuffers {
                    obs,
                    rewards: &mut self.rewards,
                    terminated: &mut self.step_terminated,
                    truncated: &mut self.step_truncated,
                    final_obs: &mut self.final_obs,
                },
            )?;
            let (infos, finals) = (batch.infos(), batch.final_infos());
            for i in 0..self.n {
                let ended = self.step_terminated[i] || self.step_truncated[i];
                let info: &StepInfo = if ended { &finals[i] } else { &infos[i] };
                self.force.push(info.force);
                self.force_ref.push(info.force_ref);
                self.command.push(info.command);
                if !self.done[i] {
                    self.length[i] += 1;
                    self.episode_terminated[i] |= self.step_terminated[i];
                }
                self.done[i] |= ended;
                self.starts[i] |= ended;
            }
            self.steps += 1;
            taken += 1;
        }
        Ok(taken)
    }
}
