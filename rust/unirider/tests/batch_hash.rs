//! A fingerprint of the stepping path: observations, rewards, done flags, info rows, terminal
//! observations and snapshots of 16 riders over 400 steps, for several configurations, on 1
//! thread (the sequential path) and 2 (the rayon path). The two must agree bit for bit (the
//! determinism contract); the printed hash is what a refactoring of the stepping path must
//! leave unchanged (`cargo test -p unirider --release --test batch_hash -- --nocapture`).

use unirider::env::step_info::info::{self, PUSH_FORCE};
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task, INFO_SIZE};
use unirider::{Model, Params};

/// FNV-1a over the bytes fed to it: stable across Rust versions, unlike `DefaultHasher`.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    fn f64s(&mut self, values: &[f64]) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }

    fn f32s(&mut self, values: &[f32]) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }

    fn bools(&mut self, values: &[bool]) {
        for &v in values {
            self.bytes(&[v as u8]);
        }
    }
}

/// Deterministic actions in [−1.25, 1.25] (some clipped), different per rider and step.
fn actions(n: usize, step: usize) -> Vec<f64> {
    (0..3 * n)
        .map(|j| {
            let mut z = (step as u64) << 32 | j as u64;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            2.5 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.25
        })
        .collect()
}

/// The configurations: each task, the in-batch controllers, the muscles, the pedal modes,
/// the crossing rules, bodies (observed), an upright start.
const CONFIGS: &[(Task, &str, Autoreset, usize)] = &[
    (Task::Ride, "{}", Autoreset::NextStep, 400),
    (Task::Balance, "{}", Autoreset::SameStep, 400),
    (Task::Paper, r#"{"start": "upright"}"#, Autoreset::SameStep, 400),
    (
        Task::Ride,
        r#"{"controller": "trim_lqr", "time_limit": 2.0}"#,
        Autoreset::SameStep,
        400,
    ),
    (
        Task::Balance,
        r#"{"controller": "split_lqr", "pedal_mode": "clip"}"#,
        Autoreset::NextStep,
        400,
    ),
    (
        Task::Ride,
        r#"{"actuator": "muscle", "pedal_mode": "free", "crossing_pay": "bucket"}"#,
        Autoreset::SameStep,
        400,
    ),
    (
        Task::Ride,
        r#"{"bodies": {"height": [1.5, 1.8], "mass": [50, 80]}, "observe_body": true, "time_limit": 1.5}"#,
        Autoreset::SameStep,
        400,
    ),
    (
        Task::Balance,
        r#"{"controller": "mpc", "mpc_horizon": 8, "mpc_samples": 4, "time_limit": 0.5}"#,
        Autoreset::SameStep,
        60,
    ),
];

/// The push task: pushes both ways at the default rate; one large push with the trim LQR; the
/// track task's speed changes, with the trim LQR following them.
const PUSH_CONFIGS: &[(Task, &str, Autoreset, usize)] = &[
    (
        Task::Track,
        r#"{"controller": "trim_lqr", "speed_change_interval": 1.0}"#,
        Autoreset::SameStep,
        400,
    ),
    (Task::Push, r#"{"time_limit": 3.0}"#, Autoreset::SameStep, 400),
    (
        Task::Push,
        r#"{"controller": "trim_lqr", "push_interval": 0, "push_start": 0.5, "push_impulse_min": 15}"#,
        Autoreset::NextStep,
        200,
    ),
];

/// The info columns added after the fingerprints were published (the commanded torques, the
/// crank readouts), hashed apart from them.
const LATER: [usize; 7] = [
    info::TAU_CMD,
    info::TAU_CMD + 1,
    info::TAU_CMD + 2,
    info::CRANKS,
    info::CRANKS + 1,
    info::CRANKS + 2,
    info::CRANKS + 3,
];

/// (the published fingerprint, the later columns' hash) of one configuration.
fn fingerprint(task: Task, overrides: &str, mode: Autoreset, steps: usize, threads: usize) -> (u64, u64) {
    let with_push_column = matches!(task, Task::Push | Task::Track);
    let n = 16;
    let params = Params::default();
    let overrides: serde_json::Value = serde_json::from_str(overrides).unwrap();
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, n, 11, 3, threads, mode).unwrap();
    let mut buf = Buffers::new(n, batch.obs_size());
    let (mut h, mut later) = (Fnv::new(), Fnv::new());
    batch.reset(Seeds::One(5), None, &mut buf.outputs()).unwrap();
    h.f32s(&buf.obs);
    for s in 0..steps {
        batch.step(&actions(n, s), &mut buf.outputs()).unwrap();
        h.f32s(&buf.obs);
        h.f64s(&buf.reward);
        h.bools(&buf.terminated);
        h.bools(&buf.truncated);
        // The info columns of before pushes existed: without pushes the push column must be 0
        // exactly and the rest hash as they always did; with pushes it is hashed too. The
        // columns added after the fingerprints were published (`LATER`) go into a hash of their
        // own, so that the published ones still pin everything else.
        for row in buf.info.chunks(INFO_SIZE) {
            for (k, v) in row.iter().enumerate() {
                if LATER.contains(&k) {
                    later.f64s(&[*v]);
                } else if with_push_column || k != PUSH_FORCE {
                    h.f64s(&[*v]);
                } else {
                    assert!(*v == 0.0, "a push without pushes: {v}");
                }
            }
        }
        // Only the rows of riders done at this step are written (same-step autoreset).
        let w = batch.obs_size();
        for i in 0..n {
            if buf.terminated[i] || buf.truncated[i] {
                h.f32s(&buf.terminal_obs[i * w..(i + 1) * w]);
            }
        }
        if s % 100 == 99 {
            h.bytes(serde_json::to_string(&batch.snapshot()).unwrap().as_bytes());
        }
    }
    (h.0, later.0)
}

#[test]
fn the_stepping_path_has_one_fingerprint_on_one_and_two_threads() {
    let mut all = Fnv::new();
    for &(task, overrides, mode, steps) in CONFIGS {
        let one = fingerprint(task, overrides, mode, steps, 1);
        let two = fingerprint(task, overrides, mode, steps, 2);
        assert_eq!(one, two, "{task:?} {overrides}: 1 and 2 threads differ");
        println!("{:016x}  {} {overrides}", one.0, task.name());
        all.bytes(&one.0.to_le_bytes());
    }
    println!("batch hash {:016x}", all.0);
    assert_eq!(
        all.0, 0xd2ad_ecb9_299c_14ce,
        "the stepping path changed (the published batch hash)"
    );
}

#[test]
fn pushes_have_one_fingerprint_on_one_and_two_threads() {
    let mut all = Fnv::new();
    for &(task, overrides, mode, steps) in PUSH_CONFIGS {
        let one = fingerprint(task, overrides, mode, steps, 1);
        let two = fingerprint(task, overrides, mode, steps, 2);
        assert_eq!(one, two, "{task:?} {overrides}: 1 and 2 threads differ");
        println!("{:016x}  {} {overrides}", one.0, task.name());
        all.bytes(&one.0.to_le_bytes());
    }
    println!("push hash {:016x}", all.0);
    assert_eq!(
        all.0, 0xc8f9_edeb_304a_01fc,
        "the pushed stepping path changed (the published push hash)"
    );
}
