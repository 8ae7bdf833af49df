//! Bindings of the stress runs (`exo_core::stress`), for `benchmarks/stress.py`.

use exo_core::error::check_range;
use exo_core::stress::{self, Failure};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::to_py;

fn failure_dict<'py>(py: Python<'py>, f: &Failure) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("seed", f.seed)?;
    d.set_item("step", f.step)?;
    d.set_item("message", &f.message)?;
    Ok(d)
}

/// `episodes` randomised stress episodes seeded `first_seed + i` over the whole validated
/// parameter space (random, bang-bang and slack-phase policies), every step checked; totals.
#[pyfunction]
#[pyo3(signature = (first_seed, episodes, episode_seconds = 1.5))]
fn stress_episodes<'py>(
    py: Python<'py>,
    first_seed: u64,
    episodes: u64,
    episode_seconds: f64,
) -> PyResult<Bound<'py, PyDict>> {
    check_range("episode_seconds", episode_seconds, 1e-3, 3600.0).map_err(to_py)?;
    let r = py.detach(|| stress::run_episodes(first_seed, episodes, episode_seconds));
    let d = PyDict::new(py);
    d.set_item("episodes", r.episodes)?;
    d.set_item("steps", r.steps)?;
    d.set_item("failures", r.failures)?;
    let examples = PyList::empty(py);
    for f in &r.examples {
        examples.append(failure_dict(py, f)?)?;
    }
    d.set_item("examples", examples)?;
    d.set_item("random", r.by_policy[0])?;
    d.set_item("bang_bang", r.by_policy[1])?;
    d.set_item("slack_phases", r.by_policy[2])?;
    d.set_item("max_force", r.max_force)?;
    d.set_item("min_energy_margin", r.min_energy_margin)?;
    Ok(d)
}

/// One episode of `steps` control steps without reset, the last `hold_steps` with the command
/// held at zero; reports failures and the force's drift over the hold.
#[pyfunction]
#[pyo3(signature = (steps, hold_steps = 100_000, seed = 0))]
fn stress_long<'py>(
    py: Python<'py>,
    steps: u64,
    hold_steps: u64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    check_range("steps", steps as f64, 1.0, 1e8).map_err(to_py)?;
    let r = py.detach(|| stress::long_episode(steps, hold_steps, seed));
    if r.interrupted {
        return Err(crate::interrupt::take());
    }
    let d = PyDict::new(py);
    d.set_item("steps", r.steps)?;
    match &r.failure {
        Some(f) => d.set_item("failure", failure_dict(py, f)?)?,
        None => d.set_item("failure", py.None())?,
    }
    d.set_item("held_force", r.held_force)?;
    d.set_item("held_drift", r.held_drift)?;
    d.set_item("hold_steps", r.hold_steps)?;
    d.set_item("max_force", r.max_force)?;
    d.set_item("min_energy_margin", r.min_energy_margin)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(stress_episodes, m)?)?;
    m.add_function(wrap_pyfunction!(stress_long, m)?)?;
    Ok(())
}
