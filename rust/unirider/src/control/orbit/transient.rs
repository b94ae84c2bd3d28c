//! A transient onto an orbit: from a given start (the paper's upright one), the torques held
//! over `steps` control steps of the orbit's own `dt_control` that end on a state of the orbit,
//! with margins (both feet pushing, seated, cp on the saddle, legs within reach: the caller's,
//! often the physics' rather than the orbit's) met at every sub-step and the torques within the
//! model's limits.
//!
//! The same nonlinear program as the half orbit, with its ends fixed instead of closed
//! (`problem::Ends::Fixed`): the first node is the start, the last step lands on the orbit's
//! state at the crank angle the wheel reaches turning at ω from the start, and the objective
//! is the orbit's (cp², then torque²), the solve stopping at the first feasible point (a
//! transient is wanted for its feasibility). A start far from the orbit is reached by
//! continuation in the start ([`transient`]); multiple shooting lets each rung start from
//! nodes that are not yet dynamically consistent.

use std::f64::consts::TAU;

use super::options::OrbitOptions;
use super::problem::{Ends, Nodes, Point, Problem};
use super::result::{split, Orbit, DEFECT_TOLERANCE};
use crate::control::linearize::NS;
use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;

/// The longest transient solved, in control steps (20 s at 10 ms).
pub const MAX_TRANSIENT_STEPS: usize = 2000;

/// A transient from a start onto an orbit; see the module doc.
#[derive(Clone, Debug)]
pub struct Transient {
    pub dt_control: f64,
    pub substeps: usize,
    /// The state at each step, `steps + 1` rows, as the torques replayed from the start reach
    /// them (plain f64, as `Model.simulate` does it); the last is on the orbit within `end_miss`.
    /// Fewer rows when the replay left the model's reach (legs that cannot reach their pedals:
    /// a transient that did not converge), `end_miss` then infinite.
    pub q: Vec<[f64; NQ]>,
    pub qd: Vec<[f64; NQ]>,
    /// Torques held over each step [N·m].
    pub tau: Vec<[f64; NU]>,
    /// At the start of every physics sub-step (steps · substeps samples).
    pub pedal_forces: Vec<[f64; 2]>,
    pub f_saddle: Vec<f64>,
    pub cp: Vec<f64>,
    /// The orbit's state the transient ends on (θw unwrapped), and the orbit step it is.
    pub end: [f64; NS],
    pub end_step: usize,
    /// The solved nodes' larger |RK4(x_k, τ_k) − x_{k+1}| [rad, rad/s].
    pub max_defect: f64,
    /// The solved nodes' largest constraint violation, scaled by its unit (forces per 100 N, cp
    /// per cm, span per 1 % of the leg).
    pub max_violation: f64,
    /// The larger |x(steps) − end| of the replay [rad, rad/s]: the defects, grown by the
    /// unstable dynamics (infinite when the replay did not reach the end).
    pub end_miss: f64,
    /// The least margin over the replay's sub-steps, each scaled by its unit (forces per 100 N,
    /// cp per cm, torques per 10 N·m; ≥ 0 when met). A transient rides its margins, so the
    /// replay's drift (`end_miss`) may cross one by a little.
    pub least_margin: f64,
    /// The solved nodes meet every margin and torque limit (to 1e-6 of its unit) and join within
    /// [`DEFECT_TOLERANCE`], and the replay reaches the end.
    pub feasible: bool,
    pub iterations: usize,
}

/// The orbit's state `t` control steps after its first, on any turn (θw unwrapped).
fn orbit_state(orbit: &Orbit, t: i64) -> [f64; NS] {
    let n = orbit.n as i64;
    let (i, turns) = (t.rem_euclid(n) as usize, t.div_euclid(n));
    let mut x: [f64; NS] = std::array::from_fn(|a| if a < NQ { orbit.q[i][a] } else { orbit.qd[i][a - NQ] });
    x[idx::TH_W] += TAU * turns as f64;
    x
}

/// The orbit step the transient ends on: the one whose unwrapped crank angle is nearest the
/// wheel's after `steps` steps at the orbit's mean speed from `theta_w0`.
fn end_step(orbit: &Orbit, theta_w0: f64, steps: usize) -> i64 {
    let reached = theta_w0 + orbit.omega * orbit.dt_control * steps as f64;
    let guess = (reached / TAU * orbit.n as f64).round() as i64;
    (guess - 2..=guess + 2)
        .min_by(|&a, &b| {
            let d = |t: i64| (orbit_state(orbit, t)[idx::TH_W] - reached).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(guess)
}

/// The first guess: the orbit's last `steps` steps before the end (its first node replaced by
/// the start's rung).
fn first_guess(orbit: &Orbit, start: &[f64; NS], end_t: i64, steps: usize) -> Nodes {
    let (mut x, tau): (Vec<[f64; NS]>, Vec<[f64; NU]>) = (0..steps)
        .map(|k| {
            let t = end_t - steps as i64 + k as i64;
            (orbit_state(orbit, t), orbit.tau[t.rem_euclid(orbit.n as i64) as usize])
        })
        .unzip();
    x[0] = *start;
    Nodes { x, tau }
}

/// The transient of `steps` control steps from `start` ([q, q̇]) onto `orbit`, with the margins
/// of `o` (its `max_iterations` per rung too; its discretization is the orbit's), by
/// continuation in the start: from the orbit's own state `steps` steps before the end (where
/// the orbit itself is the transient) the start is moved toward `start` in rungs, each solved
/// from the one before, the rung halved when one fails and widened when one succeeds. A start
/// far from the orbit is rarely solved directly (the SQP stalls on its defects); moved in
/// rungs, each problem starts next to a solution.
///
/// Returns the transient of the farthest rung solved and how far it is, α ∈ [0, 1] (the start
/// reached is `x̄ + α (start − x̄)`; α = 1: `start` itself). An error means none could be
/// evaluated.
pub fn transient(
    model: &Model,
    orbit: &Orbit,
    start: [f64; NS],
    steps: usize,
    o: &OrbitOptions,
) -> Result<(Transient, f64)> {
    check_finite("start", &start)?;
    check_steps(steps)?;
    let o = OrbitOptions {
        n: orbit.n,
        substeps: orbit.substeps,
        ..*o
    };
    o.validate(model)?;
    let end_t = end_step(orbit, start[idx::TH_W], steps);
    let base = orbit_state(orbit, end_t - steps as i64);
    let at = |alpha: f64| -> [f64; NS] { std::array::from_fn(|i| base[i] + alpha * (start[i] - base[i])) };
    let mut guess = first_guess(orbit, &base, end_t, steps);
    let (mut best, _) = solve_fixed(model, &o, orbit, at(0.0), end_t, steps, guess.clone())?;
    let (mut alpha, mut rung) = (0.0, FIRST_RUNG);
    while alpha < 1.0 && rung >= LEAST_RUNG {
        interrupt::poll()?;
        let next = (alpha + rung).min(1.0);
        let mut trial = guess.clone();
        trial.x[0] = at(next);
        match solve_fixed(model, &o, orbit, at(next), end_t, steps, trial) {
            Ok((t, nodes)) if t.feasible => {
                (alpha, best, guess) = (next, t, nodes);
                rung *= 1.5;
            }
            Err(Error::Interrupted) => return Err(Error::Interrupted),
            _ => rung /= 2.0,
        }
    }
    Ok((best, alpha))
}

/// Refuses a transient of `steps` control steps unless 1 ≤ steps ≤ [`MAX_TRANSIENT_STEPS`]:
/// [`transient`]'s check, for callers that solve the orbit first to check before it.
pub fn check_steps(steps: usize) -> Result<()> {
    if (1..=MAX_TRANSIENT_STEPS).contains(&steps) {
        Ok(())
    } else {
        Err(Error::Input(format!(
            "steps = {steps} must be 1 to {MAX_TRANSIENT_STEPS} control steps"
        )))
    }
}

/// The first rung of the continuation, and the least one tried before it gives up.
const FIRST_RUNG: f64 = 0.25;
const LEAST_RUNG: f64 = 1.0 / 64.0;

/// One rung: the transient from `start` solved from `guess`, and its nodes.
fn solve_fixed(
    model: &Model,
    o: &OrbitOptions,
    orbit: &Orbit,
    start: [f64; NS],
    end_t: i64,
    steps: usize,
    guess: Nodes,
) -> Result<(Transient, Nodes)> {
    let end = orbit_state(orbit, end_t);
    let problem = Problem {
        model,
        o: *o,
        h: orbit.dt_control / o.substeps as f64,
        m: steps,
        tau_max: model.params.tau_max(),
        ends: Ends::Fixed { start, end },
    };
    let (pt, iterations) = problem.solve(guess)?;
    let t = replay(model, o, orbit, &pt, start, end, end_t, iterations)?;
    Ok((t, pt.nodes))
}

/// The solved point's torques replayed from the start in plain f64, with their samples and
/// margins, and whether the transient is feasible (the one place that decides it).
#[allow(clippy::too_many_arguments)]
fn replay(
    model: &Model,
    o: &OrbitOptions,
    orbit: &Orbit,
    pt: &Point,
    start: [f64; NS],
    end: [f64; NS],
    end_t: i64,
    iterations: usize,
) -> Result<Transient> {
    let taus = &pt.nodes.tau;
    let p = &model.params;
    let h = orbit.dt_control / o.substeps as f64;
    let (q0, qd0) = split(&start);
    let mut s = State::new(q0, qd0);
    let mut out = Transient {
        dt_control: orbit.dt_control,
        substeps: o.substeps,
        q: vec![q0],
        qd: vec![qd0],
        tau: taus.to_vec(),
        pedal_forces: Vec::with_capacity(taus.len() * o.substeps),
        f_saddle: Vec::with_capacity(taus.len() * o.substeps),
        cp: Vec::with_capacity(taus.len() * o.substeps),
        end,
        end_step: end_t.rem_euclid(orbit.n as i64) as usize,
        max_defect: pt.max_defect,
        max_violation: pt.max_violation,
        end_miss: 0.0,
        least_margin: f64::INFINITY,
        feasible: false,
        iterations,
    };
    let tau_max = p.tau_max();
    'steps: for tau in taus {
        for _ in 0..o.substeps {
            // A transient that did not converge may lead the replay out of the model's reach:
            // the replay ends there (`q` is then shorter than `tau`).
            let Ok(e) = model.evaluate(s.q, s.qd, *tau) else {
                break 'steps;
            };
            let (pf, fs, cp) = (e.pedal_forces, e.saddle.f_saddle, e.saddle.cp);
            let margins = [
                (pf[0] - o.pedal_min) / 100.0,
                (pf[1] - o.pedal_min) / 100.0,
                (fs - o.saddle_min) / 100.0,
                (o.cp_max - cp.abs()) / 0.01,
            ];
            out.least_margin = margins.into_iter().fold(out.least_margin, f64::min);
            out.pedal_forces.push(pf);
            out.f_saddle.push(fs);
            out.cp.push(cp);
            let Ok(next) = model.step(&s, *tau, h) else {
                break 'steps;
            };
            s = next;
        }
        for u in 0..NU {
            out.least_margin = out.least_margin.min((tau_max[u] + 1e-9 - tau[u].abs()) / 10.0);
        }
        out.q.push(s.q);
        out.qd.push(s.qd);
    }
    out.end_miss = if out.q.len() == taus.len() + 1 {
        let last: [f64; NS] = std::array::from_fn(|i| if i < NQ { s.q[i] } else { s.qd[i - NQ] });
        (0..NS).map(|i| (last[i] - end[i]).abs()).fold(0.0, f64::max)
    } else {
        f64::INFINITY
    };
    out.feasible = pt.max_defect <= DEFECT_TOLERANCE && pt.max_violation <= 1e-6 && out.end_miss.is_finite();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::orbit::orbit;
    use crate::physics::params::Params;

    /// From a start on the orbit itself the transient is the orbit: the first guess is already
    /// a solution, and its replay ends where the orbit does.
    #[test]
    fn from_the_orbit_the_transient_is_the_orbit() {
        let model = Model::new(Params::default()).unwrap();
        let o = OrbitOptions::default();
        let orb = orbit(&model, 13.3, &o).unwrap();
        let start = orbit_state(&orb, 0);
        let (tr, alpha) = transient(&model, &orb, start, orb.n, &o).unwrap();
        assert!(tr.feasible, "{tr:?}");
        assert_eq!(alpha, 1.0);
        assert_eq!(tr.end_step, 0);
        assert!(tr.end_miss < 1e-6, "end miss {}", tr.end_miss);
        assert!((tr.end[idx::TH_W] - TAU).abs() < 1e-12);
    }

    /// A start off the orbit (its body leaned 0.05 rad) is brought onto it within a revolution
    /// and a half, every margin met: the replay lands on the orbit's state.
    #[test]
    fn a_leaned_start_is_brought_onto_the_orbit() {
        let model = Model::new(Params::default()).unwrap();
        let o = OrbitOptions::default();
        let orb = orbit(&model, 13.3, &o).unwrap();
        let mut start = orbit_state(&orb, 0);
        start[idx::TH_B] += 0.05;
        let steps = orb.n * 3 / 2;
        let (tr, alpha) = transient(&model, &orb, start, steps, &o).unwrap();
        assert_eq!(alpha, 1.0);
        assert!(
            tr.feasible,
            "least margin {}, defect {}",
            tr.least_margin, tr.max_defect
        );
        assert!(tr.end_miss < 1e-5, "end miss {}", tr.end_miss);
        assert_eq!(tr.q.len(), steps + 1);
        assert_eq!(tr.q[0], split(&start).0);
    }

    #[test]
    fn bad_requests_are_refused_by_name() {
        let model = Model::new(Params::default()).unwrap();
        let o = OrbitOptions::default();
        let orb = orbit(&model, 13.3, &o).unwrap();
        let start = orbit_state(&orb, 0);
        let e = transient(&model, &orb, start, 0, &o).unwrap_err().to_string();
        assert!(e.contains("steps = 0"), "{e}");
        let mut nan = start;
        nan[2] = f64::NAN;
        let e = transient(&model, &orb, nan, 10, &o).unwrap_err().to_string();
        assert!(e.contains("start"), "{e}");
    }
}
