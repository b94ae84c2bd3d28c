//! Periodic orbits over one crank revolution (spec §8.3): riding is a periodic motion, not a
//! still posture.
//!
//! An orbit at wheel speed ω is a state x = [q, q̇] and torques held per control step, n steps
//! of `dt_control = (2π/ω)/n`, each integrated by RK4 with `substeps` sub-steps exactly as
//! `Model.simulate` does, that returns after one period to its start with θw + 2π (so the mean
//! wheel speed is exactly ω). Found by direct multiple shooting over the half revolution: the
//! model is symmetric under θw + π with the legs swapped, so the second half is the first with
//! τtL and τtR exchanged, and the shooting closes on `x_{n/2} = x_0 + π e_θw`.
//!
//! Constraints at every physics sub-step (its start, and each step's end under the step's own
//! torques, the instant before they switch): both pedal forces ≥ `pedal_min`, the saddle force ≥
//! `saddle_min`, |cp| ≤ `cp_max`, both legs within `reach_max` of their length, and
//! |τ| ≤ the model's limits. The margins are the robustness (the orbit LQR's survival depends on
//! them, not on the torque); among the orbits that meet them, the objective prefers cp near the
//! saddle's centre, then low torque.
//!
//! Solver: a sequential quadratic program with an ℓ1 exact-penalty merit and a trust region
//! (Fletcher's Sℓ1QP). Each step's sensitivity ∂x_{k+1}/∂(x_k, τ_k) and the constraints'
//! gradients are exact: the RK4 sub-steps run on [`Jet`]s seeded on the step's 11 inputs (the
//! model's nested jets already differentiate q̈). The objective is exactly quadratic, so each
//! subproblem is a convex QP (Gauss–Newton: no constraint curvature), solved by Clarabel, an
//! interior-point conic solver; elastic slacks make every subproblem feasible (a zero step with
//! slacks equal to the violations is a point of it). In floating point the solver can still
//! fail on badly scaled ones, so the contact margins are bounded by the rider's weight
//! ([`OrbitOptions::validate`]) and a failed subproblem is reported with the margins it had.

use std::f64::consts::{PI, TAU};
use std::sync::{Arc, LazyLock};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use rayon::prelude::*;

use super::linearize::{InputMatrix, StateMatrix, NS};
use super::trim::TrimTable;
use super::trim_lqr::CONTROL_PERIOD;
use crate::control::cache::{self, Cache, Footprint};
use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::{Jet, Real};
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;
use crate::physics::pedals::pedal_forces;
use crate::physics::saddle::saddle_contact;

/// Seeds of a step's jets: the state (8) and the held torques (3).
const NZ: usize = NS + NU;
/// Constraints at every sub-step: P_L, P_R, f_saddle, cp_max − cp, cp_max + cp, reach L, R.
const NC: usize = 7;
/// Scales of the variables in the subproblems: angles [rad], rates [rad/s], torques [N·m].
const X_SCALE: [f64; NS] = [0.1, 0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 1.0];
const TAU_SCALE: f64 = 10.0;
/// Scales of the constraints: forces [N], cp [m], leg span [fraction of its length].
const C_SCALE: [f64; NC] = [100.0, 100.0, 100.0, 0.01, 0.01, 0.01, 0.01];
/// Weight of the ℓ1 penalty on the scaled defects and violations (the objective is O(1)).
const PENALTY: f64 = 1e3;
/// An orbit is closed when every step reproduces its successor within this [rad, rad/s].
pub const DEFECT_TOLERANCE: f64 = 1e-9;
/// A closed, feasible orbit is optimal enough when a subproblem predicts less merit reduction
/// than this (relative): the Gauss–Newton steps converge only linearly near the torque limits,
/// and a tighter tolerance there costs over a hundred iterations for digits nobody rides on.
const OPTIMALITY_TOLERANCE: f64 = 1e-6;
/// The lowest ω the trims serve as a first guess at; faster orbits continue from slower ones.
const TRIM_SEED_MAX: f64 = 8.0;
/// The largest speed increment of one continuation step [rad/s].
const CONTINUATION_STEP: f64 = 5.0;

/// The margins and the discretization of an orbit (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitOptions {
    /// Control steps per revolution (even); 0 picks the even n closest to period / 10 ms.
    pub n: usize,
    /// RK4 sub-steps per control step (the environment's 10 ms / 2 ms = 5).
    pub substeps: usize,
    /// Least pedal force of either foot at every sub-step [N].
    pub pedal_min: f64,
    /// Least saddle contact force at every sub-step [N].
    pub saddle_min: f64,
    /// Largest |cp| at every sub-step [m] (at most the saddle's half length).
    pub cp_max: f64,
    /// Largest leg span |J − x_p| / (l_c + l_t) at every sub-step.
    pub reach_max: f64,
    /// Weight of cp² (in units of cp_max) against the torques² (in units of their limits).
    pub cp_weight: f64,
    /// SQP iterations at most per speed.
    pub max_iterations: usize,
}

impl Default for OrbitOptions {
    fn default() -> Self {
        OrbitOptions {
            n: 0,
            substeps: 5,
            pedal_min: 5.0,
            saddle_min: 150.0,
            cp_max: 0.05,
            reach_max: 0.97,
            cp_weight: 1.0,
            max_iterations: 150,
        }
    }
}

impl OrbitOptions {
    pub fn validate(&self, model: &Model) -> Result<()> {
        let bad = |what: String| Err(Error::Input(what));
        if self.n != 0 && (self.n < 8 || !self.n.is_multiple_of(2) || self.n > 2000) {
            return bad(format!(
                "n = {} must be 0 (automatic) or an even number of steps in 8..=2000",
                self.n
            ));
        }
        if !(1..=100).contains(&self.substeps) {
            return bad(format!("substeps = {} must be 1 to 100", self.substeps));
        }
        for (name, v) in [
            ("pedal_min", self.pedal_min),
            ("saddle_min", self.saddle_min),
            ("cp_max", self.cp_max),
            ("reach_max", self.reach_max),
            ("cp_weight", self.cp_weight),
        ] {
            if !v.is_finite() {
                return bad(format!("{name} = {v} must be finite"));
            }
        }
        if self.pedal_min < 0.0 {
            return bad(format!(
                "pedal_min = {} N must be >= 0 (a foot cannot pull)",
                self.pedal_min
            ));
        }
        if self.saddle_min <= 0.0 {
            return bad(format!(
                "saddle_min = {} N must be > 0 (the rider must stay seated)",
                self.saddle_min
            ));
        }
        let p = &model.params;
        let weight = (p.m_w + p.m_s + p.m_h + p.m_b + 2.0 * (p.m_t + p.m_c + p.m_p)) * p.g;
        for (name, v) in [("pedal_min", self.pedal_min), ("saddle_min", self.saddle_min)] {
            if v >= weight {
                return bad(format!(
                    "{name} = {v} N must be below the weight of rider and unicycle, W = {weight:.1} N (a \
                     contact force held at every instant of the revolution)"
                ));
            }
        }
        let half = model.params.saddle_half_length;
        if !(self.cp_max > 0.0 && self.cp_max < half) {
            return bad(format!(
                "cp_max = {} m must lie in (0, {half}) m, inside the saddle's half length",
                self.cp_max
            ));
        }
        if !(self.reach_max > 0.5 && self.reach_max < 1.0) {
            return bad(format!(
                "reach_max = {} must lie in (0.5, 1): the legs are singular at 1",
                self.reach_max
            ));
        }
        if self.cp_weight < 0.0 {
            return bad(format!("cp_weight = {} must be >= 0", self.cp_weight));
        }
        if !(1..=10_000).contains(&self.max_iterations) {
            return bad(format!("max_iterations = {} must be 1 to 10000", self.max_iterations));
        }
        Ok(())
    }

    /// n for speed ω: the given one, or the even count closest to period / 10 ms (at least 8).
    pub fn steps(&self, omega: f64) -> usize {
        if self.n != 0 {
            return self.n;
        }
        let half = (TAU / omega / CONTROL_PERIOD / 2.0).round() as usize;
        (2 * half).max(8)
    }

    fn key(&self) -> [f64; 8] {
        [
            self.n as f64,
            self.substeps as f64,
            self.pedal_min,
            self.saddle_min,
            self.cp_max,
            self.reach_max,
            self.cp_weight,
            self.max_iterations as f64,
        ]
    }
}

/// A periodic orbit at wheel speed ω; see the module doc.
#[derive(Clone, Debug)]
pub struct Orbit {
    pub omega: f64,
    pub period: f64,
    pub n: usize,
    pub substeps: usize,
    pub dt_control: f64,
    /// The state at each step, n + 1 rows; the last is the first with θw + 2π.
    pub q: Vec<[f64; NQ]>,
    pub qd: Vec<[f64; NQ]>,
    /// Torques held over each of the n steps.
    pub tau: Vec<[f64; NU]>,
    /// At the start of every physics sub-step (n · substeps samples), from each step's start.
    pub pedal_forces: Vec<[f64; 2]>,
    pub f_saddle: Vec<f64>,
    pub cp: Vec<f64>,
    /// The larger |RK4(x_k, τ_k) − x_{k+1}| over the steps [rad, rad/s].
    pub max_defect: f64,
    /// Closed within [`DEFECT_TOLERANCE`] with every constraint met (to 1e-6 of its unit).
    pub feasible: bool,
    /// Every constraint and torque limit met (to 1e-6 of its unit), however closely the orbit
    /// closes: `feasible` but for `max_defect`.
    pub margins_met: bool,
    /// SQP iterations spent on this speed (0 for a cached copy's source).
    pub iterations: usize,
    /// Each step's exact sensitivity: `x_{k+1} ≈ x̄_{k+1} + a_k (x_k − x̄_k) + b_k (τ_k − τ̄_k)`.
    pub a: Vec<StateMatrix>,
    pub b: Vec<InputMatrix>,
}

impl Orbit {
    /// The step k and the fraction σ ∈ [0, 1) of it at which the orbit passes crank angle θw
    /// (q[k][0] rises from 0 to 2π over the n + 1 rows; orbits that turn the wheel backwards
    /// within a step are not located correctly, see `OrbitLqr`).
    pub fn locate(&self, theta_w: f64) -> (usize, f64) {
        let crank = theta_w.rem_euclid(TAU);
        let k = self.q[1..self.n].partition_point(|q| q[0] <= crank);
        let (lo, hi) = (self.q[k][0], self.q[k + 1][0]);
        (k, ((crank - lo) / (hi - lo)).clamp(0.0, 1.0 - 1e-15))
    }

    /// The orbit's posture at crank angle θw, linear between its steps (θw itself as given).
    pub fn posture_at(&self, theta_w: f64) -> [f64; NQ] {
        let (k, s) = self.locate(theta_w);
        let mut q: [f64; NQ] = std::array::from_fn(|a| self.q[k][a] + s * (self.q[k + 1][a] - self.q[k][a]));
        q[0] = theta_w;
        q
    }
}

impl Footprint for Orbit {
    fn bytes(&self) -> usize {
        std::mem::size_of::<Orbit>()
            + self.q.capacity() * 64
            + self.tau.capacity() * 24
            + self.pedal_forces.capacity() * 32
            + self.a.capacity() * std::mem::size_of::<StateMatrix>()
            + self.b.capacity() * std::mem::size_of::<InputMatrix>()
    }
}

/// Orbits of every (parameters, options, ω) solved, for exact hits.
static ORBITS: LazyLock<Cache<Orbit>> = LazyLock::new(|| Cache::new(64 << 20));

/// One step's value and exact derivatives, and the constraints at each of its sub-steps.
struct StepEval {
    next: [f64; NS],
    a: StateMatrix,
    b: InputMatrix,
    /// Constraint values at each sub-step start and at the step's end (≥ 0 when met), unscaled.
    c: Vec<[f64; NC]>,
    /// Their gradients with respect to (x_k, τ_k).
    dc: Vec<[[f64; NZ]; NC]>,
}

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
fn eval_step(model: &Model, o: &OrbitOptions, x: &[f64; NS], tau: &[f64; NU], h: f64) -> Result<StepEval> {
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

/// The decision variables of the half orbit: m nodes of (x_k, τ_k).
#[derive(Clone, Debug)]
struct Nodes {
    x: Vec<[f64; NS]>,
    tau: Vec<[f64; NU]>,
}

/// Where the last node's step must land: the first state half a turn on.
fn half_turn(x: &[f64; NS]) -> [f64; NS] {
    let mut y = *x;
    y[idx::TH_W] += PI;
    y
}

/// The problem at one speed.
struct Problem<'a> {
    model: &'a Model,
    o: OrbitOptions,
    /// The RK4 sub-step [s].
    h: f64,
    m: usize,
    tau_max: [f64; NU],
}

/// Values of the merit's parts at an iterate, with the step evaluations behind them.
struct Point {
    nodes: Nodes,
    steps: Vec<StepEval>,
    objective: f64,
    /// Σ |scaled defect| + Σ max(0, −scaled constraint).
    infeasibility: f64,
    max_defect: f64,
    max_violation: f64,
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

    fn target(&self, nodes: &Nodes, k: usize) -> [f64; NS] {
        if k + 1 < self.m {
            nodes.x[k + 1]
        } else {
            half_turn(&nodes.x[0])
        }
    }

    fn evaluate(&self, nodes: Nodes) -> Result<Point> {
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

    fn merit(&self, pt: &Point) -> f64 {
        pt.objective + PENALTY * pt.infeasibility
    }

    /// The Sℓ1QP subproblem at `pt` within trust radius `radius` (scaled units): the step of
    /// the nodes and the model's merit at it.
    fn subproblem(&self, pt: &Point, radius: f64) -> Result<(Nodes, f64)> {
        let m = self.m;
        let nv = NZ * m; // scaled steps Δẑ
        let ne = NS * m; // defect rows (each with two elastic slacks)
        let ni = NC * (self.o.substeps + 1) * m; // inequality rows (each with one slack)
        let n_total = nv + 2 * ne + ni;
        let scale = |j: usize| if j < NS { X_SCALE[j] } else { TAU_SCALE };
        let var = |k: usize, j: usize| NZ * k + j;
        let e_plus = |r: usize| nv + r;
        let e_minus = |r: usize| nv + ne + r;
        let slack = |r: usize| nv + 2 * ne + r;

        // Objective ½ Δᵀ P Δ + qᵀ Δ, P upper triangular.
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        let mut q = vec![0.0; n_total];
        let r = self.model.params.R;
        let wcp = 2.0 * self.o.cp_weight * (r / self.o.cp_max).powi(2) / m as f64;
        for k in 0..m {
            let x = &pt.nodes.x[k];
            let (s, h) = (var(k, idx::TH_S), var(k, idx::TH_H));
            let (ds, dh) = (X_SCALE[idx::TH_S], X_SCALE[idx::TH_H]);
            // f ∋ w (θh − θs)²: Hessian 2w [[1, −1], [−1, 1]] on (θs, θh).
            pi.extend([s, s, h]);
            pj.extend([s, h, h]);
            pv.extend([wcp * ds * ds, -wcp * ds * dh, wcp * dh * dh]);
            let phi = x[idx::TH_H] - x[idx::TH_S];
            q[s] += -wcp * phi * ds;
            q[h] += wcp * phi * dh;
            for u in 0..NU {
                let w = 2.0 / (self.tau_max[u] * self.tau_max[u]) / m as f64;
                let c = var(k, NS + u);
                pi.push(c);
                pj.push(c);
                pv.push(w * TAU_SCALE * TAU_SCALE);
                q[c] += w * pt.nodes.tau[k][u] * TAU_SCALE;
            }
        }
        for v in q.iter_mut().skip(nv) {
            *v = PENALTY;
        }
        let p_mat = CscMatrix::new_from_triplets(n_total, n_total, pi, pj, pv);

        // Constraints A Δ + s = b: zero cone (defects, phase), then the nonnegative cone.
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::new();
        let mut row = 0;
        for (k, st) in pt.steps.iter().enumerate() {
            let target = self.target(&pt.nodes, k);
            let next_k = if k + 1 < m { k + 1 } else { 0 };
            for i in 0..NS {
                let rs = 1.0 / X_SCALE[i];
                for j in 0..NZ {
                    let d = if j < NS { st.a[(i, j)] } else { st.b[(i, j - NS)] };
                    if d != 0.0 {
                        ai.push(row);
                        aj.push(var(k, j));
                        av.push(d * scale(j) * rs);
                    }
                }
                ai.extend([row, row, row]);
                aj.extend([var(next_k, i), e_plus(NS * k + i), e_minus(NS * k + i)]);
                av.extend([-X_SCALE[i] * rs, -1.0, 1.0]);
                b.push(-(st.next[i] - target[i]) * rs);
                row += 1;
            }
        }
        // The phase: θw = 0 at the first node.
        ai.push(row);
        aj.push(var(0, idx::TH_W));
        av.push(X_SCALE[idx::TH_W]);
        b.push(-pt.nodes.x[0][idx::TH_W]);
        row += 1;
        let zero_rows = row;
        // Linearized constraints c + ∇c Δ + slack ≥ 0, scaled: −∇c Δ − slack ≤ c.
        let mut ci = 0;
        for (k, st) in pt.steps.iter().enumerate() {
            for (c, dc) in st.c.iter().zip(&st.dc) {
                for jc in 0..NC {
                    let rs = 1.0 / C_SCALE[jc];
                    for j in 0..NZ {
                        let d = dc[jc][j];
                        if d != 0.0 {
                            ai.push(row);
                            aj.push(var(k, j));
                            av.push(-d * scale(j) * rs);
                        }
                    }
                    ai.push(row);
                    aj.push(slack(ci));
                    av.push(-1.0);
                    b.push(c[jc] * rs);
                    row += 1;
                    ci += 1;
                }
            }
        }
        // Slacks ≥ 0.
        for v in nv..n_total {
            ai.push(row);
            aj.push(v);
            av.push(-1.0);
            b.push(0.0);
            row += 1;
        }
        // Torque bounds and the trust region.
        for k in 0..m {
            for j in 0..NZ {
                let (lo, hi) = if j < NS {
                    (-radius, radius)
                } else {
                    let (t, tm, sc) = (pt.nodes.tau[k][j - NS], self.tau_max[j - NS], TAU_SCALE);
                    (
                        ((-tm - t) / sc).max(-radius).min(0.0),
                        ((tm - t) / sc).min(radius).max(0.0),
                    )
                };
                ai.extend([row, row + 1]);
                aj.extend([var(k, j), var(k, j)]);
                av.extend([1.0, -1.0]);
                b.extend([hi, -lo]);
                row += 2;
            }
        }
        let a_mat = CscMatrix::new_from_triplets(row, n_total, ai, aj, av);
        let cones = [
            SupportedConeT::ZeroConeT(zero_rows),
            SupportedConeT::NonnegativeConeT(row - zero_rows),
        ];
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter: 200,
            ..DefaultSettings::default()
        };
        let solved = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
                .map_err(|e| Error::State(format!("orbit QP setup: {e}")))?;
            solver.solve();
            match solver.solution.status {
                SolverStatus::Solved | SolverStatus::AlmostSolved => {
                    Ok((solver.solution.x.clone(), solver.solution.obj_val))
                }
                status => Err(Error::State(format!("orbit QP: {status:?}"))),
            }
        }))
        .map_err(|_| Error::State("orbit QP: the solver panicked".into()))??;
        let (dz, model_value) = solved;
        let nodes = Nodes {
            x: (0..m)
                .map(|k| std::array::from_fn(|i| pt.nodes.x[k][i] + dz[var(k, i)] * X_SCALE[i]))
                .collect(),
            tau: (0..m)
                .map(|k| {
                    std::array::from_fn(|u| {
                        let t = pt.nodes.tau[k][u] + dz[var(k, NS + u)] * TAU_SCALE;
                        t.clamp(-self.tau_max[u], self.tau_max[u])
                    })
                })
                .collect(),
        };
        // The model's merit: the objective's exact quadratic plus the penalized slacks.
        Ok((nodes, pt.objective + model_value))
    }

    /// Sℓ1QP with a trust region from `start`; returns the last accepted point and the iterations.
    fn solve(&self, start: Nodes) -> Result<(Point, usize)> {
        let mut pt = self.evaluate(start)?;
        let mut radius = 1.0;
        for it in 0..self.o.max_iterations {
            let merit = self.merit(&pt);
            let (trial, predicted) = match self.subproblem(&pt, radius) {
                Ok(s) => s,
                Err(e) if radius > 1e-6 => {
                    let _ = e;
                    radius *= 0.25;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let reduction_predicted = merit - predicted;
            let converged = pt.max_defect <= DEFECT_TOLERANCE
                && pt.max_violation <= 1e-9
                && reduction_predicted <= OPTIMALITY_TOLERANCE * (1.0 + pt.objective.abs());
            if converged {
                return Ok((pt, it));
            }
            match self.evaluate(trial) {
                Ok(next) => {
                    let actual = merit - self.merit(&next);
                    let ratio = actual / reduction_predicted.max(1e-300);
                    if ratio > 1e-4 && actual > 0.0 {
                        if ratio > 0.75 {
                            radius = (radius * 2.0).min(10.0);
                        } else if ratio < 0.25 {
                            radius *= 0.5;
                        }
                        pt = next;
                    } else {
                        radius *= 0.25;
                    }
                }
                Err(Error::Interrupted) => return Err(Error::Interrupted),
                Err(_) => radius *= 0.25,
            }
            if radius < 1e-10 {
                return Ok((pt, it + 1));
            }
        }
        Ok((pt, self.o.max_iterations))
    }
}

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

/// The full orbit from the solved half: the second half by symmetry, every step re-simulated
/// in plain f64 as `Model.simulate` does it, with its sub-step samples and exact sensitivities.
fn assemble(
    model: &Model,
    o: &OrbitOptions,
    omega: f64,
    n: usize,
    dt: f64,
    pt: &Point,
    iterations: usize,
) -> Result<Orbit> {
    let m = n / 2;
    let mut xs: Vec<[f64; NS]> = pt.nodes.x.clone();
    let mut taus: Vec<[f64; NU]> = pt.nodes.tau.clone();
    for k in 0..m {
        xs.push(half_turn(&pt.nodes.x[k]));
        let t = pt.nodes.tau[k];
        taus.push([t[0], t[2], t[1]]);
    }
    let mut last = xs[0];
    last[idx::TH_W] += TAU;
    xs.push(last);
    let h = dt / o.substeps as f64;
    let per_step = (0..n)
        .into_par_iter()
        .map(|k| {
            let (q, qd) = split(&xs[k]);
            let mut s = crate::physics::integrate::State::new(q, qd);
            let mut samples = Vec::with_capacity(o.substeps);
            for _ in 0..o.substeps {
                let e = model.evaluate(s.q, s.qd, taus[k])?;
                samples.push((e.pedal_forces, e.saddle.f_saddle, e.saddle.cp));
                s = model.step(&s, taus[k], h)?;
            }
            let end: [f64; NS] = std::array::from_fn(|i| if i < NQ { s.q[i] } else { s.qd[i - NQ] });
            let defect = (0..NS).map(|i| (end[i] - xs[k + 1][i]).abs()).fold(0.0, f64::max);
            let jet = eval_step(model, o, &xs[k], &taus[k], h)?;
            let min_c: f64 = jet
                .c
                .iter()
                .flat_map(|c| (0..NC).map(move |j| c[j] / C_SCALE[j]))
                .fold(f64::INFINITY, f64::min);
            Ok((samples, defect, jet.a, jet.b, min_c))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut orbit = Orbit {
        omega,
        period: TAU / omega,
        n,
        substeps: o.substeps,
        dt_control: dt,
        q: xs.iter().map(|x| split(x).0).collect(),
        qd: xs.iter().map(|x| split(x).1).collect(),
        tau: taus,
        pedal_forces: Vec::with_capacity(n * o.substeps),
        f_saddle: Vec::with_capacity(n * o.substeps),
        cp: Vec::with_capacity(n * o.substeps),
        max_defect: 0.0,
        feasible: true,
        margins_met: true,
        iterations,
        a: Vec::with_capacity(n),
        b: Vec::with_capacity(n),
    };
    let tau_max = model.params.tau_max();
    for (samples, defect, a, b, min_c) in per_step {
        for (pf, fs, cp) in samples {
            orbit.pedal_forces.push(pf);
            orbit.f_saddle.push(fs);
            orbit.cp.push(cp);
        }
        orbit.max_defect = orbit.max_defect.max(defect);
        orbit.margins_met &= min_c >= -1e-6;
        orbit.a.push(a);
        orbit.b.push(b);
    }
    orbit.margins_met &= orbit
        .tau
        .iter()
        .all(|t| (0..NU).all(|u| t[u].abs() <= tau_max[u] + 1e-9));
    orbit.feasible = orbit.margins_met && orbit.max_defect <= DEFECT_TOLERANCE;
    Ok(orbit)
}

fn split(x: &[f64; NS]) -> ([f64; NQ], [f64; NQ]) {
    (std::array::from_fn(|i| x[i]), std::array::from_fn(|i| x[NQ + i]))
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
    check_finite("omega", &[omega])?;
    if !(1.0..=100.0).contains(&omega) {
        return Err(Error::Input(format!(
            "omega = {omega} rad/s: orbits are solved for wheel speeds 1 to 100 rad/s (below that the \
             trims are the ride: use the trim LQR)"
        )));
    }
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
