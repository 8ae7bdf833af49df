//! N environments stepped in one call, in parallel over environments above a size threshold.
//!
//! Each environment has its own parameters, randomisation and generator. Seed scheme: resetting
//! the batch with seed `s` resets environment `i` with seed `s + i` (wrapping), so environment
//! `i` of a batch is bit-identical to a single [`ForceEnv`] reset with `s + i`. Environments are
//! independent, so the results do not depend on the number of threads.
//!
//! Autoreset is same-step by default (SB3's convention, and Gymnasium's
//! `AutoresetMode.SAME_STEP`): an environment that terminates or truncates writes its final
//! observation into `final_obs`, is reset at once (drawing its next episode from its own master
//! generator), and returns the first observation of the new episode in `obs`. With
//! [`Autoreset::NextStep`] (Gymnasium's default, which its observation wrappers need) it returns
//! its final observation in `obs`, and the next step resets it instead of stepping it: that
//! step ignores its action and returns the new episode's first observation, reward 0, neither
//! terminated nor truncated. Both draw the same episodes.

use crate::env::{EnvConfig, ForceEnv, IntoValidConfig, StepInfo, ValidConfig};
use crate::error::{check_range, Error, Result};
use crate::plant::{Plant, LANES};
use crate::scheduler::{for_each_chunk, Rows, Workers};

mod episodes;
pub use crate::control::BatchPolicy;
pub use episodes::EpisodeRun;

/// Batches smaller than this (and every batch when the pool has one thread) are stepped on the
/// calling thread.
pub const PARALLEL_THRESHOLD: usize = 64;

/// When an environment that has ended its episode starts the next (Gymnasium's
/// `AutoresetMode`; the module's documentation says what each returns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Autoreset {
    /// In the step that ends the episode.
    #[default]
    SameStep,
    /// In the step after it, which takes no action.
    NextStep,
}

/// Output buffers of [`BatchEnv::step`], one row or entry per environment.
pub struct StepBuffers<'a> {
    pub obs: &'a mut [f32],
    pub rewards: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// Final observation of each environment that ended this step (other rows untouched).
    pub final_obs: &'a mut [f32],
}

/// A batch of environments (sharing one configuration, or one each).
#[derive(Debug)]
pub struct BatchEnv {
    envs: Vec<ForceEnv>,
    final_infos: Vec<StepInfo>,
    /// Copies of the environments' latest reports, written while each is in the caches, so
    /// that reading them all is one pass over one array.
    infos: Vec<StepInfo>,
    dim: usize,
    autoreset: Autoreset,
    /// Under [`Autoreset::NextStep`]: the environments whose episode ended in the last step,
    /// which the next step resets.
    ended: Vec<bool>,
}

/// Memory a batch may take: the environments of a batch need at most this much (estimated
/// from the configuration by [`bytes_per_env`]), and at most ten million of them.
pub const MEMORY_BUDGET: usize = 16 << 30;

/// Most environments in a batch, whatever their size (as many as a batch has controllers).
pub const MAX_ENVS: usize = crate::control::batch::MAX_CONTROLLERS;

/// An upper estimate of one environment's memory under `config`: its state, and the delay lines
/// at the largest delays its randomisation can draw (a shadow copy of the episode doubles it).
pub fn bytes_per_env(config: &EnvConfig) -> usize {
    let high = |name: &str| {
        config
            .randomization
            .ranges()
            .iter()
            .find(|r| r.name() == name)
            .map_or_else(|| config.params.get(name).unwrap_or(0.0), |r| r.high)
    };
    let dt = config.physics_dt();
    let samples = (high("loop_delay") / dt).round()
        + (high("force_delay") / dt).round()
        + high("command_latency")
        + 3.0;
    // State, controllers and reports: about 3 kB measured at the default configuration.
    let one = std::mem::size_of::<ForceEnv>() + 4096 + 8 * samples as usize;
    let copies = if config.residual.as_ref().is_some_and(|r| r.harm > 0.0) {
        2
    } else {
        1
    };
    one * copies + 2 * std::mem::size_of::<StepInfo>()
}

/// A batch holds at least one environment, at most ten million, and within [`MEMORY_BUDGET`].
fn check_count(n: usize, config: &EnvConfig) -> Result<()> {
    let bytes = bytes_per_env(config);
    let most = (MEMORY_BUDGET / bytes).clamp(1, MAX_ENVS);
    check_range("num_envs", n as f64, 1.0, most as f64).map(|_| ())
}

/// `n` slots, or `MemoryError` where the allocation fails.
fn reserve<T>(n: usize, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::OutOfMemory {
        what: what.to_string(),
        bytes: n.saturating_mul(std::mem::size_of::<T>()),
    })?;
    Ok(v)
}

fn build(configs: impl Iterator<Item = ValidConfig>, n: usize) -> Result<Vec<ForceEnv>> {
    let mut envs = reserve(n, "a batch of num_envs environments")?;
    for config in configs {
        envs.push(ForceEnv::shared(config)?);
    }
    Ok(envs)
}

fn reports(n: usize) -> Result<Vec<StepInfo>> {
    let mut v = reserve(n, "the batch's step reports")?;
    v.resize(n, StepInfo::default());
    Ok(v)
}

impl BatchEnv {
    /// `n` environments of `config` (call [`BatchEnv::reset`] before stepping).
    pub fn new(config: impl IntoValidConfig, n: usize) -> Result<Self> {
        let config = config.into_valid()?;
        check_count(n, &config)?;
        let envs = build(std::iter::repeat_n(config.clone(), n), n)?;
        Ok(Self {
            dim: config.observation_dim(),
            final_infos: reports(n)?,
            infos: reports(n)?,
            envs,
            autoreset: Autoreset::SameStep,
            ended: vec![false; n],
        })
    }

    /// One environment per configuration, for evaluating a policy on many conditions at once
    /// (every configuration must give observations of the same length).
    pub fn from_configs<C: IntoValidConfig>(configs: Vec<C>) -> Result<Self> {
        let configs = configs
            .into_iter()
            .map(IntoValidConfig::into_valid)
            .collect::<Result<Vec<_>>>()?;
        let n = configs.len();
        if n == 0 {
            return Err(Error::invalid(
                "configs",
                "needs at least one configuration",
            ));
        }
        let bytes: usize = configs.iter().map(|c| bytes_per_env(c)).sum();
        if bytes > MEMORY_BUDGET || n > MAX_ENVS {
            return Err(Error::invalid(
                "configs",
                format!(
                    "{n} environments need about {bytes} bytes; a batch may take at most \
                     {MEMORY_BUDGET} bytes and ten million environments"
                ),
            ));
        }
        let dim = configs[0].observation_dim();
        if let Some(i) = configs.iter().position(|c| c.observation_dim() != dim) {
            return Err(Error::invalid(
                format!("configs[{i}]"),
                format!(
                    "observation length {} differs from configs[0]'s {dim}",
                    configs[i].observation_dim()
                ),
            ));
        }
        let envs = build(configs.into_iter(), n)?;
        Ok(Self {
            envs,
            final_infos: reports(n)?,
            infos: reports(n)?,
            dim,
            autoreset: Autoreset::SameStep,
            ended: vec![false; n],
        })
    }

    /// When an ended episode's environment starts the next (same-step unless set).
    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    /// Sets when an ended episode's environment starts the next (an environment already
    /// waiting for its next-step reset gets it in the next step either way).
    pub fn set_autoreset(&mut self, autoreset: Autoreset) {
        self.autoreset = autoreset;
    }

    /// Whether environment `i`'s episode ended in the last step and it waits for the next
    /// step's reset ([`Autoreset::NextStep`]).
    pub fn awaits_reset(&self, i: usize) -> bool {
        self.ended[i]
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never: construction needs at least one).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length.
    pub fn observation_dim(&self) -> usize {
        self.dim
    }

    /// Environment `i`.
    pub fn env(&self, i: usize) -> &ForceEnv {
        &self.envs[i]
    }

    /// The latest report of every environment (after an autoreset: that of the reset).
    pub fn infos(&self) -> &[StepInfo] {
        &self.infos
    }

    /// The report of the last step of each environment's latest finished episode.
    pub fn final_infos(&self) -> &[StepInfo] {
        &self.final_infos
    }

    fn check(&self, name: &str, len: usize, expected: usize) -> Result<()> {
        if len != expected {
            return Err(Error::invalid(
                name,
                format!("needs length {expected}, got {len}"),
            ));
        }
        Ok(())
    }

    /// Resets every environment; with `seed`, environment `i` gets `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.check("observation buffer", obs.len(), self.envs.len() * self.dim)?;
        let n = self.envs.len();
        let parts = (
            Rows::new(&mut self.envs, n)?,
            Rows::new(&mut self.infos, n)?,
            Rows::new(obs, n)?,
        );
        self.ended.fill(false);
        let out = for_each_chunk(parts, 1, workers(n), |rows, (env, info, row)| {
            crate::interrupt::check()?;
            let (env, info) = (&mut env[0], &mut info[0]);
            env.reset(seed.map(|s| s.wrapping_add(rows.start as u64)), &[], row)?;
            *info = *env.info();
            Ok(())
        });
        if out.is_err() {
            // A reset cut short (an error, Ctrl-C) leaves no mix of old and new episodes: every
            // environment waits for the next reset.
            self.envs.iter_mut().for_each(ForceEnv::abandon);
        }
        out
    }

    /// Resets environment `i` (with its own `seed`, and parameters fixed by `overrides`).
    pub fn reset_one(
        &mut self,
        i: usize,
        seed: Option<u64>,
        overrides: &[(usize, f64)],
        obs_row: &mut [f32],
    ) -> Result<()> {
        if i >= self.envs.len() {
            return Err(Error::OutOfRange {
                name: "index".into(),
                value: i as f64,
                min: 0.0,
                max: (self.envs.len() - 1) as f64,
            });
        }
        self.ended[i] = false;
        self.envs[i].reset(seed, overrides, obs_row)?;
        self.infos[i] = *self.envs[i].info();
        Ok(())
    }

    /// Steps every environment with its action (fraction of the rated speed, in [−1, 1]).
    ///
    /// Every action is checked before any environment moves: a NaN, infinite or out-of-range
    /// action is an error naming its index, and the batch is left unchanged. A step stopped
    /// half-way (Ctrl-C, see [`crate::interrupt`]) leaves every environment waiting for a reset.
    pub fn step(&mut self, actions: &[f64], out: StepBuffers<'_>) -> Result<()> {
        let n = self.envs.len();
        self.check("actions", actions.len(), n)?;
        self.check("observation buffer", out.obs.len(), n * self.dim)?;
        self.check(
            "final observation buffer",
            out.final_obs.len(),
            n * self.dim,
        )?;
        self.check("reward buffer", out.rewards.len(), n)?;
        self.check("terminated buffer", out.terminated.len(), n)?;
        self.check("truncated buffer", out.truncated.len(), n)?;
        for (i, &a) in actions.iter().enumerate() {
            if !a.is_finite() || !(-1.0..=1.0).contains(&a) {
                let name = format!("actions[{i}]");
                return Err(if a.is_finite() {
                    Error::OutOfRange {
                        name,
                        value: a,
                        min: -1.0,
                        max: 1.0,
                    }
                } else {
                    Error::NotFinite { name, value: a }
                });
            }
        }
        let ended = &self.ended;
        if let Some(i) = (0..n).position(|i| self.envs[i].needs_reset() && !ended[i]) {
            return Err(Error::State(format!(
                "environment {i} has no running episode (its reset failed or was interrupted): \
                 reset the batch before step()"
            )));
        }
        let (dim, next_step) = (self.dim, self.autoreset == Autoreset::NextStep);
        let parts = (
            (
                Rows::new(&mut self.envs, n)?,
                Rows::new(&mut self.ended, n)?,
            ),
            Rows::new(&mut self.final_infos, n)?,
            Rows::new(&mut self.infos, n)?,
            Rows::new(out.obs, n)?,
            Rows::new(out.rewards, n)?,
            Rows::new(out.terminated, n)?,
            Rows::new(out.truncated, n)?,
            Rows::new(out.final_obs, n)?,
        );
        let out = for_each_chunk(parts, GROUP, workers(n), |rows, chunk| {
            crate::interrupt::check()?;
            let ((envs, ended), final_infos, infos, obs, rewards, terminated, truncated, final_obs) =
                chunk;
            let group = Group {
                envs,
                ended,
                next_step,
                final_infos,
                infos,
                actions: &actions[rows],
            };
            step_group(group, obs, rewards, terminated, truncated, final_obs, dim)
        });
        if out.is_err() {
            // A step cut short (Ctrl-C in a large batch) has moved some environments and not
            // others: none of them goes on from that, every one waits for the next reset
            // (the batch's, not a next-step reset of those that had ended).
            self.envs.iter_mut().for_each(ForceEnv::abandon);
            self.ended.fill(false);
        }
        out
    }
}

/// Below [`PARALLEL_THRESHOLD`] environments, or in a one-thread pool, the calling thread
/// steps them all; above, it shares them out with the rest of the current rayon pool (see
/// [`crate::scheduler`]).
fn workers(n: usize) -> Workers {
    if n < PARALLEL_THRESHOLD {
        Workers::Caller
    } else {
        Workers::CallerAndPool
    }
}

/// Environments stepped together: their physics runs in lockstep, one physics step of each in
/// turn, so that the processor overlaps their independent dependency chains.
pub const GROUP: usize = LANES;

struct Group<'a> {
    envs: &'a mut [ForceEnv],
    /// Which of them wait for their next-step reset (they take no step).
    ended: &'a mut [bool],
    /// Whether an environment that ends waits for the next step's reset.
    next_step: bool,
    final_infos: &'a mut [StepInfo],
    infos: &'a mut [StepInfo],
    actions: &'a [f64],
}

fn step_group(
    group: Group<'_>,
    obs: &mut [f32],
    rewards: &mut [f64],
    terminated: &mut [bool],
    truncated: &mut [bool],
    final_obs: &mut [f32],
    dim: usize,
) -> Result<()> {
    let Group {
        envs,
        ended,
        next_step,
        final_infos,
        infos,
        actions,
    } = group;
    // The batch checked the buffers' lengths. An environment waiting for its reset has no step
    // to begin, so no period is pending for it below.
    for ((env, &a), &waits) in envs.iter_mut().zip(actions).zip(ended.iter()) {
        if !waits {
            env.begin_step(a)?;
        }
    }
    let mut commands = [0.0f64; GROUP];
    let mut active = [false; GROUP];
    loop {
        let mut any = false;
        for (k, env) in envs.iter_mut().enumerate() {
            active[k] = env.period_pending();
            if active[k] {
                commands[k] = env.begin_period();
                any = true;
            }
        }
        if !any {
            break;
        }
        // Plants with the same number of physics steps per period run in lockstep (a batch of
        // configurations may mix them; a batch of one configuration is one pass).
        let mut pending = active;
        while let Some(first) = pending.iter().position(|&p| p) {
            let substeps = envs[first].substeps();
            let mut plants: [Option<&mut Plant>; LANES] = Default::default();
            let mut held = [0.0; LANES];
            let mut count = 0;
            for (k, env) in envs.iter_mut().enumerate() {
                if pending[k] && env.substeps() == substeps {
                    pending[k] = false;
                    plants[count] = Some(env.plant_mut());
                    held[count] = commands[k];
                    count += 1;
                }
            }
            Plant::run_slots(&mut plants, &held, substeps);
        }
        for (k, env) in envs.iter_mut().enumerate() {
            if active[k] {
                env.end_period();
            }
        }
    }
    for (k, env) in envs.iter_mut().enumerate() {
        let row = &mut obs[k * dim..(k + 1) * dim];
        if ended[k] {
            // The next-step reset: the new episode's first observation, nothing earned.
            ended[k] = false;
            env.reset(None, &[], row)?;
            (rewards[k], terminated[k], truncated[k]) = (0.0, false, false);
            infos[k] = *env.info();
            continue;
        }
        let r = env.finish_step(row);
        rewards[k] = r.reward;
        terminated[k] = r.terminated;
        truncated[k] = r.truncated;
        if r.terminated || r.truncated {
            final_obs[k * dim..(k + 1) * dim].copy_from_slice(row);
            final_infos[k] = *env.info();
            if next_step {
                ended[k] = true;
            } else {
                env.reset(None, &[], row)?;
            }
        }
        infos[k] = *env.info();
    }
    Ok(())
}

#[cfg(test)]
mod tests;
