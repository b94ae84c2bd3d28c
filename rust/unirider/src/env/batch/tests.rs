//! The batch's tests: results that do not depend on threads, splits or bodies; bad actions;
//! the autoreset modes; a controller in the batch; interruptions part way through a step.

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
