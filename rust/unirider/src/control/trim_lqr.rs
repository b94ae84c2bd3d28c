//! The trim-scheduled LQR with push-only allocation (spec §8.2).
//!
//! Offline, once per (parameters, ω) and cached: the trim table (step 1–2), the full model
//! linearized at every trim with the θw column of A zeroed (θw is the scheduling variable),
//! discretized with a zero-order hold at Ts = 10 ms and a discrete LQR gain per trim (step 3;
//! a continuous design held for 10 ms is unstable). Online, every control step: trim and gain
//! interpolated at the measured θw, `τ_cmd = τ* − K (x − x_ref)` (step 4), then the push-only
//! allocation QP (step 5), which keeps the commanded saddle, hip and body accelerations and
//! gives up wheel acceleration first.

use std::sync::{Arc, LazyLock};

use nalgebra::{DMatrix, SMatrix, SVector};

use super::linearize::{linearize, zoh, NS};
use super::riccati::dare;
use super::trim::{PeriodicCubic, TrimTable};
use super::Controller;
use crate::control::cache::{self, Cache, Footprint};
use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;
use crate::physics::observation::Decoded;
use crate::physics::params::Params;
use crate::physics::pedals::{pedal_affine_with, PedalAffine};
use crate::physics::push_only::{push_only, Allocation};

/// Control period the gains are designed for [s] (spec §8.2 step 3).
pub const CONTROL_PERIOD: f64 = 0.01;
/// Crank angles in the schedule (spec §8.2 step 2).
pub const TABLE_SIZE: usize = 72;
/// Least pedal force the allocation keeps [N] (spec §8.2 step 5).
pub const ALLOCATION_MIN_FORCE: f64 = 5.0;
/// Bryson scales of z = [θw, θs, φ, θb, θ̇w, θ̇s, φ̇, θ̇b] (spec §8.2 step 3).
pub const Z_MAX: [f64; NS] = [3.0, 0.03, 0.2, 0.08, 2.0, 0.3, 1.0, 0.5];
/// Bryson scales of the torques (τb, τtL, τtR) [N·m].
pub const U_MAX: [f64; NU] = [15.0, 20.0, 20.0];
/// Weights of the errors of (θ̈w, θ̈s, φ̈, θ̈b) in the allocation (spec §8.2 step 5).
pub const ALLOCATION_WEIGHTS: [f64; NQ] = [0.01, 1.0, 1.0, 0.3];

pub type Gain = SMatrix<f64, NU, NS>;

/// `z = T x`: the posture coordinates of the weights, with φ = θh − θs (also for q̈).
pub(crate) fn posture_map<const N: usize>() -> SMatrix<f64, N, N> {
    let mut t = SMatrix::<f64, N, N>::identity();
    for block in 0..N / NQ {
        let o = block * NQ;
        t[(o + 2, o + 1)] = -1.0;
    }
    t
}

/// The schedule for one (parameters, ω): trims and a discrete LQR gain per crank angle.
#[derive(Clone, Debug)]
pub struct TrimLqrGains {
    pub omega: f64,
    pub table: Arc<TrimTable>,
    /// K at each table angle (u = τ* − K (x − x_ref)).
    pub k: Vec<Gain>,
}

impl TrimLqrGains {
    fn build(model: &Model, omega: f64) -> Result<TrimLqrGains> {
        let table = TrimTable::shared(model, omega, TABLE_SIZE)?;
        let t = posture_map::<NS>();
        let w = SMatrix::<f64, NS, NS>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (Z_MAX[i] * Z_MAX[i])));
        let q = (t.transpose() * w * t) * CONTROL_PERIOD;
        let r = SMatrix::<f64, NU, NU>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (U_MAX[i] * U_MAX[i])))
            * CONTROL_PERIOD;
        let mut k = Vec::with_capacity(table.trims.len());
        for (i, trim) in table.trims.iter().enumerate() {
            interrupt::poll()?;
            let mut lin = linearize(model, trim.q, trim.qd, trim.tau)?;
            lin.a.column_mut(0).fill(0.0);
            let (ad, bd) = zoh(&lin.a, &lin.b, CONTROL_PERIOD)?;
            let to_d = |m: &[f64], rows: usize, cols: usize| DMatrix::from_column_slice(rows, cols, m);
            let (_, kd) = dare(
                &to_d(ad.as_slice(), NS, NS),
                &to_d(bd.as_slice(), NS, NU),
                &to_d(q.as_slice(), NS, NS),
                &to_d(r.as_slice(), NU, NU),
            )
            .map_err(|e| {
                Error::State(format!(
                    "trim LQR at ω = {omega} rad/s, θw = {:.4} rad: {e}",
                    table.angle(i)
                ))
            })?;
            k.push(Gain::from_column_slice(kd.as_slice()));
        }
        Ok(TrimLqrGains { omega, table, k })
    }

    /// K interpolated periodically at crank angle θw.
    pub fn gain_at(&self, theta_w: f64) -> Gain {
        let w = PeriodicCubic::new(self.k.len(), theta_w);
        Gain::from_fn(|r, c| w.value(|i| self.k[i][(r, c)]))
    }

    /// The reference state `[θw − θw_ref = 0, θs*, θh*, θb*, ω, (dx*/dθw) ω]` and τ* at θw
    /// (spec §8.2 step 4); the first entry is the wheel-angle error's reference (zero).
    pub fn reference(&self, theta_w: f64) -> (SVector<f64, NS>, [f64; NU]) {
        let trim = self.table.at(theta_w);
        let slope = self.table.slope(theta_w);
        let mut x = SVector::<f64, NS>::zeros();
        for a in 1..NQ {
            x[a] = trim.q[a];
            x[NQ + a] = slope[a] * self.omega;
        }
        x[NQ] = self.omega;
        (x, trim.tau)
    }
}

/// Schedules of every (parameters, ω) in use (the trim table each holds is shared with, and
/// counted by, the trim-table cache).
static SCHEDULES: LazyLock<Cache<TrimLqrGains>> = LazyLock::new(|| Cache::new(64 << 20));

impl Footprint for TrimLqrGains {
    fn bytes(&self) -> usize {
        std::mem::size_of::<TrimLqrGains>() + self.k.capacity() * std::mem::size_of::<Gain>()
    }
}

/// The trim-scheduled LQR for one reference speed ω. Cloning shares the cached schedule.
#[derive(Clone, Debug)]
pub struct TrimLqr {
    gains: Arc<TrimLqrGains>,
    theta_w0: f64,
}

/// What one control step computed, for diagnostics.
#[derive(Clone, Copy, Debug)]
pub struct TrimLqrStep {
    /// `τ* − K (x − x_ref)` before allocation.
    pub command: [f64; NU],
    pub allocation: Allocation,
}

impl TrimLqr {
    /// The controller for reference speed ω; the schedule is built on the first call for these
    /// parameters and ω (tens of ms) and shared from a process-wide cache afterwards.
    pub fn new(model: &Model, omega: f64) -> Result<TrimLqr> {
        Ok(TrimLqr {
            gains: Self::schedule(model, omega)?,
            theta_w0: 0.0,
        })
    }

    /// The cached schedule for (parameters, ω).
    pub fn schedule(model: &Model, omega: f64) -> Result<Arc<TrimLqrGains>> {
        check_finite("omega", &[omega])?;
        SCHEDULES.get_or_build(cache::key(model, &[omega]), || TrimLqrGains::build(model, omega))
    }

    pub fn gains(&self) -> &TrimLqrGains {
        &self.gains
    }

    /// `τ* − K (x − x_ref)` (spec §8.2 step 4) for the state and the wheel-angle error
    /// θw − (θw0 + ω t).
    pub fn command(&self, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        let (x_ref, tau_ref) = self.gains.reference(q[0]);
        let mut dx = SVector::<f64, NS>::zeros();
        dx[0] = wheel_error;
        for a in 1..NQ {
            dx[a] = q[a] - x_ref[a];
        }
        for a in 0..NQ {
            dx[NQ + a] = qd[a] - x_ref[NQ + a];
        }
        let u = self.gains.gain_at(q[0]) * dx;
        std::array::from_fn(|i| tau_ref[i] - u[i])
    }

    /// One control step: the command, then the push-only allocation at this state (spec §8.2
    /// step 5). Where the state is outside the model's reach, the command clipped to the bounds.
    pub fn step(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> TrimLqrStep {
        let command = self.command(q, qd, wheel_error);
        let allocation = allocate_at(model, q, qd, &command);
        TrimLqrStep { command, allocation }
    }

    /// The torques (already push-only) for the state and wheel-angle error.
    pub fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        self.step(model, q, qd, wheel_error).allocation.tau
    }

    /// [`TrimLqr::torque`] with what the allocation reads of the dynamics at (q, q̇) already
    /// evaluated, as the planner's rollouts have it: the same torques, no dynamics evaluation.
    pub fn torque_with(
        &self,
        model: &Model,
        terms: &AllocationTerms,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
    ) -> [f64; NU] {
        allocate_with(model, terms, &self.command(q, qd, wheel_error)).tau
    }

    /// The torques from an observation read back by [`crate::physics::observation::decode`]; the
    /// schedule is this controller's (build it with the observation's ω_ref).
    pub fn act_observed(&self, model: &Model, obs: &Decoded) -> [f64; NU] {
        self.torque(model, &obs.q, &obs.qd, obs.wheel_error)
    }
}

/// The push-only allocation of `command` at (q, q̇) (spec §8.2 step 5); where the state is
/// outside the model's reach or the command is not finite, the command clipped to the bounds
/// (0 where not finite), marked infeasible.
pub(crate) fn allocate_at(model: &Model, q: &[f64; NQ], qd: &[f64; NQ], command: &[f64; NU]) -> Allocation {
    match model.dynamics(*q, *qd) {
        Ok(dy) => allocate_with(model, &AllocationTerms::new(&dy, &model.params), command),
        Err(_) => clipped(model, command),
    }
}

/// [`allocate_at`] with what it reads of the dynamics at the state evaluated.
pub(crate) fn allocate_with(model: &Model, terms: &AllocationTerms, command: &[f64; NU]) -> Allocation {
    if command.iter().all(|v| v.is_finite()) {
        allocate(terms, command, &model.params.tau_max())
    } else {
        clipped(model, command)
    }
}

/// What the push-only allocation reads of the dynamics at a state (the planner's rollouts
/// evaluate it in lanes and keep no rider's dynamics).
#[derive(Clone, Copy, Debug)]
pub struct AllocationTerms {
    /// ∂q̈/∂τ (`Dynamics::qdd_per_torque`).
    pub per_torque: [[f64; NU]; NQ],
    /// The pedal forces' `P = P0 + Gτ`.
    pub pedals: PedalAffine,
}

impl AllocationTerms {
    pub fn new(dy: &Dynamics<f64>, p: &Params) -> Self {
        let per_torque = dy.qdd_per_torque();
        let (p0, g) = pedal_affine_with(dy, p, &per_torque);
        AllocationTerms {
            per_torque,
            pedals: PedalAffine { p0, g },
        }
    }
}

/// The command clipped to the bounds (0 where not finite), marked infeasible.
fn clipped(model: &Model, command: &[f64; NU]) -> Allocation {
    let bounds = model.params.tau_max();
    Allocation {
        tau: std::array::from_fn(|i| {
            if command[i].is_finite() {
                command[i].clamp(-bounds[i], bounds[i])
            } else {
                0.0
            }
        }),
        feasible: false,
        violation: 0.0,
    }
}

/// min (τ − τ_cmd)ᵀ Aᵀ Wa A (τ − τ_cmd), A = ∂(θ̈w, θ̈s, φ̈, θ̈b)/∂τ, s.t. P ≥ 5 N, |τ| ≤ τmax.
fn allocate(terms: &AllocationTerms, command: &[f64; NU], bounds: &[f64; NU]) -> Allocation {
    let a = posture_map::<NQ>() * SMatrix::<f64, NQ, NU>::from_fn(|r, c| terms.per_torque[r][c]);
    let wa = SMatrix::<f64, NQ, NQ>::from_diagonal(&SVector::from(ALLOCATION_WEIGHTS));
    let h = a.transpose() * wa * a;
    let hessian: [[f64; NU]; NU] = std::array::from_fn(|r| std::array::from_fn(|c| h[(r, c)]));
    push_only(&hessian, command, &terms.pedals, ALLOCATION_MIN_FORCE, bounds)
}

impl Controller for TrimLqr {
    fn reset(&mut self, q0: [f64; NQ]) {
        self.theta_w0 = q0[0];
    }

    fn act(&mut self, model: &Model, q: [f64; NQ], qd: [f64; NQ], t: f64) -> Result<[f64; 3]> {
        let wheel_error = q[0] - (self.theta_w0 + self.gains.omega * t);
        Ok(self.torque(model, &q, &qd, wheel_error))
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }

    fn omega(&self) -> f64 {
        self.gains.omega
    }

    fn theta_w0(&self) -> f64 {
        self.theta_w0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    #[test]
    fn gains_command_and_allocation_are_consistent() {
        let model = Model::new(Params::default()).unwrap();
        let c = TrimLqr::new(&model, 2.0).unwrap();
        let g = c.gains();
        assert_eq!(g.k.len(), TABLE_SIZE);
        assert!(g.k.iter().all(|k| k.iter().all(|v| v.is_finite())));
        // At the trim itself, the command is the trim torque.
        let trim = g.table.at(1.3);
        let slope = g.table.slope(1.3);
        let qd: [f64; NQ] = std::array::from_fn(|a| slope[a] * 2.0);
        let cmd = c.command(&trim.q, &qd, 0.0);
        assert!(
            (0..3).all(|i| (cmd[i] - trim.tau[i]).abs() < 1e-9),
            "{cmd:?} vs {:?}",
            trim.tau
        );
        let step = c.step(&model, &trim.q, &qd, 0.0);
        assert!(step.allocation.feasible);
        let p = model.evaluate(trim.q, qd, step.allocation.tau).unwrap().pedal_forces;
        assert!(p.iter().all(|&f| f >= ALLOCATION_MIN_FORCE - 1e-6), "{p:?}");
        // Cached: a second controller shares the schedule.
        let again = TrimLqr::new(&model, 2.0).unwrap();
        assert!(Arc::ptr_eq(&c.gains, &again.gains));
        assert!(TrimLqr::new(&model, f64::INFINITY).is_err());
    }
}
