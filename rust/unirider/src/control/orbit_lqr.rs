//! The periodic LQR around an orbit (spec §8.3), with the trim LQR's push-only allocation.
//!
//! Offline, once per (parameters, ω) and cached: the orbit ([`super::orbit`]), each control
//! step's exact sensitivity (A_k, B_k) with the θw column cleared (θw is the scheduling
//! variable, as in the trim LQR), and the periodic discrete Riccati equation solved by backward
//! sweeps over the revolution until P at the orbit's start repeats. Online, every control
//! step: the orbit's state, torque and gain at the measured crank angle,
//! `τ_cmd = τ̄ − K (x − x̄)`, then the same push-only allocation as the trim LQR.
//!
//! The wheel-angle error is the environment's, θw − (θw0 + ω t), less the orbit's own: the
//! orbit's wheel speed varies within a revolution, so on the orbit that error is the bounded
//! periodic g(θw) − g(θw0), g(θ) = θ − ω t̄(θ) with t̄ the orbit's time at crank angle θ.

use std::f64::consts::TAU;
use std::sync::{Arc, LazyLock};

use nalgebra::{SMatrix, SVector};

use super::linearize::{InputMatrix, StateMatrix, NS};
use super::orbit::{orbit, Orbit, OrbitOptions};
use super::trim_lqr::{allocate_at, allocate_with, posture_map, AllocationTerms, CONTROL_PERIOD, U_MAX, Z_MAX};
use super::Controller;
use crate::control::cache::{self, Cache, Footprint};
use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;
use crate::physics::observation::Decoded;
use crate::physics::push_only::Allocation;

pub type Gain = SMatrix<f64, NU, NS>;

/// Bryson scales of z = [θw, θs, φ, θb, θ̇w, θ̇s, φ̇, θ̇b]: the trim LQR's halved, but for the
/// wheel angle's (the torques' scales are the trim LQR's). Measured from the orbit's start plus
/// 22 corners of the `ride` task's start noise and the perturbation, 10 s: 22 and 23 of
/// 23 ride at 15 and 18.5 rad/s, against 21 and 22 with the trim LQR's scales (tighter, 0.3 or
/// 0.25, and torque scales 0.5 or 2 times ride no more).
pub const ORBIT_Z_MAX: [f64; NS] = [
    Z_MAX[0],
    Z_MAX[1] * 0.5,
    Z_MAX[2] * 0.5,
    Z_MAX[3] * 0.5,
    Z_MAX[4] * 0.5,
    Z_MAX[5] * 0.5,
    Z_MAX[6] * 0.5,
    Z_MAX[7] * 0.5,
];

/// How firm the orbit LQR's feedback is: its torque scales (Bryson's, R = diag(1 / (s·U_MAX)²))
/// multiplied by `torque_scale` = s. At 1 (the default) the gains of the cruise speeds; the
/// paper's 10π rad/s needs firmer ones (s = 4: 96 % of the `paper` task's noisy orbit starts
/// ridden for 10 s, against 0 % at 1; docs/results.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitTuning {
    pub torque_scale: f64,
}

impl OrbitTuning {
    pub const DEFAULT: OrbitTuning = OrbitTuning { torque_scale: 1.0 };
    /// The range of `torque_scale` accepted.
    pub const TORQUE_SCALE: (f64, f64) = (0.1, 100.0);

    pub fn validate(&self) -> Result<()> {
        let (lo, hi) = Self::TORQUE_SCALE;
        if !(self.torque_scale.is_finite() && (lo..=hi).contains(&self.torque_scale)) {
            return Err(Error::Input(format!(
                "orbit LQR: torque_scale = {} must be in [{lo}, {hi}]",
                self.torque_scale
            )));
        }
        Ok(())
    }
}

impl Default for OrbitTuning {
    fn default() -> OrbitTuning {
        OrbitTuning::DEFAULT
    }
}

/// Backward sweeps over the revolution at most before the periodic Riccati solution repeats.
const MAX_SWEEPS: usize = 2000;
/// Relative change of P at the orbit's start between two sweeps that counts as converged.
const SWEEP_TOLERANCE: f64 = 1e-10;

/// The schedule for one (parameters, ω): the orbit and a periodic LQR gain per step.
#[derive(Clone, Debug)]
pub struct OrbitLqrGains {
    pub omega: f64,
    pub orbit: Arc<Orbit>,
    /// K at the start of each of the orbit's n steps (u = τ̄ − K (x − x̄)).
    pub k: Vec<Gain>,
    /// Backward sweeps the periodic Riccati equation took.
    pub sweeps: usize,
}

impl Footprint for OrbitLqrGains {
    fn bytes(&self) -> usize {
        std::mem::size_of::<OrbitLqrGains>() + self.k.capacity() * std::mem::size_of::<Gain>()
    }
}

static SCHEDULES: LazyLock<Cache<OrbitLqrGains>> = LazyLock::new(|| Cache::new(64 << 20));

/// The periodic discrete LQR: P_k = Q + A_kᵀ P_{k+1} (A_k − B_k K_k),
/// K_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k, swept backwards with P_n = P_0 until P_0
/// repeats. Returns the gains and the sweeps taken.
pub fn periodic_lqr(
    a: &[StateMatrix],
    b: &[InputMatrix],
    q: &StateMatrix,
    r: &SMatrix<f64, NU, NU>,
) -> Result<(Vec<Gain>, usize)> {
    let n = a.len();
    if n == 0 || b.len() != n {
        return Err(Error::Input(format!(
            "periodic LQR: {} A and {} B matrices (need the same number, at least one)",
            a.len(),
            b.len()
        )));
    }
    let mut p = *q;
    let mut k = vec![Gain::zeros(); n];
    for sweep in 1..=MAX_SWEEPS {
        if sweep % 16 == 0 {
            interrupt::poll()?;
        }
        let start = p;
        for i in (0..n).rev() {
            let bt_p = b[i].transpose() * p;
            let s = r + bt_p * b[i];
            let chol = s
                .cholesky()
                .ok_or_else(|| Error::State(format!("periodic LQR: R + BᵀPB is not positive definite at step {i}")))?;
            k[i] = chol.solve(&(bt_p * a[i]));
            let closed = a[i] - b[i] * k[i];
            p = q + a[i].transpose() * p * closed;
            p = (p + p.transpose()) * 0.5;
        }
        if !p.iter().all(|v| v.is_finite()) {
            return Err(Error::State("periodic LQR: the Riccati sweep diverged".into()));
        }
        let change = (p - start).abs().max() / p.abs().max().max(1e-300);
        if change < SWEEP_TOLERANCE {
            return Ok((k, sweep));
        }
    }
    Err(Error::State(format!(
        "periodic LQR: P did not repeat within {MAX_SWEEPS} sweeps over the revolution"
    )))
}

impl OrbitLqrGains {
    fn build(model: &Model, omega: f64, options: &OrbitOptions, tuning: OrbitTuning) -> Result<OrbitLqrGains> {
        let orbit = orbit(model, omega, options)?;
        if !orbit.feasible {
            return Err(Error::Input(format!(
                "no feasible orbit at ω = {omega} rad/s with these margins and limits (max defect {:.1e}, \
                 see control.orbit): the orbit LQR needs one",
                orbit.max_defect
            )));
        }
        if let Some(k) = (0..orbit.n).find(|&k| orbit.q[k + 1][0] <= orbit.q[k][0]) {
            return Err(Error::Input(format!(
                "the orbit at ω = {omega} rad/s turns the wheel backwards at step {k}: it cannot be scheduled by crank angle"
            )));
        }
        let t = posture_map::<NS>();
        let ts = orbit.dt_control;
        let w =
            SMatrix::<f64, NS, NS>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (ORBIT_Z_MAX[i] * ORBIT_Z_MAX[i])));
        let q = (t.transpose() * w * t) * ts;
        let u_max = U_MAX.map(|u| u * tuning.torque_scale);
        let r = SMatrix::<f64, NU, NU>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (u_max[i] * u_max[i]))) * ts;
        // θw schedules: only the wheel-angle error's own integration stays in its column.
        let a: Vec<StateMatrix> = orbit
            .a
            .iter()
            .map(|a| {
                let mut a = *a;
                a.column_mut(0).fill(0.0);
                a[(0, 0)] = 1.0;
                a
            })
            .collect();
        let (k, sweeps) = periodic_lqr(&a, &orbit.b, &q, &r)
            .map_err(|e| Error::State(format!("orbit LQR at ω = {omega} rad/s: {e}")))?;
        Ok(OrbitLqrGains {
            omega,
            orbit,
            k,
            sweeps,
        })
    }

    fn locate(&self, theta_w: f64) -> (usize, f64) {
        self.orbit.locate(theta_w)
    }

    /// g(θ) = θ − ω t̄(θ) at crank angle θ (see the module doc), wrapped with the crank.
    fn phase_lag(&self, theta_w: f64) -> f64 {
        let (k, s) = self.locate(theta_w);
        let t = (k as f64 + s) * self.orbit.dt_control;
        theta_w.rem_euclid(TAU) - self.omega * t
    }

    /// The orbit's state x̄ (its θw entry 0), torque τ̄ and gain at crank angle θw: the state by
    /// cubic Hermite interpolation between the steps (q with q̇ as its slope), q̇ linearly,
    /// τ̄ that of the step the coming control period mostly lies in.
    pub fn reference(&self, theta_w: f64, wheel_rate: f64) -> (SVector<f64, NS>, [f64; NU], Gain) {
        let o = &self.orbit;
        let (k, s) = self.locate(theta_w);
        let h = o.dt_control;
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        let mut x = SVector::<f64, NS>::zeros();
        for a in 1..NQ {
            x[a] = h00 * o.q[k][a] + h10 * h * o.qd[k][a] + h01 * o.q[k + 1][a] + h11 * h * o.qd[k + 1][a];
        }
        for a in 0..NQ {
            x[NQ + a] = o.qd[k][a] + s * (o.qd[k + 1][a] - o.qd[k][a]);
        }
        let ahead = theta_w + wheel_rate.max(0.0) * CONTROL_PERIOD * 0.5;
        let (held, _) = self.locate(ahead);
        let gain = self.k[k] * (1.0 - s) + self.k[(k + 1) % o.n] * s;
        (x, o.tau[held], gain)
    }
}

/// The orbit LQR for one reference speed ω. Cloning shares the cached schedule.
#[derive(Clone, Debug)]
pub struct OrbitLqr {
    gains: Arc<OrbitLqrGains>,
    theta_w0: f64,
    /// g(θw0): the orbit's own wheel-angle error at the start.
    lag0: f64,
}

impl OrbitLqr {
    /// The controller on the default orbit margins ([`OrbitOptions::default`]).
    pub fn new(model: &Model, omega: f64) -> Result<OrbitLqr> {
        Self::with_options(model, omega, &OrbitOptions::default())
    }

    pub fn with_options(model: &Model, omega: f64, options: &OrbitOptions) -> Result<OrbitLqr> {
        Self::tuned(model, omega, options, OrbitTuning::DEFAULT)
    }

    /// The controller on `options`' orbit with the feedback's firmness `tuning`.
    pub fn tuned(model: &Model, omega: f64, options: &OrbitOptions, tuning: OrbitTuning) -> Result<OrbitLqr> {
        Ok(OrbitLqr {
            gains: Self::schedule(model, omega, options, tuning)?,
            theta_w0: 0.0,
            lag0: 0.0,
        })
    }

    /// The cached schedule for (parameters, options, tuning, ω).
    pub fn schedule(
        model: &Model,
        omega: f64,
        options: &OrbitOptions,
        tuning: OrbitTuning,
    ) -> Result<Arc<OrbitLqrGains>> {
        check_finite("omega", &[omega])?;
        options.validate(model)?;
        tuning.validate()?;
        let key = [
            &[omega][..],
            &[
                options.n as f64,
                options.substeps as f64,
                options.pedal_min,
                options.saddle_min,
                options.cp_max,
                options.reach_max,
                options.cp_weight,
                options.max_iterations as f64,
                tuning.torque_scale,
            ],
        ]
        .concat();
        SCHEDULES.get_or_build(cache::key(model, &key), || {
            OrbitLqrGains::build(model, omega, options, tuning)
        })
    }

    pub fn gains(&self) -> &OrbitLqrGains {
        &self.gains
    }

    /// `τ̄ − K (x − x̄)` for the state and the environment's wheel-angle error θw − (θw0 + ω t).
    pub fn command(&self, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        let g = &self.gains;
        let (x_ref, tau_ref, gain) = g.reference(q[0], qd[0]);
        let mut dx = SVector::<f64, NS>::zeros();
        dx[0] = wheel_error - (g.phase_lag(q[0]) - self.lag0);
        for a in 1..NQ {
            dx[a] = q[a] - x_ref[a];
        }
        for a in 0..NQ {
            dx[NQ + a] = qd[a] - x_ref[NQ + a];
        }
        let u = gain * dx;
        std::array::from_fn(|i| tau_ref[i] - u[i])
    }

    /// One control step: the command, then the push-only allocation (as the trim LQR's).
    pub fn step(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> ([f64; NU], Allocation) {
        let command = self.command(q, qd, wheel_error);
        (command, allocate_at(model, q, qd, &command))
    }

    pub fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; NU] {
        self.step(model, q, qd, wheel_error).1.tau
    }

    /// [`OrbitLqr::torque`] with what the allocation reads of the dynamics at (q, q̇) already
    /// evaluated (as the trim LQR's).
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

    /// The torques from an observation (its wheel-angle error counts from the episode's start,
    /// whose crank angle the observation does not carry: g(θw0) is taken as 0, a bounded
    /// offset the weak wheel-angle weight hardly feels).
    pub fn act_observed(&self, model: &Model, obs: &Decoded) -> [f64; NU] {
        let plain = OrbitLqr {
            lag0: 0.0,
            ..self.clone()
        };
        plain.torque(model, &obs.q, &obs.qd, obs.wheel_error)
    }
}

impl Controller for OrbitLqr {
    fn reset(&mut self, q0: [f64; NQ]) {
        self.theta_w0 = q0[0];
        self.lag0 = self.gains.phase_lag(q0[0]);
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
    fn periodic_lqr_of_a_constant_system_is_the_dare_gain() {
        let model = Model::new(Params::default()).unwrap();
        let o = orbit(&model, 5.0, &OrbitOptions::default()).unwrap();
        let (a, b) = (o.a[0], o.b[0]);
        let q = StateMatrix::identity();
        let r = SMatrix::<f64, NU, NU>::identity();
        let (k, _) = periodic_lqr(&vec![a; 50], &vec![b; 50], &q, &r).unwrap();
        let to_d = |m: &[f64], rows, cols| nalgebra::DMatrix::from_column_slice(rows, cols, m);
        let (_, kd) = super::super::riccati::dare(
            &to_d(a.as_slice(), NS, NS),
            &to_d(b.as_slice(), NS, NU),
            &to_d(q.as_slice(), NS, NS),
            &to_d(r.as_slice(), NU, NU),
        )
        .unwrap();
        for g in &k {
            assert!((g - Gain::from_column_slice(kd.as_slice())).abs().max() < 1e-6 * kd.abs().max());
        }
    }
}
