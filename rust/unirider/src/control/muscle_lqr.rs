//! The trim-scheduled LQR for a body with muscles (`actuator = "muscle"`, `env/actuator.rs`).
//!
//! With muscles the body's torque is τ = τmax (a⁺ − a⁻), which follows the command through
//! first-order activation dynamics (Zajac 1989, eq. 1): the trim LQR, designed for a torque
//! applied at once, meets a lag it does not know of. This is the classical answer, in three
//! parts, every control step:
//!
//! 1. The LQR of spec §8.2 step 3 on the state augmented with the net torque,
//!    `x_a = [x, τ]`, `ẋ = A x + B τ`, `τ̇ = (τ_cmd − τ) / T` (the net activation's lag
//!    linearised with one time constant T, [`MuscleLag::design`]), discretised exactly over
//!    the control period by a zero-order hold of the augmented system (`linearize::zoh`), one
//!    discrete gain per trim of the trim LQR's schedule: `τ_lin = τ* − K [x − x_ref, τ − τ*]`,
//!    τ read from the observed activations.
//! 2. The torque that command makes over the step under the design's lag, its mean
//!    `τ̄ = τ_lin + (τ − τ_lin)(1 − e^{−h/T}) T/h`, through the trim LQR's push-only
//!    allocation (spec §8.2 step 5), so that the feet the muscles drive keep pushing.
//! 3. The excitation under which the real muscles, agonist and antagonist with their own
//!    activation and deactivation constants, make that mean torque over the step: their
//!    step mean is piecewise linear in the command, and inverted exactly
//!    ([`MuscleLag::excitation_for`]).
//!
//! The command returned (N·m) is τmax times that excitation, which the environment turns back
//! into the excitation. docs/controllers.md measures it, and what each part does.

use std::sync::{Arc, LazyLock};

use nalgebra::{DMatrix, SMatrix, SVector};

use super::linearize::{linearize, zoh, NS};
use super::riccati::dare;
use super::trim::PeriodicCubic;
use super::trim_lqr::{allocate_at, posture_map, TrimLqr, TrimLqrGains, CONTROL_PERIOD, U_MAX, Z_MAX};
use super::Controller;
use crate::control::cache::{self, Cache, Footprint};
use crate::error::{check_finite, Error, Result};
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;
use crate::physics::observation::Decoded;
use crate::physics::push_only::Allocation;

/// States of the augmented model: [q, q̇] and the net torque of each joint.
pub const NA: usize = NS + NU;

pub type AugmentedGain = SMatrix<f64, NU, NA>;

/// The muscles' time constants [s] (the environment's `muscle_activation_time` and
/// `muscle_deactivation_time`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MuscleLag {
    pub activation: f64,
    pub deactivation: f64,
}

impl MuscleLag {
    /// The environment's defaults (Thelen 2003: 15 ms and 50 ms).
    pub const DEFAULT: MuscleLag = MuscleLag {
        activation: 0.015,
        deactivation: 0.050,
    };

    /// The one time constant T of the linearised lag: the slower of the two. The net
    /// activation rises at most at the activation constant and falls by relaxation at the
    /// deactivation constant (faster only with the antagonist's help), so the slower constant
    /// is a lag the muscles can follow both ways, and the exact inversion of step 3 makes them
    /// follow it wherever the excitation is not saturated: the LQR's model is then the
    /// muscles' behaviour. Measured against the activation constant and the mean of the two
    /// in docs/controllers.md.
    pub fn design(&self) -> f64 {
        self.activation.max(self.deactivation)
    }

    /// The mean over a control period of one activation from `a` under excitation `e` held:
    /// its time constant is fixed over the period (a never crosses e), so the mean is exact.
    fn mean_activation(&self, a: f64, e: f64) -> f64 {
        let t = if e > a { self.activation } else { self.deactivation };
        e + (a - e) * mean_factor(CONTROL_PERIOD, t)
    }

    /// The mean net activation a⁺ − a⁻ of one joint over a control period under command u.
    pub fn mean_net(&self, [pos, neg]: &[f64; 2], u: f64) -> f64 {
        self.mean_activation(*pos, u.max(0.0)) - self.mean_activation(*neg, (-u).max(0.0))
    }

    /// The command u ∈ [−1, 1] under which the joint's mean net activation over the control
    /// period is `target` (the nearest end where none reaches it). The mean is continuous,
    /// increasing and piecewise linear in u, with corners where an excitation meets its
    /// activation (u = −a⁻, 0, a⁺): the segment holding the target is interpolated, exactly.
    pub fn excitation_for(&self, pair: &[f64; 2], target: f64) -> f64 {
        let corners = [-1.0, -pair[1], 0.0, pair[0], 1.0];
        let values = corners.map(|u| self.mean_net(pair, u));
        if !(target > values[0]) {
            return -1.0;
        }
        for k in 1..corners.len() {
            if target <= values[k] {
                let (u0, u1, v0, v1) = (corners[k - 1], corners[k], values[k - 1], values[k]);
                return if v1 > v0 {
                    u0 + (u1 - u0) * (target - v0) / (v1 - v0)
                } else {
                    u1
                };
            }
        }
        1.0
    }

    fn check(&self) -> Result<()> {
        check_finite("muscle time constants", &[self.activation, self.deactivation])?;
        if !(self.activation > 0.0 && self.deactivation > 0.0) {
            return Err(Error::Input(format!(
                "muscle time constants must be positive, got {self:?}"
            )));
        }
        Ok(())
    }
}

/// The schedule for one (parameters, ω, lag): the trim LQR's trims and references, and an
/// augmented gain per crank angle.
#[derive(Clone, Debug)]
pub struct MuscleLqrGains {
    pub trims: Arc<TrimLqrGains>,
    pub lag: MuscleLag,
    /// The linearised lag T it is designed for [s].
    pub design: f64,
    /// K at each table angle (τ_lin = τ* − K [x − x_ref, τ − τ*]).
    pub k: Vec<AugmentedGain>,
}

impl MuscleLqrGains {
    fn build(model: &Model, omega: f64, lag: MuscleLag, t: f64) -> Result<MuscleLqrGains> {
        let trims = TrimLqr::schedule(model, omega)?;
        // The trim LQR's weights on x and τ; the net torque, a state now, is not weighted.
        let posture = posture_map::<NS>();
        let w = SMatrix::<f64, NS, NS>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (Z_MAX[i] * Z_MAX[i])));
        let mut q = SMatrix::<f64, NA, NA>::zeros();
        q.fixed_view_mut::<NS, NS>(0, 0)
            .copy_from(&(posture.transpose() * w * posture * CONTROL_PERIOD));
        let r = SMatrix::<f64, NU, NU>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (U_MAX[i] * U_MAX[i])))
            * CONTROL_PERIOD;
        let mut k = Vec::with_capacity(trims.table.trims.len());
        for (i, trim) in trims.table.trims.iter().enumerate() {
            interrupt::poll()?;
            let mut lin = linearize(model, trim.q, trim.qd, trim.tau)?;
            lin.a.column_mut(0).fill(0.0);
            let mut a = SMatrix::<f64, NA, NA>::zeros();
            a.fixed_view_mut::<NS, NS>(0, 0).copy_from(&lin.a);
            a.fixed_view_mut::<NS, NU>(0, NS).copy_from(&lin.b);
            let mut b = SMatrix::<f64, NA, NU>::zeros();
            for j in 0..NU {
                a[(NS + j, NS + j)] = -1.0 / t;
                b[(NS + j, j)] = 1.0 / t;
            }
            let (ad, bd) = zoh(&a, &b, CONTROL_PERIOD)?;
            let to_d = |m: &[f64], rows: usize, cols: usize| DMatrix::from_column_slice(rows, cols, m);
            let (_, kd) = dare(
                &to_d(ad.as_slice(), NA, NA),
                &to_d(bd.as_slice(), NA, NU),
                &to_d(q.as_slice(), NA, NA),
                &to_d(r.as_slice(), NU, NU),
            )
            .map_err(|e| {
                Error::State(format!(
                    "muscle LQR at ω = {omega} rad/s, θw = {:.4} rad: {e}",
                    trims.table.angle(i)
                ))
            })?;
            k.push(AugmentedGain::from_column_slice(kd.as_slice()));
        }
        Ok(MuscleLqrGains {
            trims,
            lag,
            design: t,
            k,
        })
    }

    /// K interpolated periodically at crank angle θw.
    pub fn gain_at(&self, theta_w: f64) -> AugmentedGain {
        let w = PeriodicCubic::new(self.k.len(), theta_w);
        AugmentedGain::from_fn(|r, c| w.value(|i| self.k[i][(r, c)]))
    }
}

static SCHEDULES: LazyLock<Cache<MuscleLqrGains>> = LazyLock::new(|| Cache::new(64 << 20));

impl Footprint for MuscleLqrGains {
    fn bytes(&self) -> usize {
        std::mem::size_of::<MuscleLqrGains>() + self.k.capacity() * std::mem::size_of::<AugmentedGain>()
    }
}

/// (1 − e^{−h/T}) / (h/T): a first-order lag's mean over h, as a fraction of its start gap.
fn mean_factor(h: f64, t: f64) -> f64 {
    let x = h / t;
    -(-x).exp_m1() / x
}

/// What one control step computed, for diagnostics.
#[derive(Clone, Copy, Debug)]
pub struct MuscleLqrStep {
    /// The augmented LQR's command for the design's linear lag, `τ* − K [x − x_ref, τ − τ*]`.
    pub linear: [f64; NU],
    /// The push-only allocation of the torque that command makes over the step.
    pub allocation: Allocation,
    /// τmax times the excitation under which the muscles produce the allocated torque.
    pub command: [f64; NU],
}

/// The muscle LQR for one reference speed ω and muscle lag. Cloning shares the schedule.
#[derive(Clone, Debug)]
pub struct MuscleLqr {
    gains: Arc<MuscleLqrGains>,
    theta_w0: f64,
}

impl MuscleLqr {
    /// The controller for reference speed ω and the default muscles ([`MuscleLag::DEFAULT`]).
    pub fn new(model: &Model, omega: f64) -> Result<MuscleLqr> {
        MuscleLqr::with_lag(model, omega, MuscleLag::DEFAULT)
    }

    /// The controller for reference speed ω and muscles of time constants `lag`; the schedule
    /// is built once per (parameters, ω, lag) and shared from a process-wide cache.
    pub fn with_lag(model: &Model, omega: f64, lag: MuscleLag) -> Result<MuscleLqr> {
        MuscleLqr::with_design(model, omega, lag, lag.design())
    }

    /// [`MuscleLqr::with_lag`] designed for another linearised lag T [s] than
    /// [`MuscleLag::design`]'s: the comparison of docs/controllers.md.
    pub fn with_design(model: &Model, omega: f64, lag: MuscleLag, design: f64) -> Result<MuscleLqr> {
        check_finite("omega", &[omega])?;
        lag.check()?;
        if !(design.is_finite() && design > 0.0) {
            return Err(Error::Input(format!("design lag T = {design} s must be positive")));
        }
        let key = cache::key(model, &[omega, lag.activation, lag.deactivation, design]);
        let gains = SCHEDULES.get_or_build(key, || MuscleLqrGains::build(model, omega, lag, design))?;
        Ok(MuscleLqr { gains, theta_w0: 0.0 })
    }

    pub fn gains(&self) -> &MuscleLqrGains {
        &self.gains
    }

    /// One control step for the state, the wheel-angle error θw − (θw0 + ω t) and the
    /// muscles' activations: the torque the body should produce over the step, then the
    /// command (τmax times the excitation) under which the muscles produce it.
    pub fn step(
        &self,
        model: &Model,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
        activations: &[[f64; 2]; NU],
    ) -> MuscleLqrStep {
        let lag = &self.gains.lag;
        let tau_max = model.params.tau_max();
        let (x_ref, tau_ref) = self.gains.trims.reference(q[0]);
        let tau: [f64; NU] = std::array::from_fn(|j| tau_max[j] * (activations[j][0] - activations[j][1]));
        let mut dx = SVector::<f64, NA>::zeros();
        dx[0] = wheel_error;
        for a in 1..NQ {
            dx[a] = q[a] - x_ref[a];
        }
        for a in 0..NQ {
            dx[NQ + a] = qd[a] - x_ref[NQ + a];
        }
        for j in 0..NU {
            dx[NS + j] = tau[j] - tau_ref[j];
        }
        let k = self.gains.gain_at(q[0]) * dx;
        let linear: [f64; NU] = std::array::from_fn(|j| tau_ref[j] - k[j]);
        // The design's lag T over the step: its mean torque, from τ toward the command.
        let mu = mean_factor(CONTROL_PERIOD, self.gains.design);
        let mean: [f64; NU] = std::array::from_fn(|j| linear[j] + (tau[j] - linear[j]) * mu);
        let allocation = allocate_at(model, q, qd, &mean);
        let command =
            std::array::from_fn(|j| tau_max[j] * lag.excitation_for(&activations[j], allocation.tau[j] / tau_max[j]));
        MuscleLqrStep {
            linear,
            allocation,
            command,
        }
    }

    /// The command (N·m, τmax times the excitation) of [`MuscleLqr::step`].
    pub fn command(
        &self,
        model: &Model,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        wheel_error: f64,
        activations: &[[f64; 2]; NU],
    ) -> [f64; NU] {
        self.step(model, q, qd, wheel_error, activations).command
    }

    /// The command from an observation read back by [`crate::physics::observation::decode`],
    /// which must hold the activations (an environment with `actuator = "muscle"`).
    pub fn act_observed(&self, model: &Model, obs: &Decoded) -> Result<[f64; NU]> {
        let activations = obs.activations.ok_or_else(needs_muscles)?;
        if let Some(a) = activations.iter().flatten().find(|a| !(0.0..=1.0).contains(*a)) {
            return Err(Error::Input(format!(
                "muscle activations must be in [0, 1], got {a} in {activations:?}"
            )));
        }
        Ok(self.command(model, &obs.q, &obs.qd, obs.wheel_error, &activations))
    }
}

/// The refusal of a body without muscles.
fn needs_muscles() -> Error {
    Error::Input(
        "\"muscle_lqr\" commands muscles and reads their activations: it rides an environment with \
         actuator = \"muscle\" (the trim LQR, \"trim_lqr\", rides one with direct torques)"
            .into(),
    )
}

impl Controller for MuscleLqr {
    fn reset(&mut self, q0: [f64; NQ]) {
        self.theta_w0 = q0[0];
    }

    fn act(&mut self, _model: &Model, _q: [f64; NQ], _qd: [f64; NQ], _t: f64) -> Result<[f64; 3]> {
        Err(needs_muscles())
    }

    fn act_with_muscles(
        &mut self,
        model: &Model,
        q: [f64; NQ],
        qd: [f64; NQ],
        t: f64,
        activations: &[[f64; 2]; 3],
    ) -> Result<[f64; 3]> {
        let wheel_error = q[0] - (self.theta_w0 + self.omega() * t);
        Ok(self.command(model, &q, &qd, wheel_error, activations))
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }

    fn omega(&self) -> f64 {
        self.gains.trims.omega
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
    fn the_excitation_makes_the_mean_net_activation_asked_for() {
        let lag = MuscleLag::DEFAULT;
        for pair in [[0.0, 0.0], [0.7, 0.0], [0.0, 0.4], [0.3, 0.2], [1.0, 1.0]] {
            let (low, high) = (lag.mean_net(&pair, -1.0), lag.mean_net(&pair, 1.0));
            for i in 0..=40 {
                let target = -1.0 + 0.05 * i as f64;
                let u = lag.excitation_for(&pair, target);
                assert!((-1.0..=1.0).contains(&u));
                let want = target.clamp(low, high);
                assert!(
                    (lag.mean_net(&pair, u) - want).abs() < 1e-12,
                    "{pair:?} → {target}: u = {u}"
                );
            }
        }
        // At rest under u held, u holds the mean where it is.
        assert!((lag.excitation_for(&[0.4, 0.0], 0.4) - 0.4).abs() < 1e-12);
        assert_eq!(lag.excitation_for(&[0.0, 0.0], f64::NAN), -1.0);
    }

    #[test]
    fn at_the_trim_with_the_muscles_at_its_torque_the_command_holds_it() {
        let model = Model::new(Params::default()).unwrap();
        let c = MuscleLqr::new(&model, 2.0).unwrap();
        let g = c.gains();
        assert_eq!(g.k.len(), g.trims.table.trims.len());
        assert!(g.k.iter().all(|k| k.iter().all(|v| v.is_finite())));
        let trim = g.trims.table.at(1.3);
        let slope = g.trims.table.slope(1.3);
        let qd: [f64; NQ] = std::array::from_fn(|a| slope[a] * 2.0);
        let tau_max = model.params.tau_max();
        let steady: [[f64; 2]; NU] = std::array::from_fn(|j| {
            let n = trim.tau[j] / tau_max[j];
            [n.max(0.0), (-n).max(0.0)]
        });
        let step = c.step(&model, &trim.q, &qd, 0.0, &steady);
        assert!(step.allocation.feasible);
        for j in 0..NU {
            assert!(
                (step.linear[j] - trim.tau[j]).abs() < 1e-9,
                "{step:?} vs {:?}",
                trim.tau
            );
            assert!(
                (step.command[j] - trim.tau[j]).abs() < 1e-6,
                "{step:?} vs {:?}",
                trim.tau
            );
        }
        // Cached per lag; a body without muscles is refused, with the reason.
        assert!(Arc::ptr_eq(&c.gains, &MuscleLqr::new(&model, 2.0).unwrap().gains));
        let slow = MuscleLag {
            activation: 0.03,
            deactivation: 0.1,
        };
        assert!(!Arc::ptr_eq(
            &c.gains,
            &MuscleLqr::with_lag(&model, 2.0, slow).unwrap().gains
        ));
        let e = c.clone().act(&model, trim.q, qd, 0.0).unwrap_err().to_string();
        assert!(e.contains("actuator = \"muscle\""), "{e}");
        assert!(MuscleLqr::with_lag(
            &model,
            2.0,
            MuscleLag {
                activation: 0.0,
                ..slow
            }
        )
        .is_err());
    }
}
