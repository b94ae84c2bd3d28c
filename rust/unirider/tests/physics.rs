//! Checks that would catch a wrong model: energy conservation, the paper's constraints,
//! eq. 31, the saddle and pin forces against an independent joint-by-joint constraint
//! formulation, force balance and left/right mirror symmetry.

use nalgebra::{DMatrix, DVector};
use unirider::physics::constraints::{jacobian, residual, NC};
use unirider::physics::jet::{Jet, Real};
use unirider::physics::kinematics::{coordinates, idx, kinematics, NQ, NX};
use unirider::{Model, Params, State};

/// A small deterministic generator of test states (no test should depend on luck).
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn state(&mut self) -> ([f64; 4], [f64; 4], [f64; 3]) {
        let q = [
            self.uniform(-7.0, 7.0),
            self.uniform(-0.15, 0.1),
            self.uniform(-0.3, 0.3),
            self.uniform(-0.3, 0.3),
        ];
        let qd = [
            self.uniform(-12.0, 12.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-2.0, 2.0),
            self.uniform(-2.0, 2.0),
        ];
        let tau = [
            self.uniform(-60.0, 60.0),
            self.uniform(-40.0, 80.0),
            self.uniform(-40.0, 80.0),
        ];
        (q, qd, tau)
    }
}

fn states(n: usize) -> Vec<([f64; 4], [f64; 4], [f64; 3])> {
    let mut rng = Lcg(7);
    (0..n).map(|_| rng.state()).collect()
}

#[test]
fn passive_motion_conserves_energy_with_fourth_order_error() {
    let model = Model::new(Params {
        C_ws: 0.0,
        ..Params::default()
    })
    .unwrap();
    let drift = |dt: f64| {
        let mut s = State::new([0.3, -0.05, -0.05, 0.0], [2.0, 0.3, -0.2, 0.1]);
        let (t0, v0) = model.energy(s.q, s.qd).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..(0.4 / dt).round() as usize {
            s = model.step(&s, [0.0; 3], dt).unwrap();
            let (t, v) = model.energy(s.q, s.qd).unwrap();
            worst = worst.max((t + v - t0 - v0).abs());
        }
        worst
    };
    let (coarse, fine) = (drift(0.002), drift(0.001));
    assert!(fine < 1e-7, "energy drift {fine} J at dt = 1 ms");
    let order = (coarse / fine).log2();
    assert!((3.5..4.6).contains(&order), "convergence order {order}");
}

#[test]
fn friction_dissipates_energy() {
    let model = Model::new(Params::default()).unwrap();
    let mut s = State::new([0.3, -0.05, -0.05, 0.0], [4.0, 0.0, 0.0, 0.0]);
    let (t0, v0) = model.energy(s.q, s.qd).unwrap();
    for _ in 0..200 {
        s = model.step(&s, [0.0; 3], 0.001).unwrap();
    }
    let (t, v) = model.energy(s.q, s.qd).unwrap();
    assert!(t + v < t0 + v0);
}

#[test]
fn postures_satisfy_the_papers_constraints_and_d_spans_their_null_space() {
    let p = Params::default();
    for (q, qd, _) in states(20) {
        let k = kinematics(&p, q, qd).unwrap();
        let phi = residual(&p, &k.x);
        assert!(phi.iter().all(|r| r.abs() < 1e-12), "Φ(x(q)) = {phi:?}");
        let c = jacobian(&p, &k.x);
        for row in &c {
            for j in 0..NQ {
                let cd: f64 = (0..NX).map(|i| row[i] * k.d[i][j]).sum();
                assert!(cd.abs() < 1e-11, "C·D = {cd}");
            }
        }
        // C has full row rank 26: exactly 4 degrees of freedom remain.
        let cm = DMatrix::from_fn(NC, NX, |r, i| c[r][i]);
        assert_eq!(cm.rank(1e-9), NC);
    }
}

fn model_and_mass() -> (Model, DVector<f64>) {
    let model = Model::new(Params::default()).unwrap();
    let mass = DVector::from_row_slice(model.mass());
    (model, mass)
}

/// M(Dq̈ + Ḋq̇) − h: the constraint force every formulation must reproduce (eqs. 26–27).
fn reaction(model: &Model, q: [f64; 4], qd: [f64; 4], tau: [f64; 3]) -> DVector<f64> {
    DVector::from_row_slice(&model.constraint_forces(q, qd, tau).unwrap())
}

#[test]
fn constraint_reaction_matches_the_papers_eq_31() {
    let (model, mass) = model_and_mass();
    let p = &model.params;
    for (q, qd, tau) in states(10) {
        let k = kinematics(p, q, qd).unwrap();
        let c = jacobian(p, &k.x);
        let c = DMatrix::from_fn(NC, NX, |r, i| c[r][i]);
        let m_inv = DMatrix::from_diagonal(&mass.map(|m| 1.0 / m));
        let h = DVector::from_row_slice(&unirider::physics::dynamics::applied_forces(p, model.mass(), &qd, &tau));
        let dd_qd = DVector::from_row_slice(&k.dd_qd);
        // eq. 31: Cᵀλ = Cᵀ (C M⁻¹ Cᵀ)⁻¹ C (Ḋq̇ − M⁻¹h)
        let lambda = (&c * &m_inv * c.transpose())
            .lu()
            .solve(&(&c * (dd_qd - &m_inv * h)))
            .unwrap();
        let eq31 = c.transpose() * lambda;
        let ours = reaction(&model, q, qd, tau);
        assert!(
            (&eq31 - &ours).amax() < 1e-6 * (1.0 + ours.amax()),
            "{}",
            (&eq31 - &ours).amax()
        );
    }
}

/// The same mechanism with every joint written between the two bodies it joins, so that λ of
/// a joint's rows is the force that joint transmits. Rows: ground (2), axle (2), hip–saddle
/// rolling contact (2), hip joint–body (2), then per leg: crank pin (2), shank–foot weld (3),
/// knee (2), hip joint–thigh (2).
fn joint_residual<S: Real>(p: &Params, x: &[S; NX]) -> Vec<S> {
    let c = S::cst;
    let at = |i: usize| [x[i], x[i + 1]];
    let e = |th: S, len: f64| {
        let (s, co) = th.sin_cos();
        [s * len, co * len]
    };
    let t = |th: S, len: S| {
        let (s, co) = th.sin_cos();
        [co * len, -(s * len)]
    };
    let sub = |a: [S; 2], b: [S; 2]| [a[0] - b[0], a[1] - b[1]];
    let add = |a: [S; 2], b: [S; 2]| [a[0] + b[0], a[1] + b[1]];
    let (tw, ts, th, tb) = (x[0], x[1], x[2], x[3]);
    let (xw, xs, xh, xb) = (at(idx::X_W), at(idx::X_S), at(idx::X_H), at(idx::X_B));
    // The hip joint as a point of the hip body.
    let joint = add(xh, e(th, p.l_h - p.r_h));
    let mut rows = Vec::new();
    let mut push = |v: [S; 2]| rows.extend(v);
    push(sub(xw, [tw * p.r_w, c(p.r_w)]));
    push(sub(xs, add(xw, e(ts, p.r_s))));
    // Hip on saddle: contact point from the saddle CoG, then up the normal by R to the arc centre.
    let contact = add(add(xs, e(ts, p.l_s - p.r_s)), t(ts, (th - ts) * p.R));
    push(sub(xh, sub(add(contact, e(ts, p.R)), e(th, p.R - p.r_h))));
    push(sub(xb, add(joint, e(tb, p.r_b))));
    let mut welds = Vec::new();
    for (k, side) in [1.0, -1.0].into_iter().enumerate() {
        let b = idx::leg(k);
        let (xt, xc, xp) = (at(b + idx::THIGH), at(b + idx::SHANK), at(b + idx::PEDAL));
        let (tt, tc, tp) = (x[b + idx::TH_T], x[b + idx::TH_C], x[b + idx::TH_P]);
        push(sub(xp, add(xw, e(tw, side * p.r_p))));
        push(sub(xc, add(xp, e(tp, p.r_c))));
        welds.push(tp - tc);
        push(sub(xt, add(add(xc, e(tc, p.l_c - p.r_c)), e(tt, p.r_t))));
        push(sub(joint, add(xt, e(tt, p.l_t - p.r_t))));
    }
    rows.extend(welds);
    rows
}

/// λ of the joint-by-joint formulation: the least-squares (here exact) solution of Cᵀλ = f.
fn joint_lambda(p: &Params, x: &[f64; NX], reaction: &DVector<f64>) -> DVector<f64> {
    let seeds: [Jet<NX, f64>; NX] = std::array::from_fn(|i| Jet::variable(x[i], i, 0.0));
    let rows = joint_residual(p, &seeds);
    assert_eq!(rows.len(), NC);
    assert!(joint_residual(p, x).iter().all(|r| r.abs() < 1e-12));
    let c = DMatrix::from_fn(NC, NX, |r, i| rows[r].g[i]);
    let lambda = (&c * c.transpose()).cholesky().unwrap().solve(&(&c * reaction));
    // The reaction must lie in the span of Cᵀ: that is what the equations of motion say.
    assert!((c.transpose() * &lambda - reaction).amax() < 1e-7 * (1.0 + reaction.amax()));
    lambda
}

#[test]
fn saddle_and_pin_forces_match_a_joint_by_joint_formulation() {
    let (model, _) = model_and_mass();
    let p = &model.params;
    for (q, qd, tau) in states(12) {
        let lambda = joint_lambda(p, &kinematics(p, q, qd).unwrap().x, &reaction(&model, q, qd, tau));
        let e = model.evaluate(q, qd, tau).unwrap();
        let f = model.frame(q).unwrap();
        // Rows 4..6 hold the hip–saddle contact: λ is the saddle's force on the hip.
        let saddle = [lambda[4], lambda[5]];
        let normal = saddle[0] * f.saddle_normal.x + saddle[1] * f.saddle_normal.y;
        let tangential = saddle[0] * f.saddle_tangent.x + saddle[1] * f.saddle_tangent.y;
        assert!(
            (normal - e.saddle.f_saddle).abs() < 1e-6,
            "{normal} vs {}",
            e.saddle.f_saddle
        );
        assert!((tangential - e.saddle.f_saddle_t).abs() < 1e-6);
        let pins = model.pin_forces(q, qd, tau).unwrap();
        for (k, first_row) in [8usize, 16].into_iter().enumerate() {
            assert!((lambda[first_row] - pins[k].x).abs() < 1e-6, "pin {k} x");
            assert!((lambda[first_row + 1] - pins[k].y).abs() < 1e-6, "pin {k} y");
            let push = lambda[first_row] * f.legs[k].shank_dir.x + lambda[first_row + 1] * f.legs[k].shank_dir.y;
            assert!((push - e.pedal_forces[k]).abs() < 1e-6);
        }
    }
}

#[test]
fn saddle_pedals_and_ground_carry_the_weight_at_rest() {
    let (model, _) = model_and_mass();
    let p = model.params.clone();
    let rider_weight = p.g * (p.m_h + p.m_b + 2.0 * (p.m_t + p.m_c + p.m_p));
    let total_weight = rider_weight + p.g * (p.m_w + p.m_s);
    for theta_w in [0.0, 1.0, 2.0, 4.0] {
        let (q, qd, tau) = ([theta_w, -0.05, -0.05, 0.0], [0.0; 4], [0.0; 3]);
        let k = kinematics(&p, q, qd).unwrap();
        let qdd = model.accelerations(q, qd, tau).unwrap();
        let lambda = joint_lambda(&p, &k.x, &reaction(&model, q, qd, tau));
        // Released from rest the bodies accelerate: each balance carries Σ m a_y.
        let dy = model.dynamics(q, qd).unwrap();
        let lift = |i: usize, m: f64| m * dy.coordinate_acceleration(i, &qdd);
        let mut rider_lift = lift(idx::X_H + 1, p.m_h) + lift(idx::X_B + 1, p.m_b);
        for kk in 0..2 {
            let b = idx::leg(kk);
            rider_lift +=
                lift(b + idx::THIGH + 1, p.m_t) + lift(b + idx::SHANK + 1, p.m_c) + lift(b + idx::PEDAL + 1, p.m_p);
        }
        let frame_lift = lift(idx::X_W + 1, p.m_w) + lift(idx::X_S + 1, p.m_s);
        let pins = model.pin_forces(q, qd, tau).unwrap();
        let saddle_y = lambda[5];
        assert!((saddle_y + pins[0].y + pins[1].y - rider_weight - rider_lift).abs() < 1e-6);
        let ground_y = lambda[1];
        assert!((ground_y - total_weight - rider_lift - frame_lift).abs() < 1e-6);
        // The saddle carries most of the rider; the feet press the pedals.
        let e = model.evaluate(q, qd, tau).unwrap();
        assert!((470.0..530.0).contains(&e.saddle.f_saddle), "{}", e.saddle.f_saddle);
        assert!(e.pedal_forces.iter().all(|&f| f > 0.0), "{:?}", e.pedal_forces);
        assert!((e.saddle.f_paper - p.m_h * p.g).abs() < 0.05 * p.m_h * p.g);
    }
}

#[test]
fn swapping_the_legs_by_half_a_crank_turn_mirrors_everything() {
    let model = Model::new(Params::default()).unwrap();
    for (q, qd, tau) in states(10) {
        let q2 = [q[0] + std::f64::consts::PI, q[1], q[2], q[3]];
        let tau2 = [tau[0], tau[2], tau[1]];
        let (a, b) = (
            model.evaluate(q, qd, tau).unwrap(),
            model.evaluate(q2, qd, tau2).unwrap(),
        );
        for i in 0..4 {
            assert!((a.qdd[i] - b.qdd[i]).abs() < 1e-9 * (1.0 + a.qdd[i].abs()));
        }
        assert!((a.pedal_forces[0] - b.pedal_forces[1]).abs() < 1e-8);
        assert!((a.pedal_forces[1] - b.pedal_forces[0]).abs() < 1e-8);
        assert!((a.saddle.f_saddle - b.saddle.f_saddle).abs() < 1e-8);
        let (xa, xb) = (
            coordinates(&model.frame(q).unwrap()),
            coordinates(&model.frame(q2).unwrap()),
        );
        let shift = model.params.r_w * std::f64::consts::PI;
        for j in 0..9 {
            let offset = if j % 3 == 0 { shift } else { 0.0 };
            assert!((xa[idx::leg(0) + j] + offset - xb[idx::leg(1) + j]).abs() < 1e-9);
        }
    }
}

#[test]
fn pedal_forces_are_affine_in_the_torques() {
    let model = Model::new(Params::default()).unwrap();
    for (q, qd, tau) in states(10) {
        let affine = model.pedal_affine(q, qd).unwrap();
        let direct = model.evaluate(q, qd, tau).unwrap().pedal_forces;
        let predicted = affine.eval(&tau);
        for k in 0..2 {
            assert!((direct[k] - predicted[k]).abs() < 1e-8 * (1.0 + direct[k].abs()));
        }
    }
}

#[test]
fn mbp_decomposes_into_its_components() {
    for mbp_force in [unirider::MbpForce::Saddle, unirider::MbpForce::Paper] {
        let model = Model::new(Params {
            mbp_force,
            ..Params::default()
        })
        .unwrap();
        for (q, qd, tau) in states(10) {
            let s = model.evaluate(q, qd, tau).unwrap().saddle;
            let force = if mbp_force == unirider::MbpForce::Saddle {
                s.f_saddle
            } else {
                s.f_paper
            };
            if force <= 0.0 {
                assert!(s.mbp.is_nan());
                continue;
            }
            let sum = s.cp + s.mbp_w + s.mbp_h + s.mbp_b + s.mbp_q;
            assert!((s.mbp - sum).abs() < 1e-9 * (1.0 + s.mbp.abs()), "{} vs {sum}", s.mbp);
            assert!((s.mbp - s.cp - s.tau_s / force).abs() < 1e-12 * (1.0 + s.mbp.abs()));
        }
    }
}

#[test]
fn bad_states_are_errors_not_nans() {
    let model = Model::new(Params::default()).unwrap();
    let err = model
        .accelerations([f64::NAN, 0.0, 0.0, 0.0], [0.0; 4], [0.0; 3])
        .unwrap_err();
    assert!(err.to_string().contains("q[0]"), "{err}");
    let err = model
        .accelerations([0.0; 4], [0.0; 4], [0.0, f64::INFINITY, 0.0])
        .unwrap_err();
    assert!(err.to_string().contains("tau[1]"), "{err}");
    let err = model.step(&State::new([0.0; 4], [0.0; 4]), [0.0; 3], -1.0).unwrap_err();
    assert!(err.to_string().contains("dt"), "{err}");
    let err = model
        .evaluate([0.45 + std::f64::consts::PI, 0.0, 2.5, 0.0], [0.0; 4], [0.0; 3])
        .unwrap_err();
    assert!(err.to_string().contains("cannot reach"), "{err}");
}
