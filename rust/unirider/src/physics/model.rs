//! The rider model: parameters plus everything evaluated from a state, behind one type.

use crate::error::{check_finite, Error, Result};
use crate::physics::dynamics::HEIGHTS;
use crate::physics::dynamics::{accelerations, accelerations_pushed, Dynamics, NU};
use crate::physics::integrate::{rk4_step, Accelerations, State};
use crate::physics::kinematics::V2;
use crate::physics::kinematics::{frame, idx, mass_diag, Frame, NQ, NX};
use crate::physics::params::Params;
use crate::physics::pedals::{pedal_forces, pin_forces, PedalAffine};
use crate::physics::saddle::Saddle;

/// Largest |angle| accepted (rad): beyond it f64 no longer resolves the crank angle to a
/// micro-radian (θw grows by 2π a wheel turn: 10⁹ rad are 1.6·10⁸ turns).
pub const MAX_ANGLE: f64 = 1e9;

fn check_angles(q: &[f64; NQ]) -> Result<()> {
    match q.iter().position(|v| v.abs() > MAX_ANGLE) {
        None => Ok(()),
        Some(i) => Err(Error::Input(format!(
            "q[{i}] = {} rad is beyond ±{MAX_ANGLE:e} rad, where angles lose their precision",
            q[i]
        ))),
    }
}

/// Everything the environment reads at one instant, from one kinematics evaluation.
#[derive(Clone, Copy, Debug)]
pub struct Evaluation {
    pub qdd: [f64; NQ],
    pub saddle: Saddle,
    pub pedal_forces: [f64; 2],
}

/// A validated parameter set with its precomputed mass matrix.
#[derive(Clone, Debug)]
pub struct Model {
    pub params: Params,
    mass: [f64; NX],
}

impl Model {
    pub fn new(params: Params) -> Result<Model> {
        params.validate()?;
        let mass = mass_diag(&params);
        Ok(Model { params, mass })
    }

    /// The diagonal of M (eq. 8).
    pub fn mass(&self) -> &[f64; NX] {
        &self.mass
    }

    fn check(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> Result<()> {
        check_finite("q", q)?;
        check_finite("qd", qd)?;
        check_angles(q)
    }

    pub fn frame(&self, q: [f64; NQ]) -> Result<Frame<f64>> {
        check_finite("q", &q)?;
        check_angles(&q)?;
        frame(&self.params, q)
    }

    pub fn dynamics(&self, q: [f64; NQ], qd: [f64; NQ]) -> Result<Dynamics<f64>> {
        self.check(&q, &qd)?;
        let dy = Dynamics::new(&self.params, &self.mass, q, qd)?;
        // Finite inputs inside the legs' reach give a finite, positive definite Mq; check anyway
        // at the boundary of reach, where D grows without bound.
        if !dy.mq.iter().flatten().chain(&dy.bias).all(|v| v.is_finite()) {
            return Err(Error::State(format!(
                "Mq or the generalized forces are not finite at q = {q:?}, qd = {qd:?}"
            )));
        }
        Ok(dy)
    }

    /// [`Model::dynamics`] under a horizontal push F (N, +x forward) on the upper body's centre
    /// of mass ([`Dynamics::push`]); F = 0 is the unpushed evaluation, bit for bit.
    pub fn dynamics_pushed(&self, q: [f64; NQ], qd: [f64; NQ], push: f64) -> Result<Dynamics<f64>> {
        let mut dy = self.dynamics(q, qd)?;
        if push != 0.0 {
            check_finite("push", &[push])?;
            dy.push(push);
        }
        Ok(dy)
    }

    /// The model under a constant horizontal push F (N) on the upper body's centre of mass, for
    /// RK4 (every stage sees the push through its own Jacobian); F = 0 is the model itself.
    pub fn pushed(&self, push: f64) -> Pushed<'_> {
        Pushed { model: self, push }
    }

    /// q̈ for torques (τb, τtL, τtR) applied as given (eq. 27).
    pub fn accelerations(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<[f64; NQ]> {
        check_finite("tau", &tau)?;
        self.check(&q, &qd)?;
        let qdd = accelerations(&self.params, &self.mass, q, qd, &tau)?;
        check_finite("q̈", &qdd).map_err(|e| Error::State(e.to_string()))?;
        Ok(qdd)
    }

    /// q̈, saddle quantities and pedal forces at one state.
    pub fn evaluate(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<Evaluation> {
        check_finite("tau", &tau)?;
        let dy = self.dynamics(q, qd)?;
        let e = self.evaluate_with(&dy, &tau);
        // The MBP may be NaN by definition (F ≤ 0); nothing else may.
        let s = &e.saddle;
        let forces = [
            s.cp,
            s.tau_s,
            s.f_paper,
            s.f_saddle,
            s.f_saddle_t,
            e.pedal_forces[0],
            e.pedal_forces[1],
        ];
        check_finite("q̈", &e.qdd)
            .and_then(|_| check_finite("saddle and pedal forces", &forces))
            .map_err(|err| Error::State(format!("{err} at q = {q:?}, qd = {qd:?}")))?;
        Ok(e)
    }

    pub fn evaluate_with(&self, dy: &Dynamics<f64>, tau: &[f64; NU]) -> Evaluation {
        let qdd = dy.qdd(tau);
        Evaluation {
            qdd,
            saddle: Saddle::new(dy, &self.params, &self.mass, &qdd, tau),
            pedal_forces: pedal_forces(dy, &self.params, &qdd, tau),
        }
    }

    /// The crank pins' forces on the pedal+foot bodies (world frame).
    pub fn pin_forces(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<[V2<f64>; 2]> {
        let dy = self.dynamics(q, qd)?;
        let qdd = dy.qdd(&tau);
        Ok(pin_forces(&dy, &self.params, &qdd, &tau))
    }

    /// `P = P0 + Gτ` at a state (spec §6).
    pub fn pedal_affine(&self, q: [f64; NQ], qd: [f64; NQ]) -> Result<PedalAffine> {
        let a = PedalAffine::new(&self.dynamics(q, qd)?, &self.params);
        check_finite("P0", &a.p0)
            .and_then(|_| check_finite("G", a.g.as_flattened()))
            .map_err(|e| Error::State(format!("{e} at q = {q:?}, qd = {qd:?}")))?;
        Ok(a)
    }

    /// `Cᵀλ` on the 30 unconstrained coordinates (eq. 31).
    pub fn constraint_forces(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<[f64; NX]> {
        let dy = self.dynamics(q, qd)?;
        let qdd = dy.qdd(&tau);
        Ok(dy.constraint_forces(&self.params, &self.mass, &qd, &qdd, &tau))
    }

    /// Kinetic `T = ½ q̇ᵀ Mq q̇` and potential `V = Σ m g y` energy.
    pub fn energy(&self, q: [f64; NQ], qd: [f64; NQ]) -> Result<(f64, f64)> {
        let dy = self.dynamics(q, qd)?;
        let mut t = 0.0;
        for a in 0..NQ {
            for b in 0..NQ {
                t += 0.5 * qd[a] * dy.mq[a][b] * qd[b];
            }
        }
        let v = HEIGHTS
            .iter()
            .map(|&i| self.mass[i] * self.params.g * dy.kin.x[i])
            .sum();
        check_finite("energy (T, V)", &[t, v]).map_err(|e| Error::State(format!("{e} at q = {q:?}, qd = {qd:?}")))?;
        Ok((t, v))
    }

    /// One RK4 step at constant torques.
    pub fn step(&self, s: &State, tau: [f64; NU], dt: f64) -> Result<State> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::Input(format!("dt = {dt} must be a positive finite time step")));
        }
        check_finite("tau", &tau)?;
        self.check(&s.q, &s.qd)?;
        let next = rk4_step(self, s, &tau, dt)?;
        if !next.is_finite() {
            return Err(Error::State(format!("the step from {s:?} produced a non-finite state")));
        }
        Ok(next)
    }

    /// The crank angle θw of the left pedal, wrapped to [0, 2π).
    pub fn crank_angle(q: &[f64; NQ]) -> f64 {
        q[idx::TH_W].rem_euclid(std::f64::consts::TAU)
    }
}

/// A model under a constant horizontal push on the upper body's centre of mass ([`Model::pushed`]).
#[derive(Clone, Copy, Debug)]
pub struct Pushed<'a> {
    pub model: &'a Model,
    /// N, along +x (forward).
    pub push: f64,
}

impl Accelerations for Pushed<'_> {
    fn qdd(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<[f64; NQ]> {
        if self.push == 0.0 {
            return self.model.accelerations(q, qd, tau);
        }
        let m = self.model;
        check_finite("tau", &tau)?;
        check_finite("push", &[self.push])?;
        m.check(&q, &qd)?;
        let qdd = accelerations_pushed(&m.params, &m.mass, q, qd, &tau, Some(self.push))?;
        check_finite("q̈", &qdd).map_err(|e| Error::State(e.to_string()))?;
        Ok(qdd)
    }
}

/// RK4 integrates the model's q̈ ([`Model::accelerations`]).
impl Accelerations for Model {
    fn qdd(&self, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<[f64; NQ]> {
        self.accelerations(q, qd, tau)
    }
}
