//! Pedal forces (spec §6): the force λ_p of each crank pin on its pedal+foot body from the
//! Newton–Euler balance of the leg, and the pedal effort `P = e(θc)·λ_p`, affine in τ.

use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::Real;
use crate::physics::kinematics::{idx, NQ, V2};
use crate::physics::params::Params;

/// Clockwise moment of force `f` applied at offset `r` (angles are clockwise positive).
#[inline(always)]
fn cw<S: Real>(r: V2<S>, f: V2<S>) -> S {
    r.y * f.x - r.x * f.y
}

/// `m (a + g ŷ)`: the force a body of mass m needs to move with acceleration a against gravity.
#[inline(always)]
pub fn inertial_load<S: Real>(dy: &Dynamics<S>, p: &Params, mass: f64, x_index: usize, qdd: &[S; NQ]) -> V2<S> {
    let ax = dy.coordinate_acceleration(x_index, qdd);
    let ay = dy.coordinate_acceleration(x_index + 1, qdd);
    V2::new(ax * mass, (ay + p.g) * mass)
}

/// λ_p of both legs (world frame): the crank pin's force on the pedal+foot body.
///
/// Two moment balances fix it: the shank with its foot about the passive knee, and the thigh
/// about the hip joint, where τt acts.
#[inline(always)]
pub fn pin_forces<S: Real>(dy: &Dynamics<S>, p: &Params, qdd: &[S; NQ], tau: &[S; NU]) -> [V2<S>; 2] {
    let f = &dy.kin.frame;
    std::array::from_fn(|k| {
        let leg = &f.legs[k];
        let b = idx::leg(k);
        let shank_load = inertial_load(dy, p, p.m_c, b + idx::SHANK, qdd);
        let pedal_load = inertial_load(dy, p, p.m_p, b + idx::PEDAL, qdd);
        let thigh_load = inertial_load(dy, p, p.m_t, b + idx::THIGH, qdd);
        let theta_c_dd = dy.coordinate_acceleration(b + idx::TH_C, qdd);
        let theta_t_dd = dy.coordinate_acceleration(b + idx::TH_T, qdd);
        let knee = leg.knee;

        // Shank + foot about the knee: only the pin force and gravity have moments there.
        let r_pin = leg.pedal - knee;
        let rhs_knee =
            theta_c_dd * (p.J_c + p.J_p) + cw(leg.shank - knee, shank_load) + cw(leg.pedal - knee, pedal_load);
        // Thigh about the hip joint: τt, and the knee force (shank+foot load minus the pin force).
        let r_knee = knee - f.hip_joint;
        let lower_load = shank_load + pedal_load;
        let rhs_hip =
            theta_t_dd * p.J_t + cw(leg.thigh - f.hip_joint, thigh_load) + cw(r_knee, lower_load) - tau[1 + k];
        // [r_pin.y, −r_pin.x; r_knee.y, −r_knee.x] λ = [rhs_knee, rhs_hip]
        let det = r_knee.x * r_pin.y - r_pin.x * r_knee.y;
        V2::new(
            (r_knee.x * rhs_knee - r_pin.x * rhs_hip) / det,
            (r_knee.y * rhs_knee - r_pin.y * rhs_hip) / det,
        )
    })
}

/// Pedal efforts (P_L, P_R) = e(θc)·λ_p: positive while the foot presses the pedal.
#[inline(always)]
pub fn pedal_forces<S: Real>(dy: &Dynamics<S>, p: &Params, qdd: &[S; NQ], tau: &[S; NU]) -> [S; 2] {
    let pins = pin_forces(dy, p, qdd, tau);
    std::array::from_fn(|k| dy.kin.frame.legs[k].shank_dir.dot(pins[k]))
}

/// What each foot does to its crank, in cycling's terms: the moment about the wheel axle of the
/// foot's force on the crank pin (−λ_p), clockwise positive (driving the wheel forward), which
/// is the force's component tangential to the crank times the crank length r_p; and the force's
/// magnitude |λ_p| (the "total" pedal force of an instrumented pedal, of which P is the part
/// along the shank).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cranks<S> {
    pub torque: [S; 2],
    pub force: [S; 2],
}

/// [`Cranks`] of both legs under accelerations q̈ and torques τ.
#[inline(always)]
pub fn cranks<S: Real>(dy: &Dynamics<S>, p: &Params, qdd: &[S; NQ], tau: &[S; NU]) -> Cranks<S> {
    let pins = pin_forces(dy, p, qdd, tau);
    let f = &dy.kin.frame;
    Cranks {
        torque: std::array::from_fn(|k| cw(f.legs[k].pedal - f.wheel, V2::new(-pins[k].x, -pins[k].y))),
        force: pins.map(|l| (l.x * l.x + l.y * l.y).sqrt()),
    }
}

/// `P = P0 + G τ` at one state (spec §6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PedalAffine {
    pub p0: [f64; 2],
    pub g: [[f64; NU]; 2],
}

impl PedalAffine {
    pub fn new(dy: &Dynamics<f64>, p: &Params) -> Self {
        let (p0, g) = pedal_affine(dy, p);
        PedalAffine { p0, g }
    }

    pub fn eval(&self, tau: &[f64; NU]) -> [f64; 2] {
        std::array::from_fn(|k| self.p0[k] + (0..NU).map(|u| self.g[k][u] * tau[u]).sum::<f64>())
    }
}

/// `(P0, G)` of [`PedalAffine`], generic: in lanes each rider's own numbers bit for bit.
#[inline(always)]
pub fn pedal_affine<S: Real>(dy: &Dynamics<S>, p: &Params) -> ([S; 2], [[S; NU]; 2]) {
    pedal_affine_with(dy, p, &dy.qdd_per_torque())
}

/// [`pedal_affine`] with `∂q̈/∂τ` (`Dynamics::qdd_per_torque`) already evaluated.
#[inline(always)]
pub fn pedal_affine_with<S: Real>(dy: &Dynamics<S>, p: &Params, per_torque: &[[S; NU]; NQ]) -> ([S; 2], [[S; NU]; 2]) {
    // P is linear in (q̈, τ) for fixed kinematics and q̈ is affine in τ: evaluate the
    // constant part and each unit torque's increment exactly.
    let zero = [S::zero(); NU];
    let qdd0 = dy.qdd(&zero);
    let p0 = pedal_forces(dy, p, &qdd0, &zero);
    let mut g = [[S::zero(); NU]; 2];
    for u in 0..NU {
        let mut tau = zero;
        tau[u] = S::cst(1.0);
        let qdd: [S; NQ] = std::array::from_fn(|r| qdd0[r] + per_torque[r][u]);
        let pu = pedal_forces(dy, p, &qdd, &tau);
        for k in 0..2 {
            g[k][u] = pu[k] - p0[k];
        }
    }
    (p0, g)
}
