//! How every core call crosses the boundary: [`native`] releases the GIL, lets Python's signal
//! handlers run about every 50 ms (so Ctrl-C raises `KeyboardInterrupt` in the middle of a long
//! simulation, step or construction), and turns a panic into `RuntimeError`; [`guarded`] does
//! the last alone, for calls too short to release the GIL for.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex};

use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use unirider::interrupt;

use crate::convert::value_error;

/// Runs a core call with the GIL released and Python's signal handlers polled.
pub fn native<T: Send>(py: Python<'_>, f: impl FnOnce() -> unirider::Result<T> + Send) -> PyResult<T> {
    // The exception a signal handler raised (KeyboardInterrupt, or whatever it chose).
    let raised: Arc<Mutex<Option<PyErr>>> = Arc::default();
    let sink = raised.clone();
    let result = py.detach(move || {
        let hook: interrupt::Hook = Box::new(move || {
            Python::attach(|py| match py.check_signals() {
                Ok(()) => false,
                Err(e) => {
                    *sink.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                    true
                }
            })
        });
        interrupt::with_hook(hook, || catch_unwind(AssertUnwindSafe(f)))
    });
    // The handler's exception wins over whatever the call returned: once raised it is the
    // caller's (as Python raises it after any C call), never dropped for a result or an error
    // that some layer of the core made of the interruption.
    if let Some(exception) = raised.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(exception);
    }
    match result {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(unirider::Error::Interrupted)) => Err(PyKeyboardInterrupt::new_err("interrupted")),
        Ok(Err(e)) => Err(value_error(e)),
        Err(panic) => Err(internal_error(panic)),
    }
}

/// Runs a short core call with the GIL held; a panic becomes `RuntimeError`.
pub fn guarded<T>(f: impl FnOnce() -> unirider::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(value_error),
        Err(panic) => Err(internal_error(panic)),
    }
}

fn internal_error(panic: Box<dyn std::any::Any + Send>) -> PyErr {
    let message = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    PyRuntimeError::new_err(format!(
        "internal error in unirider's core (please report it with the call that caused it): {message}"
    ))
}
