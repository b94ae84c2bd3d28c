//! What the controller classes (`TrimLQR`, `SplitLQR`, `OrbitLQR`, `MPC`) share, written once:
//! [`controller_class!`] declares each class with the methods every controller has, and their
//! `act`, `predict` and gain tables call the functions here with the class's native controller.

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use unirider::control::{torques_at_own_reference, Controller};
use unirider::physics::observation::Decoded;
use unirider::Model;

use crate::convert::{scalar, vector};
use crate::guard::native;
use crate::predict::predict_with;

/// `act(q, qd, t)`: the controller's torques (τb, τtL, τtR) in N·m at time t since `reset`,
/// with the GIL released (a planning step can take milliseconds, and polls for Ctrl-C).
pub fn act<'py>(
    py: Python<'py>,
    controller: &mut dyn Controller,
    model: &Model,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    t: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (q, qd, t) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, scalar(t, "t")?);
    let tau = native(py, || controller.act(model, q, qd, t))?;
    Ok(PyArray1::from_slice(py, &tau))
}

/// SB3-style `predict(obs)` of a controller built for one reference speed ω: rows of another
/// ω_ref are refused (`torques_at_own_reference`). The return is SB3's (actions, state=None).
pub fn predict<'py>(
    py: Python<'py>,
    model: &Model,
    omega: f64,
    obs: &Bound<'py, PyAny>,
    act: impl Fn(&Decoded) -> unirider::Result<[f64; 3]> + Sync,
) -> PyResult<(Bound<'py, PyAny>, Option<Py<PyAny>>)> {
    let torques = |rows: &[f32], width| torques_at_own_reference(omega, rows, width, &act);
    Ok((predict_with(py, model, obs, torques)?, None))
}

/// What a controller's `act_observed` returns: torques, or torques it may refuse (the muscle
/// LQR refuses rows without the muscles' activations).
pub trait Observed {
    fn observed(self) -> unirider::Result<[f64; 3]>;
}

impl Observed for [f64; 3] {
    fn observed(self) -> unirider::Result<[f64; 3]> {
        Ok(self)
    }
}

impl Observed for unirider::Result<[f64; 3]> {
    fn observed(self) -> unirider::Result<[f64; 3]> {
        self
    }
}

/// A gain table as an array of shape (n, 3, 8): one K per table entry, u = ū − K (x − x̄).
pub fn gains<'py>(py: Python<'py>, k: &[unirider::control::trim_lqr::Gain]) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat: Vec<f64> = k
        .iter()
        .flat_map(|g| (0..3).flat_map(move |r| (0..8).map(move |c| g[(r, c)])))
        .collect();
    PyArray1::from_vec(py, flat).reshape([k.len(), 3, 8])
}

/// Declares a controller's Python class: the struct (its native controller and the model it acts
/// on) and the methods every controller has — `omega` and `theta_w0` (read-only), `reset(q0)`,
/// `act(q, qd, t)` (GIL released, Ctrl-C polled) — beside the class's own methods.
///
/// `Name("PyName"): Native, new = Native::new;` adds what the LQR baselines share on top:
/// `new(omega, model=None)`, `predict(obs)` on observations of its own reference speed (the
/// native `act_observed`) and `__repr__`; `Name("PyName"): Native, custom;` leaves those to the
/// class (the planner: its settings, its plan kept from call to call).
macro_rules! controller_class {
    (
        $(#[$doc:meta])*
        $py:ident ($name:literal): $native:ty, new = $new:path;
        $($items:tt)*
    ) => {
        controller_class! {
            $(#[$doc])*
            $py ($name): $native, custom;

            #[new]
            #[pyo3(signature = (omega, model=None))]
            fn new(
                py: Python<'_>,
                #[pyo3(from_py_with = $crate::convert::real::omega)] omega: f64,
                model: Option<&Bound<'_, PyModel>>,
            ) -> PyResult<Self> {
                let omega = $crate::convert::scalar(omega, "omega")?;
                let model = $crate::params::model_of(model)?;
                let inner = $crate::guard::native(py, || $new(&model, omega))?;
                Ok(Self { inner, model })
            }

            #[pyo3(signature = (obs, state=None, episode_start=None, deterministic=true))]
            fn predict<'py>(
                &self,
                py: Python<'py>,
                obs: &Bound<'py, PyAny>,
                state: Option<&Bound<'py, PyAny>>,
                episode_start: Option<&Bound<'py, PyAny>>,
                deterministic: bool,
            ) -> PyResult<(Bound<'py, PyAny>, Option<Py<PyAny>>)> {
                let _ = (state, episode_start, deterministic);
                let (c, model) = (&self.inner, &self.model);
                let omega = unirider::Controller::omega(c);
                $crate::baseline::predict(py, model, omega, obs, |d| {
                    $crate::baseline::Observed::observed(c.act_observed(model, d))
                })
            }

            fn __repr__(&self) -> String {
                format!("unirider.control.{}(omega={})", $name, unirider::Controller::omega(&self.inner))
            }

            $($items)*
        }
    };
    (
        $(#[$doc:meta])*
        $py:ident ($name:literal): $native:ty, custom;
        $($items:tt)*
    ) => {
        $(#[$doc])*
        #[pyclass(name = $name, module = "unirider._core")]
        pub struct $py {
            pub inner: $native,
            model: unirider::Model,
        }

        #[pymethods]
        impl $py {
            /// The reference speed ω (rad/s of the wheel).
            #[getter]
            fn omega(&self) -> f64 {
                unirider::Controller::omega(&self.inner)
            }

            /// θw0 of the wheel-angle reference θw0 + ω t (set by `reset`).
            #[getter]
            fn theta_w0(&self) -> f64 {
                unirider::Controller::theta_w0(&self.inner)
            }

            /// Starts an episode at q0 (θw0 = q0[0] starts the wheel-angle reference).
            fn reset(&mut self, q0: &Bound<'_, PyAny>) -> PyResult<()> {
                let q0 = $crate::convert::vector::<4>(q0, "q0")?;
                unirider::Controller::reset(&mut self.inner, q0);
                Ok(())
            }

            /// The torques (τb, τtL, τtR) in N·m at time t since `reset`.
            fn act<'py>(
                &mut self,
                py: Python<'py>,
                q: &Bound<'py, PyAny>,
                qd: &Bound<'py, PyAny>,
                t: f64,
            ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
                $crate::baseline::act(py, &mut self.inner, &self.model, q, qd, t)
            }

            $($items)*
        }
    };
}

pub(crate) use controller_class;
