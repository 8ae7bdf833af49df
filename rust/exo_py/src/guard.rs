//! No Rust panic reaches Python as a panic: a call into the core that panics becomes a
//! `RuntimeError`, and the object it happened in refuses every later call, saying why.

use std::panic::{catch_unwind, AssertUnwindSafe};

use exo_core::error::panic_message;
use exo_core::Error;
use pyo3::exceptions::PyRuntimeError;
use pyo3::PyResult;

use crate::convert::to_py;

/// Whether an object is still usable, and why not.
#[derive(Debug, Default)]
pub struct Guard {
    broken: Option<String>,
    /// Test hook: the next guarded call panics (exercises the recovery path).
    fault: bool,
}

impl Guard {
    /// The error for a call on a broken object, if it is.
    pub fn check(&self, what: &str) -> PyResult<()> {
        match &self.broken {
            Some(reason) => Err(PyRuntimeError::new_err(format!(
                "this {what} refuses further calls: an earlier call failed inside the simulator \
                 ({reason}); create a new one"
            ))),
            None => Ok(()),
        }
    }

    /// Makes the next guarded call panic (test builds only).
    #[cfg(feature = "testing")]
    pub fn inject_fault(&mut self) {
        self.fault = true;
    }

    /// Whether a fault is armed (taken by the next call).
    pub fn take_fault(&mut self) -> bool {
        std::mem::take(&mut self.fault)
    }

    /// Records a caught panic and returns the Python error for it.
    pub fn fail(&mut self, what: &str, payload: Box<dyn std::any::Any + Send>) -> pyo3::PyErr {
        let message = panic_message(payload.as_ref()).unwrap_or_else(|| "unknown panic".into());
        let reason = format!("internal error: {message}");
        self.broken = Some(reason.clone());
        PyRuntimeError::new_err(format!(
            "{reason}; this {what} refuses further calls (please report it with the seed and \
             parameters)"
        ))
    }
}

/// Runs `f` (on any thread, the GIL released or not), catching a panic.
pub fn run<T>(
    fault: bool,
    f: impl FnOnce() -> Result<T, Error>,
) -> Result<Result<T, Error>, Box<dyn std::any::Any + Send>> {
    exo_core::interrupt::clear();
    catch_unwind(AssertUnwindSafe(|| {
        if fault {
            panic!("injected fault (test hook)");
        }
        f()
    }))
}

/// The outcome of a guarded call as a Python result, breaking `guard` on a panic.
pub fn finish<T>(
    guard: &mut Guard,
    what: &str,
    outcome: Result<Result<T, Error>, Box<dyn std::any::Any + Send>>,
) -> PyResult<T> {
    match outcome {
        Ok(result) => result.map_err(to_py),
        Err(payload) => Err(guard.fail(what, payload)),
    }
}
