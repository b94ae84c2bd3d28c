//! The environment's observation layout, shared by the environment (which writes it) and the
//! controllers' `predict` (which reads it back), so a baseline sees exactly what an agent sees.
//!
//! All entries are float32 in the observation; W = total weight of rider and unicycle (N).

use crate::kinematics::NQ;

pub const SIN_THETA_W: usize = 0;
pub const COS_THETA_W: usize = 1;
pub const THETA_S: usize = 2;
/// φ = θh − θs: the hip's rolling angle on the saddle (CP = R φ).
pub const PHI: usize = 3;
pub const THETA_B: usize = 4;
pub const THETA_W_DOT: usize = 5;
pub const THETA_S_DOT: usize = 6;
pub const PHI_DOT: usize = 7;
pub const THETA_B_DOT: usize = 8;
/// Reference wheel speed ω_ref [rad/s].
pub const OMEGA_REF: usize = 9;
/// θ̇w − ω_ref [rad/s].
pub const SPEED_ERROR: usize = 10;
/// θw − (θw0 + ω_ref t) [rad], the wheel-angle tracking error, clipped to ±WHEEL_ERROR_CLIP.
pub const WHEEL_ERROR: usize = 11;
/// t / time_limit.
pub const TIME_FRACTION: usize = 12;
/// mbp − cp [m] (0 where the MBP is undefined).
pub const MBP_MINUS_CP: usize = 13;
/// P_L / W, P_R / W.
pub const PEDAL_L: usize = 14;
pub const PEDAL_R: usize = 15;
/// f_saddle / W.
pub const F_SADDLE: usize = 16;
/// The previous action (in [-1, 1]³), so that a policy can be penalised for its rate.
pub const PREV_ACTION: usize = 17;
pub const SIZE: usize = 20;

pub const WHEEL_ERROR_CLIP: f64 = 10.0;

/// What a feedback controller needs, read back from an observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub omega_ref: f64,
    pub wheel_error: f64,
}

pub fn decode(obs: &[f32]) -> Decoded {
    let o = |i: usize| obs[i] as f64;
    let theta_w = o(SIN_THETA_W).atan2(o(COS_THETA_W)).rem_euclid(std::f64::consts::TAU);
    let theta_s = o(THETA_S);
    Decoded {
        q: [theta_w, theta_s, theta_s + o(PHI), o(THETA_B)],
        qd: [
            o(THETA_W_DOT),
            o(THETA_S_DOT),
            o(THETA_S_DOT) + o(PHI_DOT),
            o(THETA_B_DOT),
        ],
        omega_ref: o(OMEGA_REF),
        wheel_error: o(WHEEL_ERROR),
    }
}
