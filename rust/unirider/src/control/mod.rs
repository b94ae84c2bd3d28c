//! Controllers (spec §8): trims, linearization, Riccati solvers, the paper's split LQR and
//! the trim-scheduled LQR with push-only torque allocation.
//!
//! CONTRACT (owned by the control work; the environment codes against these signatures).
//!
//! This file holds the [`Controller`] trait only: the controllers and everything built on them
//! ([`kind`], [`policy`]) are children, so that a child's `super::Controller` is no cycle.

pub(crate) mod cache;
pub mod foresight;
pub mod kind;
pub mod linearize;
pub mod mpc;
pub mod muscle_lqr;
pub mod nominal;
pub mod orbit;
pub mod orbit_lqr;
pub mod policy;
pub mod riccati;
pub mod split_lqr;
pub mod trim;
pub mod trim_lqr;

pub use foresight::Foresight;
pub use kind::ControllerKind;
pub use policy::{actions_from_torques, torques_at_own_reference, torques_from_observations};

use crate::error::Result;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;

/// A feedback controller stepped inside the batch: no Python per step.
pub trait Controller: Send + Sync {
    /// Starts an episode at q0 (θw0 sets the wheel-angle reference).
    fn reset(&mut self, q0: [f64; NQ]);
    /// Torques (τb, τtL, τtR) in N·m at time t since reset (already push-only for TrimLqr).
    /// Fails only when interrupted (a planner polls between its rollout steps), and then
    /// leaves the controller as it was, or when it needs muscles the body has not
    /// ([`muscle_lqr`]: use [`Controller::act_with_muscles`]).
    fn act(&mut self, model: &Model, q: [f64; NQ], qd: [f64; NQ], t: f64) -> Result<[f64; 3]>;
    /// [`Controller::act`] on a body with muscles (`actuator = "muscle"`), whose activations
    /// (a⁺, a⁻ per joint, in the order τb, τtL, τtR) are observed: a controller that models
    /// them reads them ([`muscle_lqr`]); the others act as on a body without.
    fn act_with_muscles(
        &mut self,
        model: &Model,
        q: [f64; NQ],
        qd: [f64; NQ],
        t: f64,
        activations: &[[f64; 2]; 3],
    ) -> Result<[f64; 3]> {
        let _ = activations;
        self.act(model, q, qd, t)
    }
    /// A copy in its current state: the batch keeps one controller per body and speed, never
    /// reset, and starts each episode with a copy of it (no rebuild, no cache lookup).
    fn boxed_clone(&self) -> Box<dyn Controller>;
    /// The reference speed ω it was built for (rad/s of the wheel).
    fn omega(&self) -> f64;
    /// The wheel-angle reference's start: the reference is θw0 + ω t (θw0 = q0\[0\] at reset).
    fn theta_w0(&self) -> f64;
    /// Control steps its own look-ahead has simulated since it was made (a planner's rollouts,
    /// summed over threads; 0 for a feedback law). Per controller: a copy starts from the count
    /// of what it was copied from.
    fn rollout_steps(&self) -> u64 {
        0
    }
    /// Where it is to be told the episode's next control steps before each [`Controller::act`]
    /// (the clairvoyant planner's foresight, sized to what it looks ahead), or None: told
    /// nothing, and then the environment computes nothing (the default).
    fn foresight(&mut self) -> Option<&mut Foresight> {
        None
    }
}
