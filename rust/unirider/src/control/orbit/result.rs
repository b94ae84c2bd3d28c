//! The result: a full periodic [`Orbit`], assembled from the solved half by symmetry and
//! re-simulated step by step in plain f64, as `Model.simulate` does it.

use std::f64::consts::TAU;

use rayon::prelude::*;

use super::options::OrbitOptions;
use super::problem::{half_turn, Nodes, Point, C_SCALE};
use super::step::{eval_step, NC};
use crate::control::cache::Footprint;
use crate::control::linearize::{InputMatrix, StateMatrix, NS};
use crate::error::Result;
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;

/// An orbit is closed when every step reproduces its successor within this [rad, rad/s].
pub const DEFECT_TOLERANCE: f64 = 1e-9;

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
            + (self.q.capacity() + self.qd.capacity()) * 64
            + (self.f_saddle.capacity() + self.cp.capacity()) * 8
            + self.tau.capacity() * 24
            + self.pedal_forces.capacity() * 32
            + self.a.capacity() * std::mem::size_of::<StateMatrix>()
            + self.b.capacity() * std::mem::size_of::<InputMatrix>()
    }
}

/// The states and torques of the full revolution from the solved half: the second half is the
/// first half a turn on with the legs' torques exchanged, and the last state is the first a
/// whole turn on.
fn full_revolution(half: &Nodes) -> (Vec<[f64; NS]>, Vec<[f64; NU]>) {
    let mut xs: Vec<[f64; NS]> = half.x.clone();
    let mut taus: Vec<[f64; NU]> = half.tau.clone();
    for k in 0..half.x.len() {
        xs.push(half_turn(&half.x[k]));
        let t = half.tau[k];
        taus.push([t[0], t[2], t[1]]);
    }
    let mut last = xs[0];
    last[idx::TH_W] += TAU;
    xs.push(last);
    (xs, taus)
}

/// One step of the full orbit re-simulated: the samples at its sub-steps' starts, how far its
/// end misses the next state, its exact sensitivities and its least scaled constraint.
struct Resimulated {
    /// Pedal forces, saddle force and cp at each sub-step's start.
    samples: Vec<([f64; 2], f64, f64)>,
    defect: f64,
    a: StateMatrix,
    b: InputMatrix,
    min_c: f64,
}

/// The step from `x` under `tau` (sub-step `h`), which should land on `next`.
fn resimulate(
    model: &Model,
    o: &OrbitOptions,
    x: &[f64; NS],
    next: &[f64; NS],
    tau: &[f64; NU],
    h: f64,
) -> Result<Resimulated> {
    let (q, qd) = split(x);
    let mut s = State::new(q, qd);
    let mut samples = Vec::with_capacity(o.substeps);
    for _ in 0..o.substeps {
        let e = model.evaluate(s.q, s.qd, *tau)?;
        samples.push((e.pedal_forces, e.saddle.f_saddle, e.saddle.cp));
        s = model.step(&s, *tau, h)?;
    }
    let end: [f64; NS] = std::array::from_fn(|i| if i < NQ { s.q[i] } else { s.qd[i - NQ] });
    let defect = (0..NS).map(|i| (end[i] - next[i]).abs()).fold(0.0, f64::max);
    let jet = eval_step(model, o, x, tau, h)?;
    let min_c: f64 = jet
        .c
        .iter()
        .flat_map(|c| (0..NC).map(move |j| c[j] / C_SCALE[j]))
        .fold(f64::INFINITY, f64::min);
    Ok(Resimulated {
        samples,
        defect,
        a: jet.a,
        b: jet.b,
        min_c,
    })
}

/// The full orbit of n steps of `dt` at ω from the solved half `pt`, every step re-simulated
/// in plain f64 as `Model.simulate` does it, with its sub-step samples and exact sensitivities.
pub(super) fn assemble(
    model: &Model,
    o: &OrbitOptions,
    omega: f64,
    n: usize,
    dt: f64,
    pt: &Point,
    iterations: usize,
) -> Result<Orbit> {
    let (xs, taus) = full_revolution(&pt.nodes);
    let h = dt / o.substeps as f64;
    let per_step = (0..n)
        .into_par_iter()
        .map(|k| resimulate(model, o, &xs[k], &xs[k + 1], &taus[k], h))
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
    for step in per_step {
        for (pf, fs, cp) in step.samples {
            orbit.pedal_forces.push(pf);
            orbit.f_saddle.push(fs);
            orbit.cp.push(cp);
        }
        orbit.max_defect = orbit.max_defect.max(step.defect);
        orbit.margins_met &= step.min_c >= -1e-6;
        orbit.a.push(step.a);
        orbit.b.push(step.b);
    }
    orbit.margins_met &= orbit
        .tau
        .iter()
        .all(|t| (0..NU).all(|u| t[u].abs() <= tau_max[u] + 1e-9));
    orbit.feasible = orbit.margins_met && orbit.max_defect <= DEFECT_TOLERANCE;
    Ok(orbit)
}

pub(super) fn split(x: &[f64; NS]) -> ([f64; NQ], [f64; NQ]) {
    (std::array::from_fn(|i| x[i]), std::array::from_fn(|i| x[NQ + i]))
}
