//! One control step of an orbit on jets seeded on its 11 inputs (x_k, τ_k): the step map, its
//! exact sensitivities and the constraints (with their gradients) at each of its sub-steps.

use super::options::OrbitOptions;
use crate::control::linearize::{InputMatrix, StateMatrix, NS};
use crate::error::{Error, Result};
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::{Jet, Real};
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;
use crate::physics::pedals::pedal_forces;
use crate::physics::saddle::saddle_contact;

/// Seeds of a step's jets: the state (8) and the held torques (3).
pub(super) const NZ: usize = NS + NU;
/// Constraints at every sub-step: P_L, P_R, f_saddle, cp_max − cp, cp_max + cp, reach L, R.
pub(super) const NC: usize = 7;

/// One step's value and exact derivatives, and the constraints at each of its sub-steps.
pub(super) struct StepEval {
    pub(super) next: [f64; NS],
    pub(super) a: StateMatrix,
    pub(super) b: InputMatrix,
    /// Constraint values at each sub-step start and at the step's end (≥ 0 when met), unscaled.
    pub(super) c: Vec<[f64; NC]>,
    /// Their gradients with respect to (x_k, τ_k).
    pub(super) dc: Vec<[[f64; NZ]; NC]>,
}

/// The constraints at one sub-step (≥ 0 when met), unscaled, in the order of [`NC`].
fn constraints<S: Real>(model: &Model, o: &OrbitOptions, dy: &Dynamics<S>, qdd: &[S; NQ], tau: &[S; NU]) -> [S; NC] {
    let p = &model.params;
    let pedal = pedal_forces(dy, p, qdd, tau);
    let f = &dy.kin.frame;
    let f_saddle = saddle_contact(dy, p, qdd, tau).dot(f.saddle_normal);
    let cp = (f.q[idx::TH_H] - f.q[idx::TH_S]) * p.R;
    let reach = |k: usize| {
        let d = f.hip_joint - f.legs[k].pedal;
        S::cst(o.reach_max) - d.dot(d).sqrt() / (p.l_c + p.l_t)
    };
    [
        pedal[0] - o.pedal_min,
        pedal[1] - o.pedal_min,
        f_saddle - o.saddle_min,
        S::cst(o.cp_max) - cp,
        cp + o.cp_max,
        reach(0),
        reach(1),
    ]
}

/// The RK4 sub-steps of one control step on jets seeded on (x, τ): the step map, its exact
/// Jacobians and the constraints at each sub-step start.
pub(super) fn eval_step(model: &Model, o: &OrbitOptions, x: &[f64; NS], tau: &[f64; NU], h: f64) -> Result<StepEval> {
    type J = Jet<NZ, f64>;
    let p = &model.params;
    let tj: [J; NU] = std::array::from_fn(|u| J::variable(tau[u], NS + u, 0.0));
    let mut s: [J; NS] = std::array::from_fn(|i| J::variable(x[i], i, 0.0));
    let rate = |s: &[J; NS]| -> Result<([J; NS], Dynamics<J>, [J; NQ])> {
        let q: [J; NQ] = std::array::from_fn(|i| s[i]);
        let qd: [J; NQ] = std::array::from_fn(|i| s[NQ + i]);
        let dy = Dynamics::new(p, model.mass(), q, qd)?;
        let qdd = dy.qdd(&tj);
        Ok((
            std::array::from_fn(|i| if i < NQ { qd[i] } else { qdd[i - NQ] }),
            dy,
            qdd,
        ))
    };
    let (mut c, mut dc) = (Vec::with_capacity(o.substeps + 1), Vec::with_capacity(o.substeps + 1));
    for _ in 0..o.substeps {
        let (k1, dy, qdd) = rate(&s)?;
        let cj = constraints(model, o, &dy, &qdd, &tj);
        c.push(cj.map(|v| v.v));
        dc.push(cj.map(|v| v.g));
        let ahead = |k: &[J; NS], f: f64| -> [J; NS] { std::array::from_fn(|i| s[i] + k[i] * f) };
        let (k2, ..) = rate(&ahead(&k1, h / 2.0))?;
        let (k3, ..) = rate(&ahead(&k2, h / 2.0))?;
        let (k4, ..) = rate(&ahead(&k3, h))?;
        s = std::array::from_fn(|i| s[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0));
    }
    // The step's end under its own torques: the forces just before the next step's switch.
    let (_, dy, qdd) = rate(&s)?;
    let cj = constraints(model, o, &dy, &qdd, &tj);
    c.push(cj.map(|v| v.v));
    dc.push(cj.map(|v| v.g));
    let next = s.map(|v| v.v);
    if !next
        .iter()
        .chain(s.iter().flat_map(|v| v.g.iter()))
        .all(|v| v.is_finite())
    {
        return Err(Error::State(format!("the step from x = {x:?} is not finite")));
    }
    let a = StateMatrix::from_fn(|r, col| s[r].g[col]);
    let b = InputMatrix::from_fn(|r, col| s[r].g[NS + col]);
    Ok(StepEval { next, a, b, c, dc })
}
