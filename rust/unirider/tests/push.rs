//! Pushes act as a horizontal force on the upper body's centre of mass should: their
//! generalized force is that point's Jacobian times F, their work is the energy they add, and
//! the push task applies them where and how long it says.

use unirider::env::step_info::info;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task, INFO_SIZE};
use unirider::physics::integrate::rk4_step;
use unirider::physics::kinematics::{idx, NQ};
use unirider::{Model, Params, State};

const STATES: [([f64; NQ], [f64; NQ]); 3] = [
    ([0.3, -0.05, -0.05, 0.0], [2.0, 0.3, -0.2, 0.1]),
    ([2.1, 0.04, 0.1, -0.2], [-4.0, -0.5, 1.0, 0.7]),
    ([-5.0, -0.1, -0.2, 0.25], [7.0, 0.2, -1.5, -1.0]),
];

#[test]
fn the_generalized_push_force_is_the_body_centres_jacobian_times_f() {
    let model = Model::new(Params::default()).unwrap();
    let force = 120.0;
    for (q, qd) in STATES {
        let plain = model.dynamics(q, qd).unwrap();
        let pushed = model.dynamics_pushed(q, qd, force).unwrap();
        for a in 0..NQ {
            // ∂x_b/∂q_a by central differences of the body centre's position.
            let h = 1e-6;
            let at = |d: f64| {
                let mut q = q;
                q[a] += d;
                model.frame(q).unwrap().body.x
            };
            let jacobian = (at(h) - at(-h)) / (2.0 * h);
            let generalized = (pushed.bias[a] - plain.bias[a]) / force;
            assert!(
                (generalized - jacobian).abs() < 1e-7,
                "q = {q:?}, coordinate {a}: Dᵀf / F = {generalized}, ∂x_b/∂q = {jacobian}"
            );
        }
        // q̈ follows: Mq (q̈_pushed − q̈) = Jᵀ F; the RK4 stages' path (Model::pushed) agrees.
        let tau = [5.0, 20.0, 10.0];
        let (a0, a1) = (plain.qdd(&tau), pushed.qdd(&tau));
        let stages = unirider::physics::integrate::Accelerations::qdd(&model.pushed(force), q, qd, tau).unwrap();
        for r in 0..NQ {
            let lhs: f64 = (0..NQ).map(|c| plain.mq[r][c] * (a1[c] - a0[c])).sum();
            assert!((lhs - (pushed.bias[r] - plain.bias[r])).abs() < 1e-9);
            assert!((stages[r] - a1[r]).abs() < 1e-9 * (1.0 + a1[r].abs()));
        }
        // No push is the plain model, bit for bit.
        assert_eq!(model.dynamics_pushed(q, qd, 0.0).unwrap().bias, plain.bias);
    }
}

#[test]
fn in_passive_motion_a_push_adds_its_work_as_energy() {
    let model = Model::new(Params {
        C_ws: 0.0,
        ..Params::default()
    })
    .unwrap();
    let (force, dt, n) = (80.0, 0.001, 100);
    for (q, qd) in STATES {
        let mut s = State::new(q, qd);
        let energy = |s: &State| {
            let (t, v) = model.energy(s.q, s.qd).unwrap();
            t + v
        };
        let body_speed = |s: &State| model.dynamics(s.q, s.qd).unwrap().kin.velocity(idx::X_B, &s.qd);
        let e0 = energy(&s);
        let mut speeds = vec![body_speed(&s)];
        for _ in 0..n {
            s = rk4_step(&model.pushed(force), &s, &[0.0; 3], dt).unwrap();
            speeds.push(body_speed(&s));
        }
        // ∫ F v_xb dt by Simpson's rule over the sub-steps (error O(dt⁴), far below RK4's).
        let simpson: f64 = (0..n / 2)
            .map(|k| speeds[2 * k] + 4.0 * speeds[2 * k + 1] + speeds[2 * k + 2])
            .sum::<f64>()
            * dt
            / 3.0;
        let work = force * simpson;
        let gained = energy(&s) - e0;
        assert!(work.abs() > 1.0, "the push did little work ({work} J): no test");
        assert!(
            (gained - work).abs() < 1e-6,
            "from q = {q:?}: energy gained {gained} J, work of the push {work} J"
        );
    }
}

fn run(task: Task, overrides: serde_json::Value, steps: usize) -> (Vec<Vec<f32>>, Vec<Vec<f64>>) {
    let params = Params::default();
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, 2, 3, 0, 1, Autoreset::SameStep).unwrap();
    let mut buf = Buffers::new(2, batch.obs_size());
    batch.reset(Seeds::One(9), None, &mut buf.outputs()).unwrap();
    let (mut obs, mut infos) = (vec![buf.obs.clone()], vec![]);
    for _ in 0..steps {
        batch.step(&[0.0; 6], &mut buf.outputs()).unwrap();
        obs.push(buf.obs.clone());
        infos.push(buf.info.clone());
    }
    (obs, infos)
}

#[test]
fn the_push_task_pushes_where_and_as_long_as_it_says_and_is_ride_before() {
    let one_push = serde_json::json!({
        "controller": "trim_lqr", "push_interval": 0, "push_start": 0.5,
        "push_impulse_min": 10, "push_impulse_max": 10, "push_direction": "backward",
    });
    let (pushed_obs, infos) = run(Task::Push, one_push, 80);
    let (ride_obs, _) = run(Task::Ride, serde_json::json!({"controller": "trim_lqr"}), 80);
    for (k, row) in infos.iter().enumerate() {
        for rider in row.chunks(INFO_SIZE) {
            let expected = if (50..60).contains(&k) { -100.0 } else { 0.0 };
            assert!(
                (rider[info::PUSH_FORCE] - expected).abs() < 1e-9,
                "step {k}: {}",
                rider[info::PUSH_FORCE]
            );
        }
    }
    // The same start and steps as ride until the push, a different rider after it.
    assert_eq!(pushed_obs[..=50], ride_obs[..=50]);
    assert_ne!(pushed_obs[51], ride_obs[51]);
}

#[test]
fn the_track_task_changes_the_reference_and_keeps_the_wheel_reference_continuous() {
    let (obs, infos) = run(
        Task::Track,
        serde_json::json!({"controller": "trim_lqr", "speed_change_interval": 1.0}),
        400,
    );
    let width = obs[0].len() / 2;
    let omega = unirider::schema::index_of(unirider::env::INFO_FIELDS, "omega_ref");
    let wheel_error = unirider::physics::observation::WHEEL_ERROR;
    let mut changes = 0;
    for k in 1..infos.len() {
        for i in 0..2 {
            let (before, after) = (infos[k - 1][i * INFO_SIZE + omega], infos[k][i * INFO_SIZE + omega]);
            if before != after {
                changes += 1;
                // The reference angle θw0 + ω_ref t does not jump with ω_ref: the wheel error
                // moves by at most what one step of riding moves it.
                let (e0, e1) = (obs[k][i * width + wheel_error], obs[k + 1][i * width + wheel_error]);
                assert!((e1 - e0).abs() < 0.2, "step {k}: the wheel error jumps {e0} → {e1}");
            }
        }
    }
    assert!(changes >= 2, "{changes} speed changes in 4 s at a 1 s interval");
}

/// `run`, with `before(k, batch)` called before step k.
fn run_with(
    task: Task,
    overrides: serde_json::Value,
    steps: usize,
    before: impl Fn(usize, &mut Batch),
) -> (Vec<Vec<f32>>, Vec<Vec<f64>>, Batch) {
    let params = Params::default();
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).unwrap();
    let mut batch = Batch::new(Model::new(params).unwrap(), cfg, 2, 3, 0, 1, Autoreset::SameStep).unwrap();
    let mut buf = Buffers::new(2, batch.obs_size());
    batch.reset(Seeds::One(9), None, &mut buf.outputs()).unwrap();
    let (mut obs, mut infos) = (vec![buf.obs.clone()], vec![]);
    for k in 0..steps {
        before(k, &mut batch);
        batch.step(&[0.0; 6], &mut buf.outputs()).unwrap();
        obs.push(buf.obs.clone());
        infos.push(buf.info.clone());
    }
    (obs, infos, batch)
}

#[test]
fn a_given_push_is_a_drawn_push_of_the_same_impulse() {
    let one_push = serde_json::json!({
        "controller": "trim_lqr", "push_interval": 0, "push_start": 0.5,
        "push_impulse_min": 10, "push_impulse_max": 10, "push_direction": "backward",
    });
    let (drawn, _) = run(Task::Push, one_push, 80);
    let ride = serde_json::json!({"controller": "trim_lqr"});
    let (given, infos, mut batch) = run_with(Task::Ride, ride, 80, |k, b| {
        if k == 50 {
            b.push(0, -10.0).unwrap();
            b.push(1, -10.0).unwrap();
        }
    });
    // The same riders until one falls (obs[k + 1] after a fall at step k is the next
    // episode's, whose reset draws a push on the push task).
    let fall = (0..infos.len())
        .find(|&k| (0..2).any(|i| infos[k][i * INFO_SIZE + info::TERMINATION] != 0.0))
        .unwrap_or(infos.len());
    assert!(fall > 55, "a rider fell at step {fall}, before the push's end: no test");
    assert_eq!(given[..=fall], drawn[..=fall]);
    assert!((infos[55][info::PUSH_FORCE] + 100.0).abs() < 1e-9);
    // A snapshot taken during a given push restores (on a task without pushes of its own).
    batch.push(0, 25.0).unwrap();
    let snapshot = batch.snapshot();
    batch.restore(&snapshot).unwrap();
    for bad in [f64::NAN, f64::INFINITY, 1001.0, -1001.0] {
        assert!(batch.push(0, bad).is_err(), "a push of {bad} N·s was taken");
    }
    assert!(batch.push(2, 1.0).is_err(), "a push on rider 2 of 2 was taken");
}

#[test]
fn a_speed_set_from_outside_is_a_grid_speed_and_keeps_the_wheel_reference_continuous() {
    let omega = unirider::schema::index_of(unirider::env::INFO_FIELDS, "omega_ref");
    let ride = serde_json::json!({"controller": "trim_lqr"});
    let (obs, infos, mut batch) = run_with(Task::Ride, ride, 60, |k, b| {
        if k == 30 {
            b.set_speed(0, 1.5).unwrap();
        }
    });
    let r_w = Params::default().r_w;
    assert!(
        (infos[30][omega] * r_w - 1.5).abs() < 1e-9,
        "{}",
        infos[30][omega] * r_w
    );
    assert_ne!(infos[29][omega], infos[30][omega]);
    // Rider 1 was left alone.
    assert_eq!(infos[29][INFO_SIZE + omega], infos[30][INFO_SIZE + omega]);
    let wheel_error = unirider::physics::observation::WHEEL_ERROR;
    let (e0, e1) = (obs[30][wheel_error], obs[31][wheel_error]);
    assert!((e1 - e0).abs() < 0.2, "the wheel error jumps {e0} → {e1}");
    for bad in [1.234, 2.0, f64::NAN] {
        let e = batch.set_speed(0, bad).unwrap_err().to_string();
        assert!(e.contains("speed grid"), "{e}");
    }
}
