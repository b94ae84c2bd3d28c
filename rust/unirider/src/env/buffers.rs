//! What the batch reads and writes: the autoreset mode, the seeds of a reset, and the output
//! buffers (the caller's memory: numpy's, from the binding) with an owned set for Rust callers.

use crate::env::step_info::INFO_SIZE;

/// What happens to a rider after its episode ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Autoreset {
    /// Nothing: the caller resets (the single `Env`).
    Disabled,
    /// Gymnasium's next-step mode: the next `step` resets the rider instead of stepping it,
    /// returning the start observation, reward 0 and not done.
    NextStep,
    /// SB3's same-step mode: the rider is reset within the step that ended it; the final
    /// observation goes to `terminal_obs`, the returned one is the new start.
    SameStep,
}

/// Which seeds a reset uses.
#[derive(Clone, Copy, Debug)]
pub enum Seeds<'a> {
    /// Every rider continues its own random stream.
    Keep,
    /// Rider i is reseeded from (seed, first_rider + i).
    One(u64),
    /// Rider i is reseeded from (seeds[i], first_rider + i).
    PerRider(&'a [u64]),
}

/// The caller's output buffers: row i belongs to rider i.
pub struct Outputs<'a> {
    /// N × observation::SIZE.
    pub obs: &'a mut [f32],
    pub reward: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    /// N × INFO_SIZE (fields in `step_info::INFO_FIELDS`).
    pub info: &'a mut [f64],
    /// N × observation::SIZE: the final observation of the riders done at this step
    /// (same-step autoreset only; other rows are stale).
    pub terminal_obs: &'a mut [f32],
}

/// Owned buffers for Rust callers (tests, benchmarks).
#[derive(Clone, Debug)]
pub struct Buffers {
    pub obs: Vec<f32>,
    pub reward: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub info: Vec<f64>,
    pub terminal_obs: Vec<f32>,
}

impl Buffers {
    /// Buffers for n riders of observations of `obs_size` entries ([`Batch::obs_size`]).
    pub fn new(n: usize, obs_size: usize) -> Buffers {
        Buffers {
            obs: vec![0.0; n * obs_size],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            info: vec![0.0; n * INFO_SIZE],
            terminal_obs: vec![0.0; n * obs_size],
        }
    }

    pub fn outputs(&mut self) -> Outputs<'_> {
        Outputs {
            obs: &mut self.obs,
            reward: &mut self.reward,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            info: &mut self.info,
            terminal_obs: &mut self.terminal_obs,
        }
    }
}
