//! `unirider._core.MPC`: the planner of `control/mpc.rs` as a controller for `Model.simulate`
//! and as a policy on consecutive observations of one rider.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use unirider::control::mpc::{Mpc, MpcNominal, MpcSettings};
use unirider::control::{torques_at_own_reference, Controller};
use unirider::physics::pedal_rule::PedalMode;

use crate::baseline::controller_class;
use crate::convert::{arg, real, scalar, value_error};
use crate::guard::native;
use crate::params::{model_of, PyModel};
use crate::predict::predict_with;

controller_class! {
    /// Predictive sampling around the trim LQR or the orbit LQR at reference speed ω (control/mpc.rs).
    ///
    /// `MPC(omega, horizon, samples, sigma, knots, relax, screen, seed, pedal_mode="project",
    /// model=None, nominal)`, each setting's default the core's (`MpcSettings::DEFAULT`: 30, 32,
    /// 0.3, 4, 0.9, True, 0, "trim_lqr"): `act(q, qd, t)` after `reset(q0)` plans and returns the
    /// torques (τb, τtL, τtR) in N·m; `predict(obs)` plans from one observation of a rider whose
    /// consecutive observations it is given (it keeps its plan from call to call: one MPC a rider).
    PyMpc("MPC"): Mpc, custom;

    #[new]
    #[pyo3(signature = (
        omega,
        horizon = MpcSettings::DEFAULT.horizon,
        samples = MpcSettings::DEFAULT.samples,
        sigma = MpcSettings::DEFAULT.sigma,
        knots = MpcSettings::DEFAULT.knots,
        relax = MpcSettings::DEFAULT.relax,
        screen = MpcSettings::DEFAULT.screen,
        seed = MpcSettings::DEFAULT.seed,
        pedal_mode = MpcSettings::DEFAULT.pedal_mode.name(),
        model = None,
        nominal = MpcSettings::DEFAULT.nominal.name(),
    ))]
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

    /// The planner's settings, by the constructor's argument names (their defaults are the
    /// core's `MpcSettings::DEFAULT`).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.settings();
        let d = PyDict::new(py);
        d.set_item("horizon", s.horizon)?;
        d.set_item("samples", s.samples)?;
        d.set_item("sigma", s.sigma)?;
        d.set_item("knots", s.knots)?;
        d.set_item("relax", s.relax)?;
        d.set_item("screen", s.screen)?;
        d.set_item("seed", s.seed)?;
        d.set_item("pedal_mode", s.pedal_mode.name())?;
        d.set_item("nominal", s.nominal.name())?;
        Ok(d)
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
