//! Fixed-step classical Runge–Kutta (RK4) for the state (q, q̇) at constant torques.
//!
//! RK4 rather than a symplectic scheme: the model is dissipative (friction, actuators) and
//! its mass matrix depends on q, so explicit symplectic splittings do not apply; RK4's
//! energy error falls as dt⁴ (measured table in the README), 1 ms keeps it far below the
//! energy the actuators exchange.

use crate::error::Result;
use crate::kinematics::NQ;
use crate::model::Model;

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
pub fn rate(model: &Model, s: &State, tau: &[f64; 3]) -> Result<State> {
    Ok(State {
        q: s.qd,
        qd: model.accelerations(s.q, s.qd, *tau)?,
    })
}

/// One RK4 step of length dt. Fails (and leaves nothing changed) if any stage leaves the
/// model's reach.
pub fn rk4_step(model: &Model, s: &State, tau: &[f64; 3], dt: f64) -> Result<State> {
    let k1 = rate(model, s, tau)?;
    let k2 = rate(model, &s.advanced(&k1, dt / 2.0), tau)?;
    let k3 = rate(model, &s.advanced(&k2, dt / 2.0), tau)?;
    let k4 = rate(model, &s.advanced(&k3, dt), tau)?;
    Ok(State {
        q: std::array::from_fn(|i| s.q[i] + dt / 6.0 * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i])),
        qd: std::array::from_fn(|i| s.qd[i] + dt / 6.0 * (k1.qd[i] + 2.0 * k2.qd[i] + 2.0 * k3.qd[i] + k4.qd[i])),
    })
}
