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
    /// A step or reset was interrupted part-way: riders are at different times.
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
    /// after `f` ran on any rider, the riders are at different times: the batch then refuses to
    /// step until a full reset.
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
                self.interrupted |= start > 0 || ran > 0;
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
                rider.reset(sh, slot.obs, Some(slot.info));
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
                "an earlier step or reset was interrupted part-way, so the riders are at different \
                 times: call reset() (all riders) first"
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
                    rider.reset(sh, slot.obs, Some(slot.info));
                    *slot.reward = 0.0;
                    *slot.terminated = false;
                    *slot.truncated = false;
                    return Ok(());
                }
                let mut slot = slot;
                rider.step(sh, action, &mut slot)?;
                if mode == Autoreset::SameStep && rider.needs_reset {
                    term_obs.copy_from_slice(slot.obs);
                    rider.reset(sh, slot.obs, None);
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
mod tests {
    use super::*;
    use crate::control::trim::TrimTable;
    use crate::env::buffers::Buffers;
    use crate::env::step_info::{info, Termination};
    use crate::env::task::Task;
    use crate::physics::observation as ob;
    use crate::physics::params::Params;
    use std::sync::Arc;

    fn batch(task: Task, n: usize, seed: u64, first: u64, threads: usize, mode: Autoreset) -> Batch {
        let p = Params::default();
        let cfg = EnvConfig::preset(task, &p);
        Batch::new(Model::new(p).unwrap(), cfg, n, seed, first, threads, mode).unwrap()
    }

    /// A deterministic, rider-dependent action sequence.
    fn actions(n: usize, first: u64, step: usize) -> Vec<f64> {
        (0..n * 3)
            .map(|j| {
                let (i, k) = (first as usize + j / 3, j % 3);
                0.05 * ((0.37 * step as f64 + 1.3 * i as f64 + 2.1 * k as f64).sin())
            })
            .collect()
    }

    fn run(b: &mut Batch, steps: usize) -> Buffers {
        let n = b.num_envs();
        let mut buf = Buffers::new(n, ob::BASE_SIZE);
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        let mut trace = Buffers::new(n, ob::BASE_SIZE);
        trace.obs.clear();
        trace.reward.clear();
        trace.info.clear();
        for s in 0..steps {
            b.step(&actions(n, b.first_rider(), s), &mut buf.outputs()).unwrap();
            trace.obs.extend_from_slice(&buf.obs);
            trace.reward.extend_from_slice(&buf.reward);
            trace.info.extend_from_slice(&buf.info);
        }
        trace
    }

    #[test]
    fn results_do_not_depend_on_threads_or_splits() {
        let steps = 60;
        let one = run(&mut batch(Task::Ride, 4, 7, 0, 1, Autoreset::NextStep), steps);
        let two = run(&mut batch(Task::Ride, 4, 7, 0, 2, Autoreset::NextStep), steps);
        assert_eq!(one.obs, two.obs);
        assert_eq!(
            one.reward.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
            two.reward.iter().map(|r| r.to_bits()).collect::<Vec<_>>()
        );
        // Riders 2 and 3 alone, in their own batch, see exactly the same.
        let half = run(&mut batch(Task::Ride, 2, 7, 2, 2, Autoreset::NextStep), steps);
        for s in 0..steps {
            let w = ob::BASE_SIZE;
            let whole = &one.obs[(s * 4 + 2) * w..(s * 4 + 4) * w];
            assert_eq!(whole, &half.obs[s * 2 * w..(s + 1) * 2 * w], "step {s}");
        }
    }

    /// A ride batch at one speed whose riders draw their bodies from a 3 × 3 grid.
    fn bodies_batch(n: usize, seed: u64, first: u64, threads: usize) -> Batch {
        let p = Params::default();
        let json = serde_json::json!({
            "speed_min": 1.0, "speed_max": 1.0,
            "bodies": {"height": [1.3, 1.9], "mass": [30, 100], "height_step": 0.3, "mass_step": 35},
        });
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json).unwrap();
        Batch::new(
            Model::new(p).unwrap(),
            cfg,
            n,
            seed,
            first,
            threads,
            Autoreset::NextStep,
        )
        .unwrap()
    }

    #[test]
    fn randomized_bodies_do_not_depend_on_threads_or_splits() {
        let steps = 150;
        let one = run(&mut bodies_batch(6, 9, 0, 1), steps);
        let two = run(&mut bodies_batch(6, 9, 0, 2), steps);
        assert_eq!(one.obs, two.obs);
        assert_eq!(
            one.info.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            two.info.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let half = run(&mut bodies_batch(3, 9, 3, 2), steps);
        for s in 0..steps {
            let whole = &one.info[(s * 6 + 3) * INFO_SIZE..(s * 6 + 6) * INFO_SIZE];
            let part = &half.info[s * 3 * INFO_SIZE..(s + 1) * 3 * INFO_SIZE];
            assert_eq!(
                whole.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                part.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "step {s}"
            );
        }
        // The bodies really differ: over the episodes of 150 steps, several heights and masses.
        let column = |k: usize| -> std::collections::BTreeSet<u64> {
            one.info.chunks(INFO_SIZE).map(|row| row[k].to_bits()).collect()
        };
        assert!(column(info::HEIGHT).len() >= 2 && column(info::MASS).len() >= 2);
    }

    #[test]
    fn each_rider_reads_its_own_body() {
        let mut b = bodies_batch(16, 4, 0, 1);
        assert_eq!(b.shared().cells.len(), 9);
        let mut buf = Buffers::new(16, b.obs_size());
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        let mut bodies = std::collections::BTreeSet::new();
        for (i, rider) in b.riders().iter().enumerate() {
            let cell = rider.cell(b.shared());
            let body = cell.body.unwrap();
            let row = &buf.info[i * INFO_SIZE..(i + 1) * INFO_SIZE];
            assert_eq!((row[info::HEIGHT], row[info::MASS]), (body.height, body.mass));
            assert_eq!(cell.model.params, Params::from_body(body.height, body.mass).unwrap());
            // Forces are observed per the rider's own weight; the speed is its wheel's.
            let f = buf.obs[i * b.obs_size() + ob::F_SADDLE] as f64 * cell.weight;
            assert!(
                (f - row[info::F_SADDLE]).abs() < 1e-4 * cell.weight,
                "{f} vs {}",
                row[info::F_SADDLE]
            );
            assert!((rider.omega_ref * cell.model.params.r_w - 1.0).abs() < 1e-12);
            bodies.insert((body.height.to_bits(), body.mass.to_bits()));
        }
        assert!(bodies.len() >= 4, "16 riders drew {} bodies", bodies.len());
        // The trim posture of the reward and the start is the rider's own.
        let r = &b.riders()[0];
        let own = TrimTable::shared(&r.cell(b.shared()).model, r.omega_ref, 72).unwrap();
        assert!(Arc::ptr_eq(&own, &r.cell(b.shared()).grid.trims[0]));
    }

    #[test]
    fn bad_actions_fail_before_stepping() {
        let mut b = batch(Task::Balance, 2, 1, 0, 1, Autoreset::NextStep);
        let mut buf = Buffers::new(2, ob::BASE_SIZE);
        b.reset(Seeds::One(3), None, &mut buf.outputs()).unwrap();
        let before = b.state(0);
        let err = b
            .step(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0], &mut buf.outputs())
            .unwrap_err()
            .to_string();
        assert!(err.contains("rider 1 entry 1"), "{err}");
        assert!(b
            .step(&[0.0; 5], &mut buf.outputs())
            .unwrap_err()
            .to_string()
            .contains("shape (2, 3)"));
        assert_eq!(b.state(0), before);
    }

    #[test]
    fn autoreset_modes() {
        // Without torque the rider falls within a few seconds.
        for mode in [Autoreset::NextStep, Autoreset::SameStep] {
            let mut b = batch(Task::Balance, 1, 5, 0, 1, mode);
            let mut buf = Buffers::new(1, ob::BASE_SIZE);
            b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
            let mut done_at = None;
            let mut fell = false;
            for s in 0..1000 {
                let prev = buf.obs.clone();
                b.step(&[0.0; 3], &mut buf.outputs()).unwrap();
                assert!(buf.obs.iter().all(|v| v.is_finite()));
                if let Some(d) = done_at {
                    if mode == Autoreset::NextStep && s == d + 1 {
                        assert_eq!(buf.reward[0], 0.0);
                        assert!(!buf.terminated[0] && !buf.truncated[0]);
                        assert_ne!(buf.obs, prev);
                        assert_eq!(b.riders()[0].steps, 0);
                        break;
                    }
                }
                if buf.terminated[0] {
                    assert_ne!(buf.info[info::TERMINATION], Termination::None as u8 as f64);
                    fell = true;
                    if mode == Autoreset::SameStep {
                        // The returned observation is already the new start.
                        assert_eq!(b.riders()[0].steps, 0);
                        assert_ne!(buf.terminal_obs, buf.obs);
                        break;
                    }
                    done_at = Some(s);
                }
            }
            assert!(fell, "{mode:?}: never fell");
        }
    }

    #[test]
    fn trim_lqr_in_the_batch_rides() {
        let p = Params::default();
        let json = serde_json::json!({"controller": "trim_lqr", "speed_min": 0.9, "speed_max": 0.9});
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json).unwrap();
        let mut b = Batch::new(Model::new(p).unwrap(), cfg, 2, 11, 0, 1, Autoreset::Disabled).unwrap();
        let mut buf = Buffers::new(2, ob::BASE_SIZE);
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        let mut crossings = 0.0;
        for s in 0..200 {
            b.step(&[0.0; 6], &mut buf.outputs()).unwrap();
            assert!(
                !buf.terminated[0] && !buf.terminated[1],
                "fell at step {s}: {:?}",
                &buf.info[info::TERMINATION]
            );
            crossings += buf.info[info::CROSSING];
        }
        assert!(crossings > 0.0);
    }

    /// 16 riders of 10⁴ sub-steps a control step (≈ 20 ms each on one core).
    fn slow_batch() -> Batch {
        let p = Params::default();
        let json = serde_json::json!({"control_period": 0.1, "physics_dt": 1e-5});
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json).unwrap();
        Batch::new(Model::new(p).unwrap(), cfg, 16, 1, 0, 1, Autoreset::NextStep).unwrap()
    }

    #[test]
    fn a_step_interrupted_part_way_asks_for_a_full_reset() {
        use crate::interrupt;
        let mut b = slow_batch();
        let n = b.num_envs();
        let mut buf = Buffers::new(n, ob::BASE_SIZE);
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        // Two riders a chunk (10⁴ sub-steps each, ≈ 300 ms in all): the hook, first asked once
        // an interval has passed, stops the step after a chunk or more.
        let zeros = [0.0; 48];
        let stopped = interrupt::with_hook(Box::new(|| true), || b.step(&zeros, &mut buf.outputs()));
        assert_eq!(stopped, Err(Error::Interrupted));
        let stepped = b.riders().iter().filter(|r| r.steps == 1).count();
        assert!(stepped > 0 && stepped < n, "{stepped} of {n} riders stepped");
        let err = b.step(&zeros, &mut buf.outputs()).unwrap_err().to_string();
        assert!(err.contains("call reset()"), "{err}");
        // A partial reset does not bring the riders back in step; a full one does.
        let some: Vec<bool> = (0..n).map(|i| i % 2 == 0).collect();
        b.reset(Seeds::Keep, Some(&some), &mut buf.outputs()).unwrap();
        assert!(b.step(&zeros, &mut buf.outputs()).is_err());
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        b.step(&zeros, &mut buf.outputs()).unwrap();
    }

    #[test]
    fn a_snapshot_keeps_the_interrupted_guard() {
        use crate::interrupt;
        let mut b = slow_batch();
        let n = b.num_envs();
        let mut buf = Buffers::new(n, ob::BASE_SIZE);
        b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
        let before = b.snapshot();
        assert!(!serde_json::to_string(&before).unwrap().contains("interrupted"));
        let zeros = [0.0; 48];
        let stopped = interrupt::with_hook(Box::new(|| true), || b.step(&zeros, &mut buf.outputs()));
        assert_eq!(stopped, Err(Error::Interrupted));
        // Restored elsewhere (as unpickling does), the interrupted batch still asks for a reset.
        let after = b.snapshot();
        assert!(after.iter().all(|s| s.interrupted));
        let mut copy = slow_batch();
        copy.restore(&serde_json::from_str::<Vec<RiderSnapshot>>(&serde_json::to_string(&after).unwrap()).unwrap())
            .unwrap();
        let err = copy.step(&zeros, &mut buf.outputs()).unwrap_err().to_string();
        assert!(err.contains("call reset()"), "{err}");
        // A snapshot from before the interruption gives back a batch that steps.
        b.restore(&before).unwrap();
        b.step(&zeros, &mut buf.outputs()).unwrap();
        assert!(b.riders().iter().all(|r| r.steps == 1));
    }

    #[test]
    fn a_planner_step_stops_inside_a_rider() {
        use crate::interrupt;
        let p = Params::default();
        // One plan ≈ 0.45 s of one core a rider (measured on the development machine; rollouts
        // end early where a rider falls): far longer than the interval between two asks of the
        // hook, on a machine several times faster too.
        let json = serde_json::json!({"controller": "mpc", "mpc_screen": false, "mpc_horizon": 500, "mpc_samples": 1500,
                                      "speed_min": 1.0, "speed_max": 1.0});
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json).unwrap();
        for threads in [1, 2] {
            let make = || {
                Batch::new(
                    Model::new(p.clone()).unwrap(),
                    cfg.clone(),
                    2,
                    3,
                    0,
                    threads,
                    Autoreset::Disabled,
                )
            };
            let (mut b, mut fresh) = (make().unwrap(), make().unwrap());
            let mut buf = Buffers::new(2, ob::BASE_SIZE);
            b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
            fresh.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
            // Stop at the second ask of the hook, one interval (50 ms) into the first rider's
            // plan: polled by riders, the step would not notice.
            let asked = std::cell::Cell::new(0);
            let hook: interrupt::Hook = Box::new(move || {
                asked.set(asked.get() + 1);
                asked.get() >= 2
            });
            let stopped = interrupt::with_hook(hook, || b.step(&[0.0; 6], &mut buf.outputs()));
            assert_eq!(stopped, Err(Error::Interrupted), "{threads} threads");
            let stepped = b.riders().iter().filter(|r| r.steps == 1).count();
            // The riders stopped inside their plans are as they were; the result of the next
            // step is that of a batch never interrupted.
            if stepped == 0 {
                let mut mine = Buffers::new(2, ob::BASE_SIZE);
                b.step(&[0.0; 6], &mut mine.outputs()).unwrap();
                fresh.step(&[0.0; 6], &mut buf.outputs()).unwrap();
                assert_eq!(mine.obs, buf.obs, "{threads} threads");
            } else {
                assert!(b.step(&[0.0; 6], &mut buf.outputs()).is_err());
            }
        }
    }

    #[test]
    fn an_interrupted_grid_of_bodies_is_an_interruption_not_bad_input() {
        use crate::interrupt;
        use std::cell::Cell;
        let p = Params::default();
        let json = serde_json::json!({"bodies": {"height": [1.15, 2.1], "mass": [20, 146], "mass_step": 6}});
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json).unwrap();
        for threads in [1, 2] {
            // Stop at the second ask, 100 ms in: inside a body's trim solves (≈ 0.15 s a body).
            let asked = Cell::new(0);
            let hook: interrupt::Hook = Box::new(move || {
                asked.set(asked.get() + 1);
                asked.get() >= 2
            });
            let model = Model::new(p.clone()).unwrap();
            let built = interrupt::with_hook(hook, || {
                Batch::new(model, cfg.clone(), 2, 0, 0, threads, Autoreset::NextStep).map(|_| ())
            });
            assert_eq!(built, Err(Error::Interrupted), "{threads} threads");
        }
    }
}
