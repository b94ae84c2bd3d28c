//! Bindings of the controllers (spec §8): trims, the two LQR baselines as controllers for
//! `Model.simulate` and as SB3-style policies on the environment's observation, and the
//! linear-algebra pieces behind them (linearization, ZOH, Riccati solvers) for inspection.

use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use unirider::control::linearize::{linearize, zoh, InputMatrix, StateMatrix};
use unirider::control::muscle_lqr::MuscleLqr;
use unirider::control::riccati::DMatrix;
use unirider::control::split_lqr::SplitLqr;
use unirider::control::trim::{solve_trim, Trim, TrimTable};
use unirider::control::trim_lqr::TrimLqr;
use unirider::control::{riccati, torques_from_observations, Controller, ControllerKind};

use crate::baseline;
use crate::baseline::controller_class;
use crate::convert::{arg, float_array, real, scalar, value_error, vector};
use crate::guard::{guarded, native};
use crate::params::{model_of, PyModel};
use crate::predict::predict_with;

/// CONTRACT: a fresh copy of the native controller wrapped by `obj` (for `Model.simulate`).
pub fn controller_from(obj: &Bound<'_, PyAny>) -> PyResult<Box<dyn Controller>> {
    unwrap_controller(obj, 0)
}

/// Wrappers are unwrapped through `_native` a few levels deep at most: a wrapper whose
/// `_native` makes a new wrapper every time would otherwise recurse until the stack overflows.
const MAX_WRAPPERS: usize = 4;

fn unwrap_controller(obj: &Bound<'_, PyAny>, depth: usize) -> PyResult<Box<dyn Controller>> {
    if let Ok(c) = obj.cast::<PyTrimLqr>() {
        return Ok(Box::new(c.borrow().inner.clone()));
    }
    if let Ok(c) = obj.cast::<PySplitLqr>() {
        return Ok(Box::new(c.borrow().inner.clone()));
    }
    if let Ok(c) = obj.cast::<PyMuscleLqr>() {
        return Ok(Box::new(c.borrow().inner.clone()));
    }
    if let Ok(c) = obj.cast::<crate::orbit::PyOrbitLqr>() {
        return Ok(Box::new(c.borrow().inner.clone()));
    }
    if let Some(c) = crate::mpc::controller_of(obj) {
        return Ok(c);
    }
    // The friendly wrappers of `unirider.control` keep the native object in `_native`.
    if let Ok(native) = obj.getattr("_native") {
        if !native.is(obj) && depth < MAX_WRAPPERS {
            return unwrap_controller(&native, depth + 1);
        }
    }
    Err(PyValueError::new_err(format!(
        "{} is not a unirider controller (use unirider.control.TrimLQR, SplitLQR, OrbitLQR, MuscleLQR or MPC)",
        obj.get_type().name()?
    )))
}

fn trim_dict<'py>(py: Python<'py>, omega: f64, t: &Trim) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("omega", omega)?;
    d.set_item("theta_w", t.q[0])?;
    d.set_item("q", PyArray1::from_slice(py, &t.q))?;
    d.set_item("qd", PyArray1::from_slice(py, &t.qd))?;
    d.set_item("tau", PyArray1::from_slice(py, &t.tau))?;
    d.set_item("qdd", PyArray1::from_slice(py, &t.qdd))?;
    d.set_item("pedal_forces", PyArray1::from_slice(py, &t.pedal_forces))?;
    d.set_item("f_saddle", t.f_saddle)?;
    d.set_item("exact", t.exact)?;
    Ok(d)
}

/// The push-only trim at wheel speed ω [rad/s] and crank angle θw [rad] (spec §8.2 step 1).
#[pyfunction]
#[pyo3(signature = (omega, theta_w, model=None))]
fn trim<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = real::omega)] omega: f64,
    #[pyo3(from_py_with = real::theta_w)] theta_w: f64,
    model: Option<&Bound<'py, PyModel>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (omega, theta_w) = (scalar(omega, "omega")?, scalar(theta_w, "theta_w")?);
    let model = model_of(model)?;
    let t = native(py, || solve_trim(&model, omega, theta_w))?;
    trim_dict(py, omega, &t)
}

/// Trims at n equally spaced crank angles 2πi/n (cached per parameters, ω and n).
#[pyfunction]
#[pyo3(signature = (omega, n=72, model=None))]
fn trim_table<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = real::omega)] omega: f64,
    #[pyo3(from_py_with = arg::n)] n: usize,
    model: Option<&Bound<'py, PyModel>>,
) -> PyResult<Bound<'py, PyList>> {
    let omega = scalar(omega, "omega")?;
    if !(4..=10_000).contains(&n) {
        return Err(PyValueError::new_err(format!(
            "n must be 4 to 10000 crank angles, got {n}"
        )));
    }
    let model = model_of(model)?;
    let table = native(py, || TrimTable::shared(&model, omega, n))?;
    let list = PyList::empty(py);
    for t in &table.trims {
        list.append(trim_dict(py, omega, t)?)?;
    }
    Ok(list)
}

controller_class! {
    /// The trim-scheduled LQR with push-only allocation (spec §8.2) at reference speed ω.
    ///
    /// `act(q, qd, t)` returns the push-only torques (τb, τtL, τtR) in N·m at time t since
    /// `reset(q0)` (θw0 = q0[0] starts the wheel-angle reference θw0 + ω t). `predict(obs)` is
    /// this controller (its gains at ω) on the environment's observation: rows of another
    /// reference speed are refused (`TrimLQRPolicy` follows each row's own ω_ref).
    PyTrimLqr("TrimLQR"): TrimLqr, new = TrimLqr::new;

    /// One step with diagnostics: the command before allocation and the allocation's result.
    fn step<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (q, qd, t) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, scalar(t, "t")?);
        let wheel_error = q[0] - (self.inner.theta_w0() + self.inner.omega() * t);
        let s = guarded(|| Ok(self.inner.step(&self.model, &q, &qd, wheel_error)))?;
        let d = PyDict::new(py);
        d.set_item("command", PyArray1::from_slice(py, &s.command))?;
        d.set_item("tau", PyArray1::from_slice(py, &s.allocation.tau))?;
        d.set_item("feasible", s.allocation.feasible)?;
        d.set_item("violation", s.allocation.violation)?;
        Ok(d)
    }

    /// The gain table K, shape (n, 3, 8): u = τ* − K (x − x_ref), x = [q, q̇].
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        baseline::gains(py, &self.inner.gains().k)
    }

    /// The crank angles θw of the table entries, shape (n,).
    fn angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let table = &self.inner.gains().table;
        let a: Vec<f64> = (0..table.trims.len()).map(|i| table.angle(i)).collect();
        PyArray1::from_vec(py, a)
    }
}

controller_class! {
    /// The paper's split LQR (spec §8.1) at reference speed ω: `act` returns (τb, τtL, τtR) in
    /// N·m by the leg rule (no pedal-force enforcement: that is the paper's controller).
    /// `predict(obs)` is this controller on observations of its own reference speed ω.
    PySplitLqr("SplitLQR"): SplitLqr, new = SplitLqr::new;

    /// The two gains and their linear models: `k_ws` (4,) on [θw − θw_ref, θs, θ̇w − ω, θ̇s],
    /// `k_b` (2,) on [θb, θ̇b], with `a_ws` (4, 4), `b_ws` (4,), `a_b` (2, 2), `b_b` (2,).
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.inner.gains();
        let d = PyDict::new(py);
        d.set_item("k_ws", PyArray1::from_slice(py, &g.k_ws))?;
        d.set_item("k_b", PyArray1::from_slice(py, &g.k_b))?;
        d.set_item("a_ws", PyArray2::from_vec2(py, &g.a_ws.map(|r| r.to_vec()))?)?;
        d.set_item("b_ws", PyArray1::from_slice(py, &g.b_ws))?;
        d.set_item("a_b", PyArray2::from_vec2(py, &g.a_b.map(|r| r.to_vec()))?)?;
        d.set_item("b_b", PyArray1::from_slice(py, &g.b_b))?;
        Ok(d)
    }
}

controller_class! {
    /// The trim LQR for a body with muscles (`actuator = "muscle"`, the default time constants
    /// 15 ms and 50 ms) at reference speed ω: the LQR on the state augmented with the muscles'
    /// net torque, the push-only allocation, and the excitation that makes the muscles produce
    /// it. `act(q, qd, t)` is refused (it needs the activations): `act_with_muscles(q, qd, t,
    /// activations)` takes the six activations in the observation's order (a⁺, a⁻ of τb, τtL,
    /// τtR). `predict(obs)` reads them from the observation's activation block.
    PyMuscleLqr("MuscleLQR"): MuscleLqr, new = MuscleLqr::new;

    /// The command (τb, τtL, τtR) in N·m (τmax times the excitation) at time t since `reset`,
    /// for the muscles' six activations, each in [0, 1].
    fn act_with_muscles<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        t: f64,
        activations: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, t) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, scalar(t, "t")?);
        let flat = vector::<6>(activations, "activations")?;
        if let Some(a) = flat.iter().find(|a| !(0.0..=1.0).contains(*a)) {
            return Err(PyValueError::new_err(format!(
                "activations must be in [0, 1] (a⁺, a⁻ of τb, τtL, τtR), got {a} in {flat:?}"
            )));
        }
        let pairs: [[f64; 2]; 3] = std::array::from_fn(|k| [flat[2 * k], flat[2 * k + 1]]);
        let (inner, model) = (&mut self.inner, &self.model);
        let tau = native(py, || inner.act_with_muscles(model, q, qd, t, &pairs))?;
        Ok(PyArray1::from_slice(py, &tau))
    }

    /// The gain table K, shape (n, 3, 11): τ_lin = τ* − K [x − x_ref, τ − τ*], x = [q, q̇],
    /// τ the muscles' net torque.
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let k = &self.inner.gains().k;
        let cols = unirider::control::muscle_lqr::NA;
        let flat: Vec<f64> = k
            .iter()
            .flat_map(|g| (0..3).flat_map(move |r| (0..cols).map(move |c| g[(r, c)])))
            .collect();
        PyArray1::from_vec(py, flat).reshape([k.len(), 3, cols])
    }
}

/// `predict` for a baseline by name (one of `CONTROLLERS`), reading ω_ref from each row.
#[pyfunction]
#[pyo3(signature = (kind, obs, model=None))]
fn baseline_actions<'py>(
    py: Python<'py>,
    kind: &str,
    obs: &Bound<'py, PyAny>,
    model: Option<&Bound<'py, PyModel>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = ControllerKind::from_name(kind).map_err(value_error)?;
    let model = model_of(model)?;
    predict_with(py, &model, obs, |rows, width| {
        torques_from_observations(kind, &model, rows, width)
    })
}

/// `(A (8, 8), B (8, 3))` of ẋ = f(x, τ), x = [q, q̇], at (q, q̇, τ), exact (forward-mode AD).
#[pyfunction(name = "linearize")]
#[pyo3(signature = (q, qd, tau, model=None))]
fn py_linearize<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    tau: &Bound<'py, PyAny>,
    model: Option<&Bound<'py, PyModel>>,
) -> PyResult<MatrixPair<'py>> {
    let (q, qd, tau) = (vector::<4>(q, "q")?, vector::<4>(qd, "qd")?, vector::<3>(tau, "tau")?);
    let model = model_of(model)?;
    let lin = native(py, || linearize(&model, q, qd, tau))?;
    let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| m(i, j)).collect()).collect()
    };
    let a = PyArray2::from_vec2(py, &rows(&|i, j| lin.a[(i, j)], 8, 8))?;
    let b = PyArray2::from_vec2(py, &rows(&|i, j| lin.b[(i, j)], 8, 3))?;
    Ok((a, b))
}

/// Two matrices returned together: (A, B), (X, K) or (Ad, Bd).
type MatrixPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A matrix argument as an nalgebra matrix, with its shape checked by the solver.
fn matrix(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<DMatrix<f64>> {
    let (values, shape) = float_array(obj, name)?;
    match shape.as_slice() {
        [r, c] => Ok(DMatrix::from_row_slice(*r, *c, &values)),
        [] => Ok(DMatrix::from_row_slice(1, 1, &values)),
        _ => Err(PyValueError::new_err(format!(
            "{name} must be a 2-D matrix, got shape {shape:?}"
        ))),
    }
}

fn to_numpy<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rows: Vec<Vec<f64>> = (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect();
    Ok(PyArray2::from_vec2(py, &rows)?)
}

type RiccatiSolver =
    fn(&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>) -> unirider::Result<(DMatrix<f64>, DMatrix<f64>)>;

fn riccati_call<'py>(
    py: Python<'py>,
    solver: RiccatiSolver,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
) -> PyResult<MatrixPair<'py>> {
    let (a, b, q, r) = (matrix(a, "A")?, matrix(b, "B")?, matrix(q, "Q")?, matrix(r, "R")?);
    let (x, k) = native(py, || solver(&a, &b, &q, &r))?;
    Ok((to_numpy(py, &x)?, to_numpy(py, &k)?))
}

/// `(X, K)`: the stabilizing DARE solution and the gain K = (R + BᵀXB)⁻¹BᵀXA.
#[pyfunction]
fn dare<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
) -> PyResult<MatrixPair<'py>> {
    riccati_call(py, riccati::dare, a, b, q, r)
}

/// `(X, K)`: the stabilizing CARE solution and the gain K = R⁻¹BᵀX.
#[pyfunction]
fn care<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
) -> PyResult<MatrixPair<'py>> {
    riccati_call(py, riccati::care, a, b, q, r)
}

/// `(Ad, Bd)`: zero-order-hold discretization of (A (8, 8), B (8, 3)) with period ts.
#[pyfunction(name = "zoh")]
fn py_zoh<'py>(py: Python<'py>, a: &Bound<'py, PyAny>, b: &Bound<'py, PyAny>, ts: f64) -> PyResult<MatrixPair<'py>> {
    let (a, b) = (matrix(a, "A")?, matrix(b, "B")?);
    if a.shape() != (8, 8) || b.shape() != (8, 3) {
        return Err(PyValueError::new_err(format!(
            "zoh takes A (8, 8) and B (8, 3), got {:?} and {:?}",
            a.shape(),
            b.shape()
        )));
    }
    let a = StateMatrix::from_iterator(a.iter().copied());
    let b = InputMatrix::from_iterator(b.iter().copied());
    let (ad, bd) = native(py, || zoh(&a, &b, ts))?;
    let ad = DMatrix::from_iterator(8, 8, ad.iter().copied());
    let bd = DMatrix::from_iterator(8, 3, bd.iter().copied());
    Ok((to_numpy(py, &ad)?, to_numpy(py, &bd)?))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CONTROLLERS", PyTuple::new(m.py(), ControllerKind::NAMES)?)?;
    let aliases = PyDict::new(m.py());
    for (alias, kind) in ControllerKind::ALIASES {
        aliases.set_item(alias, kind.name())?;
    }
    m.add("CONTROLLER_ALIASES", aliases)?;
    m.add_class::<PyTrimLqr>()?;
    m.add_class::<PySplitLqr>()?;
    m.add_class::<PyMuscleLqr>()?;
    m.add_function(wrap_pyfunction!(trim, m)?)?;
    m.add_function(wrap_pyfunction!(trim_table, m)?)?;
    m.add_function(wrap_pyfunction!(baseline_actions, m)?)?;
    m.add_function(wrap_pyfunction!(py_linearize, m)?)?;
    m.add_function(wrap_pyfunction!(py_zoh, m)?)?;
    m.add_function(wrap_pyfunction!(dare, m)?)?;
    m.add_function(wrap_pyfunction!(care, m)?)?;
    Ok(())
}
