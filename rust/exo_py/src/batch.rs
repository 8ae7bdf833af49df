//! Bindings of the batched environment: one call steps every environment with the GIL
//! released, reading actions from and writing results into preallocated numpy arrays.

use exo_core::batch::{BatchEnv, BatchPolicy, EpisodeRun as CoreRun, StepBuffers};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadwriteArray1, PyReadwriteArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{param_overrides, to_py};
use crate::guard::{self, Guard};
use crate::{params_dict, CoreEnv};

/// N environments of one configuration (that of a template `CoreEnv`), stepped in Rust.
#[pyclass(module = "exo_env._core", name = "BatchCore")]
pub struct BatchCore {
    batch: BatchEnv,
    guard: Guard,
    /// The actions of the step being taken, copied from the caller's array while the GIL is
    /// held, so that no other thread can change them half-way through a step.
    actions: Vec<f64>,
}

/// `num_envs` as a whole number of at least one (the batch checks the upper bound).
fn count(num_envs: &Bound<'_, PyAny>) -> PyResult<usize> {
    let n = crate::convert::number(num_envs, "num_envs")?;
    exo_core::error::check_integer("num_envs", n, 1.0, exo_core::batch::MAX_ENVS as f64)
        .map(|n| n as usize)
        .map_err(to_py)
}

fn slice_mut<'a, T: numpy::Element>(
    array: &'a mut PyReadwriteArray1<'_, T>,
    name: &str,
) -> PyResult<&'a mut [T]> {
    array
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{name} must be a contiguous array")))
}

fn slice2_mut<'a>(
    array: &'a mut PyReadwriteArray2<'_, f32>,
    name: &str,
) -> PyResult<&'a mut [f32]> {
    array
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{name} must be a contiguous array")))
}

impl BatchCore {
    /// An environment's index, checked against the batch's size.
    fn index(&self, index: &Bound<'_, PyAny>) -> PyResult<usize> {
        let last = (self.batch.len() - 1) as f64;
        crate::convert::whole(index, "index", last).map(|i| i as usize)
    }
}

#[pymethods]
impl BatchCore {
    /// `num_envs` copies of `template`'s configuration.
    #[new]
    fn new(num_envs: &Bound<'_, PyAny>, template: PyRef<'_, CoreEnv>) -> PyResult<Self> {
        Ok(Self {
            batch: BatchEnv::new(template.config(), count(num_envs)?).map_err(to_py)?,
            guard: Guard::default(),
            actions: Vec::new(),
        })
    }

    /// One environment per template, each with its own configuration (all with observations
    /// of the same length).
    #[staticmethod]
    fn from_templates(templates: Vec<PyRef<'_, CoreEnv>>) -> PyResult<Self> {
        let configs: Vec<_> = templates.iter().map(|t| t.config().clone()).collect();
        Ok(Self {
            batch: BatchEnv::from_configs(configs).map_err(to_py)?,
            guard: Guard::default(),
            actions: Vec::new(),
        })
    }

    /// Whether an environment that ends its episode starts the next in the following step
    /// (next-step autoreset, Gymnasium's default) rather than in the step that ends it
    /// (same-step, the default here and SB3's convention).
    #[getter]
    fn get_next_step(&self) -> bool {
        self.batch.autoreset() == exo_core::batch::Autoreset::NextStep
    }

    #[setter]
    fn set_next_step(&mut self, next_step: bool) {
        self.batch.set_autoreset(if next_step {
            exo_core::batch::Autoreset::NextStep
        } else {
            exo_core::batch::Autoreset::SameStep
        });
    }

    /// Resets all; with `seed`, environment `i` is seeded `seed + i`.
    #[pyo3(signature = (obs, seed = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        mut obs: PyReadwriteArray2<'_, f32>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let seed = crate::convert::seed(seed, "seed")?;
        let obs = slice2_mut(&mut obs, "obs")?;
        self.guard.check("batch")?;
        let fault = self.guard.take_fault();
        let batch = &mut self.batch;
        let outcome = py.detach(|| guard::run(fault, || batch.reset(seed, obs)));
        guard::finish(&mut self.guard, "batch", outcome)
    }

    /// Resets environment `index` (own `seed`, `params` fixed for the episode) into `obs_row`.
    #[pyo3(signature = (index, obs_row, seed = None, params = None))]
    fn reset_one(
        &mut self,
        index: &Bound<'_, PyAny>,
        mut obs_row: PyReadwriteArray1<'_, f32>,
        seed: Option<&Bound<'_, PyAny>>,
        params: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let index = self.index(index)?;
        let seed = crate::convert::seed(seed, "seed")?;
        let overrides = match params.filter(|p| !p.is_none()) {
            Some(p) => param_overrides(p, "options['params']")?,
            None => Vec::new(),
        };
        let row = slice_mut(&mut obs_row, "obs_row")?;
        self.guard.check("batch")?;
        let fault = self.guard.take_fault();
        let batch = &mut self.batch;
        let outcome = guard::run(fault, || batch.reset_one(index, seed, &overrides, row));
        guard::finish(&mut self.guard, "batch", outcome)
    }

    #[cfg(feature = "testing")]
    /// Test hook: the next `reset`, `reset_one` or `step` panics inside the core, to exercise
    /// the recovery (the call raises `RuntimeError` and the batch refuses further calls).
    fn _inject_fault(&mut self) {
        self.guard.inject_fault();
    }

    /// Steps every environment (same-step autoreset), writing into the given arrays. The actions
    /// (float64) are checked, every one, before any environment moves.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, f64>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
        mut final_obs: PyReadwriteArray2<'_, f32>,
    ) -> PyResult<()> {
        self.actions.clear();
        self.actions.extend_from_slice(
            actions
                .as_slice()
                .map_err(|_| PyValueError::new_err("actions must be a contiguous array"))?,
        );
        drop(actions);
        let out = StepBuffers {
            obs: slice2_mut(&mut obs, "obs")?,
            rewards: slice_mut(&mut rewards, "rewards")?,
            terminated: slice_mut(&mut terminated, "terminated")?,
            truncated: slice_mut(&mut truncated, "truncated")?,
            final_obs: slice2_mut(&mut final_obs, "final_obs")?,
        };
        self.guard.check("batch")?;
        let fault = self.guard.take_fault();
        let (batch, actions) = (&mut self.batch, &self.actions);
        let outcome = py.detach(|| guard::run(fault, || batch.step(actions, out)));
        guard::finish(&mut self.guard, "batch", outcome)
    }

    /// The quantities `infos` writes, in the order of its rows.
    #[classattr]
    #[allow(non_snake_case)]
    #[allow(clippy::type_complexity)]
    fn INFO_FIELDS() -> (
        &'static str,
        &'static str,
        &'static str,
        &'static str,
        &'static str,
        &'static str,
        &'static str,
    ) {
        (
            "time",
            "force",
            "force_measured",
            "force_ref",
            "tension_motor",
            "speed",
            "command",
        )
    }

    /// Fills `out` (float64, shape `(7, num_envs)`, C-contiguous) with the per-environment
    /// quantities of the last step, one row per name of `INFO_FIELDS` (with `final`, those of
    /// the last step of each one's latest finished episode).
    #[pyo3(signature = (out, r#final = false))]
    fn infos(&self, mut out: PyReadwriteArray2<'_, f64>, r#final: bool) -> PyResult<()> {
        let n = self.batch.len();
        let fields = 7;
        if out.shape() != [fields, n] {
            return Err(PyValueError::new_err(format!(
                "infos out needs shape ({fields}, {n}), got {:?}",
                out.shape()
            )));
        }
        let table = out
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("infos out must be a C-contiguous array"))?;
        let infos = if r#final {
            self.batch.final_infos()
        } else {
            self.batch.infos()
        };
        for (i, info) in infos.iter().enumerate() {
            let values = [
                info.time,
                info.force,
                info.force_measured,
                info.force_ref,
                info.tension_motor,
                info.speed,
                info.command,
            ];
            for (row, v) in values.into_iter().enumerate() {
                table[row * n + i] = v;
            }
        }
        Ok(())
    }

    /// Physical parameters of environment `index`'s current episode.
    fn params<'py>(
        &self,
        py: Python<'py>,
        index: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        params_dict(py, self.batch.env(self.index(index)?).params())
    }

    fn __len__(&self) -> usize {
        self.batch.len()
    }
}

/// The record of a run: force, reference and command, each `(steps, num_envs)`.
type Record<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// One episode of every environment of a batch under a policy that steps in Rust (an exported
/// actor, `MlpPolicy`, or a classical preset's `Controllers`): the evaluation loop without a
/// call into Python per step (`exo_core::batch::EpisodeRun`).
///
///     run = EpisodeRun(batch, obs)        # after batch.reset(...) wrote obs
///     while not run.finished:
///         run.advance(policy, 200)        # GIL released; Ctrl-C stops it
///     force, force_ref, command = run.record()   # (steps, num_envs) float64 each
#[pyclass(module = "exo_env._core", name = "EpisodeRun")]
pub struct EpisodeRun {
    run: CoreRun,
    batch: Py<BatchCore>,
    obs: Py<numpy::PyArray2<f32>>,
}

/// The error of a run that finds `what` in another call: another thread stepping the batch or
/// running the same policy (the GIL is released while they step).
fn in_use(what: &str) -> PyErr {
    PyRuntimeError::new_err(format!(
        "{what} is in use by another call (another thread's step or run): a batch, its \
         observations and a policy take one call at a time; give each thread its own"
    ))
}

#[pymethods]
impl EpisodeRun {
    /// A run of `batch` from the observations `obs` of its reset (updated as it steps).
    #[new]
    fn new(batch: Bound<'_, BatchCore>, obs: Bound<'_, PyAny>) -> PyResult<Self> {
        let (n, dim) = {
            let b = batch.try_borrow().map_err(|_| in_use("the batch"))?;
            (b.batch.len(), b.batch.observation_dim())
        };
        let Ok(obs) = obs.cast_into::<numpy::PyArray2<f32>>() else {
            return Err(PyValueError::new_err(format!(
                "obs must be the batch's ({n}, {dim}) float32 observation array"
            )));
        };
        if obs.shape() != [n, dim] || !obs.is_c_contiguous() {
            return Err(PyValueError::new_err(format!(
                "obs must be a C-contiguous ({n}, {dim}) float32 array, got shape {:?}",
                obs.shape()
            )));
        }
        Ok(Self {
            run: CoreRun::new(n, dim),
            batch: batch.unbind(),
            obs: obs.unbind(),
        })
    }

    /// Up to `steps` (at least 1) steps under `policy` (stops when every episode has ended);
    /// returns the steps taken.
    fn advance(
        &mut self,
        py: Python<'_>,
        policy: &Bound<'_, PyAny>,
        steps: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let steps = crate::convert::whole(steps, "steps", 1e15)? as usize;
        if steps == 0 {
            return Err(PyValueError::new_err(
                "steps = 0 is out of range: allowed 1 <= steps <= 1e15",
            ));
        }
        let mut batch = self
            .batch
            .bind(py)
            .try_borrow_mut()
            .map_err(|_| in_use("the batch"))?;
        batch.guard.check("batch")?;
        let mut obs_array = self
            .obs
            .bind(py)
            .try_readwrite()
            .map_err(|_| in_use("the observation array"))?;
        let obs = slice2_mut(&mut obs_array, "obs")?;
        let run = &mut self.run;
        let fault = batch.guard.take_fault();
        let core = &mut batch.batch;
        let outcome = if let Ok(mlp) = policy.cast::<crate::learned::MlpPolicy>() {
            let mut mlp = mlp.try_borrow_mut().map_err(|_| in_use("the policy"))?;
            let policy: &mut dyn BatchPolicy = &mut mlp.mlp;
            py.detach(|| guard::run(fault, || run.advance(core, policy, obs, steps)))
        } else if let Ok(c) = policy.cast::<crate::controllers::Controllers>() {
            let mut c = c.try_borrow_mut().map_err(|_| in_use("the policy"))?;
            let policy: &mut dyn BatchPolicy = &mut c.batch;
            py.detach(|| guard::run(fault, || run.advance(core, policy, obs, steps)))
        } else {
            return Err(PyValueError::new_err(format!(
                "policy must be an exo_env._core.MlpPolicy or Controllers, got {}",
                policy.get_type().name()?
            )));
        };
        guard::finish(&mut batch.guard, "batch", outcome)
    }

    /// Whether every environment has ended its episode.
    #[getter]
    fn finished(&self) -> bool {
        self.run.finished()
    }

    /// Steps taken so far.
    #[getter]
    fn steps(&self) -> usize {
        self.run.steps()
    }

    /// `(force, force_ref, command)`: `(steps, num_envs)` float64 arrays, per step and
    /// environment (of the step that ended an episode, its last report).
    fn record<'py>(&self, py: Python<'py>) -> PyResult<Record<'py>> {
        let shape = [self.run.steps(), self.run.lengths().len()];
        let table = |v: &Vec<f64>| PyArray1::from_slice(py, v).reshape(shape);
        Ok((
            table(&self.run.force)?,
            table(&self.run.force_ref)?,
            table(&self.run.command)?,
        ))
    }

    /// Each environment's episode length (agent steps).
    fn lengths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_slice(py, self.run.lengths())
    }

    /// Whether each environment's episode terminated (rather than being truncated).
    fn terminated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.run.terminated())
    }
}
