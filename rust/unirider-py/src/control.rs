//! Bindings of the controllers (owned by the control work).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use unirider::control::Controller;

/// CONTRACT: a fresh copy of the native controller wrapped by `obj` (for `Model.simulate`).
pub fn controller_from(obj: &Bound<'_, PyAny>) -> PyResult<Box<dyn Controller>> {
    Err(PyValueError::new_err(format!(
        "{} is not a unirider controller",
        obj.get_type().name()?
    )))
}

pub fn register(_m: &Bound<'_, PyModule>) -> PyResult<()> {
    Ok(())
}
