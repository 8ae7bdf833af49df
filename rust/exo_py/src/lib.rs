//! Python bindings of `exo_core`, built by maturin as `exo_env._core`.
//!
//! Thin wrappers only: convert inputs (naming the offending key in every error), run the core
//! with the GIL released, return numpy arrays and dicts.

mod convert;

use exo_core::control::preset;
use exo_core::env::{
    env_specs as core_env_specs, EnvConfig, ForceEnv, OptionGroup, StepInfo, ValidConfig,
};
use exo_core::observation::{ENTRIES, RATED_SPEED};
use exo_core::options::{OptionValue, Value};
use exo_core::params::{PlantParams, PARAM_SPECS};
use exo_core::randomize::Randomization;
use exo_core::rollout::run_episode;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use convert::{number, settings_list, to_py};

mod batch;
mod controllers;
mod guard;
mod interrupt;
mod learned;
#[cfg(feature = "testing")]
mod stress;

pub(crate) fn params_dict<'py>(py: Python<'py>, p: &PlantParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, value) in p.to_pairs() {
        d.set_item(name, value)?;
    }
    Ok(d)
}

fn info_dict<'py>(py: Python<'py>, info: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", info.time)?;
    d.set_item("force", info.force)?;
    d.set_item("force_measured", info.force_measured)?;
    d.set_item("force_ref", info.force_ref)?;
    d.set_item("tension_motor", info.tension_motor)?;
    d.set_item("speed", info.speed)?;
    d.set_item("speed_measured", info.speed_measured)?;
    d.set_item("command", info.command)?;
    d.set_item("mu_theta", info.mu_theta)?;
    d.set_item("reward_tracking", info.reward_tracking)?;
    d.set_item("reward_rate", info.reward_rate)?;
    d.set_item("reward_residual", info.reward_residual)?;
    d.set_item("reward_harm", info.reward_harm)?;
    d.set_item("reward_shaping", info.reward_shaping)?;
    d.set_item("reward_tracking_base", info.reward_tracking_base)?;
    d.set_item("reward_safety", info.reward_safety)?;
    d.set_item("residual_share", info.residual_share)?;
    Ok(d)
}

/// The force-tracking environment of the Bowden-cable rig (the core of `BowdenForce-v0`).
#[pyclass(module = "exo_env._core", name = "CoreEnv")]
pub(crate) struct CoreEnv {
    env: ForceEnv,
    obs: Vec<f32>,
    guard: guard::Guard,
}

impl CoreEnv {
    pub(crate) fn config(&self) -> &ValidConfig {
        self.env.config()
    }
}

#[pymethods]
impl CoreEnv {
    /// An environment of the keyword options listed by `env_specs()` (the residual group's
    /// too, with `residual=True`).
    #[new]
    #[pyo3(signature = (*, residual = false, **options))]
    fn new(residual: bool, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let config =
            EnvConfig::from_keywords(&convert::keywords(options)?, residual).map_err(to_py)?;
        let obs = vec![0.0; config.observation_dim()];
        Ok(Self {
            env: ForceEnv::shared(config).map_err(to_py)?,
            obs,
            guard: guard::Guard::default(),
        })
    }

    /// Starts an episode; returns `(observation, info)` with this episode's `params` in `info`.
    #[pyo3(signature = (seed = None, params = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
        params: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let seed = convert::seed(seed, "seed")?;
        let overrides = match params.filter(|p| !p.is_none()) {
            Some(p) => convert::param_overrides(p, "options['params']")?,
            None => Vec::new(),
        };
        self.guard.check("environment")?;
        let fault = self.guard.take_fault();
        let (env, obs) = (&mut self.env, &mut self.obs);
        let outcome = py.detach(|| guard::run(fault, || env.reset(seed, &overrides, obs)));
        guard::finish(&mut self.guard, "environment", outcome)?;
        let info = info_dict(py, self.env.info())?;
        info.set_item("params", params_dict(py, self.env.params())?)?;
        Ok((PyArray1::from_slice(py, &self.obs), info))
    }

    /// Applies `action` (fraction of the rated speed in [-1, 1]); returns
    /// `(observation, reward, terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let action = number(action, "action")?;
        self.guard.check("environment")?;
        let fault = self.guard.take_fault();
        let (env, obs) = (&mut self.env, &mut self.obs);
        let outcome = py.detach(|| guard::run(fault, || env.step(action, obs)));
        let out = guard::finish(&mut self.guard, "environment", outcome)?;
        Ok((
            PyArray1::from_slice(py, &self.obs),
            out.reward,
            out.terminated,
            out.truncated,
            info_dict(py, self.env.info())?,
        ))
    }

    #[cfg(feature = "testing")]
    /// Test hook: the next `reset` or `step` panics inside the core, to exercise the recovery
    /// (the call raises `RuntimeError` and the environment refuses further calls).
    fn _inject_fault(&mut self) {
        self.guard.inject_fault();
    }

    /// Runs one whole episode (reset with `seed`) under a controller preset (settings override
    /// its defaults) and returns its trace as arrays.
    #[pyo3(signature = (controller, seed = None, **settings))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        controller: &str,
        seed: Option<&Bound<'py, PyAny>>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let seed = convert::seed(seed, "seed")?.unwrap_or(0);
        let config = self.env.config().clone();
        let dt = config.step_seconds();
        let mut ctrl = preset::build(controller, dt, &settings_list(settings)?).map_err(to_py)?;
        let outcome = py.detach(|| guard::run(false, || run_episode(&config, ctrl.as_mut(), seed)));
        let trace = guard::finish(&mut guard::Guard::default(), "rollout", outcome)?;
        let d = PyDict::new(py);
        for (name, values) in [
            ("time", &trace.time),
            ("force", &trace.force),
            ("force_measured", &trace.force_measured),
            ("force_ref", &trace.force_ref),
            ("tension_motor", &trace.tension_motor),
            ("speed", &trace.speed),
            ("speed_measured", &trace.speed_measured),
            ("command", &trace.command),
            ("angle", &trace.motor_angle),
        ] {
            d.set_item(name, PyArray1::from_slice(py, values))?;
        }
        d.set_item("reward", trace.reward)?;
        d.set_item("terminated", trace.terminated)?;
        Ok(d)
    }

    /// The current episode's reference at `times`: an `(n, 4)` array of value and derivatives.
    fn reference_values<'py>(
        &self,
        py: Python<'py>,
        times: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let times = times.as_slice()?;
        if let Some(i) = times.iter().position(|t| !t.is_finite()) {
            return Err(to_py(exo_core::Error::NotFinite {
                name: format!("times[{i}]"),
                value: times[i],
            }));
        }
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|&t| self.env.reference().eval(t).to_vec())
            .collect();
        if rows.is_empty() {
            return Ok(PyArray2::zeros(py, [0, 4], false));
        }
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Energy bookkeeping and internal state of the plant (for tests and diagnostics).
    fn plant_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let plant = self.env.plant();
        let d = PyDict::new(py);
        d.set_item("motor_work", plant.motor_work())?;
        d.set_item("motor_work_error_bound", plant.motor_work_error_bound())?;
        d.set_item("stored_energy", plant.stored_energy())?;
        d.set_item("tension_motor", plant.cable.tension_motor)?;
        d.set_item("tension_distal", plant.cable.tension_distal)?;
        d.set_item("friction", plant.cable.friction)?;
        d.set_item("motor_speed", plant.servo.speed)?;
        d.set_item("motor_angle", plant.servo.angle)?;
        d.set_item("motor_torque", plant.servo.torque)?;
        Ok(d)
    }

    /// Names of the observation's entries.
    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.env.config().observation_names()
    }

    /// Scale each observation entry's physical value is divided by.
    #[getter]
    fn observation_scales(&self) -> Vec<f64> {
        self.env.config().observation_scales()
    }

    /// Bound of each scaled observation entry's magnitude.
    #[getter]
    fn observation_bounds(&self) -> Vec<f64> {
        self.env.layout().bounds()
    }

    /// Length of the observation.
    #[getter]
    fn observation_dim(&self) -> usize {
        self.env.config().observation_dim()
    }

    /// Agent steps per episode.
    #[getter]
    fn max_steps(&self) -> u64 {
        self.env.config().max_steps()
    }

    /// Seconds of simulated time per agent step.
    #[getter]
    fn step_seconds(&self) -> f64 {
        self.env.config().step_seconds()
    }

    /// This episode's reference period (or its gait period for a profile without one) used for
    /// the phase observation (s); before the first reset, the configuration's.
    #[getter]
    fn period(&self) -> f64 {
        self.env.period()
    }

    /// This episode's physical parameters.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_dict(py, self.env.params())
    }

    /// The residual options in effect (`None` for a plain environment).
    #[getter]
    fn residual_settings<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.env.config().residual else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("base", &r.base)?;
        d.set_item("base_settings", to_object(py, &r.settings.to_value())?)?;
        d.set_item("residual_scale", r.scale)?;
        d.set_item("observe_base", r.observe_base)?;
        d.set_item("clip_command", r.clip)?;
        Ok(Some(d))
    }

    /// The base command of the next control period (residual environments), fraction of the
    /// rated speed.
    #[getter]
    fn base_command(&self) -> f64 {
        self.env.base_command()
    }

    /// Agent steps taken in this episode.
    #[getter]
    fn steps(&self) -> u64 {
        self.env.steps()
    }
}

/// The parameter overrides of the named rig `name` (`nominal`: none; see `RIGS` in params.rs).
#[pyfunction]
fn rig_params<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in exo_core::params::rig(name).map_err(to_py)? {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// Names of the rigs.
#[pyfunction]
fn rig_names() -> Vec<&'static str> {
    exo_core::params::RIGS.iter().map(|(n, _)| *n).collect()
}

/// Every physical parameter: name, default, min, max, integer, unit, doc.
#[pyfunction]
fn param_specs(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    PARAM_SPECS
        .iter()
        .map(|s| {
            let d = PyDict::new(py);
            d.set_item("name", s.name)?;
            d.set_item("default", s.default)?;
            d.set_item("min", s.min)?;
            d.set_item("max", s.max)?;
            d.set_item("integer", s.integer)?;
            d.set_item("unit", s.unit)?;
            d.set_item("doc", s.doc.trim())?;
            Ok(d)
        })
        .collect()
}

/// The default training ranges: name -> (low, high, distribution).
#[pyfunction]
fn training_ranges(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for r in Randomization::training().ranges() {
        d.set_item(r.name(), (r.low, r.high, r.dist.name()))?;
    }
    Ok(d)
}

/// A core value as a Python object.
fn to_object<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::None => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(x) => x.into_pyobject(py)?.into_any(),
        Value::Str(s) => s.into_pyobject(py)?.into_any(),
        Value::List(items) => {
            let list = pyo3::types::PyList::empty(py);
            for item in items {
                list.append(to_object(py, item)?)?;
            }
            list.into_any()
        }
        Value::Map(entries) => {
            let d = PyDict::new(py);
            for (k, item) in entries {
                d.set_item(k, to_object(py, item)?)?;
            }
            d.into_any()
        }
    })
}

/// Every keyword of the environments: name, group (`env` or `residual`), type, default, min,
/// max, unit, doc.
#[pyfunction]
fn env_specs(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    core_env_specs()
        .iter()
        .map(|(group, s)| {
            let d = PyDict::new(py);
            d.set_item("name", s.name)?;
            let group = match group {
                OptionGroup::Env => "env",
                OptionGroup::Residual => "residual",
            };
            d.set_item("group", group)?;
            d.set_item("type", s.kind)?;
            d.set_item("default", to_object(py, &s.default)?)?;
            let finite = |x: f64| x.is_finite().then_some(x);
            d.set_item("min", finite(s.bounds.min))?;
            d.set_item("max", finite(s.bounds.max))?;
            d.set_item("unit", s.unit)?;
            d.set_item(
                "doc",
                s.doc.split_whitespace().collect::<Vec<_>>().join(" "),
            )?;
            Ok(d)
        })
        .collect()
}

/// Every observation entry: name (a preview entry's is a prefix, completed by `<ms>ms`),
/// doc, unit, scale and when it is present (`always`, `per_preview`, `travel`, `base`).
#[pyfunction]
fn observation_specs(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    ENTRIES
        .iter()
        .map(|s| {
            let d = PyDict::new(py);
            d.set_item("name", s.name)?;
            d.set_item("doc", s.doc)?;
            d.set_item("unit", s.unit)?;
            d.set_item("scale", s.scale)?;
            d.set_item("bound", s.bound)?;
            let presence = match s.presence {
                exo_core::observation::Presence::Always => "always",
                exo_core::observation::Presence::PerPreview => "per_preview",
                exo_core::observation::Presence::Travel => "travel",
                exo_core::observation::Presence::Base => "base",
                exo_core::observation::Presence::Estimate => "stiffness",
                exo_core::observation::Presence::Friction => "friction",
            };
            d.set_item("presence", presence)?;
            Ok(d)
        })
        .collect()
}

/// Loads NumPy's C API now, while an error can still be an ordinary exception: rust-numpy
/// loads it at the first array conversion and panics if that fails (a pending Ctrl-C while it
/// imports NumPy's modules would otherwise reach Python as `PanicException`).
fn init_numpy(py: Python<'_>) -> PyResult<()> {
    py.import("numpy")?;
    let load = || {
        std::panic::catch_unwind(|| {
            PyArray1::<f64>::zeros(py, 0, false);
        })
        .is_ok()
    };
    if load() {
        return Ok(());
    }
    // A failed load is retried: a signal handler that raised during the first has run.
    if load() {
        return Err(pyo3::exceptions::PyKeyboardInterrupt::new_err(
            "interrupted while importing exo_env._core",
        ));
    }
    Err(pyo3::exceptions::PyImportError::new_err(
        "exo_env._core could not load NumPy's C API: is the installed numpy the one the \
         extension was built for (numpy >= 1.24)?",
    ))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    init_numpy(m.py())?;
    interrupt::install();
    m.add_class::<CoreEnv>()?;
    controllers::register(m)?;
    #[cfg(feature = "testing")]
    stress::register(m)?;
    m.add_class::<batch::BatchCore>()?;
    m.add_class::<batch::EpisodeRun>()?;
    m.add_class::<learned::MlpPolicy>()?;
    m.add_function(wrap_pyfunction!(param_specs, m)?)?;
    m.add_function(wrap_pyfunction!(rig_params, m)?)?;
    m.add_function(wrap_pyfunction!(rig_names, m)?)?;
    m.add_function(wrap_pyfunction!(training_ranges, m)?)?;
    m.add_function(wrap_pyfunction!(env_specs, m)?)?;
    m.add_function(wrap_pyfunction!(observation_specs, m)?)?;
    m.add("RATED_SPEED", RATED_SPEED)?;
    m.add(
        "REFERENCE_NAMES",
        exo_core::reference::REFERENCE_NAMES.to_vec(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
