//! Binding of the learned-policy forward pass (`exo_core::learned`): an exported actor as a
//! batched predictor that runs without torch.

use exo_core::learned::{Activation, Layer, Mlp, Normalizer, Squash};
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::to_py;

/// The deterministic actor of an exported stable-baselines3 `MlpPolicy` (see
/// `agents.export`): `layers` of `(weight (out, in) float32, bias (out,) float32,
/// activation)`, the observation normaliser's `obs_mean`/`obs_var` (or `None`), and the
/// output's `squash` (`"clip"` or `"tanh"`), and the bound `mean_clip` on the output before the
/// squash (SAC's `clip_mean` under gSDE), or `None`.
#[pyclass(module = "exo_env._core", name = "MlpPolicy")]
pub struct MlpPolicy {
    pub(crate) mlp: Mlp,
}

#[pymethods]
impl MlpPolicy {
    #[new]
    #[pyo3(signature = (layers, obs_mean = None, obs_var = None, epsilon = 1e-8, clip_obs = 10.0, squash = "clip", mean_clip = None))]
    fn new(
        layers: Vec<(PyReadonlyArray2<'_, f32>, PyReadonlyArray1<'_, f32>, String)>,
        obs_mean: Option<Vec<f64>>,
        obs_var: Option<Vec<f64>>,
        epsilon: f64,
        clip_obs: f64,
        squash: &str,
        mean_clip: Option<f64>,
    ) -> PyResult<Self> {
        let mut built = Vec::with_capacity(layers.len());
        for (i, (w, b, act)) in layers.iter().enumerate() {
            let [out, inputs] = [w.shape()[0], w.shape()[1]];
            let weight = w.as_array().iter().copied().collect::<Vec<f32>>();
            let bias = b.as_array().to_vec();
            if bias.len() != out {
                return Err(PyValueError::new_err(format!(
                    "layers[{i}]: {out} weight rows but {} biases",
                    bias.len()
                )));
            }
            let activation = Activation::parse(act).map_err(to_py)?;
            built.push(Layer::new(weight, inputs, bias, activation).map_err(to_py)?);
        }
        let normalizer = match (obs_mean, obs_var) {
            (Some(m), Some(v)) => Some(Normalizer::new(m, v, epsilon, clip_obs).map_err(to_py)?),
            (None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "obs_mean and obs_var go together (both or neither)",
                ))
            }
        };
        let squash = Squash::parse(squash).map_err(to_py)?;
        let mut mlp = Mlp::new(built, normalizer, squash).map_err(to_py)?;
        if let Some(bound) = mean_clip {
            mlp = mlp.with_mean_clip(bound).map_err(to_py)?;
        }
        Ok(Self { mlp })
    }

    /// Actions `(n, outputs)` float32 of observations `(n, inputs)` float32.
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let rows = obs.shape()[0];
        if obs.shape()[1] != self.mlp.inputs() {
            return Err(PyValueError::new_err(format!(
                "obs needs {} entries per row, got {}",
                self.mlp.inputs(),
                obs.shape()[1]
            )));
        }
        let input = obs.as_array().iter().copied().collect::<Vec<f32>>();
        let mut actions = vec![0.0f32; rows * self.mlp.outputs()];
        let mlp = &mut self.mlp;
        py.detach(|| mlp.act_batch(&input, &mut actions))
            .map_err(to_py)?;
        let out = numpy::ndarray::Array2::from_shape_vec((rows, self.mlp.outputs()), actions)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, out))
    }

    /// Observation length.
    #[getter]
    fn inputs(&self) -> usize {
        self.mlp.inputs()
    }

    /// Action length.
    #[getter]
    fn outputs(&self) -> usize {
        self.mlp.outputs()
    }
}
