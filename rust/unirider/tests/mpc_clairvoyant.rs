//! The clairvoyant planner (`mpc_clairvoyant`, for the suite's ceiling): told the episode's
//! pushes before they come, it rides a push that the plain planner of the same budget does not,
//! from one fixed start; told nothing (stepped outside an environment), it plans what the plain
//! planner plans, number for number. Switched off, the planner's plans and episodes are those
//! it always made: `tests/mpc_plans.rs` and `tests/batch_hash.rs` pin them. What it is told is
//! what the episode then does.

use unirider::control::mpc::{Mpc, MpcSettings};
use unirider::control::trim::TrimTable;
use unirider::control::{Controller, Foresight};
use unirider::env::step_info::info;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task, INFO_SIZE};
use unirider::{Model, Params};

/// Whether the in-batch planner (horizon 60, 32 samples; zero actions) rides an episode of
/// `push` with one backward push of `impulse` N·s at 1 s, to the episode's end at 2.5 s, from
/// the start of seed 7.
fn survives(clairvoyant: bool, impulse: f64) -> bool {
    let params = Params::default();
    let overrides = serde_json::json!({
        "controller": "mpc", "mpc_clairvoyant": clairvoyant, "mpc_horizon": 60, "mpc_samples": 32,
        "time_limit": 2.5, "push_interval": 0, "push_start": 1.0, "push_direction": "backward",
        "push_impulse_min": impulse, "push_impulse_max": impulse,
    });
    let cfg = EnvConfig::with_overrides(Task::Push, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, 1, 11, 3, 2, Autoreset::Disabled).unwrap();
    let mut buf = Buffers::new(1, batch.obs_size());
    batch.reset(Seeds::One(7), None, &mut buf.outputs()).unwrap();
    loop {
        batch.step(&[0.0; 3], &mut buf.outputs()).unwrap();
        if buf.terminated[0] || buf.truncated[0] {
            return !buf.terminated[0];
        }
    }
}

#[test]
fn knowing_the_push_the_planner_rides_one_the_plain_planner_falls_to() {
    // 32 N·s: the plain planner feels it only once it acts, and falls.
    assert!(
        !survives(false, 32.0),
        "the plain planner rides the push: the test shows nothing"
    );
    assert!(
        survives(true, 32.0),
        "the clairvoyant planner falls to a push it knew of"
    );
}

#[test]
fn told_nothing_the_clairvoyant_planner_plans_what_the_plain_one_does() {
    let model = Model::new(Params::default()).unwrap();
    let omega = 1.0 / model.params.r_w;
    let trim = TrimTable::new(&model, omega, 72).unwrap().at(0.4);
    let plan = |clairvoyant: bool| {
        let settings = MpcSettings {
            screen: false,
            samples: 12,
            clairvoyant,
            ..MpcSettings::DEFAULT
        };
        let mut mpc = Mpc::new(&model, omega, settings).unwrap();
        mpc.reset(trim.q);
        (0..6)
            .map(|k| {
                let mut qd = trim.qd;
                qd[1] += 0.3 * k as f64;
                mpc.act(&model, trim.q, qd, k as f64 * 0.01).unwrap().map(f64::to_bits)
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(plan(true), plan(false));
}

#[test]
fn the_foresight_is_what_the_episode_then_does_and_draws_nothing_of_the_riders_stream() {
    let params = Params::default();
    let overrides = serde_json::json!({
        "controller": "trim_lqr", "speed_min": 0.5, "speed_max": 1.0, "speed_change_interval": 0.8,
        "push_impulse_min": 1.0, "push_impulse_max": 3.0, "push_interval": 0.4, "push_start": 0.2,
    });
    let cfg = EnvConfig::with_overrides(Task::Track, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, 2, 5, 0, 1, Autoreset::Disabled).unwrap();
    let mut buf = Buffers::new(2, batch.obs_size());
    batch.reset(Seeds::One(3), None, &mut buf.outputs()).unwrap();
    let steps = 250;
    let mut told = Foresight::with_steps(steps);
    let rider = &batch.riders()[1];
    let next = rider.rng().clone();
    rider.foresee(batch.shared(), &mut told);
    assert_eq!(rider.rng(), &next, "foresight drew from the rider's own stream");
    let (mut pushed, mut changes) = (0, 0);
    for j in 0..steps {
        let omega = batch.riders()[1].omega_ref;
        assert_eq!(told.omega[j], omega, "step {j}: reference speed");
        batch.step(&[0.0; 6], &mut buf.outputs()).unwrap();
        let force = buf.info[INFO_SIZE + info::PUSH_FORCE];
        assert_eq!(told.force[j], force, "step {j}: push force");
        assert!(!buf.terminated[1], "the rider fell at step {j}: the test compares less");
        pushed += usize::from(force != 0.0);
        changes += usize::from(j > 0 && told.omega[j] != told.omega[j - 1]);
    }
    // Pushes and speed changes, both drawn within the steps compared.
    assert!(
        pushed >= 30 && changes >= 2,
        "{pushed} pushed steps, {changes} speed changes"
    );
}
