//! The half orbit (or a transient onto an orbit) as a nonlinear program: its decision variables
//! (the nodes), the exactly quadratic objective, the defects and violations, and the ℓ1 merit
//! that weighs them.

use std::f64::consts::PI;

use rayon::prelude::*;

use super::options::OrbitOptions;
use super::step::{eval_step, StepEval, NC};
use crate::control::linearize::NS;
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::kinematics::idx;
use crate::physics::model::Model;

/// Scales of the variables in the subproblems: angles [rad], rates [rad/s], torques [N·m].
pub(super) const X_SCALE: [f64; NS] = [0.1, 0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 1.0];
pub(super) const TAU_SCALE: f64 = 10.0;
/// Scales of the constraints: forces [N], cp [m], leg span [fraction of its length].
pub(super) const C_SCALE: [f64; NC] = [100.0, 100.0, 100.0, 0.01, 0.01, 0.01, 0.01];
/// Weight of the ℓ1 penalty on the scaled defects and violations (the objective is O(1)).
pub(super) const PENALTY: f64 = 1e3;

/// The decision variables of the half orbit: m nodes of (x_k, τ_k).
#[derive(Clone, Debug)]
pub(super) struct Nodes {
    pub(super) x: Vec<[f64; NS]>,
    pub(super) tau: Vec<[f64; NU]>,
}

/// Where the last node's step must land: the first state half a turn on.
pub(super) fn half_turn(x: &[f64; NS]) -> [f64; NS] {
    let mut y = *x;
    y[idx::TH_W] += PI;
    y
}

/// How the nodes are tied at their ends.
#[derive(Clone, Copy, Debug)]
pub(super) enum Ends {
    /// A half orbit: the last step lands on the first node half a turn on, θw = 0 there.
    HalfTurn,
    /// A transient: the first node is `start`, the last step lands on `end`.
    Fixed { start: [f64; NS], end: [f64; NS] },
}

/// The problem at one speed.
pub(super) struct Problem<'a> {
    pub(super) model: &'a Model,
    pub(super) o: OrbitOptions,
    /// The RK4 sub-step [s].
    pub(super) h: f64,
    /// Nodes of the half orbit (n / 2).
    pub(super) m: usize,
    pub(super) tau_max: [f64; NU],
    pub(super) ends: Ends,
}

/// Values of the merit's parts at an iterate, with the step evaluations behind them.
pub(super) struct Point {
    pub(super) nodes: Nodes,
    pub(super) steps: Vec<StepEval>,
    pub(super) objective: f64,
    /// Σ |scaled defect| + Σ max(0, −scaled constraint).
    pub(super) infeasibility: f64,
    pub(super) max_defect: f64,
    pub(super) max_violation: f64,
}

impl Problem<'_> {
    /// The exactly quadratic objective: cp² at the nodes and torques², scaled, per node.
    fn objective(&self, nodes: &Nodes) -> f64 {
        let mut f = 0.0;
        let r = self.model.params.R;
        for k in 0..self.m {
            let cp = r * (nodes.x[k][idx::TH_H] - nodes.x[k][idx::TH_S]) / self.o.cp_max;
            f += self.o.cp_weight * cp * cp;
            for u in 0..NU {
                let t = nodes.tau[k][u] / self.tau_max[u];
                f += t * t;
            }
        }
        f / self.m as f64
    }

    /// Where node k's step must land: the next node, or for the last the first half a turn on
    /// (or the transient's end).
    pub(super) fn target(&self, nodes: &Nodes, k: usize) -> [f64; NS] {
        match self.ends {
            _ if k + 1 < self.m => nodes.x[k + 1],
            Ends::HalfTurn => half_turn(&nodes.x[0]),
            Ends::Fixed { end, .. } => end,
        }
    }

    /// Every step of the nodes evaluated (in parallel), and the merit's parts at them.
    pub(super) fn evaluate(&self, nodes: Nodes) -> Result<Point> {
        interrupt::poll()?;
        let steps = (0..self.m)
            .into_par_iter()
            .map(|k| eval_step(self.model, &self.o, &nodes.x[k], &nodes.tau[k], self.h))
            .collect::<Result<Vec<_>>>()?;
        interrupt::poll()?;
        let (mut infeasibility, mut max_defect, mut max_violation) = (0.0, 0.0f64, 0.0f64);
        for (k, st) in steps.iter().enumerate() {
            let target = self.target(&nodes, k);
            for i in 0..NS {
                let d = (st.next[i] - target[i]).abs();
                max_defect = max_defect.max(d);
                infeasibility += d / X_SCALE[i];
            }
            for c in &st.c {
                for j in 0..NC {
                    let v = (-c[j]).max(0.0);
                    max_violation = max_violation.max(v / C_SCALE[j]);
                    infeasibility += v / C_SCALE[j];
                }
            }
            for u in 0..NU {
                let over = (nodes.tau[k][u].abs() - self.tau_max[u]).max(0.0);
                infeasibility += over / TAU_SCALE;
            }
        }
        Ok(Point {
            objective: self.objective(&nodes),
            nodes,
            steps,
            infeasibility,
            max_defect,
            max_violation,
        })
    }

    /// The ℓ1 exact-penalty merit.
    pub(super) fn merit(&self, pt: &Point) -> f64 {
        pt.objective + PENALTY * pt.infeasibility
    }
}
