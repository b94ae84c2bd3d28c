//! A rider's checkpoint: everything that evolves, serialisable, checked before it is restored
//! (the controller is rebuilt from q0 and ω_ref, not stored).

use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use super::random::never_reset;
use super::Rider;
use crate::env::actuator::Muscles;
use crate::env::push::Push;
use crate::env::reward::Crossings;
use crate::env::shared::Shared;
use crate::env::speed_profile::SpeedChange;
use crate::env::step_info::EpisodeAccumulator;
use crate::error::Result;
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::kinematics::NQ;

/// A rider's evolving state, serialisable (the controller is rebuilt from q0 and ω_ref).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RiderSnapshot {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub steps: u64,
    pub omega_ref: f64,
    pub theta_w0: f64,
    pub q0: [f64; NQ],
    pub grid: usize,
    /// The episode's body (its cell of the batch's body grid); absent in snapshots from
    /// before bodies existed, whose riders all had cell 0.
    #[serde(default)]
    pub body: usize,
    pub prev_action: [f64; NU],
    pub crossings: Crossings,
    pub rng: Xoshiro256PlusPlus,
    pub needs_reset: bool,
    pub obs: Vec<f32>,
    /// Absent in snapshots from before the statistics existed: they restart from zero.
    #[serde(default)]
    pub episode: EpisodeAccumulator,
    /// The muscles' activations (`actuator = "muscle"`; zero otherwise).
    #[serde(default)]
    pub muscles: Muscles,
    /// The episode's current or next push (`env/push.rs`); absent without pushes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub push: Option<Push>,
    /// The reference speed's change under way or next (`env/speed_profile.rs`); absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_change: Option<SpeedChange>,
    /// The batch's guard, on every rider of its snapshot: a step or reset of the batch was
    /// interrupted part-way, so its riders are at different times (`Batch::snapshot`). Written
    /// only when set.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interrupted: bool,
}

impl Rider {
    /// Everything that evolves, for pickling and checkpoints.
    pub fn snapshot(&self, sh: &Shared) -> RiderSnapshot {
        RiderSnapshot {
            q: self.state.q,
            qd: self.state.qd,
            steps: self.steps,
            omega_ref: self.omega_ref,
            theta_w0: self.theta_w0,
            q0: self.q0,
            grid: self.grid,
            body: self.body,
            prev_action: self.prev_action,
            crossings: self.crossings,
            rng: self.rng.clone(),
            needs_reset: self.needs_reset,
            obs: self.obs[..sh.obs_box.layout.size].to_vec(),
            episode: self.episode,
            muscles: self.muscles,
            push: self.push,
            speed_change: self.speed_change,
            interrupted: false,
        }
    }

    /// Whether a snapshot fits this environment and could have come from [`Rider::snapshot`]:
    /// a restored clock, speed or state outside the episode's reach would misreport silently.
    pub fn check_snapshot(sh: &Shared, s: &RiderSnapshot) -> Result<()> {
        let bad = |what: String| Err(crate::error::Error::Input(format!("invalid rider snapshot: {what}")));
        if s.body >= sh.cells.len()
            || s.grid >= sh.cells[s.body].grid.omegas.len()
            || s.obs.len() != sh.obs_box.layout.size
        {
            return bad(
                "it does not fit this environment's configuration (body grid, speed grid, observation size)".into(),
            );
        }
        let cell = &sh.cells[s.body];
        // A rider never reset has no speed of its own yet.
        if !never_reset(s.needs_reset, s.steps) && s.omega_ref.to_bits() != cell.grid.omegas[s.grid].to_bits() {
            return bad(format!(
                "omega_ref = {} is not the speed of its grid point ({})",
                s.omega_ref, cell.grid.omegas[s.grid]
            ));
        }
        if s.steps > sh.cfg.max_steps() {
            return bad(format!(
                "steps = {} is past the episode's end ({} control steps)",
                s.steps,
                sh.cfg.max_steps()
            ));
        }
        let numbers =
            s.q.iter()
                .chain(&s.qd)
                .chain(&s.q0)
                .chain(&s.prev_action)
                .chain([&s.theta_w0]);
        if !numbers.clone().all(|v| v.is_finite()) || !s.obs.iter().all(|v| v.is_finite()) {
            return bad("it holds a non-finite number".into());
        }
        if s.prev_action.iter().any(|a| a.abs() > 1.0) || !s.crossings.is_valid(&sh.cfg, s.steps) {
            return bad("its previous action or crossing counter is out of range".into());
        }
        if !s.muscles.is_valid() || (cell.actuation.muscle.is_none() && s.muscles != Muscles::default()) {
            return bad(format!(
                "its muscle activations {:?} are not in [0, 1] (or not zero for direct actuation)",
                s.muscles.0
            ));
        }
        let ramp = sh.cfg.ramp_steps();
        if s.speed_change
            .is_some_and(|c| c.target >= cell.grid.omegas.len() || (c.every != 0 && c.every != ramp))
        {
            return bad(format!(
                "its speed change {:?} does not fit the speed grid or ramp",
                s.speed_change
            ));
        }
        if s.push.is_some_and(|p| !p.is_valid(&sh.cfg)) {
            return bad(format!("its push {:?} does not fit the push fields", s.push));
        }
        if !s.needs_reset && cell.model.dynamics(s.q, s.qd).is_err() {
            return bad(format!("its state q = {:?} is outside the model's reach", s.q));
        }
        Ok(())
    }

    /// Restores a snapshot taken from a batch with the same configuration.
    pub fn restore(&mut self, sh: &Shared, s: &RiderSnapshot) -> Result<()> {
        Self::check_snapshot(sh, s)?;
        self.state = State::new(s.q, s.qd);
        self.steps = s.steps;
        self.omega_ref = s.omega_ref;
        self.theta_w0 = s.theta_w0;
        self.q0 = s.q0;
        self.grid = s.grid;
        self.body = s.body;
        self.prev_action = s.prev_action;
        self.crossings = s.crossings;
        self.rng = s.rng.clone();
        self.needs_reset = s.needs_reset;
        self.obs[..s.obs.len()].copy_from_slice(&s.obs);
        self.episode = s.episode;
        self.muscles = s.muscles;
        self.push = s.push;
        self.speed_change = s.speed_change;
        self.start_controller(sh)
    }
}
