//! Ctrl-C for long calls: the core's long loops ask [`interrupted`] (installed as the core's
//! interrupt hook at import) every 20 ms, which runs Python's pending signal handlers. A handler
//! that raises (the default SIGINT handler raises `KeyboardInterrupt`) stops the call, and the
//! call raises that exception once it is back in Python.

use std::cell::RefCell;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

thread_local! {
    static PENDING: RefCell<Option<PyErr>> = const { RefCell::new(None) };
}

/// The core's interrupt hook: whether a signal handler raised (the error is kept for [`take`]).
fn interrupted() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(err) => {
            PENDING.with(|p| *p.borrow_mut() = Some(err));
            true
        }
    })
}

/// The exception a signal handler raised during the interrupted call on this thread.
pub fn take() -> PyErr {
    PENDING
        .with(|p| p.borrow_mut().take())
        .unwrap_or_else(|| PyKeyboardInterrupt::new_err("interrupted"))
}

/// Installs the hook.
pub fn install() {
    exo_core::interrupt::set_hook(interrupted);
}
