//! The planner's choices, pinned: the torques it commands from a chain of starts (planning at
//! every step, warm starts carried from one to the next) and the episodes it rides in the
//! environment (ride and push, screened as by default), on 1 thread and 2. A change to how the
//! planner computes its plans (pruning, lanes) must leave every hash unchanged: the same plan
//! wins, the same torque is applied. Printed with
//! `cargo test -p unirider --release --test mpc_plans -- --nocapture`.

use unirider::control::mpc::{Mpc, MpcSettings};
use unirider::control::trim::TrimTable;
use unirider::control::Controller;
use unirider::env::step_info::info;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task, INFO_SIZE};
use unirider::{Model, Params};

/// FNV-1a over the bits of the values fed to it.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn f64s(&mut self, values: &[f64]) {
        for v in values {
            for b in v.to_bits().to_le_bytes() {
                self.0 ^= b as u64;
                self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }

    fn f32s(&mut self, values: &[f32]) {
        self.f64s(&values.iter().map(|&v| v as f64).collect::<Vec<_>>());
    }
}

fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// The torques of 12 planning steps (32 rollouts of 30 control steps each, no screen) from
/// starts around the 1 m/s trim, ever farther from it, with the plan carried between them.
fn planned_torques(threads: usize) -> (u64, Vec<[f64; 3]>) {
    let model = Model::new(Params::default()).unwrap();
    let omega = 1.0 / model.params.r_w;
    let trim = TrimTable::new(&model, omega, 72).unwrap().at(0.4);
    let settings = MpcSettings {
        screen: false,
        ..MpcSettings::DEFAULT
    };
    on_threads(threads, || {
        let mut mpc = Mpc::new(&model, omega, settings).unwrap();
        mpc.reset(trim.q);
        let mut h = Fnv::new();
        let torques: Vec<[f64; 3]> = (0..12)
            .map(|k| {
                let x = k as f64 / 11.0;
                let mut q = trim.q;
                let mut qd = trim.qd;
                q[0] += 0.01 * k as f64;
                q[1] += 0.02 * x * (k as f64).sin();
                q[2] -= 0.03 * x;
                qd[1] += 0.8 * x;
                qd[2] -= 0.5 * x * (k as f64).cos();
                let tau = mpc.act(&model, q, qd, k as f64 * 0.01).unwrap();
                h.f64s(&tau);
                tau
            })
            .collect();
        (h.0, torques)
    })
}

#[test]
fn planning_steps_choose_the_pinned_plans() {
    let (one, torques) = planned_torques(1);
    let (two, _) = planned_torques(2);
    println!(
        "planned torques {one:016x}: first {:?}, last {:?}",
        torques[0], torques[11]
    );
    assert_eq!(one, two, "1 and 2 threads plan differently");
    assert_eq!(one, 0x3028_ab9c_2ea0_1568, "the planned torques changed: {torques:?}");
}

/// Observations, rewards and info rows (torques included) of 4 riders over `steps` control
/// steps of the in-batch planner (zero actions), with the default planner settings.
fn episodes(task: Task, overrides: &str, steps: usize, threads: usize) -> u64 {
    let n = 4;
    let params = Params::default();
    let overrides: serde_json::Value = serde_json::from_str(overrides).unwrap();
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, n, 11, 3, threads, Autoreset::SameStep).unwrap();
    let mut buf = Buffers::new(n, batch.obs_size());
    let mut h = Fnv::new();
    batch.reset(Seeds::One(7), None, &mut buf.outputs()).unwrap();
    h.f32s(&buf.obs);
    let zero = vec![0.0; 3 * n];
    for _ in 0..steps {
        batch.step(&zero, &mut buf.outputs()).unwrap();
        h.f32s(&buf.obs);
        h.f64s(&buf.reward);
        // The crank readouts came after the pins (and are checked in lanes and against the
        // physics elsewhere): every other column hashes as it did.
        for row in buf.info.chunks(INFO_SIZE) {
            h.f64s(&row[..info::CRANKS]);
            h.f64s(&row[info::CRANKS + 4..]);
        }
    }
    h.0
}

// Re-pinned when the info row gained the commanded torques (tau_cmd_*): the episodes' other
// numbers, the info's older columns included, hash to the earlier pins (0xc92b_c2fc_c0ff_2192,
// 0xa78e_9639_5534_0b42) bit for bit.
#[test]
fn the_planner_rides_the_pinned_episodes() {
    let runs: Vec<(Task, &str, u64, u64, u64)> = [
        (
            Task::Ride,
            r#"{"controller": "mpc", "time_limit": 2.0}"#,
            0x7497_9015_1416_278d,
        ),
        (
            Task::Push,
            r#"{"controller": "mpc", "time_limit": 2.0, "push_interval": 0.5, "push_impulse_min": 12}"#,
            0xd905_8c40_cd58_a450,
        ),
    ]
    .into_iter()
    .map(|(task, overrides, pinned)| {
        let one = episodes(task, overrides, 200, 1);
        println!("{one:016x}  {} {overrides}", task.name());
        (task, overrides, pinned, one, episodes(task, overrides, 200, 2))
    })
    .collect();
    for (task, overrides, pinned, one, two) in runs {
        assert_eq!(one, two, "{task:?} {overrides}: 1 and 2 threads differ");
        assert_eq!(one, pinned, "{task:?} {overrides}: the planner's episodes changed");
    }
}
