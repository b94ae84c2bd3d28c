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
        /// One nominal for every speed: the trim LQR below [`BY_SPEED_ORBITS_FROM`] (standing
        /// still, backwards, and the slow cadences its still postures ride), the orbit LQR from
        /// there on, so a task whose speeds reach 0 (`balance`, `track`) is planned around orbits
        /// where they ride.
        BySpeed = "by_speed",
    }
}

/// The wheel speed [rad/s] from which `by_speed` plans around the orbit LQR. Below it the
/// trim LQR alone rides every `ride` validation episode on held-out bodies (14 of 14, where the
/// orbit LQR rides 13: docs/results.md, "One planner for every speed"), and the slow orbits are
/// the dear ones: an orbit at 1.3 rad/s has 472 steps and takes 19 SQP iterations (9 s), one at
/// 3 rad/s 210 steps and 4 iterations (1 s).
pub const BY_SPEED_ORBITS_FROM: f64 = 2.5;

impl MpcNominal {
    /// A fresh nominal of this kind for reference speed ω (gains from the shared cache), the
    /// orbit LQR with firmness `orbit`. `by_speed` picks by ω: the orbit LQR's errors above the
    /// slowest orbit are its own.
    pub fn build(self, model: &Model, omega: f64, orbit: OrbitTuning) -> Result<Box<dyn Nominal>> {
        Ok(match self {
            MpcNominal::TrimLqr => Box::new(TrimLqr::new(model, omega)?),
            MpcNominal::OrbitLqr => Box::new(OrbitLqr::tuned(model, omega, &OrbitOptions::default(), orbit)?),
            MpcNominal::BySpeed if !self.needs_orbit(omega) => MpcNominal::TrimLqr.build(model, omega, orbit)?,
            MpcNominal::BySpeed => MpcNominal::OrbitLqr.build(model, omega, orbit)?,
        })
    }

    /// Whether this nominal at ω is the orbit LQR, which needs the orbit of ω.
    pub fn needs_orbit(self, omega: f64) -> bool {
        match self {
            MpcNominal::TrimLqr => false,
            MpcNominal::OrbitLqr => true,
            MpcNominal::BySpeed => omega >= BY_SPEED_ORBITS_FROM,
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    /// `by_speed` is the trim LQR below `BY_SPEED_ORBITS_FROM` and the orbit LQR from there on:
    /// the same postures and commands, so nothing it plans around is n/a at any task's speed.
    #[test]
    fn by_speed_is_the_trim_lqr_at_rest_and_the_orbit_lqr_where_orbits_are() {
        let model = Model::new(Params::default()).unwrap();
        let (q, qd) = ([0.0, -0.05, 0.02, 0.01], [2.0, 0.0, 0.0, 0.0]);
        for (omega, like) in [
            (0.0, MpcNominal::TrimLqr),
            (-2.0, MpcNominal::TrimLqr),
            (2.0, MpcNominal::TrimLqr),
            (BY_SPEED_ORBITS_FROM, MpcNominal::OrbitLqr),
            (15.0, MpcNominal::OrbitLqr),
        ] {
            let mine = MpcNominal::BySpeed.build(&model, omega, OrbitTuning::DEFAULT).unwrap();
            let theirs = like.build(&model, omega, OrbitTuning::DEFAULT).unwrap();
            for theta_w in [0.0, 1.0, 4.0] {
                assert_eq!(mine.posture(theta_w), theirs.posture(theta_w), "ω = {omega}");
            }
            assert_eq!(
                mine.torque(&model, &q, &qd, 0.1),
                theirs.torque(&model, &q, &qd, 0.1),
                "ω = {omega}"
            );
        }
        // Above the orbits the orbit LQR refuses the speed, and the orbit LQR alone refuses rest.
        assert!(MpcNominal::BySpeed.build(&model, 150.0, OrbitTuning::DEFAULT).is_err());
        assert!(MpcNominal::OrbitLqr.build(&model, 0.0, OrbitTuning::DEFAULT).is_err());
    }
}
