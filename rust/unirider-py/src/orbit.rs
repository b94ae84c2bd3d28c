//! Bindings of the periodic orbits (spec §8.3): `orbit(omega, model=None, **options)`, the
//! orbit LQR that tracks them, and `transient(omega, q0, qd0, steps, …)` onto one.

use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use unirider::control::orbit::{
    check_steps, orbit as solve_orbit, transient as solve_transient, Orbit, OrbitOptions, Transient,
};
use unirider::control::orbit_lqr::OrbitLqr;

use crate::baseline;
use crate::baseline::controller_class;
use crate::convert::{arg, real, scalar, vector};
use crate::guard::native;
use crate::params::{model_of, PyModel};

/// An integer option in `lo..=hi`, named in the error.
fn count(value: usize, name: &str, lo: usize, hi: usize) -> PyResult<usize> {
    if (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} = {value} must be an integer in {lo}..={hi}"
        )))
    }
}

fn rows<'py, const N: usize>(py: Python<'py>, rows: &[[f64; N]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let v: Vec<Vec<f64>> = rows.iter().map(|r| r.to_vec()).collect();
    Ok(PyArray2::from_vec2(py, &v)?)
}

/// The sampled trajectory an orbit and a transient share, as arrays: the state and torques at
/// each control step, the pedal and saddle forces and cp at each physics sub-step.
fn set_samples(
    d: &Bound<'_, PyDict>,
    q: &[[f64; 4]],
    qd: &[[f64; 4]],
    tau: &[[f64; 3]],
    pedal_forces: &[[f64; 2]],
    f_saddle: &[f64],
    cp: &[f64],
) -> PyResult<()> {
    let py = d.py();
    d.set_item("q", rows(py, q)?)?;
    d.set_item("qd", rows(py, qd)?)?;
    d.set_item("tau", rows(py, tau)?)?;
    d.set_item("pedal_forces", rows(py, pedal_forces)?)?;
    d.set_item("f_saddle", PyArray1::from_slice(py, f_saddle))?;
    d.set_item("cp", PyArray1::from_slice(py, cp))?;
    Ok(())
}

pub fn orbit_dict<'py>(py: Python<'py>, o: &Orbit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("omega", o.omega)?;
    d.set_item("period", o.period)?;
    d.set_item("n", o.n)?;
    d.set_item("substeps", o.substeps)?;
    d.set_item("dt_control", o.dt_control)?;
    set_samples(&d, &o.q, &o.qd, &o.tau, &o.pedal_forces, &o.f_saddle, &o.cp)?;
    d.set_item("max_defect", o.max_defect)?;
    d.set_item("feasible", o.feasible)?;
    d.set_item("margins_met", o.margins_met)?;
    d.set_item("iterations", o.iterations)?;
    Ok(d)
}

fn transient_dict<'py>(py: Python<'py>, t: &Transient, reached: f64) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("reached", reached)?;
    d.set_item("dt_control", t.dt_control)?;
    d.set_item("substeps", t.substeps)?;
    set_samples(&d, &t.q, &t.qd, &t.tau, &t.pedal_forces, &t.f_saddle, &t.cp)?;
    d.set_item("end", PyArray1::from_slice(py, &t.end))?;
    d.set_item("end_step", t.end_step)?;
    d.set_item("max_defect", t.max_defect)?;
    d.set_item("max_violation", t.max_violation)?;
    d.set_item("end_miss", t.end_miss)?;
    d.set_item("least_margin", t.least_margin)?;
    d.set_item("feasible", t.feasible)?;
    d.set_item("iterations", t.iterations)?;
    Ok(d)
}

#[allow(clippy::too_many_arguments)]
fn options(
    n: usize,
    substeps: usize,
    pedal_min: f64,
    saddle_min: f64,
    cp_max: f64,
    reach_max: f64,
    cp_weight: f64,
    max_iterations: usize,
) -> PyResult<OrbitOptions> {
    Ok(OrbitOptions {
        n: count(n, "n", 0, 2000)?,
        substeps: count(substeps, "substeps", 1, 100)?,
        pedal_min,
        saddle_min,
        cp_max,
        reach_max,
        cp_weight,
        max_iterations: count(max_iterations, "max_iterations", 1, 10_000)?,
    })
}

/// The transient of `steps` control steps from (q0, qd0) onto the orbit at ω (the environment's:
/// `control.orbit`'s defaults), with the transient's own margins: by default the physics' (a foot
/// pushes, the rider stays seated, cp on the saddle) rather than the orbit's, whose margins a
/// start off the orbit may not meet at its first instant.
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (omega, q0, qd0, steps, model=None, *, pedal_min=0.0, saddle_min=1.0,
                    cp_max=0.1, reach_max=0.97, cp_weight=1.0, max_iterations=150))]
fn transient<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = real::omega)] omega: f64,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg::steps)] steps: usize,
    model: Option<&Bound<'py, PyModel>>,
    #[pyo3(from_py_with = real::pedal_min)] pedal_min: f64,
    #[pyo3(from_py_with = real::saddle_min)] saddle_min: f64,
    #[pyo3(from_py_with = real::cp_max)] cp_max: f64,
    #[pyo3(from_py_with = real::reach_max)] reach_max: f64,
    #[pyo3(from_py_with = real::cp_weight)] cp_weight: f64,
    #[pyo3(from_py_with = arg::max_iterations)] max_iterations: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let omega = scalar(omega, "omega")?;
    let q0 = vector::<4>(q0, "q0")?;
    let qd0 = vector::<4>(qd0, "qd0")?;
    let start: [f64; 8] = std::array::from_fn(|i| if i < 4 { q0[i] } else { qd0[i - 4] });
    // The discretization is the orbit's (transient() takes its n and substeps from it).
    let d = OrbitOptions::default();
    let margins = options(
        d.n,
        d.substeps,
        pedal_min,
        saddle_min,
        cp_max,
        reach_max,
        cp_weight,
        max_iterations,
    )?;
    let model = model_of(model)?;
    let (t, reached) = native(py, || {
        check_steps(steps)?; // before the orbit's solve, which takes seconds
        let orbit = solve_orbit(&model, omega, &OrbitOptions::default())?;
        solve_transient(&model, &orbit, start, steps, &margins)
    })?;
    transient_dict(py, &t, reached)
}

/// The periodic orbit at wheel speed ω [rad/s] (cached per parameters, options and ω).
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (omega, model=None, *, n=0, substeps=5, pedal_min=5.0, saddle_min=150.0,
                    cp_max=0.05, reach_max=0.97, cp_weight=1.0, max_iterations=150))]
fn orbit<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = real::omega)] omega: f64,
    model: Option<&Bound<'py, PyModel>>,
    #[pyo3(from_py_with = arg::n)] n: usize,
    #[pyo3(from_py_with = arg::substeps)] substeps: usize,
    #[pyo3(from_py_with = real::pedal_min)] pedal_min: f64,
    #[pyo3(from_py_with = real::saddle_min)] saddle_min: f64,
    #[pyo3(from_py_with = real::cp_max)] cp_max: f64,
    #[pyo3(from_py_with = real::reach_max)] reach_max: f64,
    #[pyo3(from_py_with = real::cp_weight)] cp_weight: f64,
    #[pyo3(from_py_with = arg::max_iterations)] max_iterations: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let omega = scalar(omega, "omega")?;
    let options = options(
        n,
        substeps,
        pedal_min,
        saddle_min,
        cp_max,
        reach_max,
        cp_weight,
        max_iterations,
    )?;
    let model = model_of(model)?;
    let o = native(py, || solve_orbit(&model, omega, &options))?;
    orbit_dict(py, &o)
}

controller_class! {
    /// The periodic LQR around the orbit at reference speed ω (spec §8.3), with the trim LQR's
    /// push-only allocation every control step. `act(q, qd, t)` returns (τb, τtL, τtR) in N·m at
    /// time t since `reset(q0)`; `predict(obs)` is this controller on observations of its own ω.
    PyOrbitLqr("OrbitLQR"): OrbitLqr, new = OrbitLqr::new;

    /// The orbit it tracks (the dict of `control.orbit`).
    fn orbit<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        orbit_dict(py, &self.inner.gains().orbit)
    }

    /// The periodic gains K, shape (n, 3, 8), one per orbit step: u = τ̄ − K (x − x̄).
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        baseline::gains(py, &self.inner.gains().k)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(orbit, m)?)?;
    m.add_function(wrap_pyfunction!(transient, m)?)?;
    m.add_class::<PyOrbitLqr>()?;
    Ok(())
}
