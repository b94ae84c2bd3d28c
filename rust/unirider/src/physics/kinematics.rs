//! Kinematics: the 30 unconstrained coordinates x(q) (spec §3, paper eqs. 9–22), with the
//! knee-in-front leg inverse kinematics, and D = ∂x/∂q, Ḋq̇ by one pass of [`Jet`]s (eq. 25).

use std::ops::{Add, Mul, Sub};

use crate::error::{Error, Result};
use crate::physics::jet::{Jet, Real};
use crate::physics::params::Params;

/// Number of unconstrained coordinates x (paper §III-B).
pub const NX: usize = 30;
/// Number of tangent coordinates q = [θw, θs, θh, θb].
pub const NQ: usize = 4;

/// Positions of the named coordinates in x (0-based; the spec's list is 1-based).
pub mod idx {
    pub const TH_W: usize = 0;
    pub const TH_S: usize = 1;
    pub const TH_H: usize = 2;
    pub const TH_B: usize = 3;
    pub const X_W: usize = 4;
    pub const X_S: usize = 6;
    pub const X_H: usize = 8;
    pub const X_B: usize = 10;
    /// First coordinate of leg k (0 = left, 1 = right).
    pub const fn leg(k: usize) -> usize {
        12 + 9 * k
    }
    /// Offsets inside a leg block: thigh (x, y, θ), shank (x, y, θ), pedal+foot (x, y, θ).
    pub const THIGH: usize = 0;
    pub const TH_T: usize = 2;
    pub const SHANK: usize = 3;
    pub const TH_C: usize = 5;
    pub const PEDAL: usize = 6;
    pub const TH_P: usize = 8;
}

/// A planar vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V2<S> {
    pub x: S,
    pub y: S,
}

impl<S: Real> V2<S> {
    #[inline(always)]
    pub fn new(x: S, y: S) -> Self {
        V2 { x, y }
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> S {
        self.x * o.x + self.y * o.y
    }
    #[inline(always)]
    pub fn re(self) -> [f64; 2] {
        [self.x.re(), self.y.re()]
    }
    /// Multiplication by a plain number (cheaper than by a constant jet).
    #[inline(always)]
    pub fn scaled(self, k: f64) -> Self {
        V2 {
            x: self.x * k,
            y: self.y * k,
        }
    }
}

impl<S: Real> Add for V2<S> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        V2 {
            x: self.x + o.x,
            y: self.y + o.y,
        }
    }
}

impl<S: Real> Sub for V2<S> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        V2 {
            x: self.x - o.x,
            y: self.y - o.y,
        }
    }
}

impl<S: Real> Mul<S> for V2<S> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, k: S) -> Self {
        V2 {
            x: self.x * k,
            y: self.y * k,
        }
    }
}

/// `e(θ) = R(θ)[0, 1]ᵀ = [sin θ, cos θ]`: up at θ = 0, forward for θ > 0 (spec §1).
#[inline(always)]
pub fn e_dir<S: Real>(sin: S, cos: S) -> V2<S> {
    V2 { x: sin, y: cos }
}

/// `t(θ) = R(θ)[1, 0]ᵀ = [cos θ, −sin θ]`: the saddle-surface tangent (spec §1).
#[inline(always)]
pub fn t_dir<S: Real>(sin: S, cos: S) -> V2<S> {
    V2 { x: cos, y: -sin }
}

/// One leg: the pedal+foot on the crank pin, the shank and the thigh.
#[derive(Clone, Copy, Debug)]
pub struct Leg<S> {
    /// Crank pin = pedal+foot CoG (eqs. 13–14).
    pub pedal: V2<S>,
    /// Shank (cnemis) CoG (eqs. 15, 17).
    pub shank: V2<S>,
    pub knee: V2<S>,
    /// Thigh CoG (eqs. 19–20).
    pub thigh: V2<S>,
    pub theta_c: S,
    pub theta_t: S,
    /// e(θc): along the shank from the pedal to the knee, the direction of the pedal push.
    pub shank_dir: V2<S>,
}

/// Every body's position and angle for one q.
#[derive(Clone, Copy, Debug)]
pub struct Frame<S> {
    pub q: [S; NQ],
    pub wheel: V2<S>,
    pub saddle: V2<S>,
    /// Where the hip arc touches the saddle surface (the CP as a point).
    pub contact: V2<S>,
    /// Centre of the hip's rolling arc.
    pub arc_centre: V2<S>,
    pub hip: V2<S>,
    pub hip_joint: V2<S>,
    pub body: V2<S>,
    /// e(θs), the saddle normal.
    pub saddle_normal: V2<S>,
    /// t(θs), the saddle tangent.
    pub saddle_tangent: V2<S>,
    pub legs: [Leg<S>; 2],
}

/// Names of the legs, for messages.
pub const LEG_NAMES: [&str; 2] = ["L", "R"];

/// The rider's posture for q (eqs. 9–22). Fails where a leg cannot reach its pedal.
#[inline(always)]
pub fn frame<S: Real>(p: &Params, q: [S; NQ]) -> Result<Frame<S>> {
    posture(p, q, Angles::Values)
}

/// Whether the leg angles θc, θt are evaluated in full or, for a derivative-only pass on
/// jets, without their plain values (which take an `atan2` each and do not enter D or Ḋq̇).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Angles {
    Values,
    RatesOnly,
    /// θt's values (the actuator angles) and θc's rates only: for the lanes' evaluations,
    /// which read neither θc nor x (`env::lanes`).
    ThighValues,
}

#[inline(always)]
pub(crate) fn posture<S: Real>(p: &Params, q: [S; NQ], angles: Angles) -> Result<Frame<S>> {
    let [theta_w, theta_s, theta_h, theta_b] = q;
    let (sw, cw) = theta_w.sin_cos();
    let (ss, cs) = theta_s.sin_cos();
    let (sh, ch) = theta_h.sin_cos();
    let (sb, cb) = theta_b.sin_cos();
    let c = S::cst;

    let wheel = V2::new(theta_w * p.r_w, c(p.r_w)); // eq. 9, rolling without slip
    let n_s = e_dir(ss, cs);
    let t_s = t_dir(ss, cs);
    let saddle = wheel + n_s.scaled(p.r_s); // eq. 10
    let phi = theta_h - theta_s;
    // eq. 11: the arc of radius R rolls on the flat saddle surface at l_s from the axle.
    let contact = wheel + n_s.scaled(p.l_s) + t_s * (phi * p.R);
    let arc_centre = contact + n_s.scaled(p.R);
    let n_h = e_dir(sh, ch);
    let hip = arc_centre - n_h.scaled(p.R - p.r_h);
    let hip_joint = arc_centre - n_h.scaled(p.R - p.l_h); // eq. 12
    let body = hip_joint + e_dir(sb, cb).scaled(p.r_b);

    let crank = e_dir(sw, cw).scaled(p.r_p);
    // eqs. 13–14: the pedals on opposite crank pins.
    let left = leg(p, 0, wheel + crank, hip_joint, theta_w, angles)?;
    let right = leg(p, 1, wheel - crank, hip_joint, theta_w, angles)?;

    Ok(Frame {
        q,
        wheel,
        saddle,
        contact,
        arc_centre,
        hip,
        hip_joint,
        body,
        saddle_normal: n_s,
        saddle_tangent: t_s,
        legs: [left, right],
    })
}

/// Two-link inverse kinematics closing `J = x_p + l_c e(θc) + l_t e(θt)` (eqs. 21–22) with the
/// knee on the +x side of the pedal-to-hip line.
#[inline(always)]
fn leg<S: Real>(p: &Params, k: usize, pedal: V2<S>, hip_joint: V2<S>, theta_w: S, angles: Angles) -> Result<Leg<S>> {
    let span = hip_joint - pedal;
    let dist2 = span.dot(span);
    let reach = p.l_c + p.l_t;
    let fold = (p.l_c - p.l_t).abs();
    // Per rider: lanes fail as a whole, naming the first rider out of reach.
    let out_of_reach = |d: f64| !(d < reach && d > fold);
    let mut first_out = None;
    for i in 0..S::LANES {
        if out_of_reach(dist2.lane(i).sqrt()) {
            first_out = Some(i);
            break;
        }
    }
    if let Some(lane) = first_out {
        let d = dist2.lane(lane).sqrt();
        let (op, limit, name) = if d > fold {
            (">=", reach, "l_c + l_t")
        } else {
            ("<=", fold, "|l_c − l_t|")
        };
        return Err(Error::State(format!(
            "leg {} cannot reach its pedal at θw = {:.4} rad (|J − x_p| = {d:.4} m {op} {name} = {limit:.4} m)",
            LEG_NAMES[k],
            theta_w.lane(lane)
        )));
    }
    // The knee by the law of cosines in the pedal–knee–hip triangle, in the frame of the span
    // s = J − x_p and its clockwise normal n = (s_y, −s_x) (the knee in front, θc = α + β):
    // l_c e(θc) = a s + b n with a = l_c cos β / |s| = ½ + (l_c² − l_t²)/(2|s|²) and
    // b = l_c sin β / |s| = √(l_c²/|s|² − a²). Only one reciprocal and one square root of jets,
    // no inverse trigonometry, and the thigh closes the triangle: l_t e(θt) = s − l_c e(θc).
    let inv_dist2 = dist2.recip();
    let along = inv_dist2 * (0.5 * (p.l_c * p.l_c - p.l_t * p.l_t)) + 0.5;
    let across = (inv_dist2 * (p.l_c * p.l_c) - along * along).sqrt();
    let normal = V2::new(span.y, -span.x);
    let knee_offset = span * along + normal * across;
    let knee = pedal + knee_offset;
    let shank_dir = knee_offset.scaled(1.0 / p.l_c);
    let thigh_dir = (hip_joint - knee).scaled(1.0 / p.l_t);
    let angle = |e: V2<S>, value: bool| match value {
        true => S::angle_of(e.x, e.y),
        false => S::angle_rates_of(e.x, e.y),
    };
    Ok(Leg {
        pedal,
        shank: pedal + shank_dir.scaled(p.r_c), // eqs. 15, 17
        knee,
        thigh: knee + thigh_dir.scaled(p.r_t), // eqs. 19–20
        theta_c: angle(shank_dir, angles == Angles::Values),
        theta_t: angle(thigh_dir, angles != Angles::RatesOnly),
        shank_dir,
    })
}

/// The 30 unconstrained coordinates in the paper's order (spec §2).
#[inline(always)]
pub fn coordinates<S: Real>(f: &Frame<S>) -> [S; NX] {
    let mut x = [S::zero(); NX];
    x[..4].copy_from_slice(&f.q);
    for (i, point) in [f.wheel, f.saddle, f.hip, f.body].into_iter().enumerate() {
        x[4 + 2 * i] = point.x;
        x[5 + 2 * i] = point.y;
    }
    for (k, leg) in f.legs.iter().enumerate() {
        let b = idx::leg(k);
        x[b..b + 9].copy_from_slice(&[
            leg.thigh.x,
            leg.thigh.y,
            leg.theta_t,
            leg.shank.x,
            leg.shank.y,
            leg.theta_c,
            leg.pedal.x,
            leg.pedal.y,
            leg.theta_c, // eqs. 16, 18: the foot turns with the shank
        ]);
    }
    x
}

/// The diagonal of the unconstrained mass matrix M (paper eq. 8).
pub fn mass_diag(p: &Params) -> [f64; NX] {
    let leg = [p.m_t, p.m_t, p.J_t, p.m_c, p.m_c, p.J_c, p.m_p, p.m_p, p.J_p];
    let mut m = [0.0; NX];
    m[..12].copy_from_slice(&[
        p.J_w, p.J_s, p.J_h, p.J_b, p.m_w, p.m_w, p.m_s, p.m_s, p.m_h, p.m_h, p.m_b, p.m_b,
    ]);
    m[12..21].copy_from_slice(&leg);
    m[21..30].copy_from_slice(&leg);
    m
}

/// x, D = ∂x/∂q (eq. 25) and the convective acceleration Ḋq̇, in scalar `S`.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<S: Real> {
    pub frame: Frame<S>,
    pub x: [S; NX],
    pub d: [[S; NQ]; NX],
    pub dd_qd: [S; NX],
}

impl<S: Real> Kinematics<S> {
    /// Velocity of coordinate i, `(D q̇)_i`.
    pub fn velocity(&self, i: usize, qd: &[S; NQ]) -> S {
        (0..NQ).fold(S::zero(), |acc, j| acc + self.d[i][j] * qd[j])
    }
}

/// Evaluates x(q + s q̇) on jets: gradient = D, second s-derivative = Ḋq̇.
#[inline(always)]
pub fn kinematics<S: Real>(p: &Params, q: [S; NQ], qd: [S; NQ]) -> Result<Kinematics<S>> {
    let jf = jet_frame(p, q, qd, Angles::Values)?;
    Ok(Kinematics::from_jets(&jf, &coordinates(&jf)))
}

/// Every body's position and angle as a jet seeded with `g = I`, `u = q̇` (eq. 25).
#[inline(always)]
pub(crate) fn jet_frame<S: Real>(p: &Params, q: [S; NQ], qd: [S; NQ], angles: Angles) -> Result<Frame<Jet<NQ, S>>> {
    let seeds: [Jet<NQ, S>; NQ] = std::array::from_fn(|i| Jet::variable(q[i], i, qd[i]));
    posture(p, seeds, angles)
}

impl<S: Real> Kinematics<S> {
    /// Splits the jets of a frame and of its coordinates into values, D and Ḋq̇.
    #[inline(always)]
    pub(crate) fn from_jets(jf: &Frame<Jet<NQ, S>>, jx: &[Jet<NQ, S>; NX]) -> Self {
        Kinematics {
            frame: map_frame(jf, |j| j.v),
            x: jx.map(|j| j.v),
            d: jx.map(|j| j.g),
            dd_qd: jx.map(|j| j.h),
        }
    }
}

impl<S: Real> Kinematics<S> {
    /// Every value mapped by `m` (one lane of lanes: `|v| v.lane(i)`).
    pub fn map<B: Real>(&self, m: impl Fn(S) -> B) -> Kinematics<B> {
        Kinematics {
            frame: map_frame(&self.frame, &m),
            x: self.x.map(&m),
            d: self.d.map(|row| row.map(&m)),
            dd_qd: self.dd_qd.map(&m),
        }
    }
}

#[inline(always)]
fn map_frame<A: Real, B: Real>(f: &Frame<A>, m: impl Fn(A) -> B) -> Frame<B> {
    let v = |p: V2<A>| V2 { x: m(p.x), y: m(p.y) };
    let leg = |l: &Leg<A>| Leg {
        pedal: v(l.pedal),
        shank: v(l.shank),
        knee: v(l.knee),
        thigh: v(l.thigh),
        theta_c: m(l.theta_c),
        theta_t: m(l.theta_t),
        shank_dir: v(l.shank_dir),
    };
    Frame {
        q: f.q.map(&m),
        wheel: v(f.wheel),
        saddle: v(f.saddle),
        contact: v(f.contact),
        arc_centre: v(f.arc_centre),
        hip: v(f.hip),
        hip_joint: v(f.hip_joint),
        body: v(f.body),
        saddle_normal: v(f.saddle_normal),
        saddle_tangent: v(f.saddle_tangent),
        legs: [leg(&f.legs[0]), leg(&f.legs[1])],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hip rolled 0.375 m forward (φ = 2.5 rad) with the left crank pointing away from it.
    pub const OUT_OF_REACH: [f64; 4] = [0.45 + std::f64::consts::PI, 0.0, 2.5, 0.0];

    fn states() -> Vec<([f64; 4], [f64; 4])> {
        vec![
            ([0.3, -0.05, 0.1, 0.05], [4.0, 0.2, -0.3, 0.5]),
            ([2.1, 0.04, -0.2, -0.1], [-1.0, 0.5, 1.1, -0.4]),
            ([-4.0, -0.08, 0.05, 0.2], [10.0, -0.7, 0.3, 0.9]),
            ([std::f64::consts::PI, 0.0, 0.0, 0.0], [31.4, 0.0, 0.0, 0.0]),
        ]
    }

    fn x_at(p: &Params, q: [f64; 4]) -> [f64; NX] {
        coordinates(&frame(p, q).unwrap())
    }

    #[test]
    fn d_and_convective_term_match_finite_differences() {
        let p = Params::default();
        for (q, qd) in states() {
            let k = kinematics(&p, q, qd).unwrap();
            for (a, b) in k.x.iter().zip(x_at(&p, q)) {
                assert!((a - b).abs() < 1e-14);
            }
            let h = 1e-6;
            for j in 0..NQ {
                let (mut qp, mut qm) = (q, q);
                qp[j] += h;
                qm[j] -= h;
                let (xp, xm) = (x_at(&p, qp), x_at(&p, qm));
                for i in 0..NX {
                    let fd = (xp[i] - xm[i]) / (2.0 * h);
                    assert!((k.d[i][j] - fd).abs() < 1e-7, "D[{i}][{j}] {} vs {fd}", k.d[i][j]);
                }
            }
            let s = 1e-4;
            let shift = |sign: f64| std::array::from_fn(|i| q[i] + sign * s * qd[i]);
            let (xp, x0, xm) = (x_at(&p, shift(1.0)), x_at(&p, q), x_at(&p, shift(-1.0)));
            for i in 0..NX {
                let fd = (xp[i] - 2.0 * x0[i] + xm[i]) / (s * s);
                let tol = 1e-4 * (1.0 + fd.abs());
                assert!((k.dd_qd[i] - fd).abs() < tol, "Ḋq̇[{i}] {} vs {fd}", k.dd_qd[i]);
                let v: f64 = (0..NQ).map(|j| k.d[i][j] * qd[j]).sum();
                assert!((k.velocity(i, &qd) - v).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn legs_close_with_the_knee_in_front() {
        let p = Params::default();
        for (q, _) in states() {
            let f = frame(&p, q).unwrap();
            for leg in f.legs {
                let thigh_top = leg.knee + e_dir(leg.theta_t.sin(), leg.theta_t.cos()) * p.l_t;
                assert!((thigh_top.x - f.hip_joint.x).abs() < 1e-12);
                assert!((thigh_top.y - f.hip_joint.y).abs() < 1e-12);
                // The knee is on the +x side of the directed line pedal → hip joint.
                let line = f.hip_joint - leg.pedal;
                let to_knee = leg.knee - leg.pedal;
                assert!(line.y * to_knee.x - line.x * to_knee.y > 0.0);
            }
        }
    }

    #[test]
    fn out_of_reach_is_an_error_naming_the_leg() {
        let p = Params::default();
        // The hip rolled far forward on the saddle, the left pedal pointing away from it.
        let err = frame(&p, OUT_OF_REACH).unwrap_err().to_string();
        assert!(err.contains("leg L cannot reach"), "{err}");
    }
}
