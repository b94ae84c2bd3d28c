//! One rider: reset from a trim posture, then control steps in named phases — the command
//! (action, controller, limits), the sub-steps (RK4 with the pedal rule at each), the step's
//! end (readout, termination, crossing), the reward, and the outputs (observation, done flags,
//! info row, episode statistics). Allocation-free per step.
//!
//! This file holds the rider's state; each concern is a room of its own, bottom first:
//! [`random`] (its random stream), [`substeps`] (phases 1–2: the command and the sub-steps),
//! [`outputs`] (what a state reads out: termination, reward, info, observation),
//! [`foresight`] (the next steps' pushes and speeds, for a controller that asks),
//! [`episode`] (the episode's start, pushes and speed changes), [`step`] (one control step,
//! phases 1–5 in order) and [`snapshot`] (checkpoints). The rooms extend [`Rider`]; none is
//! named here but to re-export it, so no room depends on this file and this file on it.

mod episode;
mod foresight;
mod outputs;
pub mod random;
mod snapshot;
mod step;
mod substeps;

use rand_xoshiro::Xoshiro256PlusPlus;

use crate::control::Controller;
use crate::env::actuator::Muscles;
use crate::env::push::Push;
use crate::env::reward::Crossings;
use crate::env::shared::{BodyCell, Shared};
use crate::env::speed_profile::SpeedChange;
use crate::env::step_info::{EpisodeAccumulator, EpisodeStats};
use crate::env::task::EnvConfig;
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::kinematics::NQ;
use crate::physics::observation as ob;

pub(crate) use outputs::{EndEval, Readout};
use random::never_reset;
pub use random::rider_rng;
pub use snapshot::RiderSnapshot;
pub(crate) use substeps::{Command, SubStepRun, SubSteps};

/// One rider's outputs for one step, as slices of the batch buffers.
pub struct Slot<'a> {
    pub obs: &'a mut [f32],
    pub info: &'a mut [f64],
    pub reward: &'a mut f64,
    pub terminated: &'a mut bool,
    pub truncated: &'a mut bool,
}

pub struct Rider {
    pub state: State,
    /// Control steps since reset; t = steps · control_period.
    pub steps: u64,
    pub omega_ref: f64,
    /// θw at reset: the wheel-angle reference is θw0 + ω_ref t.
    pub theta_w0: f64,
    /// The start posture (the controller's reset point).
    q0: [f64; NQ],
    grid: usize,
    /// The episode's body: its cell in `Shared::cells` (0 without bodies).
    body: usize,
    prev_action: [f64; NU],
    crossings: Crossings,
    rng: Xoshiro256PlusPlus,
    controller: Option<Box<dyn Controller>>,
    /// Done at the last step, not reset since (for next-step autoreset).
    pub needs_reset: bool,
    /// The last observation; its first `layout.size` entries are used.
    obs: [f32; ob::MAX_SIZE],
    episode: EpisodeAccumulator,
    muscles: Muscles,
    /// The current or next push of the episode (None without pushes, or after the last).
    push: Option<Push>,
    /// The reference speed's change under way or next (None without speed changes).
    speed_change: Option<SpeedChange>,
}

impl Rider {
    pub fn new(seed: u64, index: u64) -> Rider {
        Rider {
            state: State::default(),
            steps: 0,
            omega_ref: 0.0,
            theta_w0: 0.0,
            q0: [0.0; NQ],
            grid: 0,
            body: 0,
            prev_action: [0.0; NU],
            crossings: Crossings::default(),
            rng: rider_rng(seed, index),
            controller: None,
            needs_reset: true,
            obs: [0.0; ob::MAX_SIZE],
            episode: EpisodeAccumulator::default(),
            muscles: Muscles::default(),
            push: None,
            speed_change: None,
        }
    }

    pub fn reseed(&mut self, seed: u64, index: u64) {
        self.rng = rider_rng(seed, index);
    }

    pub fn rng(&self) -> &Xoshiro256PlusPlus {
        &self.rng
    }

    pub fn set_rng(&mut self, rng: Xoshiro256PlusPlus) {
        self.rng = rng;
    }

    /// Never reset since it was made (a reset clears `needs_reset`; an ended episode has steps).
    pub fn never_reset(&self) -> bool {
        never_reset(self.needs_reset, self.steps)
    }

    /// The last observation written, in the layout of `sh`.
    pub fn observation(&self, sh: &Shared) -> &[f32] {
        &self.obs[..sh.obs_box.layout.size]
    }

    /// The statistics of the current episode (of the one just ended, until the next reset).
    pub fn episode_stats(&self) -> EpisodeStats {
        self.episode.stats()
    }

    pub fn time(&self, cfg: &EnvConfig) -> f64 {
        self.steps as f64 * cfg.control_period
    }

    /// The episode's in-batch controller (None without one), as this episode's steps left it.
    pub fn controller(&self) -> Option<&dyn Controller> {
        self.controller.as_deref()
    }

    /// The episode's body: its model, trims, actuation, weight and controllers.
    pub fn cell<'a>(&self, sh: &'a Shared) -> &'a BodyCell {
        &sh.cells[self.body]
    }
}
