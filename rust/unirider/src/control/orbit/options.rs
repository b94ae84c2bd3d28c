//! The margins and the discretization of an orbit, checked against the rider they are for.

use std::f64::consts::TAU;

use crate::control::trim_lqr::CONTROL_PERIOD;
use crate::error::{Error, Result};
use crate::physics::model::Model;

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

    /// What a cached orbit is keyed on, besides the parameters and ω.
    pub(super) fn key(&self) -> [f64; 8] {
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
