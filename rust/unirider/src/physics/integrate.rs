//! Fixed-step classical Runge–Kutta (RK4) for the state (q, q̇) at constant torques.
//!
//! RK4 rather than a symplectic scheme: the model is dissipative (friction, actuators) and
//! its mass matrix depends on q, so explicit symplectic splittings do not apply; RK4's
//! energy error falls as dt⁴ (the measured table: docs/model.md, "Integrator accuracy"), and
//! 1 ms keeps it far below the energy the actuators exchange.

use crate::error::Result;
use crate::physics::kinematics::NQ;

/// What RK4 integrates: q̈ at a state under constant torques (τb, τtL, τtR). The rider model
/// implements it (`model.rs`); the integrator needs nothing else of it, so data flows one way.
pub trait Accelerations {
    fn qdd(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; 3]) -> Result<[f64; NQ]>;
}

/// One rider's mechanical state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
}

impl State {
    pub fn new(q: [f64; NQ], qd: [f64; NQ]) -> Self {
        State { q, qd }
    }

    fn advanced(&self, rate: &State, h: f64) -> State {
        State {
            q: std::array::from_fn(|i| self.q[i] + h * rate.q[i]),
            qd: std::array::from_fn(|i| self.qd[i] + h * rate.qd[i]),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(&self.qd).all(|v| v.is_finite())
    }
}

/// The time derivative (q̇, q̈) of a state under constant torques.
pub fn rate<M: Accelerations + ?Sized>(model: &M, s: &State, tau: &[f64; 3]) -> Result<State> {
    Ok(State {
        q: s.qd,
        qd: model.qdd(s.q, s.qd, *tau)?,
    })
}

/// One RK4 step of length dt. Fails (and leaves nothing changed) if any stage leaves the
/// model's reach.
pub fn rk4_step<M: Accelerations + ?Sized>(model: &M, s: &State, tau: &[f64; 3], dt: f64) -> Result<State> {
    let qdd = model.qdd(s.q, s.qd, *tau)?;
    rk4_step_from(model, s, qdd, tau, dt)
}

/// One RK4 step whose first stage is q̈ already evaluated at `s` (the environment computes it
/// for the pedal rule, so it is not evaluated twice).
pub fn rk4_step_from<M: Accelerations + ?Sized>(
    model: &M,
    s: &State,
    qdd: [f64; NQ],
    tau: &[f64; 3],
    dt: f64,
) -> Result<State> {
    let k1 = State { q: s.qd, qd: qdd };
    let k2 = rate(model, &s.advanced(&k1, dt / 2.0), tau)?;
    let k3 = rate(model, &s.advanced(&k2, dt / 2.0), tau)?;
    let k4 = rate(model, &s.advanced(&k3, dt), tau)?;
    let weighted = |a: f64, b: f64, c: f64, d: f64| dt / 6.0 * (a + 2.0 * b + 2.0 * c + d);
    Ok(State {
        q: std::array::from_fn(|i| s.q[i] + weighted(k1.q[i], k2.q[i], k3.q[i], k4.q[i])),
        qd: std::array::from_fn(|i| s.qd[i] + weighted(k1.qd[i], k2.qd[i], k3.qd[i], k4.qd[i])),
    })
}
