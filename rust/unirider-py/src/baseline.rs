//! The methods the three LQR baselines (`TrimLQR`, `SplitLQR`, `OrbitLQR`) share, written once:
//! each class's `act`, `predict` and gain table call these with its own native controller.

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use unirider::control::{torques_at_own_reference, Controller};
use unirider::observation::Decoded;
use unirider::Model;

use crate::convert::{scalar, vector};
use crate::guard::guarded;
use crate::predict::predict_with;

/// `act(q, qd, t)`: the controller's torques (τb, τtL, τtR) in N·m at time t since `reset`.
pub fn act<'py>(
    py: Python<'py>,
    controller: &mut dyn Controller,
    model: &Model,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    t: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (q, qd, t) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, scalar(t, "t")?);
    let tau = guarded(|| controller.act(model, q, qd, t))?;
    Ok(PyArray1::from_slice(py, &tau))
}

/// SB3-style `predict(obs)` of a controller built for one reference speed ω: rows of another
/// ω_ref are refused (`torques_at_own_reference`). The return is SB3's (actions, state=None).
pub fn predict<'py>(
    py: Python<'py>,
    model: &Model,
    omega: f64,
    obs: &Bound<'py, PyAny>,
    act: impl Fn(&Decoded) -> [f64; 3] + Sync,
) -> PyResult<(Bound<'py, PyAny>, Option<Py<PyAny>>)> {
    let torques = |rows: &[f32], width| torques_at_own_reference(omega, rows, width, |d| Ok(act(d)));
    Ok((predict_with(py, model, obs, torques)?, None))
}

/// A gain table as an array of shape (n, 3, 8): one K per table entry, u = ū − K (x − x̄).
pub fn gains<'py>(py: Python<'py>, k: &[unirider::control::trim_lqr::Gain]) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat: Vec<f64> = k
        .iter()
        .flat_map(|g| (0..3).flat_map(move |r| (0..8).map(move |c| g[(r, c)])))
        .collect();
    PyArray1::from_vec(py, flat).reshape([k.len(), 3, 8])
}
