//! Riding with muscles (`actuator = "muscle"`): the trim LQR, designed for torques applied at
//! once, falls under the muscles' activation lag; the muscle LQR, designed on the state
//! augmented with the muscles' torque, rides. Closed loop through the environment's batch (the
//! muscles live in the rider): the first episodes of a few riders, each from its own start draw.

use unirider::control::actions_from_torques;
use unirider::control::muscle_lqr::{MuscleLag, MuscleLqr};
use unirider::control::trim_lqr::CONTROL_PERIOD;
use unirider::env::actuator::{MuscleDynamics, Muscles};
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::physics::observation::decode;
use unirider::{Model, Params};

/// Of `riders` first episodes of `task` under `controller` with muscles, how many ran to the
/// time limit rather than fell.
fn survivors(task: Task, controller: &str, riders: usize, seed: u64) -> usize {
    let params = Params::default();
    let overrides = serde_json::json!({"actuator": "muscle", "controller": controller});
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).unwrap();
    let steps = cfg.max_steps();
    let mut batch = Batch::new(
        Model::new(params).unwrap(),
        cfg,
        riders,
        seed,
        0,
        1,
        Autoreset::SameStep,
    )
    .unwrap();
    let mut buf = Buffers::new(riders, batch.obs_size());
    batch.reset(Seeds::One(seed), None, &mut buf.outputs()).unwrap();
    let mut ended: Vec<Option<bool>> = vec![None; riders];
    let zero = vec![0.0; 3 * riders];
    for _ in 0..steps {
        batch.step(&zero, &mut buf.outputs()).unwrap();
        for (k, end) in ended.iter_mut().enumerate() {
            if end.is_none() && (buf.terminated[k] || buf.truncated[k]) {
                *end = Some(!buf.terminated[k]);
            }
        }
    }
    ended.iter().filter(|e| **e == Some(true)).count()
}

#[test]
fn with_muscles_the_trim_lqr_falls_on_ride_and_the_muscle_lqr_rides() {
    let riders = 24;
    let trim = survivors(Task::Ride, "trim_lqr", riders, 7);
    let muscle = survivors(Task::Ride, "muscle_lqr", riders, 7);
    assert!(trim <= 2, "the trim LQR rode {trim} of {riders} with muscles");
    assert!(muscle >= 21, "the muscle LQR rode {muscle} of {riders} with muscles");
}

#[test]
fn the_muscle_lqr_refuses_direct_torques() {
    let params = Params::default();
    let overrides = serde_json::json!({"controller": "muscle_lqr"});
    let e = EnvConfig::with_overrides(Task::Ride, &params, &overrides)
        .unwrap_err()
        .to_string();
    assert!(e.contains("muscle_lqr") && e.contains("actuator = \"muscle\""), "{e}");
    let muscles = serde_json::json!({"controller": "muscle_lqr", "actuator": "muscle"});
    assert!(EnvConfig::with_overrides(Task::Ride, &params, &muscles).is_ok());
}

#[test]
fn the_controllers_model_of_the_muscles_is_the_environments() {
    // Over one control period in sub-steps, the environment's mean net activation is what the
    // controller inverts.
    let lag = MuscleLag::DEFAULT;
    let h = 0.002;
    let env = MuscleDynamics::new(lag.activation, lag.deactivation, h);
    let n = (CONTROL_PERIOD / h).round() as usize;
    for (start, u) in [
        ([0.6, 0.3, 0.0], [1.0, -0.5, 0.2]),
        ([0.0, -0.8, 0.4], [0.3, 0.9, -1.0]),
    ] {
        let mut muscles = Muscles::steady(&start);
        muscles.0[0][1] = 0.2; // some co-contraction
        let pairs = muscles.0;
        let mut sum = [0.0; 3];
        for _ in 0..n {
            let net = env.advance(&mut muscles, &u);
            (0..3).for_each(|k| sum[k] += net[k] / n as f64);
        }
        for k in 0..3 {
            assert!((sum[k] - lag.mean_net(&pairs[k], u[k])).abs() < 1e-12, "{k}: {sum:?}");
        }
    }
}

/// Of `riders` first episodes of `ride` with muscles, how many the muscle LQR designed for the
/// linearised lag `design` (s) rides: a policy on the observations (the controller is built
/// here, not by name), the same start draws as [`survivors`].
fn survivors_designed_for(design: f64, riders: usize, seed: u64) -> usize {
    let params = Params::default();
    let model = Model::new(params.clone()).unwrap();
    let cfg = EnvConfig::with_overrides(Task::Ride, &params, &serde_json::json!({"actuator": "muscle"})).unwrap();
    let steps = cfg.max_steps();
    let mut batch = Batch::new(model.clone(), cfg, riders, seed, 0, 1, Autoreset::SameStep).unwrap();
    let width = batch.obs_size();
    let mut buf = Buffers::new(riders, width);
    batch.reset(Seeds::One(seed), None, &mut buf.outputs()).unwrap();
    let mut controllers: Vec<(u64, MuscleLqr)> = Vec::new();
    let mut ended: Vec<Option<bool>> = vec![None; riders];
    for _ in 0..steps {
        let mut actions = Vec::with_capacity(3 * riders);
        for row in buf.obs.chunks_exact(width) {
            let d = decode(row);
            let key = d.omega_ref.to_bits();
            if !controllers.iter().any(|(k, _)| *k == key) {
                let c = MuscleLqr::with_design(&model, d.omega_ref, MuscleLag::DEFAULT, design).unwrap();
                controllers.push((key, c));
            }
            let c = &controllers.iter().find(|(k, _)| *k == key).unwrap().1;
            actions.extend(actions_from_torques(&model, &c.act_observed(&model, &d).unwrap()).map(f64::from));
        }
        batch.step(&actions, &mut buf.outputs()).unwrap();
        for (k, end) in ended.iter_mut().enumerate() {
            if end.is_none() && (buf.terminated[k] || buf.truncated[k]) {
                *end = Some(!buf.terminated[k]);
            }
        }
    }
    ended.iter().filter(|e| **e == Some(true)).count()
}

/// The design lag compared (docs/controllers.md): `cargo test -p unirider --release --test
/// muscles -- --ignored --nocapture`.
#[test]
#[ignore]
fn which_design_lag_rides() {
    let (riders, lag) = (300, MuscleLag::DEFAULT);
    for (name, design) in [
        ("T_act", lag.activation),
        ("mean", 0.5 * (lag.activation + lag.deactivation)),
        ("T_deact", lag.deactivation),
    ] {
        let n = survivors_designed_for(design, riders, 7);
        println!("design {name} = {design} s: {n} of {riders} ride episodes ridden");
    }
}
