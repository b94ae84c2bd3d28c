//! The feedback a planner's residual plans sit on ([`super::mpc`]): a controller whose torque can
//! be asked for at any state of a rollout without stepping it, and the posture a plan's cost
//! measures deviations from. A new nominal is one `impl Nominal` and one name in [`MpcNominal`].

use super::orbit::OrbitOptions;
use super::orbit_lqr::{OrbitLqr, OrbitTuning};
use super::trim_lqr::{AllocationTerms, TrimLqr};
use super::Controller;
use crate::error::Result;
use crate::physics::dynamics::NU;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;

crate::named_enum! {
    /// The feedback the planner's residual plans sit on. Serialised as its name.
    pub enum MpcNominal ("mpc_nominal") {
        /// The trim LQR (`trim_lqr.rs`): still postures, rides up to about 6 rad/s.
        TrimLqr = "trim_lqr",
        /// The orbit LQR (`orbit_lqr.rs`): the periodic orbit of the speed, human cadences.
        OrbitLqr = "orbit_lqr",
    }
}

impl MpcNominal {
    /// A fresh nominal of this kind for reference speed ω (gains from the shared cache), the
    /// orbit LQR with firmness `orbit`.
    pub fn build(self, model: &Model, omega: f64, orbit: OrbitTuning) -> Result<Box<dyn Nominal>> {
        Ok(match self {
            MpcNominal::TrimLqr => Box::new(TrimLqr::new(model, omega)?),
            MpcNominal::OrbitLqr => Box::new(OrbitLqr::tuned(model, omega, &OrbitOptions::default(), orbit)?),
        })
    }
}

/// A feedback a planner can roll out: the torque at any state for a wheel-angle error, without
/// stepping the controller, and the posture it holds at each crank angle.
pub trait Nominal: Controller {
    /// The command at (q, q̇) for the wheel-angle error θw − (θw0 + ω t), push-only.
    fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU];
    /// [`Nominal::torque`] with what its allocation reads of the dynamics at (q, q̇) evaluated
    /// already (the planner's lanes evaluate them at a step's end).
    fn torque_with(
        &self,
        model: &Model,
        terms: &AllocationTerms,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
    ) -> [f64; NU];
    /// The posture it tracks at crank angle θw: the trim's, or the orbit's.
    fn posture(&self, theta_w: f64) -> [f64; NQ];
    /// A copy in its current state (a planner is cloned for every episode).
    fn boxed_nominal(&self) -> Box<dyn Nominal>;
}

impl Clone for Box<dyn Nominal> {
    fn clone(&self) -> Self {
        self.boxed_nominal()
    }
}

impl std::fmt::Debug for dyn Nominal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Nominal(omega = {})", self.omega())
    }
}

impl Nominal for TrimLqr {
    fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        TrimLqr::torque(self, model, q, qd, wheel_error)
    }

    fn torque_with(
        &self,
        model: &Model,
        terms: &AllocationTerms,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
    ) -> [f64; NU] {
        TrimLqr::torque_with(self, model, terms, q, qd, wheel_error)
    }

    fn posture(&self, theta_w: f64) -> [f64; NQ] {
        self.gains().table.posture_at(theta_w)
    }

    fn boxed_nominal(&self) -> Box<dyn Nominal> {
        Box::new(self.clone())
    }
}

impl Nominal for OrbitLqr {
    fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        OrbitLqr::torque(self, model, q, qd, wheel_error)
    }

    fn torque_with(
        &self,
        model: &Model,
        terms: &AllocationTerms,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
    ) -> [f64; NU] {
        OrbitLqr::torque_with(self, model, terms, q, qd, wheel_error)
    }

    fn posture(&self, theta_w: f64) -> [f64; NQ] {
        self.gains().orbit.posture_at(theta_w)
    }

    fn boxed_nominal(&self) -> Box<dyn Nominal> {
        Box::new(self.clone())
    }
}
