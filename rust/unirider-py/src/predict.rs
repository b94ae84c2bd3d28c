//! SB3-style `predict` of the native controllers: observations in, actions τ/τmax out.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use unirider::control::actions_from_torques;
use unirider::physics::observation::{Layout, BASE_SIZE, MAX_SIZE};
use unirider::Model;

use crate::convert::float_array;
use crate::guard::native;

/// Observations as f32 rows of an environment's layout (the base entries first, then any
/// blocks); `single` when one row came; and the row width.
fn observation_rows(obs: &Bound<'_, PyAny>) -> PyResult<(Vec<f32>, bool, usize)> {
    let (values, shape) = float_array(obs, "obs")?;
    let (single, width) = match shape.as_slice() {
        [w] if Layout::is_width(*w) => (true, *w),
        [_, w] if Layout::is_width(*w) => (false, *w),
        _ => {
            return Err(PyValueError::new_err(format!(
                "obs must have shape (k,) or (n, k) with k an observation's size ({BASE_SIZE} to \
                 {MAX_SIZE}), got {shape:?}"
            )))
        }
    };
    Ok((values.into_iter().map(|v| v as f32).collect(), single, width))
}

/// SB3-style `predict`: actions τ/τmax in [-1, 1]³ (float32) for each observation row, from
/// `torques` of the rows (with the GIL released).
pub fn predict_with<'py>(
    py: Python<'py>,
    model: &Model,
    obs: &Bound<'py, PyAny>,
    torques: impl FnOnce(&[f32], usize) -> unirider::Result<Vec<[f64; 3]>> + Send,
) -> PyResult<Bound<'py, PyAny>> {
    let (rows, single, width) = observation_rows(obs)?;
    let actions: Vec<[f32; 3]> = native(py, || {
        torques(&rows, width).map(|t| t.iter().map(|tau| actions_from_torques(model, tau)).collect())
    })?;
    if single {
        Ok(PyArray1::from_slice(py, &actions[0]).into_any())
    } else {
        let flat: Vec<f32> = actions.iter().flatten().copied().collect();
        Ok(PyArray1::from_vec(py, flat).reshape([actions.len(), 3])?.into_any())
    }
}
