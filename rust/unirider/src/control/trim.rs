//! Push-only trims (spec §8.2 step 1) and their periodic table over the crank circle.
//!
//! A trim at wheel speed ω and crank angle θw holds the posture `φ = θh − θs = 0`, `θb = 0`
//! with `q̇ = [ω, 0, 0, 0]`. For a saddle angle θs the three conditions `θ̈s = θ̈h = θ̈b = 0`
//! fix the three torques (q̈ is affine in τ, eq. 27), which leaves one free parameter, θs,
//! and one residual, θ̈w(θs). The trim is the root of θ̈w with both pedal forces at least
//! [`TRIM_PEDAL_MARGIN`] (the least torque among several roots); where no root keeps both
//! feet pushing (the dead windows), the admissible θs with the least |θ̈w|, marked inexact;
//! where no θs at all keeps both feet pushing (high speeds), the θs with the largest smaller
//! pedal force.

use std::f64::consts::TAU;
use std::sync::{Arc, LazyLock};

use crate::control::cache::{self, Cache, Footprint};

use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::{Jet, Real};
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;
use crate::physics::pedals::pedal_forces;

/// Least pedal force of a trim [N] (spec §8.2 step 1).
pub const TRIM_PEDAL_MARGIN: f64 = 20.0;
/// Saddle angles searched for a trim [rad]; the trims of the default rider lie near −0.05.
const SEARCH: (f64, f64) = (-0.3, 0.3);
const GRID_STEP: f64 = 0.01;

/// A trim at wheel speed ω and crank angle θw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trim {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub tau: [f64; 3],
    pub qdd: [f64; NQ],
    pub pedal_forces: [f64; 2],
    pub f_saddle: f64,
    /// q̈ = 0 holds with both pedal forces ≥ the margin; false in the dead windows.
    pub exact: bool,
}

/// One member of the trim family at saddle angle θs: torques that hold the saddle, hip and
/// body still, and what they leave for the wheel and the feet.
#[derive(Clone, Copy, Debug)]
struct Member<S> {
    tau: [S; NU],
    wheel_acceleration: S,
    pedal: [S; 2],
}

impl Member<f64> {
    fn least_pedal(&self) -> f64 {
        self.pedal[0].min(self.pedal[1])
    }
    fn torque_norm(&self) -> f64 {
        self.tau.iter().map(|t| t * t).sum::<f64>().sqrt()
    }
}

/// Solves the 3×3 system `m x = rhs` by Cramer's rule (generic: it runs on jets too).
fn solve3<S: Real>(m: &[[S; 3]; 3], rhs: &[S; 3]) -> Option<[S; 3]> {
    let det3 = |a: &[[S; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let det = det3(m);
    let scale: f64 = m.iter().flatten().map(|v| v.re().abs()).fold(0.0, f64::max);
    if !(det.re().abs() > 1e-12 * scale.powi(3)) {
        return None;
    }
    Some(std::array::from_fn(|c| {
        let mut mc = *m;
        for i in 0..3 {
            mc[i][c] = rhs[i];
        }
        det3(&mc) / det
    }))
}

/// The trim posture at saddle angle θs.
fn posture<S: Real>(theta_w: f64, theta_s: S) -> [S; NQ] {
    [S::cst(theta_w), theta_s, theta_s, S::zero()]
}

fn member<S: Real>(model: &Model, omega: f64, theta_w: f64, theta_s: S) -> Option<Member<S>> {
    let p = &model.params;
    let qd = [S::cst(omega), S::zero(), S::zero(), S::zero()];
    let dy = Dynamics::new(p, model.mass(), posture(theta_w, theta_s), qd).ok()?;
    let free = dy.qdd(&[S::zero(); NU]);
    let per_torque = dy.qdd_per_torque();
    // θ̈s = θ̈h = θ̈b = 0 (rows 1..4 of q̈ = q̈(0) + ∂q̈/∂τ τ).
    let m: [[S; 3]; 3] = std::array::from_fn(|r| per_torque[r + 1]);
    let rhs: [S; 3] = std::array::from_fn(|r| -free[r + 1]);
    let tau = solve3(&m, &rhs)?;
    let qdd = dy.qdd(&tau);
    let pedal = pedal_forces(&dy, p, &qdd, &tau);
    Some(Member {
        tau,
        wheel_acceleration: qdd[0],
        pedal,
    })
}

fn member_f64(model: &Model, omega: f64, theta_w: f64, theta_s: f64) -> Option<Member<f64>> {
    member::<f64>(model, omega, theta_w, theta_s)
        .filter(|m| m.tau.iter().chain(&m.pedal).all(|v| v.is_finite()) && m.wheel_acceleration.is_finite())
}

/// θs where θ̈w = 0 inside a sign-changing bracket: Newton on exact jet derivatives,
/// safeguarded by bisection.
fn wheel_root(model: &Model, omega: f64, theta_w: f64, mut lo: f64, mut hi: f64) -> Option<f64> {
    let f_lo = member_f64(model, omega, theta_w, lo)?.wheel_acceleration;
    let mut x = 0.5 * (lo + hi);
    for _ in 0..60 {
        let j = member::<Jet<1>>(model, omega, theta_w, Jet::variable(x, 0, 0.0))?;
        let (f, df) = (j.wheel_acceleration.v, j.wheel_acceleration.g[0]);
        if !f.is_finite() {
            return None;
        }
        if (f < 0.0) == (f_lo < 0.0) {
            lo = x;
        } else {
            hi = x;
        }
        if f.abs() < 1e-12 || hi - lo < 1e-13 {
            return Some(x);
        }
        let newton = x - f / df;
        x = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    Some(x)
}

/// Where `g(θs) = least pedal force − margin` crosses zero inside [lo, hi] (bisection).
fn margin_edge(model: &Model, omega: f64, theta_w: f64, mut lo: f64, mut hi: f64) -> f64 {
    let g = |s: f64| {
        member_f64(model, omega, theta_w, s).map_or(f64::NEG_INFINITY, |m| m.least_pedal() - TRIM_PEDAL_MARGIN)
    };
    let g_lo_ok = g(lo) >= 0.0;
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if (g(mid) >= 0.0) == g_lo_ok {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // The admissible end of the final bracket.
    if g_lo_ok {
        lo
    } else {
        hi
    }
}

/// The members of the trim family on the grid of saddle angles searched (None where the legs
/// cannot reach the pedals or the system is singular).
type Grid = [(f64, Option<Member<f64>>)];

/// Both feet push with at least the trim's margin.
fn admissible(m: &Member<f64>) -> bool {
    m.least_pedal() >= TRIM_PEDAL_MARGIN - 1e-9
}

/// The trim at wheel speed ω and crank angle θw (module doc for the rule).
pub fn solve_trim(model: &Model, omega: f64, theta_w: f64) -> Result<Trim> {
    check_finite("omega", &[omega])?;
    check_finite("theta_w", &[theta_w])?;
    let count = ((SEARCH.1 - SEARCH.0) / GRID_STEP).round() as usize;
    let grid: Vec<_> = (0..=count)
        .map(|i| {
            let s = SEARCH.0 + i as f64 * GRID_STEP;
            (s, member_f64(model, omega, theta_w, s))
        })
        .collect();
    if let Some(theta_s) = exact_trim(model, omega, theta_w, &grid) {
        return finish(model, omega, theta_w, theta_s, true);
    }
    if let Some(theta_s) = least_wheel_acceleration(model, omega, theta_w, &grid) {
        return finish(model, omega, theta_w, theta_s, false);
    }
    let theta_s = most_pedal_force(model, omega, theta_w, &grid)?;
    finish(model, omega, theta_w, theta_s, false)
}

/// The rule's first case, exact trims: roots of θ̈w that keep both feet pushing; the least
/// torque wins.
fn exact_trim(model: &Model, omega: f64, theta_w: f64, grid: &Grid) -> Option<f64> {
    let mut best: Option<(f64, f64)> = None; // (torque norm, θs)
    for pair in grid.windows(2) {
        let ((a, Some(ma)), (b, Some(mb))) = (&pair[0], &pair[1]) else {
            continue;
        };
        if (ma.wheel_acceleration < 0.0) == (mb.wheel_acceleration < 0.0) {
            continue;
        }
        let Some(root) = wheel_root(model, omega, theta_w, *a, *b) else {
            continue;
        };
        let Some(m) = member_f64(model, omega, theta_w, root) else {
            continue;
        };
        if admissible(&m) && best.is_none_or(|(n, _)| m.torque_norm() < n) {
            best = Some((m.torque_norm(), root));
        }
    }
    best.map(|(_, theta_s)| theta_s)
}

/// Its second case, a dead window: the admissible θs with the least |θ̈w|, on the edges of
/// the admissible intervals (|θ̈w| has no interior minimum there without a root) or at
/// admissible grid points when an interval runs to the end of the search range.
fn least_wheel_acceleration(model: &Model, omega: f64, theta_w: f64, grid: &Grid) -> Option<f64> {
    let mut candidates: Vec<f64> = Vec::new();
    for pair in grid.windows(2) {
        let ok = |m: &Option<Member<f64>>| m.as_ref().is_some_and(admissible);
        let (oa, ob) = (ok(&pair[0].1), ok(&pair[1].1));
        if oa != ob {
            candidates.push(margin_edge(model, omega, theta_w, pair[0].0, pair[1].0));
        }
    }
    candidates.extend(
        grid.iter()
            .filter(|(_, m)| m.as_ref().is_some_and(admissible))
            .map(|(s, _)| *s),
    );
    candidates
        .into_iter()
        .filter_map(|s| {
            member_f64(model, omega, theta_w, s)
                .filter(admissible)
                .map(|m| (m.wheel_acceleration.abs(), s))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, theta_s)| theta_s)
}

/// Its third case, where no θs keeps both feet pushing: the largest smaller pedal force
/// (golden-section refinement around the best grid point).
fn most_pedal_force(model: &Model, omega: f64, theta_w: f64, grid: &Grid) -> Result<f64> {
    let Some(&(s0, _)) = grid
        .iter()
        .filter(|(_, m)| m.is_some())
        .max_by(|a, b| a.1.unwrap().least_pedal().total_cmp(&b.1.unwrap().least_pedal()))
    else {
        return Err(Error::State(format!(
            "no trim posture at ω = {omega:?} rad/s, θw = {theta_w:.4} rad: the legs cannot reach the pedals for any θs in [{}, {}]",
            SEARCH.0, SEARCH.1
        )));
    };
    let least = |s: f64| member_f64(model, omega, theta_w, s).map_or(f64::NEG_INFINITY, |m| m.least_pedal());
    let (mut lo, mut hi) = (s0 - GRID_STEP, s0 + GRID_STEP);
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (x1, x2) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
        if least(x1) >= least(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let refined = 0.5 * (lo + hi);
    Ok(if least(refined) >= least(s0) { refined } else { s0 })
}

fn finish(model: &Model, omega: f64, theta_w: f64, theta_s: f64, exact: bool) -> Result<Trim> {
    let m = member_f64(model, omega, theta_w, theta_s).ok_or_else(|| {
        Error::State(format!(
            "trim at θw = {theta_w:.4} rad, θs = {theta_s:.4} rad is singular"
        ))
    })?;
    let q = posture(theta_w, theta_s);
    let qd = [omega, 0.0, 0.0, 0.0];
    let e = model.evaluate(q, qd, m.tau)?;
    Ok(Trim {
        q,
        qd,
        tau: m.tau,
        qdd: e.qdd,
        pedal_forces: e.pedal_forces,
        f_saddle: e.saddle.f_saddle,
        exact,
    })
}

/// Trims at n equally spaced crank angles, interpolated periodically in θw.
#[derive(Clone, Debug)]
pub struct TrimTable {
    pub omega: f64,
    pub trims: Vec<Trim>,
}

/// Trim tables of every (parameters, ω, n) in use: 64 MiB hold about 4000 tables of the
/// default 72 crank angles.
static TABLES: LazyLock<Cache<TrimTable>> = LazyLock::new(|| Cache::new(64 << 20));

impl Footprint for TrimTable {
    fn bytes(&self) -> usize {
        std::mem::size_of::<TrimTable>() + self.trims.capacity() * std::mem::size_of::<Trim>()
    }
}

/// Periodic cubic (Catmull–Rom) interpolation of an n-entry table at crank angle θw,
/// continuous across the table's seams: the four entries it reads and their weights, found once
/// and applied to every column (the index arithmetic, a floating-point remainder and four
/// integer ones, costs more than a column's few products).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PeriodicCubic {
    /// The entries i − 1, i, i + 1, i + 2 (mod n), i the interval θw lies in.
    at: [usize; 4],
    /// Hermite weights of the value and of its derivative in s ∈ [0, 1), for p1, m1, p2, m2.
    value: [f64; 4],
    slope: [f64; 4],
    /// The table's step in θw.
    h: f64,
}

impl PeriodicCubic {
    pub(crate) fn new(n: usize, theta_w: f64) -> PeriodicCubic {
        let h = TAU / n as f64;
        let u = theta_w.rem_euclid(TAU) / h;
        let i = (u.floor() as usize).min(n - 1);
        let s = u - i as f64;
        let at = [-1, 0, 1, 2].map(|k: isize| (i as isize + k).rem_euclid(n as isize) as usize);
        let (s2, s3) = (s * s, s * s * s);
        let value = [
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        ];
        let slope = [
            6.0 * s2 - 6.0 * s,
            3.0 * s2 - 4.0 * s + 1.0,
            -6.0 * s2 + 6.0 * s,
            3.0 * s2 - 2.0 * s,
        ];
        PeriodicCubic { at, value, slope, h }
    }

    /// The interval's first entry i.
    pub(crate) fn entry(&self) -> usize {
        self.at[1]
    }

    /// Column `value(entry)` interpolated at θw.
    pub(crate) fn value(&self, value: impl Fn(usize) -> f64) -> f64 {
        let ([p0, p1, p2, p3], w) = (self.at.map(value), &self.value);
        let (m1, m2) = (0.5 * (p2 - p0), 0.5 * (p3 - p1));
        w[0] * p1 + w[1] * m1 + w[2] * p2 + w[3] * m2
    }

    /// The column's θw-derivative at θw.
    pub(crate) fn slope(&self, value: impl Fn(usize) -> f64) -> f64 {
        let ([p0, p1, p2, p3], w) = (self.at.map(value), &self.slope);
        let (m1, m2) = (0.5 * (p2 - p0), 0.5 * (p3 - p1));
        (w[0] * p1 + w[1] * m1 + w[2] * p2 + w[3] * m2) / self.h
    }
}

impl TrimTable {
    /// The table for (parameters, ω, n), built once and cached process-wide.
    pub fn new(model: &Model, omega: f64, n: usize) -> Result<TrimTable> {
        Ok((*Self::shared(model, omega, n)?).clone())
    }

    /// The cached table itself (no copy).
    pub fn shared(model: &Model, omega: f64, n: usize) -> Result<Arc<TrimTable>> {
        check_finite("omega", &[omega])?;
        if n < 4 {
            return Err(Error::Input(format!("a trim table needs n >= 4 crank angles, got {n}")));
        }
        TABLES.get_or_build(cache::key(model, &[omega, n as f64]), || {
            let trims = (0..n)
                .map(|i| {
                    interrupt::poll()?;
                    solve_trim(model, omega, TAU * i as f64 / n as f64)
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(TrimTable { omega, trims })
        })
    }

    /// Crank angle of entry i.
    pub fn angle(&self, i: usize) -> f64 {
        TAU * i as f64 / self.trims.len() as f64
    }

    /// The trim posture/torques at crank angle θw (any real θw; periodic interpolation).
    pub fn at(&self, theta_w: f64) -> Trim {
        let (t, w) = (&self.trims, PeriodicCubic::new(self.trims.len(), theta_w));
        let cubic = |f: &dyn Fn(&Trim) -> f64| w.value(|i| f(&t[i]));
        let i = w.entry();
        Trim {
            q: self.posture_with(&w, theta_w),
            qd: t[i].qd,
            tau: std::array::from_fn(|u| cubic(&|x| x.tau[u])),
            qdd: std::array::from_fn(|a| cubic(&|x| x.qdd[a])),
            pedal_forces: std::array::from_fn(|k| cubic(&|x| x.pedal_forces[k])),
            f_saddle: cubic(&|x| x.f_saddle),
            exact: t[i].exact && t[(i + 1) % t.len()].exact,
        }
    }

    /// The trim posture at θw, [`TrimTable::at`]'s q alone, without interpolating the torques,
    /// accelerations and forces: the reward's reference and the planner's cost read it.
    pub fn posture_at(&self, theta_w: f64) -> [f64; NQ] {
        self.posture_with(&PeriodicCubic::new(self.trims.len(), theta_w), theta_w)
    }

    fn posture_with(&self, w: &PeriodicCubic, theta_w: f64) -> [f64; NQ] {
        let cubic = |a: usize| w.value(|i| self.trims[i].q[a]);
        [theta_w, cubic(1), cubic(2), cubic(3)]
    }

    /// dq*/dθw at θw (1 for θw itself): times ω, the reference velocity of the trim posture.
    pub fn slope(&self, theta_w: f64) -> [f64; NQ] {
        let w = PeriodicCubic::new(self.trims.len(), theta_w);
        let mut d = [1.0, 0.0, 0.0, 0.0];
        for (a, da) in d.iter_mut().enumerate().skip(1) {
            *da = w.slope(|i| self.trims[i].q[a]);
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    fn model() -> Model {
        Model::new(Params::default()).unwrap()
    }

    #[test]
    fn exact_trims_are_equilibria_with_both_feet_pushing() {
        let m = model();
        for omega in [0.0, 4.0] {
            let table = TrimTable::new(&m, omega, 36).unwrap();
            let mut inexact = Vec::new();
            for (i, t) in table.trims.iter().enumerate() {
                assert_eq!(t.q[2], t.q[1], "φ = 0");
                assert_eq!(t.q[3], 0.0);
                assert_eq!(t.qd, [omega, 0.0, 0.0, 0.0]);
                // Independently of the solver: q̈ from the model at the trim's torques.
                let qdd = m.accelerations(t.q, t.qd, t.tau).unwrap();
                assert!(qdd[1..].iter().all(|a| a.abs() < 1e-9), "{qdd:?}");
                assert!(t.pedal_forces.iter().all(|&p| p >= TRIM_PEDAL_MARGIN - 1e-6), "{t:?}");
                if t.exact {
                    assert!(qdd[0].abs() < 1e-9, "{qdd:?}");
                    assert!((-0.06..=-0.035).contains(&t.q[1]), "θs* = {}", t.q[1]);
                    assert!(t.tau.iter().all(|x| x.abs() <= 13.0), "{:?}", t.tau);
                    assert!((470.0..=515.0).contains(&t.f_saddle), "{}", t.f_saddle);
                } else {
                    inexact.push(table.angle(i));
                }
            }
            // The dead windows: near 0.3–0.6 rad and the same + π, nowhere else.
            assert!(!inexact.is_empty(), "ω = {omega}: no dead window");
            for a in inexact {
                let a = a % std::f64::consts::PI;
                assert!((0.1..0.7).contains(&a), "ω = {omega}: inexact trim at {a}");
            }
        }
    }

    #[test]
    fn the_table_interpolates_its_entries_periodically() {
        let table = TrimTable::new(&model(), 4.0, 72).unwrap();
        for i in [0, 5, 71] {
            let t = table.at(table.angle(i) + 4.0 * TAU);
            assert!((t.q[1] - table.trims[i].q[1]).abs() < 1e-12);
            assert!((t.tau[1] - table.trims[i].tau[1]).abs() < 1e-9);
        }
        // Mirror symmetry of the legs: the trim half a turn later swaps the thigh torques.
        let (a, b) = (table.at(1.0), table.at(1.0 + std::f64::consts::PI));
        assert!((a.q[1] - b.q[1]).abs() < 1e-9 && (a.tau[1] - b.tau[2]).abs() < 1e-6);
        let slope = table.slope(2.0);
        let fd = (table.at(2.0 + 1e-6).q[1] - table.at(2.0 - 1e-6).q[1]) / 2e-6;
        assert!((slope[1] - fd).abs() < 1e-6, "{} vs {fd}", slope[1]);
        assert!(TrimTable::new(&model(), f64::NAN, 72).is_err());
        assert!(TrimTable::new(&model(), 1.0, 2).is_err());
    }

    #[test]
    fn at_the_papers_speed_no_posture_keeps_both_feet_pushing_everywhere() {
        let m = model();
        let bad = (0..12)
            .filter(|i| {
                let t = solve_trim(&m, 10.0 * std::f64::consts::PI, TAU * *i as f64 / 12.0).unwrap();
                t.pedal_forces[0].min(t.pedal_forces[1]) < TRIM_PEDAL_MARGIN - 1e-6
            })
            .count();
        assert!(bad >= 4, "{bad} of 12 crank angles without a push-only posture");
    }
}
