//! The batch's riders in chunks, across threads: each chunk of riders with its rows of the
//! output buffers and of the actions ([`Rows`]), the work done on each ([`Work`]: one rider at
//! a time, or four in SIMD lanes), split over the pool so that the split changes nothing.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::env::buffers::Autoreset;
use crate::env::lanes;
use crate::env::rider::{Command, Rider, Slot};
use crate::env::shared::Shared;
use crate::env::step_info::INFO_SIZE;
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::simd::lanes::LANES;

/// Sub-steps (per thread) between two polls for Ctrl-C: ≈ 40 ms of one core.
pub(crate) const WORK_PER_POLL: usize = 20_000;

/// One chunk of riders with their rows of the output buffers and of the actions.
pub(crate) struct Rows<'a> {
    pub(crate) riders: &'a mut [Rider],
    pub(crate) obs: &'a mut [f32],
    pub(crate) info: &'a mut [f64],
    pub(crate) reward: &'a mut [f64],
    pub(crate) terminated: &'a mut [bool],
    pub(crate) truncated: &'a mut [bool],
    pub(crate) terminal_obs: &'a mut [f32],
    pub(crate) actions: &'a [f64],
    /// Entries of one observation.
    pub(crate) width: usize,
    /// The batch index of the chunk's first rider.
    pub(crate) first: usize,
}

impl Rows<'_> {
    /// Runs `f` on every rider of the chunk, each after an interrupt poll (seen on the pool's
    /// threads too): in order on this thread without a pool, else on the pool in pieces of at
    /// least `min_len` riders. Each rider reads and writes only its own rows, so the split
    /// changes nothing in the results. Returns on how many riders `f` ran, and the first error:
    /// `f` fails when interrupted, before changing its rider, or where a controller its rider
    /// needs cannot be built.
    pub(crate) fn run<W: Work>(
        self,
        sh: &Shared,
        pool: Option<&rayon::ThreadPool>,
        min_len: usize,
        work: &W,
    ) -> (usize, Result<()>) {
        match pool {
            None => work.run(sh, self),
            Some(pool) => {
                let ran = AtomicUsize::new(0);
                let result = interrupt::install(Some(pool), |carrier| {
                    rayon::iter::split(self, |rows| rows.halve(min_len)).try_for_each(|rows| {
                        let (n, result) = carrier.run(|| work.run(sh, rows));
                        ran.fetch_add(n, Ordering::Relaxed);
                        result
                    })
                });
                (ran.into_inner(), result)
            }
        }
    }

    /// Runs `f` on every rider of the chunk in order, on this thread, each after an interrupt
    /// poll; stops at the first error. Returns on how many riders `f` ran, and that error.
    fn each<F>(self, sh: &Shared, f: &F) -> (usize, Result<()>)
    where
        F: Fn(&Shared, usize, &mut Rider, &[f64], Slot<'_>, &mut [f32]) -> Result<()>,
    {
        let w = self.width;
        for (k, rider) in self.riders.iter_mut().enumerate() {
            let slot = Slot {
                obs: &mut self.obs[k * w..(k + 1) * w],
                info: &mut self.info[k * INFO_SIZE..(k + 1) * INFO_SIZE],
                reward: &mut self.reward[k],
                terminated: &mut self.terminated[k],
                truncated: &mut self.truncated[k],
            };
            let action = &self.actions[3 * k..3 * k + 3];
            let terminal_obs = &mut self.terminal_obs[k * w..(k + 1) * w];
            if let Err(e) = interrupt::poll().and_then(|()| f(sh, self.first + k, rider, action, slot, terminal_obs)) {
                return (k, Err(e));
            }
        }
        (self.riders.len(), Ok(()))
    }

    /// Steps the chunk's riders (`Batch::step`'s work) four at a time: each rider's command
    /// (or next-step reset) in turn after an interrupt poll, their sub-steps and the evaluation
    /// at their end states together in lanes, then each rider's step end, reward and outputs
    /// (and same-step reset). Returns on how
    /// many riders it ran, and the first error: a command fails only when interrupted, before
    /// changing its rider, and the riders before it in the group are stepped first; a step's
    /// end or a reset fails where a controller it needs cannot be built.
    fn step_in_lanes(self, sh: &Shared, mode: Autoreset) -> (usize, Result<()>) {
        let w = self.width;
        let n = self.riders.len();
        for start in (0..n).step_by(LANES) {
            let end = (start + LANES).min(n);
            let mut commands: [Option<Command>; LANES] = [None; LANES];
            let mut failure = None;
            for k in start..end {
                let rider = &mut self.riders[k];
                let result = interrupt::poll().and_then(|()| {
                    if mode == Autoreset::NextStep && rider.needs_reset {
                        rider.reset(
                            sh,
                            &mut self.obs[k * w..(k + 1) * w],
                            Some(&mut self.info[k * INFO_SIZE..(k + 1) * INFO_SIZE]),
                        )?;
                        self.reward[k] = 0.0;
                        self.terminated[k] = false;
                        self.truncated[k] = false;
                        return Ok(());
                    }
                    commands[k - start] = Some(rider.command(sh, &self.actions[3 * k..3 * k + 3])?);
                    Ok(())
                });
                if let Err(e) = result {
                    failure = Some((k, e));
                    break;
                }
            }
            let torques: [Option<[f64; NU]>; LANES] = commands.map(|c| c.map(|c| c.tau));
            let subs = lanes::integrate(sh, &mut self.riders[start..end], &torques[..end - start]);
            for k in start..end {
                let (Some(command), Some((sub, end))) = (&commands[k - start], &subs[k - start]) else {
                    continue;
                };
                let rider = &mut self.riders[k];
                let mut slot = Slot {
                    obs: &mut self.obs[k * w..(k + 1) * w],
                    info: &mut self.info[k * INFO_SIZE..(k + 1) * INFO_SIZE],
                    reward: &mut self.reward[k],
                    terminated: &mut self.terminated[k],
                    truncated: &mut self.truncated[k],
                };
                let finished = rider
                    .finish_step(sh, command, sub, end.as_ref(), &mut slot)
                    .and_then(|()| {
                        if mode == Autoreset::SameStep && rider.needs_reset {
                            self.terminal_obs[k * w..(k + 1) * w].copy_from_slice(slot.obs);
                            rider.reset(sh, slot.obs, None)?;
                        }
                        Ok(())
                    });
                if let Err(e) = finished {
                    return (k, Err(e));
                }
            }
            if let Some((k, e)) = failure {
                return (k, Err(e));
            }
        }
        (n, Ok(()))
    }

    /// The chunk in two halves, or whole (None) when a half would be under `min_len` riders.
    /// Halves hold whole groups of four where they can, so that lanes stay full.
    fn halve(self, min_len: usize) -> (Self, Option<Self>) {
        let n = self.riders.len();
        if n < 2 * min_len.max(1) {
            return (self, None);
        }
        let half = n / 2;
        let k = if half >= LANES { half - half % LANES } else { half };
        let w = self.width;
        let (riders, riders_b) = self.riders.split_at_mut(k);
        let (obs, obs_b) = self.obs.split_at_mut(k * w);
        let (info, info_b) = self.info.split_at_mut(k * INFO_SIZE);
        let (reward, reward_b) = self.reward.split_at_mut(k);
        let (terminated, terminated_b) = self.terminated.split_at_mut(k);
        let (truncated, truncated_b) = self.truncated.split_at_mut(k);
        let (terminal_obs, terminal_obs_b) = self.terminal_obs.split_at_mut(k * w);
        let (actions, actions_b) = self.actions.split_at(3 * k);
        let first = self.first;
        let a = Rows {
            riders,
            obs,
            info,
            reward,
            terminated,
            truncated,
            terminal_obs,
            actions,
            width: w,
            first,
        };
        let b = Rows {
            riders: riders_b,
            obs: obs_b,
            info: info_b,
            reward: reward_b,
            terminated: terminated_b,
            truncated: truncated_b,
            terminal_obs: terminal_obs_b,
            actions: actions_b,
            width: w,
            first: first + k,
        };
        (a, Some(b))
    }
}

/// What a batch call does to the riders of a chunk, on one thread.
pub(crate) trait Work: Sync {
    fn run(&self, sh: &Shared, rows: Rows<'_>) -> (usize, Result<()>);
}

/// A function of one rider at a time ([`Rows::each`]).
pub(crate) struct EachRider<F>(F);

impl<F> Work for EachRider<F>
where
    F: Fn(&Shared, usize, &mut Rider, &[f64], Slot<'_>, &mut [f32]) -> Result<()> + Sync,
{
    fn run(&self, sh: &Shared, rows: Rows<'_>) -> (usize, Result<()>) {
        rows.each(sh, &self.0)
    }
}

pub(crate) fn each_rider<F>(f: F) -> EachRider<F>
where
    F: Fn(&Shared, usize, &mut Rider, &[f64], Slot<'_>, &mut [f32]) -> Result<()> + Sync,
{
    EachRider(f)
}

/// A step of four riders at a time ([`Rows::step_in_lanes`]).
pub(crate) struct StepInLanes(pub(crate) Autoreset);

impl Work for StepInLanes {
    fn run(&self, sh: &Shared, rows: Rows<'_>) -> (usize, Result<()>) {
        rows.step_in_lanes(sh, self.0)
    }
}
