//! `unirider._core.MPC`: the planner of `control/mpc.rs` as a controller for `Model.simulate`
//! and as a policy on consecutive observations of one rider.

use numpy::PyArray1;
use pyo3::prelude::*;
use unirider::control::mpc::{Mpc, MpcNominal, MpcSettings};
use unirider::control::pedal_rule::PedalMode;
use unirider::control::{torques_at_own_reference, Controller};
use unirider::Model;

use crate::convert::{arg, real, scalar, value_error, vector};
use crate::guard::native;
use crate::params::{model_of, PyModel};
use crate::predict::predict_with;

/// Predictive sampling around the trim LQR or the orbit LQR at reference speed ω (control/mpc.rs).
///
/// `MPC(omega, horizon=30, samples=32, sigma=0.3, knots=4, relax=0.9, screen=True, seed=0,
/// pedal_mode="project", model=None, nominal="trim_lqr")`: `act(q, qd, t)` after `reset(q0)` plans and returns the
/// torques (τb, τtL, τtR) in N·m; `predict(obs)` plans from one observation of a rider whose
/// consecutive observations it is given (it keeps its plan from call to call: one MPC a rider).
#[pyclass(name = "MPC", module = "unirider._core")]
pub struct PyMpc {
    pub inner: Mpc,
    model: Model,
}

#[pymethods]
impl PyMpc {
    #[new]
    #[pyo3(signature = (omega, horizon=30, samples=32, sigma=0.3, knots=4, relax=0.9, screen=true, seed=0, pedal_mode="project", model=None, nominal="trim_lqr"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = real::omega)] omega: f64,
        #[pyo3(from_py_with = arg::horizon)] horizon: usize,
        #[pyo3(from_py_with = arg::samples)] samples: usize,
        #[pyo3(from_py_with = real::sigma)] sigma: f64,
        #[pyo3(from_py_with = arg::knots)] knots: usize,
        #[pyo3(from_py_with = real::relax)] relax: f64,
        screen: bool,
        #[pyo3(from_py_with = arg::seed)] seed: u64,
        pedal_mode: &str,
        model: Option<&Bound<'_, PyModel>>,
        nominal: &str,
    ) -> PyResult<Self> {
        let omega = scalar(omega, "omega")?;
        let settings = MpcSettings {
            horizon,
            samples,
            sigma,
            knots,
            relax,
            screen,
            seed,
            pedal_mode: PedalMode::from_name(pedal_mode).map_err(value_error)?,
            nominal: MpcNominal::from_name(nominal).map_err(value_error)?,
            ..MpcSettings::DEFAULT
        };
        let model = model_of(model)?;
        let inner = native(py, || Mpc::new(&model, omega, settings))?;
        Ok(PyMpc { inner, model })
    }

    #[getter]
    fn omega(&self) -> f64 {
        self.inner.omega()
    }

    /// Starts an episode at q0: the wheel-angle reference θw0 + ω t from q0[0], an empty plan.
    fn reset(&mut self, q0: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.reset(vector::<4>(q0, "q0")?);
        Ok(())
    }

    fn act<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, t) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, scalar(t, "t")?);
        let (inner, model) = (&mut self.inner, &self.model);
        let tau = native(py, || inner.act(model, q, qd, t))?;
        Ok(PyArray1::from_slice(py, &tau))
    }

    /// Actions τ/τmax for one observation (20,) of this rider, or consecutive rows (n, 20) of it.
    #[pyo3(signature = (obs, state=None, episode_start=None, deterministic=true))]
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        state: Option<&Bound<'py, PyAny>>,
        episode_start: Option<&Bound<'py, PyAny>>,
        deterministic: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Py<PyAny>>)> {
        let _ = (state, episode_start, deterministic);
        let (inner, model) = (&mut self.inner, &self.model);
        let omega = inner.omega();
        let torques =
            |rows: &[f32], width| torques_at_own_reference(omega, rows, width, |d| inner.act_observed(model, d));
        Ok((predict_with(py, model, obs, torques)?, None))
    }

    fn __repr__(&self) -> String {
        let s = self.inner.settings();
        format!(
            "unirider.control.MPC(omega={}, horizon={}, samples={}, sigma={})",
            self.inner.omega(),
            s.horizon,
            s.samples,
            s.sigma
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMpc>()
}

/// The native planner of an `MPC` object, for `Model.simulate(controller=...)`.
pub fn controller_of(obj: &Bound<'_, PyAny>) -> Option<Box<dyn Controller>> {
    obj.cast::<PyMpc>()
        .ok()
        .map(|c| Box::new(c.borrow().inner.clone()) as Box<dyn Controller>)
}
