//! `unirider.Model`: the physics core for one rider (the class's methods; its data, `PyModel`,
//! is in `params.rs`, below the controllers, which take `model=`, and `Model.simulate` runs them).

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use unirider::physics::kinematics::V2;
use unirider::simulate::{simulate, Torques};
use unirider::{Model, Params, PedalMode};

use crate::control::controller_from;
use crate::convert::{number, rows, scalar, value_error, vector};
use crate::guard::{guarded, native};
use crate::params::{overrides_json, params_from_dict, params_to_dict, PyModel};

/// `(P0 (2,), G (2, 3))` of `P = P0 + G τ`.
type PedalAffinePair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

fn point<'py>(py: Python<'py>, v: V2<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &v.re())
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (overrides=None))]
    fn new(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let params = params_from_dict(overrides)?;
        Ok(PyModel {
            inner: Model::new(params).map_err(value_error)?,
        })
    }

    /// Reads parameter overrides from a `.toml` or `.json` file.
    #[staticmethod]
    fn from_file(path: std::path::PathBuf) -> PyResult<Self> {
        let params = Params::from_file(&path).map_err(value_error)?;
        Ok(PyModel {
            inner: Model::new(params).map_err(value_error)?,
        })
    }

    /// The rider of a height [m] and a mass [kg]: segments from Winter's anthropometric
    /// fractions, the unicycle sized for the rider (spec §7's rule), the saddle and friction
    /// of the paper's Table I; any parameter given by name in `opts` replaces the derived one
    /// (and the symbols derived from it follow it). Height 1.70 m and mass 60 kg when not
    /// given; booleans are refused.
    #[staticmethod]
    #[pyo3(signature = (height=None, mass=None, **opts))]
    fn from_body(
        height: Option<&Bound<'_, PyAny>>,
        mass: Option<&Bound<'_, PyAny>>,
        opts: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let height = height.map_or(Ok(1.70), |h| number(h, "height"))?;
        let mass = mass.map_or(Ok(60.0), |m| number(m, "mass"))?;
        let given = overrides_json(opts)?;
        let params = Params::from_body_with(height, mass, &given).map_err(value_error)?;
        Ok(PyModel {
            inner: Model::new(params).map_err(value_error)?,
        })
    }

    /// Every parameter, by its spec name.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_to_dict(py, &self.inner.params)
    }

    /// q̈ (4,) for torques τ = (τb, τtL, τtR) applied as given.
    fn accelerations<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, tau) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, vector::<3>(tau, "tau")?);
        let qdd = guarded(|| self.inner.accelerations(q, qd, tau))?;
        Ok(PyArray1::from_slice(py, &qdd))
    }

    /// The saddle quantities of spec §5 as a dict of floats.
    fn saddle<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (q, qd, tau) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, vector::<3>(tau, "tau")?);
        let s = guarded(|| self.inner.evaluate(q, qd, tau))?.saddle;
        let d = PyDict::new(py);
        for (name, value) in saddle_fields(&s) {
            d.set_item(name, value)?;
        }
        Ok(d)
    }

    /// Pedal efforts (P_L, P_R) in N: positive while the foot presses.
    fn pedal_forces<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, tau) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, vector::<3>(tau, "tau")?);
        let e = guarded(|| self.inner.evaluate(q, qd, tau))?;
        Ok(PyArray1::from_slice(py, &e.pedal_forces))
    }

    /// `(P0 (2,), G (2, 3))` with `P = P0 + G τ` at this state.
    fn pedal_affine<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<PedalAffinePair<'py>> {
        let (q, qd) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?);
        let a = guarded(|| self.inner.pedal_affine(q, qd))?;
        let g = PyArray2::from_vec2(py, &a.g.map(|r| r.to_vec())).expect("2×3 rows");
        Ok((PyArray1::from_slice(py, &a.p0), g))
    }

    /// `(T, V)`: kinetic and potential energy in J.
    fn energy(&self, q: &Bound<'_, PyAny>, qd: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let (q, qd) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?);
        guarded(|| self.inner.energy(q, qd))
    }

    /// Net constraint reaction `Cᵀλ` (30,) on the unconstrained coordinates (eq. 31).
    fn constraint_forces<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, tau) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, vector::<3>(tau, "tau")?);
        let f = guarded(|| self.inner.constraint_forces(q, qd, tau))?;
        Ok(PyArray1::from_slice(py, &f))
    }

    /// Body points (CoGs, joints, pedals) as 2-vectors, plus the saddle contact point.
    fn positions<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let q = vector::<4>(q, "q")?;
        let f = guarded(|| self.inner.frame(q))?;
        let d = PyDict::new(py);
        for (name, v) in [
            ("wheel", f.wheel),
            ("saddle", f.saddle),
            ("saddle_contact", f.contact),
            ("hip", f.hip),
            ("hip_joint", f.hip_joint),
            ("body", f.body),
        ] {
            d.set_item(name, point(py, v))?;
        }
        for (leg, side) in f.legs.iter().zip(["L", "R"]) {
            d.set_item(format!("knee_{side}"), point(py, leg.knee))?;
            d.set_item(format!("pedal_{side}"), point(py, leg.pedal))?;
            d.set_item(format!("thigh_{side}"), point(py, leg.thigh))?;
            d.set_item(format!("shank_{side}"), point(py, leg.shank))?;
        }
        Ok(d)
    }

    /// Integrates with RK4 from (q0, qd0) to t_end with step dt.
    ///
    /// `tau` is a constant (3,) torque or one (n, 3) row per step (n = round(t_end/dt));
    /// alternatively `controller` (a `unirider.control` controller) is sampled every
    /// `control_period` s. Returns a dict of arrays over the samples: t, q, qd, qdd, tau,
    /// pedal_forces and every saddle quantity, plus `stopped` (why the run ended early, or None).
    ///
    /// `pedal_mode=None` applies those torques as given (the controller's command included).
    /// `pedal_mode="project" | "clip" | "free"` applies the environment's pedal rule to them at
    /// every integration step (every dt), as the environment does at every physics sub-step;
    /// `tau` in the result is then the torque applied.
    #[pyo3(signature = (q0, qd0, tau=None, t_end=1.0, dt=0.001, controller=None, control_period=0.01, pedal_mode=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        tau: Option<&Bound<'py, PyAny>>,
        t_end: f64,
        dt: f64,
        controller: Option<&Bound<'py, PyAny>>,
        control_period: f64,
        pedal_mode: Option<&str>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (q0, qd0) = (vector::<4>(q0, "q0")?, vector::<4>(qd0, "qd0")?);
        let pedal_mode = pedal_mode.map(PedalMode::from_name).transpose().map_err(value_error)?;
        let (t_end, dt) = (scalar(t_end, "t_end")?, scalar(dt, "dt")?);
        let mut per_step = Vec::new();
        let mut constant = [0.0; 3];
        let mut feedback = None;
        match (tau, controller) {
            (Some(_), Some(_)) => return Err(PyValueError::new_err("give tau or controller, not both")),
            (Some(t), None) => match vector::<3>(t, "tau") {
                Ok(c) => constant = c,
                Err(_) => per_step = rows::<3>(t, "tau")?,
            },
            (None, Some(c)) => feedback = Some(controller_from(c)?),
            (None, None) => {}
        }
        let model = &self.inner;
        let traj = native(py, || {
            let torques = match feedback.as_mut() {
                Some(c) => Torques::Controller {
                    controller: c.as_mut(),
                    period: control_period,
                },
                None if per_step.is_empty() => Torques::Constant(constant),
                None => Torques::PerStep(&per_step),
            };
            simulate(model, q0, qd0, torques, t_end, dt, pedal_mode)
        })?;
        let d = PyDict::new(py);
        d.set_item("t", PyArray1::from_slice(py, &traj.t))?;
        let matrix = |rows: Vec<Vec<f64>>| PyArray2::from_vec2(py, &rows).expect("rectangular");
        d.set_item("q", matrix(traj.q.iter().map(|r| r.to_vec()).collect()))?;
        d.set_item("qd", matrix(traj.qd.iter().map(|r| r.to_vec()).collect()))?;
        d.set_item("qdd", matrix(traj.qdd.iter().map(|r| r.to_vec()).collect()))?;
        d.set_item("tau", matrix(traj.tau.iter().map(|r| r.to_vec()).collect()))?;
        d.set_item(
            "pedal_forces",
            matrix(traj.pedal_forces.iter().map(|r| r.to_vec()).collect()),
        )?;
        for (i, name) in SADDLE_NAMES.iter().enumerate() {
            let column: Vec<f64> = traj.saddle.iter().map(|s| saddle_fields(s)[i].1).collect();
            d.set_item(*name, PyArray1::from_vec(py, column))?;
        }
        d.set_item("stopped", traj.stopped)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        "unirider.Model(...)".to_string()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let py = slf.py();
        Ok((
            slf.get_type().into_any(),
            (params_to_dict(py, &slf.get().inner.params)?,),
        ))
    }
}

const SADDLE_NAMES: [&str; 10] = [
    "cp",
    "tau_s",
    "f_paper",
    "f_saddle",
    "f_saddle_t",
    "mbp",
    "mbp_w",
    "mbp_h",
    "mbp_b",
    "mbp_q",
];

fn saddle_fields(s: &unirider::physics::saddle::Saddle) -> [(&'static str, f64); 10] {
    let v = [
        s.cp,
        s.tau_s,
        s.f_paper,
        s.f_saddle,
        s.f_saddle_t,
        s.mbp,
        s.mbp_w,
        s.mbp_h,
        s.mbp_b,
        s.mbp_q,
    ];
    std::array::from_fn(|i| (SADDLE_NAMES[i], v[i]))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()
}
