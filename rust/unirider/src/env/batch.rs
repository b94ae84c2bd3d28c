//! N riders stepped in parallel (rayon) into caller-owned buffers: the binding hands numpy's
//! own memory here, so observations, rewards and infos reach Python without copies.
//!
//! Results are bit-identical for any thread count and any split of the riders between
//! batches: rider i draws from its own generator seeded by (seed, first_rider + i), and no
//! rider reads another's state. A step takes the riders of a chunk four at a time through SIMD
//! lanes (`env::lanes`), whose numbers are each rider's own scalar ones bit for bit, so the
//! grouping changes nothing either.

use crate::env::buffers::{Autoreset, Outputs, Seeds};
use crate::env::chunks::{each_rider, Rows, StepInLanes, Work, WORK_PER_POLL};
use crate::env::rider::{Rider, RiderSnapshot};
use crate::env::shared::Shared;
use crate::env::step_info::{EpisodeStats, INFO_SIZE};
use crate::env::task::EnvConfig;
use crate::error::{Error, Result};
use crate::interrupt;
use crate::physics::integrate::State;
use crate::physics::model::Model;

/// More riders than this is a mistake (≈ 1 GiB of state and buffers), not a workload.
pub const MAX_RIDERS: usize = 1 << 20;
/// More threads than this only costs memory and start-up: the work is the riders' (results do
/// not depend on the thread count, and more threads than riders are never started).
pub const MAX_THREADS: usize = 256;

pub struct Batch {
    shared: Shared,
    riders: Vec<Rider>,
    pool: Option<rayon::ThreadPool>,
    autoreset: Autoreset,
    first_rider: u64,
    num_threads: usize,
    /// A step or reset stopped part-way (interrupted, or a controller could not be built):
    /// riders are at different times.
    interrupted: bool,
    /// Steps take riders four at a time through SIMD lanes ([`Batch::set_lanes`]).
    lanes: bool,
}

impl Batch {
    /// `num_threads = 0` uses every available core; 1 steps on the calling thread.
    pub fn new(
        model: Model,
        cfg: EnvConfig,
        num_envs: usize,
        seed: u64,
        first_rider: u64,
        num_threads: usize,
        autoreset: Autoreset,
    ) -> Result<Batch> {
        if !(1..=MAX_RIDERS).contains(&num_envs) {
            return Err(Error::Input(format!("num_envs = {num_envs} must be 1 to {MAX_RIDERS}")));
        }
        if num_threads > MAX_THREADS {
            return Err(Error::Input(format!(
                "num_threads = {num_threads} must be at most {MAX_THREADS} (0: one per core)"
            )));
        }
        if first_rider.checked_add(num_envs as u64 - 1).is_none() {
            return Err(Error::Input(format!(
                "first_rider = {first_rider} + num_envs = {num_envs} passes 2**64: rider indices would wrap \
                 onto other riders' random streams"
            )));
        }
        let requested = if num_threads == 0 {
            std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
        } else {
            num_threads
        };
        let num_threads = requested.min(num_envs);
        let pool = if num_threads > 1 && num_envs > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(num_threads)
                    .thread_name(|i| format!("unirider-{i}"))
                    .build()
                    .map_err(|e| Error::Input(format!("cannot start {num_threads} threads: {e}")))?,
            )
        } else {
            None
        };
        let kind = cfg.controller;
        let shared = Shared::new(model, cfg, kind, pool.as_ref())?;
        let riders = (0..num_envs as u64)
            .map(|i| Rider::new(seed, first_rider + i))
            .collect();
        Ok(Batch {
            shared,
            riders,
            pool,
            autoreset,
            first_rider,
            num_threads,
            interrupted: false,
            lanes: crate::simd::lanes::avx2(),
        })
    }

    pub fn num_envs(&self) -> usize {
        self.riders.len()
    }

    pub fn num_threads(&self) -> usize {
        self.num_threads
    }

    pub fn first_rider(&self) -> u64 {
        self.first_rider
    }

    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    /// Entries of one observation (the base layout and the blocks the configuration asks for).
    pub fn obs_size(&self) -> usize {
        self.shared.obs_box.layout.size
    }

    pub fn shared(&self) -> &Shared {
        &self.shared
    }

    pub fn model(&self) -> &Model {
        &self.shared.model
    }

    pub fn config(&self) -> &EnvConfig {
        &self.shared.cfg
    }

    pub fn riders(&self) -> &[Rider] {
        &self.riders
    }

    pub fn state(&self, i: usize) -> State {
        self.riders[i].state
    }

    /// Every rider's episode statistics (of the episode just ended, until its reset).
    pub fn episode_stats(&self) -> Vec<EpisodeStats> {
        self.riders.iter().map(|r| r.episode_stats()).collect()
    }

    fn check_outputs(&self, out: &Outputs) -> Result<()> {
        let (n, w) = (self.riders.len(), self.obs_size());
        let sizes = [
            ("obs", out.obs.len(), n * w),
            ("reward", out.reward.len(), n),
            ("terminated", out.terminated.len(), n),
            ("truncated", out.truncated.len(), n),
            ("info", out.info.len(), n * INFO_SIZE),
            ("terminal_obs", out.terminal_obs.len(), n * w),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(Error::Input(format!(
                    "output buffer {name} has {got} entries, the batch needs {want}"
                )));
            }
        }
        Ok(())
    }

    /// Riders stepped between two polls for Ctrl-C: about [`WORK_PER_POLL`] sub-steps for
    /// each thread, so that a poll comes every few tens of milliseconds at any batch size.
    fn chunk_len(&self) -> usize {
        let per_thread = (WORK_PER_POLL / self.shared.cfg.substeps().max(1)).max(1);
        per_thread * self.num_threads.max(1)
    }

    /// Runs `f` on every rider with its rows of the buffers and of `actions` (3 per rider),
    /// chunk by chunk with an interrupt poll before each (and before each rider). Interrupted
    /// after `f` ran on any rider, or failed on one (a controller that cannot be built, which
    /// leaves its rider part-way), the riders are at different times: the batch then refuses
    /// to step until a full reset.
    fn for_each<W: Work>(&mut self, actions: &[f64], out: &mut Outputs, work: W) -> Result<()> {
        let (n, w) = (self.riders.len(), self.obs_size());
        let chunk = self.chunk_len();
        let mut start = 0;
        while start < n {
            if let Err(e) = interrupt::poll() {
                self.interrupted |= start > 0;
                return Err(e);
            }
            let end = (start + chunk).min(n);
            let rows = Rows {
                riders: &mut self.riders[start..end],
                obs: &mut out.obs[start * w..end * w],
                info: &mut out.info[start * INFO_SIZE..end * INFO_SIZE],
                reward: &mut out.reward[start..end],
                terminated: &mut out.terminated[start..end],
                truncated: &mut out.truncated[start..end],
                terminal_obs: &mut out.terminal_obs[start * w..end * w],
                actions: &actions[3 * start..3 * end],
                width: w,
                first: start,
            };
            let min_len = ((end - start) / (4 * self.num_threads.max(1))).max(1);
            let (ran, result) = rows.run(&self.shared, self.pool.as_ref(), min_len, &work);
            if let Err(e) = result {
                self.interrupted |= start > 0 || ran > 0 || e != Error::Interrupted;
                return Err(e);
            }
            start = end;
        }
        Ok(())
    }

    /// Resets the riders of `mask` (all when None): new start states, reward 0, not done.
    pub fn reset(&mut self, seeds: Seeds, mask: Option<&[bool]>, out: &mut Outputs) -> Result<()> {
        self.check_outputs(out)?;
        let n = self.riders.len();
        if let Some(m) = mask {
            if m.len() != n {
                return Err(Error::Input(format!(
                    "mask (reset_mask) has {} entries, expected num_envs = {n}",
                    m.len()
                )));
            }
        }
        if let Seeds::PerRider(list) = seeds {
            if list.len() != n {
                return Err(Error::Input(format!(
                    "got {} seeds, expected one per rider (num_envs = {n})",
                    list.len()
                )));
            }
        }
        let first = self.first_rider;
        let zeros = vec![0.0; 3 * n];
        let everyone = mask.is_none_or(|m| m.iter().all(|&on| on));
        if everyone {
            self.interrupted = false;
        }
        self.for_each(
            &zeros,
            out,
            each_rider(|sh, i, rider, _, slot, _| {
                if mask.is_some_and(|m| !m[i]) {
                    return Ok(());
                }
                match seeds {
                    Seeds::Keep => {}
                    Seeds::One(s) => rider.reseed(s, first + i as u64),
                    Seeds::PerRider(list) => rider.reseed(list[i], first + i as u64),
                }
                rider.reset(sh, slot.obs, Some(slot.info))?;
                *slot.reward = 0.0;
                *slot.terminated = false;
                *slot.truncated = false;
                Ok(())
            }),
        )
    }

    /// Steps every rider by one control period with its action row (N × 3, finite; each
    /// entry is clipped into [−1, 1]). Fails before stepping anything on a bad action.
    pub fn step(&mut self, actions: &[f64], out: &mut Outputs) -> Result<()> {
        self.check_outputs(out)?;
        let n = self.riders.len();
        if actions.len() != 3 * n {
            return Err(Error::Input(format!(
                "actions must have shape ({n}, 3): got {} numbers for {n} riders",
                actions.len()
            )));
        }
        if let Some(j) = actions.iter().position(|a| !a.is_finite()) {
            return Err(Error::Input(format!(
                "action of rider {} entry {} is {}: actions must be finite",
                j / 3,
                j % 3,
                actions[j]
            )));
        }
        if self.interrupted {
            return Err(Error::Input(
                "an earlier step or reset was interrupted part-way (or failed), so the riders are at \
                 different times: call reset() (all riders) first"
                    .into(),
            ));
        }
        let mode = self.autoreset;
        // Next-step autoreset starts a rider that was never reset; the other modes step it, so
        // it must have a start first.
        if mode != Autoreset::NextStep {
            if let Some(i) = self.riders.iter().position(Rider::never_reset) {
                return Err(Error::Input(format!(
                    "rider {i} was never reset: call reset() before the first step"
                )));
            }
        }
        if self.lanes {
            return self.for_each(actions, out, StepInLanes(mode));
        }
        self.for_each(
            actions,
            out,
            each_rider(|sh, _, rider, action, slot, term_obs| {
                if mode == Autoreset::NextStep && rider.needs_reset {
                    rider.reset(sh, slot.obs, Some(slot.info))?;
                    *slot.reward = 0.0;
                    *slot.terminated = false;
                    *slot.truncated = false;
                    return Ok(());
                }
                let mut slot = slot;
                rider.step(sh, action, &mut slot)?;
                if mode == Autoreset::SameStep && rider.needs_reset {
                    term_obs.copy_from_slice(slot.obs);
                    rider.reset(sh, slot.obs, None)?;
                }
                Ok(())
            }),
        )
    }

    /// Whether steps take riders four at a time through SIMD lanes (the default where the CPU
    /// has AVX2) or one at a time; the results are the same bit for bit.
    pub fn lanes(&self) -> bool {
        self.lanes
    }

    /// Steps through lanes (where the CPU has AVX2; elsewhere lanes stay off) or one rider at a
    /// time, for comparisons and benchmarks.
    pub fn set_lanes(&mut self, on: bool) {
        self.lanes = on && crate::simd::lanes::avx2();
    }

    /// A push of `impulse` N·s on rider `i` from its next step on ([`Rider::push_now`]).
    pub fn push(&mut self, i: usize, impulse: f64) -> Result<()> {
        rider_at(&mut self.riders, i)?.push_now(&self.shared, impulse)
    }

    /// Moves rider `i`'s reference to the grid speed `speed` m/s now ([`Rider::set_speed`]).
    pub fn set_speed(&mut self, i: usize, speed: f64) -> Result<()> {
        rider_at(&mut self.riders, i)?.set_speed(&self.shared, speed)
    }

    /// Every rider's evolving state, and the batch's guard: a snapshot of a batch whose step or
    /// reset was interrupted part-way is one of an interrupted batch (each rider says so), so
    /// that restored, or unpickled, it refuses to step until a full reset as the batch did.
    pub fn snapshot(&self) -> Vec<RiderSnapshot> {
        let mut riders: Vec<RiderSnapshot> = self.riders.iter().map(|r| r.snapshot(&self.shared)).collect();
        riders.iter_mut().for_each(|r| r.interrupted = self.interrupted);
        riders
    }

    /// Restores [`Batch::snapshot`] output, guard included: a snapshot taken before an
    /// interruption gives a batch that steps, one taken after it a batch that asks for a reset.
    pub fn restore(&mut self, snapshots: &[RiderSnapshot]) -> Result<()> {
        if snapshots.len() != self.riders.len() {
            return Err(Error::Input(format!(
                "the snapshot holds {} riders, this batch has {}",
                snapshots.len(),
                self.riders.len()
            )));
        }
        // Check every snapshot before changing any rider: a bad one leaves the batch as it was.
        for (i, s) in snapshots.iter().enumerate() {
            Rider::check_snapshot(&self.shared, s).map_err(|e| Error::Input(format!("rider {i}: {e}")))?;
        }
        for (r, s) in self.riders.iter_mut().zip(snapshots) {
            r.restore(&self.shared, s)?;
        }
        self.interrupted = snapshots.iter().any(|s| s.interrupted);
        Ok(())
    }
}

/// Rider `i` of `riders`, or an error naming how many there are.
fn rider_at(riders: &mut [Rider], i: usize) -> Result<&mut Rider> {
    let n = riders.len();
    riders
        .get_mut(i)
        .ok_or_else(|| Error::Input(format!("rider {i} does not exist (num_envs = {n})")))
}

#[cfg(test)]
mod tests;
