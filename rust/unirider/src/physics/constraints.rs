//! The paper's constraint residual Φ(x) (26 rows, eqs. 9–22, written literally) and its
//! Jacobian C = ∂Φ/∂x (§III-D). The dynamics never need them — D comes from x(q) directly —
//! but they define the model, so the tests check Φ(x(q)) = 0 and C·D = 0.

use crate::physics::jet::{Jet, Real};
use crate::physics::kinematics::{idx, NX};
use crate::physics::params::Params;

pub const NC: usize = 26;

/// `R(θ)[a, b]ᵀ` with the spec's clockwise rotation matrix.
fn rot<S: Real>(theta: S, a: S, b: S) -> [S; 2] {
    let (s, c) = theta.sin_cos();
    [a * c + b * s, b * c - a * s]
}

fn add<S: Real>(u: [S; 2], v: [S; 2]) -> [S; 2] {
    [u[0] + v[0], u[1] + v[1]]
}

/// Φ(x): zero exactly when x is a posture of the model.
pub fn residual<S: Real>(p: &Params, x: &[S; NX]) -> [S; NC] {
    let c = S::cst;
    let at = |i: usize| [x[i], x[i + 1]];
    let (tw, ts, th, tb) = (x[idx::TH_W], x[idx::TH_S], x[idx::TH_H], x[idx::TH_B]);
    let xw = at(idx::X_W);
    let phi = th - ts;
    // Hip CoG and hip joint in the saddle frame (eqs. 11–12).
    let local = |depth: f64| add(rot(phi, c(0.0), c(-depth)), [phi * p.R, c(p.R)]);
    let in_world = |l: [S; 2]| add(xw, rot(ts, l[0], l[1] + p.l_s));
    let hip = in_world(local(p.R - p.r_h));
    let joint = in_world(local(p.R - p.l_h));

    let mut phi_rows = Vec::with_capacity(NC);
    let mut eq = |lhs: [S; 2], rhs: [S; 2]| {
        phi_rows.push(lhs[0] - rhs[0]);
        phi_rows.push(lhs[1] - rhs[1]);
    };
    eq(xw, [tw * p.r_w, c(p.r_w)]); // eq. 9
    eq(at(idx::X_S), add(xw, rot(ts, c(0.0), c(p.r_s)))); // eq. 10
    eq(at(idx::X_H), hip); // eq. 11
    eq(at(idx::X_B), add(joint, rot(tb, c(0.0), c(p.r_b)))); // eq. 12
    for (k, side) in [1.0, -1.0].into_iter().enumerate() {
        let b = idx::leg(k);
        eq(at(b + idx::PEDAL), add(xw, rot(tw, c(0.0), c(side * p.r_p)))); // eqs. 13–14
    }
    let mut angle_rows = Vec::new();
    for k in 0..2 {
        let b = idx::leg(k);
        let (xp, tc, tt) = (at(b + idx::PEDAL), x[b + idx::TH_C], x[b + idx::TH_T]);
        let knee = add(xp, rot(tc, c(0.0), c(p.l_c)));
        eq(at(b + idx::SHANK), add(xp, rot(tc, c(0.0), c(p.r_c)))); // eqs. 15, 17
        angle_rows.push(x[b + idx::TH_P] - tc); // eqs. 16, 18
        eq(at(b + idx::THIGH), add(knee, rot(tt, c(0.0), c(p.r_t)))); // eqs. 19–20
        eq(joint, add(knee, rot(tt, c(0.0), c(p.l_t)))); // eqs. 21–22
    }
    phi_rows.extend(angle_rows);
    std::array::from_fn(|i| phi_rows[i])
}

/// C = ∂Φ/∂x (26×30), exact.
pub fn jacobian(p: &Params, x: &[f64; NX]) -> [[f64; NX]; NC] {
    let seeds: [Jet<NX, f64>; NX] = std::array::from_fn(|i| Jet::variable(x[i], i, 0.0));
    residual(p, &seeds).map(|row| row.g)
}
