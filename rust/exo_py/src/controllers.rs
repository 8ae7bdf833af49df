//! Bindings of the controllers, the DOB analysis and the identification.

use exo_core::control::batch::ControllerBatch;
use exo_core::control::dob::{robust_stability as dob_robust_stability, DobSettings, LoopModel};
use exo_core::control::ffpd::place_poles as ffpd_place_poles;
use exo_core::control::preset::{self, PRESETS};
use exo_core::control::{NominalModel, ObservationLayout};
use exo_core::env::EnvConfig;
use exo_core::identify::{identify_velocity_loop as identify, IdentifySettings};
use nalgebra::Complex;
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{settings_list, to_py};

/// One controller per environment of a batch, stepped in one call.
#[pyclass(module = "exo_env._core", name = "Controllers")]
pub struct Controllers {
    pub(crate) batch: ControllerBatch,
}

#[pymethods]
impl Controllers {
    /// `n` controllers of `preset` at sample time `dt` (s) reading observations whose entries
    /// are `observation_names` (an environment's; by default the default environment's);
    /// `settings` override the preset's defaults.
    #[new]
    #[pyo3(signature = (preset, n = 1, dt = 1e-3, observation_names = None, **settings))]
    fn new(
        preset: &str,
        n: usize,
        dt: f64,
        observation_names: Option<Vec<String>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let settings = settings_list(settings)?;
        let layout = match observation_names {
            Some(names) => ObservationLayout::from_names(&names).map_err(to_py)?,
            None => EnvConfig::default().observation_layout(),
        };
        let batch = ControllerBatch::new(preset, dt, settings, layout, n).map_err(to_py)?;
        Ok(Self { batch })
    }

    /// Changes the number of controllers (new ones start reset).
    fn resize(&mut self, n: usize) -> PyResult<()> {
        self.batch.resize(n).map_err(to_py)
    }

    /// Resets every controller, or those where `mask` is true.
    #[pyo3(signature = (mask = None))]
    fn reset(&mut self, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<()> {
        match mask {
            None => {
                self.batch.reset_all();
                Ok(())
            }
            Some(m) => self.batch.reset_where(m.as_slice()?).map_err(to_py),
        }
    }

    /// Tells controller `index` its episode's true plant (`params`: every parameter, as an
    /// environment's `params(i)` gives them). Only the oracle presets use it.
    fn set_plant(&mut self, index: usize, params: &Bound<'_, PyDict>) -> PyResult<()> {
        let n = self.batch.len();
        if index >= n {
            return Err(PyValueError::new_err(format!(
                "index = {index} is out of range: allowed 0 <= index < {n}"
            )));
        }
        let value = crate::convert::value(params.as_any(), "params")?;
        let p = <exo_core::params::PlantParams as exo_core::options::OptionValue>::from_value(
            "params", &value,
        )
        .map_err(to_py)?;
        self.batch.set_plant(index, &p).map_err(to_py)
    }

    /// Actions `(n, 1)` for observations `(n, dim)`.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let shape = obs.shape();
        let dim = self.batch.layout().dim();
        let n = self.batch.len();
        if shape[0] != n || shape[1] != dim {
            return Err(PyValueError::new_err(format!(
                "observations must have shape ({n}, {dim}), got ({}, {})",
                shape[0], shape[1]
            )));
        }
        let data = obs.as_slice()?;
        let mut actions = vec![0.0f32; n];
        let batch = &mut self.batch;
        py.detach(|| batch.act(data, &mut actions)).map_err(to_py)?;
        numpy::PyArray1::from_vec(py, actions).reshape([n, 1])
    }

    /// Number of controllers.
    fn __len__(&self) -> usize {
        self.batch.len()
    }

    /// The preset's name.
    #[getter]
    fn preset(&self) -> &str {
        self.batch.preset()
    }

    /// Every setting in effect (defaults with overrides).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        settings_dict(py, self.batch.preset(), self.batch.overrides())
    }
}

fn settings_dict<'py>(
    py: Python<'py>,
    preset: &str,
    overrides: &[(String, f64)],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in preset::settings(preset, overrides).map_err(to_py)? {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// Names of the controller presets.
#[pyfunction]
fn preset_names() -> Vec<&'static str> {
    PRESETS.to_vec()
}

/// Settings of a preset with `overrides` applied.
#[pyfunction]
#[pyo3(signature = (preset, **overrides))]
fn preset_settings<'py>(
    py: Python<'py>,
    preset: &str,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    settings_dict(py, preset, &settings_list(overrides)?)
}

/// FFPD pole placement (Eq. 25–26): `(k_p, k_d)` for poles `x` of `(s + x1)(s + x2)(s + x3)`,
/// which must sum to b̂ = 198.1. Poles may be complex (a conjugate pair).
#[pyfunction]
#[pyo3(signature = (poles, spring_stiffness = 1.0e4))]
fn place_poles(poles: Vec<Bound<'_, PyAny>>, spring_stiffness: f64) -> PyResult<(f64, f64)> {
    if poles.len() != 3 {
        return Err(PyValueError::new_err(format!(
            "poles must be three numbers, got {}",
            poles.len()
        )));
    }
    let mut values = [Complex::new(0.0, 0.0); 3];
    for (i, p) in poles.iter().enumerate() {
        let part = |name: &str| -> PyResult<f64> {
            p.getattr(name)
                .and_then(|v| v.extract::<f64>())
                .map_err(|_| PyValueError::new_err(format!("poles[{i}] must be a number")))
        };
        values[i] = Complex::new(part("real")?, part("imag")?);
    }
    let poles = values;
    exo_core::error::check_range("spring_stiffness", spring_stiffness, 100.0, 1e6)
        .map_err(to_py)?;
    ffpd_place_poles(poles, &NominalModel::for_spring(spring_stiffness)).map_err(to_py)
}

/// Eq. (15) for the DOB's Q-filter against an actual loop `g/(s² + b s + c)·e^{−s·delay}`.
#[pyfunction]
#[pyo3(signature = (g, b, c, delay = 0.0, tau_q = 0.005, q_order = 2))]
fn robust_stability<'py>(
    py: Python<'py>,
    g: f64,
    b: f64,
    c: f64,
    delay: f64,
    tau_q: f64,
    q_order: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = DobSettings {
        tau_q,
        order: q_order,
        ..DobSettings::default()
    };
    for (name, v) in [("g", g), ("b", b), ("c", c)] {
        exo_core::error::check_range(name, v, 1e-6, 1e12).map_err(to_py)?;
    }
    exo_core::error::check_range("delay", delay, 0.0, 1.0).map_err(to_py)?;
    let r = dob_robust_stability(
        &NominalModel::paper(),
        &settings,
        &LoopModel { g, b, c, delay },
    )
    .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("peak", r.peak)?;
    d.set_item("peak_frequency", r.peak_frequency)?;
    d.set_item("norm_product", r.norm_product)?;
    d.set_item("stable", r.stable)?;
    Ok(d)
}

/// Fits `g / (s² + b s + c) · e^{−s·delay}` to uniformly sampled `t`, `command`, `speed`.
#[pyfunction]
#[pyo3(signature = (t, command, speed, *, filter_corner = 150.0, max_delay = 0.02, settle = 0.2))]
fn identify_velocity_loop<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    command: PyReadonlyArray1<'py, f64>,
    speed: PyReadonlyArray1<'py, f64>,
    filter_corner: f64,
    max_delay: f64,
    settle: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = IdentifySettings {
        filter_corner,
        max_delay,
        settle,
    };
    let (t, command, speed) = (t.as_slice()?, command.as_slice()?, speed.as_slice()?);
    let r = py
        .detach(|| identify(t, command, speed, &settings))
        .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("g", r.g)?;
    d.set_item("b", r.b)?;
    d.set_item("c", r.c)?;
    d.set_item("delay", r.delay)?;
    d.set_item("residual", r.residual)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Controllers>()?;
    m.add_function(wrap_pyfunction!(preset_names, m)?)?;
    m.add_function(wrap_pyfunction!(preset_settings, m)?)?;
    m.add_function(wrap_pyfunction!(place_poles, m)?)?;
    m.add_function(wrap_pyfunction!(robust_stability, m)?)?;
    m.add_function(wrap_pyfunction!(identify_velocity_loop, m)?)?;
    Ok(())
}
