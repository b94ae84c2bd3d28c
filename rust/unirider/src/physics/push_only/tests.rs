//! The QPs' tests: KKT points that beat random feasible ones, the closed-form cases
//! (a feasible target, one active pedal, a box under a diagonal Hessian), infeasible pedals, a
//! pedal beyond reach and degenerate inputs.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const TMAX: V3 = [150.0, 150.0, 150.0];

fn diag_hessian() -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 / (TMAX[i] * TMAX[i]) } else { 0.0 }))
}

fn pedals(p0: [f64; 2], g: [[f64; 3]; 2]) -> PedalAffine {
    PedalAffine { p0, g }
}

fn cost(h: &[[f64; 3]; 3], tau: &V3, t: &V3) -> f64 {
    let d: V3 = std::array::from_fn(|i| tau[i] - t[i]);
    (0..3).map(|i| d[i] * dot(&h[i], &d)).sum()
}

/// Checks KKT at a feasible answer: 2H(τ − t) = Σ μ_r a_r over the active rows with μ ≥ 0,
/// by non-negative least squares over the (≤ 8) active rows via enumeration of supports.
fn assert_kkt(h: &[[f64; 3]; 3], t: &V3, p: &PedalAffine, min_force: f64, tau: &V3) {
    let grad: V3 = std::array::from_fn(|i| {
        let d: V3 = std::array::from_fn(|j| tau[j] - t[j]);
        2.0 * dot(&h[i], &d)
    });
    let mut active: Vec<V3> = Vec::new();
    for k in 0..2 {
        let force = p.p0[k] + dot(&p.g[k], tau);
        assert!(force >= min_force - 1e-6, "pedal {k}: {force} < {min_force}");
        if force - min_force < 1e-6 {
            active.push(p.g[k]);
        }
    }
    for i in 0..3 {
        assert!(tau[i].abs() <= TMAX[i] + 1e-9);
        let mut e = [0.0; 3];
        if TMAX[i] - tau[i] < 1e-7 {
            e[i] = -1.0;
            active.push(e);
        } else if tau[i] + TMAX[i] < 1e-7 {
            e[i] = 1.0;
            active.push(e);
        }
    }
    let gnorm = dot(&grad, &grad).sqrt();
    if gnorm < 1e-12 {
        return;
    }
    // Is grad in the cone of the active normals? Try every support of ≤ 3 rows.
    let n = active.len();
    let mut best = f64::INFINITY;
    for mask in 0u32..(1 << n) {
        let set: Vec<&V3> = (0..n).filter(|&i| mask >> i & 1 == 1).map(|i| &active[i]).collect();
        if set.len() > 3 {
            continue;
        }
        let a = nalgebra::DMatrix::from_fn(3, set.len(), |r, c| set[c][r]);
        let g = nalgebra::DVector::from_column_slice(&grad);
        let mu = if set.is_empty() {
            nalgebra::DVector::zeros(0)
        } else {
            match a.clone().svd(true, true).solve(&g, 1e-12) {
                Ok(m) => m,
                Err(_) => continue,
            }
        };
        if mu.iter().any(|&m| m < -1e-9 * gnorm.max(1.0)) {
            continue;
        }
        let r = if set.is_empty() { g.norm() } else { (a * mu - g).norm() };
        best = best.min(r);
    }
    assert!(best < 1e-6 * gnorm.max(1e-9), "KKT residual {best} (|grad| {gnorm})");
}

fn random_problem(rng: &mut Xoshiro256PlusPlus) -> ([[f64; 3]; 3], V3, PedalAffine) {
    let m: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
    let mut h = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            h[i][j] = (0..3).map(|k| m[k][i] * m[k][j]).sum::<f64>() + if i == j { 0.05 } else { 0.0 };
        }
    }
    let t: V3 = std::array::from_fn(|_| rng.random_range(-250.0..250.0));
    let g: [[f64; 3]; 2] = std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-3.0..3.0)));
    let p = pedals([rng.random_range(-300.0..300.0), rng.random_range(-300.0..300.0)], g);
    (h, t, p)
}

#[test]
fn random_feasible_problems_satisfy_kkt_and_beat_random_feasible_points() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut checked = 0;
    for _ in 0..3000 {
        let (h, t, p) = random_problem(&mut rng);
        let out = push_only(&h, &t, &p, 5.0, &TMAX);
        assert!(out.tau.iter().all(|v| v.is_finite()));
        if !out.feasible {
            continue;
        }
        checked += 1;
        assert_eq!(out.violation, 0.0);
        assert_kkt(&h, &t, &p, 5.0, &out.tau);
        let best = cost(&h, &out.tau, &t);
        for _ in 0..50 {
            let delta: V3 = std::array::from_fn(|_| rng.random_range(-5.0..5.0));
            let other: V3 = std::array::from_fn(|i| out.tau[i] + delta[i]);
            let ok = other.iter().zip(&TMAX).all(|(v, m)| v.abs() <= *m)
                && (0..2).all(|k| p.p0[k] + dot(&p.g[k], &other) >= 5.0);
            if ok {
                assert!(cost(&h, &other, &t) >= best * (1.0 - 1e-9) - 1e-12);
            }
        }
    }
    assert!(checked > 1000, "{checked}");
}

#[test]
fn a_feasible_target_is_returned_unchanged() {
    let p = pedals([50.0, 40.0], [[0.1, 2.0, -1.0], [0.2, -1.0, 2.0]]);
    let out = push_only(&diag_hessian(), &[3.0, 1.0, 2.0], &p, 0.0, &TMAX);
    assert_eq!(
        out,
        Allocation {
            tau: [3.0, 1.0, 2.0],
            feasible: true,
            violation: 0.0
        }
    );
}

#[test]
fn one_pedal_active_is_the_projection_onto_its_plane() {
    // H = I, one violated row g·τ ≥ b: τ = t + (b − g·t) g / |g|².
    let h = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let p = pedals([-10.0, 100.0], [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    let out = push_only(&h, &[1.0, 2.0, 3.0], &p, 0.0, &TMAX);
    assert!(out.feasible);
    assert!(
        (out.tau[1] - 10.0).abs() < 1e-12 && out.tau[0] == 1.0 && out.tau[2] == 3.0,
        "{out:?}"
    );
}

#[test]
fn targets_outside_the_bounds_are_clipped_under_a_diagonal_hessian() {
    let p = pedals([500.0, 500.0], [[0.0; 3]; 2]);
    let out = push_only(&diag_hessian(), &[400.0, -300.0, 20.0], &p, 0.0, &TMAX);
    assert!(out.feasible);
    assert_eq!(out.tau, [150.0, -150.0, 20.0]);
}

#[test]
fn infeasible_pedals_minimise_the_shortfall_within_bounds() {
    // P_L = 10 + τ1, P_R = 10 − τ1 − 200: at best both fall 95 short at τ1 = −100.
    let p = pedals([10.0, -190.0], [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]);
    let out = push_only(&diag_hessian(), &[7.0, 30.0, -4.0], &p, 5.0, &TMAX);
    assert!(!out.feasible);
    assert!((out.violation - 95.0).abs() < 1e-6, "{out:?}");
    assert!((out.tau[1] + 100.0).abs() < 1e-6, "{out:?}");
    // The free torques stay at the target.
    assert!(
        (out.tau[0] - 7.0).abs() < 1e-6 && (out.tau[2] + 4.0).abs() < 1e-6,
        "{out:?}"
    );
}

#[test]
fn one_pedal_beyond_reach_saturates_its_best_torque() {
    // P_L = −1000 + τ2 cannot reach 0 within |τ2| ≤ 150: τ2 = 150, shortfall 850.
    let p = pedals([-1000.0, 50.0], [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]);
    let out = push_only(&diag_hessian(), &[0.0, 0.0, 0.0], &p, 0.0, &TMAX);
    assert!(!out.feasible);
    assert!(
        (out.tau[2] - 150.0).abs() < 1e-9 && (out.violation - 850.0).abs() < 1e-6,
        "{out:?}"
    );
}

#[test]
fn degenerate_inputs_never_panic_or_give_nan() {
    let zero_rows = pedals([-5.0, 3.0], [[0.0; 3]; 2]);
    let parallel = pedals([-5.0, -5.0], [[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]]);
    let opposite = pedals([0.0, 0.0], [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]);
    let nan_row = pedals([f64::NAN, 10.0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let singular_h = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
    let nan_h = [[f64::NAN; 3]; 3];
    for p in [zero_rows, parallel, opposite, nan_row] {
        for h in [diag_hessian(), singular_h, nan_h] {
            for t in [[0.0; 3], [1e6, -1e6, 3.0], [f64::NAN, 1.0, f64::INFINITY]] {
                for tmax in [TMAX, [0.0, 150.0, f64::INFINITY], [f64::NAN, -1.0, 1.0]] {
                    let out = push_only(&h, &t, &p, 5.0, &tmax);
                    assert!(out.tau.iter().all(|v| v.is_finite()), "{out:?}");
                    assert!(out.violation.is_finite() && out.violation >= 0.0);
                }
            }
        }
    }
    // Parallel rows: τ0 + τ1 ≥ 5 binds, (2τ0 + 2τ1 ≥ 10 is the same plane).
    let out = push_only(
        &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        &[0.0; 3],
        &parallel,
        0.0,
        &TMAX,
    );
    assert!(
        out.feasible && (out.tau[0] - 2.5).abs() < 1e-9 && (out.tau[1] - 2.5).abs() < 1e-9,
        "{out:?}"
    );
    // Opposite rows with zero margin: the feasible set is the plane τ0 = 0.
    let out = push_only(&diag_hessian(), &[40.0, 1.0, 2.0], &opposite, 0.0, &TMAX);
    assert!(out.feasible && out.tau[0].abs() < 1e-9 && out.tau[1] == 1.0, "{out:?}");
    // ... and with a positive margin there is none: both fall 5 N short at τ0 = 0.
    let out = push_only(&diag_hessian(), &[40.0, 1.0, 2.0], &opposite, 5.0, &TMAX);
    assert!(
        !out.feasible && (out.violation - 5.0).abs() < 1e-9 && out.tau[0].abs() < 1e-9,
        "{out:?}"
    );
}
