//! When an episode ends: the rule the environment applies after every control step and the
//! planner applies inside its rollouts, written once so that both judge a fall alike.

use crate::physics::dynamics::Dynamics;
use crate::physics::integrate::State;
use crate::physics::jet::Real;
use crate::physics::kinematics::idx;
use crate::physics::model::Model;
use crate::physics::params::Params;
use crate::physics::saddle::Saddle;

/// Why an episode ended (the `termination` info entry).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(u8)]
pub enum Termination {
    #[default]
    None = 0,
    /// |θs| past `theta_s_limit`.
    SaddleAngle = 1,
    /// |θb| past `theta_b_limit`.
    BodyAngle = 2,
    /// |cp| > saddle_half_length: slid off the saddle.
    SlidOff = 3,
    /// f_saddle ≤ 0: lifted off the saddle.
    LiftedOff = 4,
    /// A leg at `reach_limit` of its length.
    LegReach = 5,
    /// The state left the model's reach or became non-finite (the last valid state is kept).
    ModelFailure = 6,
}

/// The names of the termination codes, by code.
pub const TERMINATION_NAMES: [&str; 7] = [
    "none",
    "saddle_angle",
    "body_angle",
    "slid_off",
    "lifted_off",
    "leg_reach",
    "model_failure",
];

/// The episode's limits (the environment's `theta_s_limit`, `theta_b_limit`, `reach_limit`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// |θs| (rad).
    pub theta_s: f64,
    /// |θb| (rad).
    pub theta_b: f64,
    /// Leg span |J − x_p| / (l_c + l_t).
    pub reach: f64,
}

/// The larger leg span |J − x_p| / (l_c + l_t) of the two legs.
pub fn leg_reach(model: &Model, dy: &Dynamics<f64>) -> f64 {
    most_reach(leg_reaches(&model.params, dy))
}

/// Each leg's |J − x_p| / (l_c + l_t), generic (in lanes, each rider's own numbers).
#[inline(always)]
pub(crate) fn leg_reaches<S: Real>(p: &Params, dy: &Dynamics<S>) -> [S; 2] {
    let f = &dy.kin.frame;
    f.legs.map(|leg| {
        let d = f.hip_joint - leg.pedal;
        d.dot(d).sqrt() / (p.l_c + p.l_t)
    })
}

/// The larger of the legs' reaches ([`leg_reach`]).
pub(crate) fn most_reach(reaches: [f64; 2]) -> f64 {
    reaches.into_iter().fold(0.0, f64::max)
}

/// Why the episode ends at state `s` with these saddle quantities and leg reach (the first
/// reason that applies), or [`Termination::None`].
pub fn termination(model: &Model, limits: &Limits, s: &State, saddle: &Saddle, reach: f64) -> Termination {
    if !s.is_finite() {
        Termination::ModelFailure
    } else if s.q[idx::TH_S].abs() > limits.theta_s {
        Termination::SaddleAngle
    } else if s.q[idx::TH_B].abs() > limits.theta_b {
        Termination::BodyAngle
    } else if saddle.cp.abs() > model.params.saddle_half_length {
        Termination::SlidOff
    } else if saddle.f_saddle.is_nan() || saddle.f_saddle <= 0.0 {
        Termination::LiftedOff
    } else if reach >= limits.reach {
        Termination::LegReach
    } else {
        Termination::None
    }
}
