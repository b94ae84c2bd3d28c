//! Exact 3-variable QPs by active-set enumeration: the push-only torque allocation
//! (spec §8.2 step 5) and the environment's "project" pedal mode (spec §6).
//!
//! The problem is `min (τ − t)ᵀ H (τ − t)` over τ ∈ ℝ³ subject to eight linear inequalities
//! `a_rᵀ τ ≥ b_r`: the two pedal rows `G_k τ ≥ min_force − P0_k` and the six bounds
//! `±τ_i ≥ −τmax_i`. With three variables the optimum lies on at most three independent
//! active constraints, so enumerating the 1 + 8 + 28 + 56 subsets (fewer: the two bounds of one
//! torque are never active together), solving each equality-constrained QP and keeping the
//! first one that is primal feasible with non-negative multipliers (a KKT point, hence the
//! global optimum of this strictly convex QP) is exact. Subsets are visited by size, so the
//! common cases (nothing or one constraint active) cost a handful of flops.
//!
//! When the pedal rows cannot both hold within the bounds, the answer minimises the larger
//! pedal shortfall `s = max_k (min_force − P_k)` over the box first (a piecewise-linear
//! problem, solved exactly on the vertices of the box cut by the plane `P_L = P_R`), then the
//! QP distance to the target with both rows relaxed by `s`: the lexicographic choice that
//! spec §6 asks for ("minimise the violation, then closeness").

use crate::physics::pedals::PedalAffine;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Allocation {
    pub tau: [f64; 3],
    /// Both pedal constraints and the bounds hold (to round-off).
    pub feasible: bool,
    /// How far the pedal constraints are violated at the answer (N, ≥ 0; 0 when feasible).
    pub violation: f64,
}

/// Number of inequality rows: two pedals, then (+τ0, −τ0, +τ1, −τ1, +τ2, −τ2) bounds.
const ROWS: usize = 8;
/// Largest bound used for an infinite `tau_max` (the enumeration needs a bounded box).
const HUGE_BOUND: f64 = 1e9;

type V3 = [f64; 3];

fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The inequality rows `a_rᵀ τ ≥ b_r`, with a flag for rows that take part.
#[derive(Clone, Copy)]
struct Rows {
    a: [V3; ROWS],
    b: [f64; ROWS],
    used: [bool; ROWS],
}

impl Rows {
    /// Bound rows never appear twice for one torque in an active set.
    fn compatible(i: usize, j: usize) -> bool {
        !(i >= 2 && j >= 2 && (i - 2) / 2 == (j - 2) / 2)
    }

    fn feasible(&self, tau: &V3, tol: &[f64; ROWS]) -> bool {
        (0..ROWS).all(|r| !self.used[r] || dot(&self.a[r], tau) >= self.b[r] - tol[r])
    }
}

/// Inverse of a symmetric positive definite 3×3 matrix by Cholesky; None if not SPD.
fn spd_inverse(h: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let mut s = h[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > 1e-14 * h[i][i].abs().max(f64::MIN_POSITIVE)) || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    // Columns of H⁻¹ by forward/back substitution on unit vectors.
    let mut inv = [[0.0; 3]; 3];
    for c in 0..3 {
        let mut y = [0.0; 3];
        for i in 0..3 {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for i in (0..3).rev() {
            let mut s = y[i];
            for k in i + 1..3 {
                s -= l[k][i] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for r in 0..3 {
            inv[r][c] = y[r];
        }
    }
    inv.iter().flatten().all(|v| v.is_finite()).then_some(inv)
}

/// A usable SPD Hessian and its inverse: the given one symmetrised, regularised if it is
/// singular, or diag(1/τmax²) when it is unusable (non-finite).
fn usable_hessian(hessian: &[[f64; 3]; 3], tmax: &V3) -> ([[f64; 3]; 3], [[f64; 3]; 3]) {
    let sym: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (hessian[i][j] + hessian[j][i])));
    if sym.iter().flatten().all(|v| v.is_finite()) {
        if let Some(inv) = spd_inverse(&sym) {
            return (sym, inv);
        }
        let trace = (sym[0][0].abs() + sym[1][1].abs() + sym[2][2].abs()).max(f64::MIN_POSITIVE);
        let mut reg = sym;
        for (i, row) in reg.iter_mut().enumerate() {
            row[i] += 1e-9 * trace;
        }
        if let Some(inv) = spd_inverse(&reg) {
            return (reg, inv);
        }
    }
    // A zero bound pins that torque anyway; 1 N·m keeps the diagonal finite.
    let diag = |v: &dyn Fn(f64) -> f64| -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| if i == j { v(tmax[i].max(1.0)) } else { 0.0 }))
    };
    (diag(&|t| 1.0 / (t * t)), diag(&|t| t * t))
}

/// The least larger pedal shortfall `s = max_k (b_k − a_kᵀτ)` over the box, and where.
///
/// `max(f_L, f_R)` is convex piecewise linear, so its minimum over the box lies on a vertex of
/// the box subdivided by the plane f_L = f_R: a box corner or a point where that plane cuts a
/// box edge. Rows not in use count as −∞.
fn least_shortfall(rows: &Rows, tmax: &V3) -> (f64, V3) {
    let shortfall = |tau: &V3| -> f64 {
        let mut s = f64::NEG_INFINITY;
        for k in 0..2 {
            if rows.used[k] {
                s = s.max(rows.b[k] - dot(&rows.a[k], tau));
            }
        }
        s
    };
    let mut best = (f64::INFINITY, [0.0; 3]);
    let mut consider = |tau: V3| {
        let s = shortfall(&tau);
        if s < best.0 {
            best = (s, tau);
        }
    };
    let sign = |bit: usize| if bit == 1 { 1.0 } else { -1.0 };
    for corner in 0..8 {
        consider(std::array::from_fn(|i| sign((corner >> i) & 1) * tmax[i]));
    }
    if rows.used[0] && rows.used[1] {
        let d: V3 = std::array::from_fn(|i| rows.a[0][i] - rows.a[1][i]);
        let e = rows.b[0] - rows.b[1];
        for free in 0..3 {
            if d[free].abs() <= 1e-300 {
                continue;
            }
            let others: Vec<usize> = (0..3).filter(|&i| i != free).collect();
            for corner in 0..4 {
                let mut tau = [0.0; 3];
                for (bit, &i) in others.iter().enumerate() {
                    tau[i] = sign((corner >> bit) & 1) * tmax[i];
                }
                let rest: f64 = others.iter().map(|&i| d[i] * tau[i]).sum();
                let x = (e - rest) / d[free];
                if x.is_finite() && x.abs() <= tmax[free] {
                    tau[free] = x;
                    consider(tau);
                }
            }
        }
    }
    best
}

/// det of a 3×3 matrix, by cofactors along the first row.
fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// The next k-subset of 0..n after `idx` (ascending indices) in lexicographic order; false
/// after the last.
fn next_subset(idx: &mut [usize], n: usize) -> bool {
    let k = idx.len();
    let Some(i) = (0..k).rev().find(|&i| idx[i] < n - k + i) else {
        return false;
    };
    idx[i] += 1;
    for j in i + 1..k {
        idx[j] = idx[j - 1] + 1;
    }
    true
}

/// The multipliers μ of an active set `set` of rows (1 to 3): the solution of the Gram
/// system `Σ_s gram(r, s) μ_s = res_r` (r, s in the set), None where it is near singular.
/// Cramer's rule: the system is at most 3×3 and well conditioned once its determinant passes.
fn multipliers(set: &[usize], gram: impl Fn(usize, usize) -> f64, res: &[f64; ROWS]) -> Option<V3> {
    match *set {
        [r] => {
            let g = gram(r, r);
            (g > 1e-300).then(|| [res[r] / g, 0.0, 0.0])
        }
        [r, s] => {
            let (grr, grs, gss) = (gram(r, r), gram(r, s), gram(s, s));
            let det = grr * gss - grs * grs;
            (det > 1e-10 * grr * gss && det.is_finite()).then(|| {
                [
                    (gss * res[r] - grs * res[s]) / det,
                    (grr * res[s] - grs * res[r]) / det,
                    0.0,
                ]
            })
        }
        [_, _, _] => {
            let m: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| gram(set[i], set[j])));
            let det = det3(&m);
            if !(det > 1e-10 * m[0][0] * m[1][1] * m[2][2]) || !det.is_finite() {
                return None;
            }
            Some(std::array::from_fn(|c| {
                let mut mc = m;
                for (i, row) in mc.iter_mut().enumerate() {
                    row[c] = res[set[i]];
                }
                det3(&mc) / det
            }))
        }
        _ => None,
    }
}

/// Solves the QP on `rows` by active-set enumeration (module doc): the active sets of 1, 2,
/// then 3 used rows (no two bounds of one torque), each in lexicographic order; the first KKT
/// point wins. None when no subset gives a feasible point (only possible through round-off in a
/// degenerate feasible set).
fn enumerate(h: &[[f64; 3]; 3], hinv: &[[f64; 3]; 3], target: &V3, rows: &Rows, tol: &[f64; ROWS]) -> Option<V3> {
    if rows.feasible(target, tol) {
        return Some(*target);
    }
    let mv = |v: &V3| -> V3 { std::array::from_fn(|i| dot(&hinv[i], v)) };
    let w: [V3; ROWS] = std::array::from_fn(|r| mv(&rows.a[r]));
    let gram = |r: usize, s: usize| dot(&rows.a[r], &w[s]);
    // Residual of row r at the target: positive where the target violates it.
    let res: [f64; ROWS] = std::array::from_fn(|r| rows.b[r] - dot(&rows.a[r], target));
    let cost = |tau: &V3| {
        let d: V3 = std::array::from_fn(|i| tau[i] - target[i]);
        (0..3).map(|i| d[i] * dot(&h[i], &d)).sum::<f64>()
    };
    let mut used = [0usize; ROWS];
    let mut n = 0;
    for r in (0..ROWS).filter(|&r| rows.used[r]) {
        used[n] = r;
        n += 1;
    }
    let mu_tol = 1e-12;
    let mut fallback: Option<(f64, V3)> = None;
    for k in 1..=n.min(3) {
        let mut idx = [0, 1, 2];
        loop {
            let set: [usize; 3] = std::array::from_fn(|i| used[idx[i.min(k - 1)]]);
            let set = &set[..k];
            let compatible = (0..k).all(|i| (i + 1..k).all(|j| Rows::compatible(set[i], set[j])));
            let mu = if compatible { multipliers(set, gram, &res) } else { None };
            if let Some(mu) = mu {
                let mut tau = *target;
                for (&r, &m) in set.iter().zip(&mu) {
                    for i in 0..3 {
                        tau[i] += m * w[r][i];
                    }
                }
                if rows.feasible(&tau, tol) {
                    if mu[..k].iter().all(|&m| m >= -mu_tol * m.abs().max(1.0)) {
                        return Some(tau);
                    }
                    let c = cost(&tau);
                    if fallback.is_none_or(|(best, _)| c < best) {
                        fallback = Some((c, tau));
                    }
                }
            }
            if !next_subset(&mut idx[..k], n) {
                break;
            }
        }
    }
    fallback.map(|(_, tau)| tau)
}

/// min (τ − target)ᵀ H (τ − target)  s.t.  P0 + Gτ ≥ min_force (both feet), |τ_i| ≤ tau_max_i.
/// When no τ satisfies both, returns the bounded τ minimising the pedal violation (then the
/// closest to target among those), with feasible = false.
///
/// Never panics and never returns NaN: non-finite targets count as 0, non-finite or
/// non-positive bounds as 0 (that torque is pinned), a pedal row with non-finite entries is
/// ignored (and the answer marked infeasible), an unusable Hessian is regularised.
pub fn push_only(
    hessian: &[[f64; 3]; 3],
    target: &[f64; 3],
    pedals: &PedalAffine,
    min_force: f64,
    tau_max: &[f64; 3],
) -> Allocation {
    let tmax: V3 = tau_max.map(|t| if t > 0.0 { t.min(HUGE_BOUND) } else { 0.0 });
    let target: V3 = std::array::from_fn(|i| if target[i].is_finite() { target[i] } else { 0.0 });
    let min_force = if min_force.is_finite() { min_force } else { 0.0 };
    let mut sane = true;

    let mut rows = Rows {
        a: [[0.0; 3]; ROWS],
        b: [0.0; ROWS],
        used: [true; ROWS],
    };
    for k in 0..2 {
        let finite = pedals.p0[k].is_finite() && pedals.g[k].iter().all(|v| v.is_finite());
        rows.used[k] = finite;
        sane &= finite;
        if finite {
            rows.a[k] = pedals.g[k];
            rows.b[k] = min_force - pedals.p0[k];
        }
    }
    for i in 0..3 {
        let mut up = [0.0; 3];
        up[i] = 1.0;
        rows.a[2 + 2 * i] = up;
        rows.b[2 + 2 * i] = -tmax[i];
        rows.a[3 + 2 * i] = up.map(|v| -v);
        rows.b[3 + 2 * i] = -tmax[i];
    }
    let scale = tmax.iter().fold(1.0f64, |m, &t| m.max(t));
    let tol: [f64; ROWS] = std::array::from_fn(|r| {
        1e-9 * (1.0 + rows.b[r].abs() + rows.a[r].iter().map(|v| v.abs()).sum::<f64>() * scale)
    });

    // The common case: the target already keeps both feet pushing within the bounds.
    if sane && rows.feasible(&target, &tol) {
        return Allocation {
            tau: target,
            feasible: true,
            violation: 0.0,
        };
    }
    // Phase 1: can both feet push within the bounds?
    let (shortfall, least_violating) = least_shortfall(&rows, &tmax);
    let relaxed = shortfall > tol[0].min(tol[1]);
    if relaxed {
        for k in 0..2 {
            rows.b[k] -= shortfall;
        }
    }
    let (h, hinv) = usable_hessian(hessian, &tmax);
    let tau = enumerate(&h, &hinv, &target, &rows, &tol).unwrap_or(least_violating);
    // Round-off can leave a bound exceeded by an ulp: clamp, then measure the result.
    let tau: V3 = std::array::from_fn(|i| {
        if tau[i].is_finite() {
            tau[i].clamp(-tmax[i], tmax[i])
        } else {
            0.0
        }
    });
    let mut violation: f64 = 0.0;
    for k in 0..2 {
        if rows.used[k] {
            let force = pedals.p0[k] + dot(&pedals.g[k], &tau);
            violation = violation.max(min_force - force);
        }
    }
    let feasible = sane && !relaxed;
    let violation = if feasible { 0.0 } else { violation.max(0.0) };
    Allocation {
        tau,
        feasible,
        violation,
    }
}

#[cfg(test)]
mod tests;
