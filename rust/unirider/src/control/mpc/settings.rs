//! The planner's settings: its own (horizon, samples, noise, nominal) and the environment's
//! rules its rollouts obey (pedal rule, control and physics steps, episode-end limits).

use crate::control::nominal::MpcNominal;
use crate::control::orbit_lqr::OrbitTuning;
use crate::error::{Error, Result};
use crate::physics::episode_end::Limits;
use crate::physics::pedal_rule::PedalMode;

/// The planner's settings; the defaults ride a 10-s episode in well under 30 s on 2 cores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcSettings {
    /// Control steps planned ahead.
    pub horizon: usize,
    /// Candidate plans per control step (≥ 2: the warm start and the plain LQR).
    pub samples: usize,
    /// Standard deviation of the noise at the knots, in units of τmax.
    pub sigma: f64,
    /// Knots of the piecewise-linear noise over the horizon.
    pub knots: usize,
    /// The shifted plan is multiplied by this each step (1: kept, 0: back to the plain LQR).
    pub relax: f64,
    /// Apply the plain LQR while it is predicted to ride twice the horizon, and plan only
    /// otherwise (most of an episode then costs one rollout a step).
    pub screen: bool,
    /// For `rescue_time` seconds after a push is felt (the rider off the screen's prediction:
    /// `mpc/screen.rs`), plan `rescue_horizon` steps ahead with `rescue_samples` candidates
    /// (0: the plain `horizon`, `samples`); `rescue_time` 0 never rescues. A budget where it is
    /// needed: a push needs a long horizon and many samples, a ride without pushes does not.
    pub rescue_horizon: usize,
    pub rescue_samples: usize,
    pub rescue_time: f64,
    pub seed: u64,
    /// Roll the plans out under the episode's known future (`Controller::foresight`): its
    /// pushes, and its reference speed's changes (the cost's speed and the nominal of each
    /// step's reference, as the environment switches them). For the suite's ceiling: no rider
    /// knows its pushes. Off by default.
    pub clairvoyant: bool,
    /// The feedback the plans are residuals on.
    pub nominal: MpcNominal,
    /// The orbit LQR's firmness where it is the nominal.
    pub orbit: OrbitTuning,
    /// The environment's rules the rollouts obey.
    pub control_period: f64,
    pub physics_dt: f64,
    pub pedal_mode: PedalMode,
    pub limits: Limits,
}

impl Default for MpcSettings {
    fn default() -> MpcSettings {
        MpcSettings::DEFAULT
    }
}

impl MpcSettings {
    pub const DEFAULT: MpcSettings = MpcSettings {
        horizon: 30,
        samples: 32,
        sigma: 0.3,
        knots: 4,
        relax: 0.9,
        screen: true,
        rescue_horizon: 0,
        rescue_samples: 0,
        rescue_time: 0.0,
        seed: 0,
        clairvoyant: false,
        nominal: MpcNominal::TrimLqr,
        orbit: OrbitTuning::DEFAULT,
        control_period: 0.01,
        physics_dt: 0.002,
        pedal_mode: PedalMode::Project,
        limits: Limits {
            theta_s: 0.5,
            theta_b: 0.8,
            reach: 0.99,
        },
    };

    /// Refuses settings no planner runs under, naming the value.
    pub fn validate(&self) -> Result<()> {
        self.orbit.validate()?;
        let bad = |m: String| Err(Error::Input(format!("MPC: {m}")));
        if !(1..=1000).contains(&self.horizon) {
            return bad(format!("horizon = {} must be 1 to 1000 control steps", self.horizon));
        }
        if !(2..=4096).contains(&self.samples) {
            return bad(format!("samples = {} must be 2 to 4096", self.samples));
        }
        if !(1..=self.horizon.max(1)).contains(&self.knots) {
            return bad(format!(
                "knots = {} must be 1 to horizon = {}",
                self.knots, self.horizon
            ));
        }
        if !(self.rescue_horizon == 0 || (self.knots..=1000).contains(&self.rescue_horizon)) {
            return bad(format!(
                "rescue_horizon = {} must be 0 (the horizon) or knots = {} to 1000 control steps",
                self.rescue_horizon, self.knots
            ));
        }
        if !(self.rescue_samples == 0 || (2..=4096).contains(&self.rescue_samples)) {
            return bad(format!(
                "rescue_samples = {} must be 0 (the samples) or 2 to 4096",
                self.rescue_samples
            ));
        }
        if !(self.rescue_time.is_finite() && (0.0..=1000.0).contains(&self.rescue_time)) {
            return bad(format!("rescue_time = {} must be in [0, 1000] s", self.rescue_time));
        }
        if !(self.sigma.is_finite() && (0.0..=2.0).contains(&self.sigma)) {
            return bad(format!("sigma = {} must be in [0, 2] (units of τmax)", self.sigma));
        }
        if !(self.relax.is_finite() && (0.0..=1.0).contains(&self.relax)) {
            return bad(format!("relax = {} must be in [0, 1]", self.relax));
        }
        let ratio = self.control_period / self.physics_dt;
        if !(self.physics_dt > 0.0 && ratio >= 1.0 - 1e-9 && (ratio - ratio.round()).abs() < 1e-6 && ratio <= 10_000.0)
        {
            return bad(format!(
                "control_period = {} must be a whole multiple (at most 10000) of physics_dt = {}",
                self.control_period, self.physics_dt
            ));
        }
        for (name, v) in [
            ("theta_s_limit", self.limits.theta_s),
            ("theta_b_limit", self.limits.theta_b),
            ("reach_limit", self.limits.reach),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be positive"));
            }
        }
        Ok(())
    }

    /// (horizon, samples) of a rescue.
    pub(super) fn rescue_budget(&self) -> (usize, usize) {
        let or = |v: usize, plain: usize| if v == 0 { plain } else { v };
        (
            or(self.rescue_horizon, self.horizon),
            or(self.rescue_samples, self.samples),
        )
    }

    /// Physics sub-steps per control step.
    pub(super) fn substeps(&self) -> usize {
        (self.control_period / self.physics_dt).round() as usize
    }
}
