//! Fletcher's Sℓ1QP at one speed: each subproblem's QP, assembled in the scaled variables and
//! solved by Clarabel, and the trust-region iteration around it.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::problem::{Ends, Nodes, Point, Problem, C_SCALE, PENALTY, TAU_SCALE, X_SCALE};
use super::result::DEFECT_TOLERANCE;
use super::step::{NC, NZ};
use crate::control::linearize::NS;
use crate::error::{Error, Result};
use crate::physics::dynamics::NU;
use crate::physics::kinematics::idx;

/// A closed, feasible orbit is optimal enough when a subproblem predicts less merit reduction
/// than this (relative): the Gauss–Newton steps converge only linearly near the torque limits,
/// and a tighter tolerance there costs over a hundred iterations for digits nobody rides on.
const OPTIMALITY_TOLERANCE: f64 = 1e-6;

/// Where each variable of a subproblem sits: the scaled steps Δẑ of the nodes, then two
/// elastic slacks per defect row, then one slack per inequality row.
struct Columns {
    /// Scaled steps Δẑ.
    nv: usize,
    /// Defect rows (each with two elastic slacks).
    ne: usize,
    /// Every variable.
    n_total: usize,
}

impl Columns {
    fn new(m: usize, substeps: usize) -> Columns {
        let nv = NZ * m;
        let ne = NS * m;
        let ni = NC * (substeps + 1) * m; // inequality rows (each with one slack)
        Columns {
            nv,
            ne,
            n_total: nv + 2 * ne + ni,
        }
    }

    /// Input j of node k (its state, then its torques).
    fn var(&self, k: usize, j: usize) -> usize {
        NZ * k + j
    }

    /// The elastic slacks of defect row r: its excess and its shortfall.
    fn e_plus(&self, r: usize) -> usize {
        self.nv + r
    }

    fn e_minus(&self, r: usize) -> usize {
        self.nv + self.ne + r
    }

    /// The slack of inequality row r.
    fn slack(&self, r: usize) -> usize {
        self.nv + 2 * self.ne + r
    }
}

/// The scale of a node's input j.
fn scale(j: usize) -> f64 {
    if j < NS {
        X_SCALE[j]
    } else {
        TAU_SCALE
    }
}

/// A sparse matrix as (row, column, value) triplets, in the order Clarabel is given them.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    values: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, value: f64) {
        self.rows.push(row);
        self.cols.push(col);
        self.values.push(value);
    }

    fn into_csc(self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.rows, self.cols, self.values)
    }
}

/// The constraints `A Δ + s = b` of a subproblem, written row by row.
#[derive(Default)]
struct Constraints {
    a: Triplets,
    b: Vec<f64>,
}

impl Constraints {
    /// Rows written so far (the index of the current one).
    fn rows(&self) -> usize {
        self.b.len()
    }

    /// An entry of the current row.
    fn entry(&mut self, col: usize, value: f64) {
        self.a.push(self.b.len(), col, value);
    }

    /// Ends the current row with its right-hand side.
    fn end_row(&mut self, b: f64) {
        self.b.push(b);
    }
}

impl Problem<'_> {
    /// The Sℓ1QP subproblem at `pt` within trust radius `radius` (scaled units): the step of
    /// the nodes and the model's merit at it.
    fn subproblem(&self, pt: &Point, radius: f64) -> Result<(Nodes, f64)> {
        let cols = Columns::new(self.m, self.o.substeps);
        let (p_mat, q) = self.quadratic(pt, &cols);
        // Constraints A Δ + s = b: zero cone (defects, phase), then the nonnegative cone.
        let mut rows = Constraints::default();
        self.defect_rows(pt, &cols, &mut rows);
        let zero_rows = rows.rows();
        self.constraint_rows(pt, &cols, &mut rows);
        self.box_rows(pt, &cols, radius, &mut rows);
        let (dz, model_value) = solve_qp(&p_mat, &q, rows, cols.n_total, zero_rows)?;
        // The model's merit: the objective's exact quadratic plus the penalized slacks.
        Ok((self.stepped(pt, &cols, &dz), pt.objective + model_value))
    }

    /// The objective ½ Δᵀ P Δ + qᵀ Δ (P upper triangular): the exact quadratic of the nodes'
    /// steps, and the penalty on every slack.
    fn quadratic(&self, pt: &Point, cols: &Columns) -> (CscMatrix<f64>, Vec<f64>) {
        let m = self.m;
        let mut p = Triplets::default();
        let mut q = vec![0.0; cols.n_total];
        let r = self.model.params.R;
        let wcp = 2.0 * self.o.cp_weight * (r / self.o.cp_max).powi(2) / m as f64;
        for k in 0..m {
            let x = &pt.nodes.x[k];
            let (s, h) = (cols.var(k, idx::TH_S), cols.var(k, idx::TH_H));
            let (ds, dh) = (X_SCALE[idx::TH_S], X_SCALE[idx::TH_H]);
            // f ∋ w (θh − θs)²: Hessian 2w [[1, −1], [−1, 1]] on (θs, θh).
            p.push(s, s, wcp * ds * ds);
            p.push(s, h, -wcp * ds * dh);
            p.push(h, h, wcp * dh * dh);
            let phi = x[idx::TH_H] - x[idx::TH_S];
            q[s] += -wcp * phi * ds;
            q[h] += wcp * phi * dh;
            for u in 0..NU {
                let w = 2.0 / (self.tau_max[u] * self.tau_max[u]) / m as f64;
                let c = cols.var(k, NS + u);
                p.push(c, c, w * TAU_SCALE * TAU_SCALE);
                q[c] += w * pt.nodes.tau[k][u] * TAU_SCALE;
            }
        }
        for v in q.iter_mut().skip(cols.nv) {
            *v = PENALTY;
        }
        (p.into_csc(cols.n_total, cols.n_total), q)
    }

    /// The zero cone: each step's linearized defect with its two elastic slacks, then the
    /// phase (an orbit) or the start (a transient).
    fn defect_rows(&self, pt: &Point, cols: &Columns, rows: &mut Constraints) {
        for (k, st) in pt.steps.iter().enumerate() {
            let target = self.target(&pt.nodes, k);
            // The node the step lands on, None for a transient's fixed end.
            let next_k = match self.ends {
                _ if k + 1 < self.m => Some(k + 1),
                Ends::HalfTurn => Some(0),
                Ends::Fixed { .. } => None,
            };
            for i in 0..NS {
                let rs = 1.0 / X_SCALE[i];
                for j in 0..NZ {
                    let d = if j < NS { st.a[(i, j)] } else { st.b[(i, j - NS)] };
                    if d != 0.0 {
                        rows.entry(cols.var(k, j), d * scale(j) * rs);
                    }
                }
                if let Some(next_k) = next_k {
                    rows.entry(cols.var(next_k, i), -X_SCALE[i] * rs);
                }
                rows.entry(cols.e_plus(NS * k + i), -1.0);
                rows.entry(cols.e_minus(NS * k + i), 1.0);
                rows.end_row(-(st.next[i] - target[i]) * rs);
            }
        }
        match self.ends {
            // The phase: θw = 0 at the first node.
            Ends::HalfTurn => {
                rows.entry(cols.var(0, idx::TH_W), X_SCALE[idx::TH_W]);
                rows.end_row(-pt.nodes.x[0][idx::TH_W]);
            }
            // The first node is the start.
            Ends::Fixed { start, .. } => {
                for i in 0..NS {
                    rows.entry(cols.var(0, i), 1.0);
                    rows.end_row((start[i] - pt.nodes.x[0][i]) / X_SCALE[i]);
                }
            }
        }
    }

    /// The linearized constraints at every sub-step with their slacks, then the slacks' signs.
    fn constraint_rows(&self, pt: &Point, cols: &Columns, rows: &mut Constraints) {
        // c + ∇c Δ + slack ≥ 0, scaled: −∇c Δ − slack ≤ c.
        let mut ci = 0;
        for (k, st) in pt.steps.iter().enumerate() {
            for (c, dc) in st.c.iter().zip(&st.dc) {
                for jc in 0..NC {
                    let rs = 1.0 / C_SCALE[jc];
                    for j in 0..NZ {
                        let d = dc[jc][j];
                        if d != 0.0 {
                            rows.entry(cols.var(k, j), -d * scale(j) * rs);
                        }
                    }
                    rows.entry(cols.slack(ci), -1.0);
                    rows.end_row(c[jc] * rs);
                    ci += 1;
                }
            }
        }
        // Slacks ≥ 0.
        for v in cols.nv..cols.n_total {
            rows.entry(v, -1.0);
            rows.end_row(0.0);
        }
    }

    /// The torque bounds and the trust region: two rows for every input of every node.
    fn box_rows(&self, pt: &Point, cols: &Columns, radius: f64, rows: &mut Constraints) {
        for k in 0..self.m {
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
                let v = cols.var(k, j);
                rows.entry(v, 1.0);
                rows.end_row(hi);
                rows.entry(v, -1.0);
                rows.end_row(-lo);
            }
        }
    }

    /// The nodes moved by a subproblem's solution, the torques kept within their limits.
    fn stepped(&self, pt: &Point, cols: &Columns, dz: &[f64]) -> Nodes {
        let m = self.m;
        Nodes {
            x: (0..m)
                .map(|k| std::array::from_fn(|i| pt.nodes.x[k][i] + dz[cols.var(k, i)] * X_SCALE[i]))
                .collect(),
            tau: (0..m)
                .map(|k| {
                    std::array::from_fn(|u| {
                        let t = pt.nodes.tau[k][u] + dz[cols.var(k, NS + u)] * TAU_SCALE;
                        t.clamp(-self.tau_max[u], self.tau_max[u])
                    })
                })
                .collect(),
        }
    }

    /// Sℓ1QP with a trust region from `start`; returns the last accepted point and the iterations.
    pub(super) fn solve(&self, start: Nodes) -> Result<(Point, usize)> {
        let mut pt = self.evaluate(start)?;
        let mut radius = 1.0;
        for it in 0..self.o.max_iterations {
            // A transient is wanted for its feasibility: it stops at the first feasible point
            // (an orbit goes on to its least torque, the margins being its robustness).
            let feasible = pt.max_defect <= DEFECT_TOLERANCE && pt.max_violation <= 1e-9;
            if feasible && matches!(self.ends, Ends::Fixed { .. }) {
                return Ok((pt, it));
            }
            let merit = self.merit(&pt);
            let (trial, predicted) = match self.subproblem(&pt, radius) {
                Ok(s) => s,
                Err(_) if radius > 1e-6 => {
                    radius *= 0.25;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let reduction_predicted = merit - predicted;
            let converged = feasible && reduction_predicted <= OPTIMALITY_TOLERANCE * (1.0 + pt.objective.abs());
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

/// Solves `min ½ zᵀ P z + qᵀ z` subject to `A z + s = b`, s in the zero cone on the first
/// `zero_rows` rows and nonnegative on the rest (n variables), by Clarabel: the solution and
/// its objective. A solver that fails or panics is a failed subproblem.
fn solve_qp(
    p_mat: &CscMatrix<f64>,
    q: &[f64],
    rows: Constraints,
    n: usize,
    zero_rows: usize,
) -> Result<(Vec<f64>, f64)> {
    let row = rows.rows();
    let b = rows.b;
    let a_mat = rows.a.into_csc(row, n);
    let cones = [
        SupportedConeT::ZeroConeT(zero_rows),
        SupportedConeT::NonnegativeConeT(row - zero_rows),
    ];
    let settings = DefaultSettings::<f64> {
        verbose: false,
        max_iter: 200,
        ..DefaultSettings::default()
    };
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut solver = DefaultSolver::new(p_mat, q, &a_mat, &b, &cones, settings)
            .map_err(|e| Error::State(format!("orbit QP setup: {e}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok((solver.solution.x.clone(), solver.solution.obj_val))
            }
            status => Err(Error::State(format!("orbit QP: {status:?}"))),
        }
    }))
    .map_err(|_| Error::State("orbit QP: the solver panicked".into()))?
}
