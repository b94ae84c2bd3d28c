//! The pedal rule (spec §6): a foot can only push, so a commanded torque that would make a
//! pedal force negative is changed before it is applied: projected onto the push-only set
//! ("project"), clipped to non-negative thigh torques ("clip", the paper's rule), or applied as
//! commanded ("free", pulling allowed and reported as a violation).
//!
//! The rule is the environment's (its `pedal_mode` option, `EnvConfig`) and, when asked for,
//! `simulate`'s; it is no model parameter: the model computes q̈ and the pedal forces for
//! whatever torque it is given.

use super::push_only::push_only;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::kinematics::NQ;
use crate::physics::params::Params;
use crate::physics::pedals::{pedal_forces, PedalAffine};

crate::named_enum! {
    /// How the "feet only push" rule (spec §6) is enforced. Serialised as its name.
    pub enum PedalMode ("pedal_mode") {
        /// At every physics sub-step, the torques closest to the command with both pedal forces ≥ 0.
        Project = "project",
        /// The paper's literal rule: thigh torques ≥ 0, nothing else.
        Clip = "clip",
        /// No enforcement (analysis only).
        Free = "free",
    }
}

/// The torques actually applied for a command at one state, under the pedal rule.
#[derive(Clone, Copy, Debug)]
pub struct Applied {
    pub tau: [f64; NU],
    /// q̈ under `tau` (RK4's first stage).
    pub qdd: [f64; NQ],
    /// (P_L, P_R) under `tau`.
    pub pedals: [f64; 2],
    /// The rule changed the command.
    pub altered: bool,
    /// Pedal shortfall below 0 N (sum over the feet), N.
    pub violation: f64,
}

impl Applied {
    /// The first evaluation of a torque (`altered`: the rule changed the command to get it).
    pub fn first(tau: [f64; NU], qdd: [f64; NQ], pedals: [f64; 2], altered: bool) -> Applied {
        Applied {
            tau,
            qdd,
            pedals,
            altered,
            violation: shortfall(&pedals),
        }
    }
}

fn shortfall(pedals: &[f64; 2]) -> f64 {
    pedals.iter().map(|p| (-p).max(0.0)).sum()
}

/// A pedal mode with what it needs precomputed for one parameter set.
#[derive(Clone, Copy, Debug)]
pub struct PedalRule {
    pub mode: PedalMode,
    tau_max: [f64; NU],
    /// diag(1/τmax²): the "project" metric (torque errors in units of their limits).
    hessian: [[f64; NU]; NU],
}

impl PedalRule {
    pub fn new(mode: PedalMode, params: &Params) -> PedalRule {
        let tau_max = params.tau_max();
        let mut hessian = [[0.0; NU]; NU];
        for u in 0..NU {
            hessian[u][u] = 1.0 / (tau_max[u] * tau_max[u]);
        }
        PedalRule { mode, tau_max, hessian }
    }

    /// Applies the rule. The pedal forces of the command are checked first (one evaluation);
    /// only when a foot would pull does "project" build P = P0 + Gτ and solve its QP.
    pub fn apply(&self, dy: &Dynamics<f64>, p: &Params, cmd: &[f64; NU]) -> Applied {
        let (tau, altered) = self.first_torque(cmd);
        let qdd = dy.qdd(&tau);
        let pedals = pedal_forces(dy, p, &qdd, &tau);
        let first = Applied::first(tau, qdd, pedals, altered);
        if self.needs_projection(&first) {
            self.project(dy, p, cmd)
        } else {
            first
        }
    }

    /// The torque evaluated first for a command, and whether the rule changed it: the command
    /// ("project", "free") or its thigh torques clipped at 0 ("clip").
    pub fn first_torque(&self, cmd: &[f64; NU]) -> ([f64; NU], bool) {
        match self.mode {
            PedalMode::Clip => {
                let tau = [cmd[0], cmd[1].max(0.0), cmd[2].max(0.0)];
                (tau, tau != *cmd)
            }
            PedalMode::Project | PedalMode::Free => (*cmd, false),
        }
    }

    /// Whether the first torque's evaluation is not the answer: "project" with a foot pulling.
    pub fn needs_projection(&self, first: &Applied) -> bool {
        self.mode == PedalMode::Project && first.violation != 0.0
    }

    /// "project" past its first evaluation: the torques closest to the command with P ≥ 0.
    pub fn project(&self, dy: &Dynamics<f64>, p: &Params, cmd: &[f64; NU]) -> Applied {
        let projection = self.projected_torque(&PedalAffine::new(dy, p), cmd);
        let qdd = dy.qdd(&projection.tau);
        let pedals = pedal_forces(dy, p, &qdd, &projection.tau);
        projection.applied(qdd, pedals)
    }

    /// The QP of "project" on a state's `P = P0 + Gτ` (`env::lanes` builds P0 and G and
    /// evaluates the answer in lanes; the QP is each rider's own).
    pub fn projected_torque(&self, pedals: &PedalAffine, cmd: &[f64; NU]) -> Projection {
        let a = push_only(&self.hessian, cmd, pedals, 0.0, &self.tau_max);
        Projection {
            tau: a.tau,
            altered: (0..NU).any(|u| (a.tau[u] - cmd[u]).abs() > 1e-9 * self.tau_max[u]),
            feasible: a.feasible,
        }
    }
}

/// The torque "project" applies instead of a command, before its evaluation.
#[derive(Clone, Copy, Debug)]
pub struct Projection {
    pub tau: [f64; NU],
    pub altered: bool,
    /// Both pedal forces can be kept ≥ 0.
    pub feasible: bool,
}

impl Projection {
    /// The applied torque with its evaluation (q̈ and the pedal forces under `tau`).
    pub fn applied(self, qdd: [f64; NQ], pedals: [f64; 2]) -> Applied {
        Applied {
            tau: self.tau,
            qdd,
            pedals,
            altered: self.altered,
            // The same measure as the other modes (sum over the feet), not the QP's worst foot.
            violation: if self.feasible { 0.0 } else { shortfall(&pedals) },
        }
    }
}
