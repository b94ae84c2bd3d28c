//! Saddle quantities (spec §5, paper §IV): CP (eq. 30), the saddle moment τs (eq. 29), the
//! paper's force F (eq. 32), the physical saddle contact force, and the MBP (eq. 3).

use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::Real;
use crate::physics::kinematics::{idx, NQ, NX, V2};
use crate::physics::params::{MbpForce, Params};
use crate::physics::pedals::{inertial_load, pin_forces};

/// The saddle quantities at one instant. MBP terms are NaN where the chosen F ≤ 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Saddle {
    /// Centre of pressure along the saddle from the seat-post top, `R(θh − θs)` [m] (eq. 30).
    pub cp: f64,
    /// The paper's "saddle moment" `Mq[2,2] θ̈s` [N·m] (eq. 29): an inertia-weighted saddle
    /// acceleration, not the physical moment on the saddle.
    pub tau_s: f64,
    /// The paper's F (eq. 32): the hip's net constraint force on the saddle normal [N].
    pub f_paper: f64,
    /// Normal force of the saddle on the hip [N], > 0 while the rider sits.
    pub f_saddle: f64,
    /// Tangential (friction) force of the saddle on the hip [N], along t(θs).
    pub f_saddle_t: f64,
    /// Moment balancing point `cp + τs / F` [m] (eq. 3 with eq. 29).
    pub mbp: f64,
    pub mbp_w: f64,
    pub mbp_h: f64,
    pub mbp_b: f64,
    pub mbp_q: f64,
}

impl Saddle {
    pub fn new(dy: &Dynamics<f64>, p: &Params, mass: &[f64; NX], qdd: &[f64; NQ], tau: &[f64; NU]) -> Self {
        SaddleTerms::new(dy, p, mass, qdd, tau).saddle(p)
    }
}

/// What [`Saddle`] is made of before its divisions by the pressing force (which depend on
/// the force's sign), generic: in lanes each rider's own numbers bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct SaddleTerms<S> {
    pub cp: S,
    pub tau_s: S,
    pub f_paper: S,
    pub f_saddle: S,
    pub f_saddle_t: S,
    /// The numerators of mbp_w, mbp_h, mbp_b and mbp_q.
    pub moments: [S; 4],
}

impl<S: Real> SaddleTerms<S> {
    #[inline(always)]
    pub fn new(dy: &Dynamics<S>, p: &Params, mass: &[f64; NX], qdd: &[S; NQ], tau: &[S; NU]) -> Self {
        let f = &dy.kin.frame;
        let q = f.q;
        // R (θh − θs), written in the operand order of the lane type (the product is exact
        // to commute).
        let cp = (q[idx::TH_H] - q[idx::TH_S]) * p.R;
        let tau_s = dy.mq[1][1] * qdd[1];

        // eq. 32: sin θs (Cᵀλ)_9 + cos θs (Cᵀλ)_10 (1-based rows of the hip's x, y).
        let ctl_x = dy.coordinate_acceleration(idx::X_H, qdd) * mass[idx::X_H];
        let ctl_y = (dy.coordinate_acceleration(idx::X_H + 1, qdd) + p.g) * mass[idx::X_H + 1];
        let f_paper = f.saddle_normal.x * ctl_x + f.saddle_normal.y * ctl_y;

        let load = saddle_contact(dy, p, qdd, tau);
        let rhs = dy.generalized_force(tau);
        SaddleTerms {
            cp,
            tau_s,
            f_paper,
            f_saddle: load.dot(f.saddle_normal),
            f_saddle_t: load.dot(f.saddle_tangent),
            moments: [
                -dy.mq[1][0] * qdd[0],
                -dy.mq[1][2] * qdd[2],
                -dy.mq[1][3] * qdd[3],
                rhs[1],
            ],
        }
    }

    /// Lane `i`'s terms (the terms themselves for scalars).
    #[inline(always)]
    pub fn lane(&self, i: usize) -> SaddleTerms<f64> {
        let m = |v: S| v.lane(i);
        SaddleTerms {
            cp: m(self.cp),
            tau_s: m(self.tau_s),
            f_paper: m(self.f_paper),
            f_saddle: m(self.f_saddle),
            f_saddle_t: m(self.f_saddle_t),
            moments: self.moments.map(m),
        }
    }
}

impl SaddleTerms<f64> {
    /// The saddle quantities: the MBP and its terms per the force `p.mbp_force` chooses.
    pub fn saddle(&self, p: &Params) -> Saddle {
        let force = match p.mbp_force {
            MbpForce::Saddle => self.f_saddle,
            MbpForce::Paper => self.f_paper,
        };
        // eq. 29 split term by term (paper Fig. 15); undefined without a pressing force.
        let per_force = |x: f64| if force > 0.0 { x / force } else { f64::NAN };
        let [w, h, b, q] = self.moments;
        Saddle {
            cp: self.cp,
            tau_s: self.tau_s,
            f_paper: self.f_paper,
            f_saddle: self.f_saddle,
            f_saddle_t: self.f_saddle_t,
            mbp: self.cp + per_force(self.tau_s),
            mbp_w: per_force(w),
            mbp_h: per_force(h),
            mbp_b: per_force(b),
            mbp_q: per_force(q),
        }
    }
}

/// The saddle's contact force on the hip (world frame), by Newton–Euler on the rider (hip,
/// upper body, both legs with their feet): the only external forces are gravity, the saddle
/// contact and the two crank pins. Generic, so that jets differentiate `f_saddle`.
#[inline(always)]
pub fn saddle_contact<S: Real>(dy: &Dynamics<S>, p: &Params, qdd: &[S; NQ], tau: &[S; NU]) -> V2<S> {
    let mut load = inertial_load(dy, p, p.m_h, idx::X_H, qdd) + inertial_load(dy, p, p.m_b, idx::X_B, qdd);
    let pins = pin_forces(dy, p, qdd, tau);
    for (k, pin) in pins.into_iter().enumerate() {
        let b = idx::leg(k);
        load = load
            + inertial_load(dy, p, p.m_t, b + idx::THIGH, qdd)
            + inertial_load(dy, p, p.m_c, b + idx::SHANK, qdd)
            + inertial_load(dy, p, p.m_p, b + idx::PEDAL, qdd)
            - pin;
    }
    load
}

/// The side of the ±ε band that `mbp − cp` was last seen on (spec §5): −1 below −ε, +1 above
/// +ε, 0 before the first such sample. A crossing is a change from one side to the other, so
/// the chatter of a rider at rest (mbp = cp) is not counted; NaN (undefined MBP) keeps the side.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CrossingSide(i8);

impl CrossingSide {
    pub fn new(epsilon: f64, mbp_minus_cp: f64) -> Self {
        let mut side = CrossingSide(0);
        side.update(epsilon, mbp_minus_cp);
        side
    }

    /// One of the three sides −1, 0 (none seen yet), 1.
    pub fn is_valid(&self) -> bool {
        (-1..=1).contains(&self.0)
    }

    /// Takes the next sample; true when it completes a crossing.
    pub fn update(&mut self, epsilon: f64, mbp_minus_cp: f64) -> bool {
        let now = if mbp_minus_cp > epsilon {
            1
        } else if mbp_minus_cp < -epsilon {
            -1
        } else {
            return false;
        };
        let crossed = self.0 != 0 && now != self.0;
        self.0 = now;
        crossed
    }
}
