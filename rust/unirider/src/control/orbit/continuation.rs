//! Orbits at any speed: the first guesses (the trims, or an orbit at another speed resampled),
//! the fixed ladder of speeds that faster orbits continue along, and the cache.

use std::f64::consts::TAU;
use std::sync::{Arc, LazyLock};

use super::options::OrbitOptions;
use super::problem::{Ends, Nodes, Problem};
use super::result::{assemble, Orbit};
use crate::control::cache::{self, Cache};
use crate::control::linearize::NS;
use crate::control::trim::TrimTable;
use crate::error::{check_finite, Error, Result};
use crate::physics::dynamics::NU;
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;

/// The wheel speeds (rad/s) orbits are solved at: below, the trims are the ride.
pub const ORBIT_SPEEDS: std::ops::RangeInclusive<f64> = 1.0..=100.0;

/// Refuses a wheel speed outside [`ORBIT_SPEEDS`] as [`orbit`] does, without solving anything.
pub fn check_speed(omega: f64) -> Result<()> {
    check_finite("omega", &[omega])?;
    if !ORBIT_SPEEDS.contains(&omega) {
        return Err(Error::Input(format!(
            "omega = {omega} rad/s: orbits are solved for wheel speeds 1 to 100 rad/s (below that the \
             trims are the ride: use the trim LQR)"
        )));
    }
    Ok(())
}

/// The lowest ω the trims serve as a first guess at; faster orbits continue from slower ones.
const TRIM_SEED_MAX: f64 = 8.0;
/// The largest speed increment of one continuation step [rad/s].
const CONTINUATION_STEP: f64 = 5.0;

/// Orbits of every (parameters, options, ω) solved, for exact hits. Sized to keep what one
/// evaluation solves between its batches of 128 riders: the suite's 36 held-out bodies at the
/// `track` grid speeds the planner rides orbits at (2.5 to 6.7 rad/s) hold about 200 MB, mostly
/// the steps' sensitivities; at 64 MB each batch solved them again.
static ORBITS: LazyLock<Cache<Orbit>> = LazyLock::new(|| Cache::new(256 << 20));

/// The nodes of the half orbit at ω from a full orbit at another speed (or a trim-built one):
/// the same states and torques at the same crank phase, rates rescaled by ω / ω_seed.
fn resample(seed: &Orbit, omega: f64, m: usize, n: usize) -> Nodes {
    let ratio = omega / seed.omega;
    let at = |phase: f64| -> ([f64; NS], [f64; NU]) {
        let u = phase * seed.n as f64;
        let i = (u.floor() as usize).min(seed.n - 1);
        let s = u - i as f64;
        let lerp = |a: f64, b: f64| a + s * (b - a);
        let mut x = [0.0; NS];
        for a in 0..NQ {
            x[a] = lerp(seed.q[i][a], seed.q[i + 1][a]);
            x[NQ + a] = lerp(seed.qd[i][a], seed.qd[i + 1][a]) * ratio;
        }
        x[idx::TH_W] = TAU * phase;
        let next = (i + 1) % seed.n;
        let tau = std::array::from_fn(|u| lerp(seed.tau[i][u], seed.tau[next][u]));
        (x, tau)
    };
    let (x, tau) = (0..m).map(|k| at(k as f64 / n as f64)).unzip();
    Nodes { x, tau }
}

/// A first guess from the trims at ω: the trim posture at each node's crank angle.
fn from_trims(model: &Model, omega: f64, m: usize, n: usize) -> Result<Nodes> {
    let table = TrimTable::shared(model, omega, 72)?;
    let mut nodes = Nodes {
        x: Vec::new(),
        tau: Vec::new(),
    };
    for k in 0..m {
        let theta_w = TAU * k as f64 / n as f64;
        let trim = table.at(theta_w);
        let slope = table.slope(theta_w);
        let mut x = [0.0; NS];
        for a in 0..NQ {
            x[a] = trim.q[a];
            x[NQ + a] = slope[a] * omega;
        }
        nodes.x.push(x);
        nodes.tau.push(trim.tau);
    }
    Ok(nodes)
}

/// Solves the orbit at ω from the given first guess (no cache).
fn solve_from(
    model: &Model,
    o: &OrbitOptions,
    omega: f64,
    start: impl FnOnce(usize, usize) -> Result<Nodes>,
) -> Result<Orbit> {
    let n = o.steps(omega);
    let m = n / 2;
    let dt = TAU / omega / n as f64;
    let problem = Problem {
        model,
        o: *o,
        h: dt / o.substeps as f64,
        m,
        tau_max: model.params.tau_max(),
        ends: Ends::HalfTurn,
    };
    let (pt, iterations) = problem.solve(start(m, n)?).map_err(|e| match e {
        Error::State(msg) if msg.starts_with("orbit QP") => Error::Input(format!(
            "no orbit at ω = {omega:?} rad/s: its subproblem failed ({msg}) with the margins pedal_min = {} N, \
             saddle_min = {} N, cp_max = {} m, reach_max = {}: lower them",
            o.pedal_min, o.saddle_min, o.cp_max, o.reach_max
        )),
        e => e,
    })?;
    assemble(model, o, omega, n, dt, &pt, iterations)
}

/// The speed an orbit at ω continues from: the highest multiple of [`CONTINUATION_STEP`]
/// below ω, None at or below [`TRIM_SEED_MAX`] (the trims are the first guess there).
fn ladder_below(omega: f64) -> Option<f64> {
    if omega <= TRIM_SEED_MAX {
        return None;
    }
    Some(CONTINUATION_STEP * ((omega / CONTINUATION_STEP).ceil() - 1.0))
}

/// The periodic orbit at wheel speed ω [rad/s] with options `o`, cached per (parameters,
/// options, ω). Above the trims' reach an orbit continues from the one on a fixed ladder of
/// speeds (multiples of 5 rad/s) just below it, which is solved (and cached) the same way:
/// 25 rad/s climbs 5 → 10 → 15 → 20 → 25 once, and every later speed starts from the cached
/// rung below it. A fixed ladder rather than the nearest orbit solved so far makes the
/// result independent of what was asked before. The orbit may be infeasible (`feasible`
/// false: the margins cannot be met at this speed); an error means no orbit could be evaluated.
pub fn orbit(model: &Model, omega: f64, o: &OrbitOptions) -> Result<Arc<Orbit>> {
    check_speed(omega)?;
    o.validate(model)?;
    ORBITS.get_or_build(
        cache::key(model, &[o.key().as_slice(), &[omega]].concat()),
        || match ladder_below(omega) {
            None => solve_from(model, o, omega, |m, n| from_trims(model, omega, m, n)),
            Some(below) => orbit_continued(model, &*orbit(model, below, o)?, omega, o),
        },
    )
}

/// The orbit at ω continued from `seed`, an orbit at another speed (no cache): what a new
/// speed costs once the rung below it is cached.
pub fn orbit_continued(model: &Model, seed: &Orbit, omega: f64, o: &OrbitOptions) -> Result<Orbit> {
    check_finite("omega", &[omega])?;
    o.validate(model)?;
    solve_from(model, o, omega, |m, n| Ok(resample(seed, omega, m, n)))
}

/// The orbit at ω solved from the trims alone (no continuation, no cache): for measurements.
pub fn orbit_from_trims(model: &Model, omega: f64, o: &OrbitOptions) -> Result<Orbit> {
    check_finite("omega", &[omega])?;
    o.validate(model)?;
    solve_from(model, o, omega, |m, n| from_trims(model, omega, m, n))
}
