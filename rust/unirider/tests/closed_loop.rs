//! The baselines in closed loop: each controller ridden by `simulate` (RK4, the control period
//! held), judged by the run's summary. Controllers stand below the simulator (`src/lib.rs`), so
//! their rides are tested here, from above, through the crate's public face.

use unirider::control::orbit_lqr::OrbitLqr;
use unirider::control::split_lqr::SplitLqr;
use unirider::control::trim_lqr::{TrimLqr, CONTROL_PERIOD};
use unirider::control::Controller;
use unirider::simulate::metrics::RunSummary;
use unirider::simulate::{simulate, Torques};
use unirider::{Model, Params, PedalMode};

const NQ: usize = 4;

/// A closed-loop run of `controller` from (q0, q̇0) for `t_end` s, RK4 at `dt`, control every 10 ms.
fn ride(
    model: &Model,
    controller: &mut dyn Controller,
    q0: [f64; NQ],
    qd0: [f64; NQ],
    t_end: f64,
    dt: f64,
    pedal_mode: Option<PedalMode>,
) -> RunSummary {
    let torques = Torques::Controller {
        controller,
        period: CONTROL_PERIOD,
    };
    let traj = simulate(model, q0, qd0, torques, t_end, dt, pedal_mode).unwrap();
    RunSummary::new(&traj, t_end, dt, CONTROL_PERIOD, model.params.saddle_half_length, 0.002)
}

/// The trim LQR from its trim at crank angle θw0 plus (dq, dq̇), RK4 1 ms.
fn trim_lqr_ride(model: &Model, omega: f64, theta_w0: f64, dq: [f64; NQ], dqd: [f64; NQ], t_end: f64) -> RunSummary {
    let mut c = TrimLqr::new(model, omega).unwrap();
    let trim = c.gains().table.at(theta_w0);
    let q0 = std::array::from_fn(|i| trim.q[i] + dq[i]);
    let qd0 = std::array::from_fn(|i| trim.qd[i] + dqd[i]);
    ride(model, &mut c, q0, qd0, t_end, 0.001, None)
}

#[test]
fn the_trim_lqr_rides_ten_seconds_at_4_rad_s_with_the_feet_pushing_and_the_rider_seated() {
    let model = Model::new(Params::default()).unwrap();
    let s = trim_lqr_ride(&model, 4.0, 0.0, [0.0, 0.02, 0.02, 0.0], [0.0; NQ], 10.0);
    assert!(s.survived, "{s:?}");
    assert!(s.min_pedal_force >= 0.0, "{s:?}");
    assert!(s.min_f_saddle > 0.0, "{s:?}");
    assert!(s.max_abs_theta_s < 0.1 && s.max_abs_cp < 0.01, "{s:?}");
}

#[test]
fn the_trim_lqr_rides_a_child_and_a_heavy_adult_ten_seconds_from_their_trims_at_4_rad_s() {
    // Each rider's own trims and gains (Params::from_body), from two crank angles.
    for (height, mass) in [(1.30, 30.0), (1.90, 100.0)] {
        let model = Model::new(Params::from_body(height, mass).unwrap()).unwrap();
        for theta_w0 in [0.0, std::f64::consts::FRAC_PI_2] {
            let s = trim_lqr_ride(&model, 4.0, theta_w0, [0.0; NQ], [0.0; NQ], 10.0);
            assert!(s.survived, "{height} m, {mass} kg from θw = {theta_w0}: {s:?}");
            assert!(
                s.min_f_saddle > 0.0 && s.max_abs_theta_s < 0.1,
                "{height} m, {mass} kg: {s:?}"
            );
        }
    }
}

#[test]
fn the_trim_lqr_holds_still_from_hip_body_and_wheel_perturbations() {
    let model = Model::new(Params::default()).unwrap();
    for (dq, dqd) in [
        ([0.0, 0.0, 0.2, 0.0], [0.0; NQ]),
        ([0.0, 0.0, 0.0, 0.1], [0.0; NQ]),
        ([0.0; NQ], [1.0, 0.0, 0.0, 0.0]),
    ] {
        let s = trim_lqr_ride(&model, 0.0, 0.0, dq, dqd, 3.0);
        assert!(s.survived && s.min_f_saddle > 0.0, "{dq:?} {dqd:?}: {s:?}");
    }
}

#[test]
fn the_orbit_lqr_rides_ten_seconds_at_15_and_18_5_rad_s_from_perturbed_orbit_starts() {
    let model = Model::new(Params::default()).unwrap();
    for omega in [15.0, 18.5] {
        // The perturbation, and a corner of the ride task's start noise.
        for (dq, dqd) in [
            ([0.0, 0.02, 0.02, -0.03], [0.4, 0.0, 0.0, 0.0]),
            ([0.0, 0.02, 0.12, 0.05], [0.5, 0.1, 0.3, 0.2]),
        ] {
            // From the orbit's start plus (dq, dq̇): RK4 2 ms, the environment's default pedal
            // rule ("project") at every sub-step.
            let mut c = OrbitLqr::new(&model, omega).unwrap();
            let o = c.gains().orbit.clone();
            let q0 = std::array::from_fn(|i| o.q[0][i] + dq[i]);
            let qd0 = std::array::from_fn(|i| o.qd[0][i] + dqd[i]);
            let s = ride(&model, &mut c, q0, qd0, 10.0, 0.002, Some(PedalMode::Project));
            assert!(s.survived, "ω = {omega}, {dq:?} {dqd:?}: {s:?}");
            assert!(s.min_f_saddle > 0.0 && s.min_pedal_force >= -1e-6, "ω = {omega}: {s:?}");
        }
    }
}

#[test]
fn the_papers_split_lqr_falls_within_a_fraction_of_a_second() {
    let model = Model::new(Params::default()).unwrap();
    for omega in [10.0 * std::f64::consts::PI, 4.0] {
        let mut c = SplitLqr::new(&model, omega).unwrap();
        let s = ride(&model, &mut c, [0.0; NQ], [omega, 0.0, 0.0, 0.0], 1.0, 0.001, None);
        let fell = s.fell_at.expect("the split LQR falls");
        assert!(fell < 0.2, "ω = {omega}: fell at {fell} s");
    }
}
