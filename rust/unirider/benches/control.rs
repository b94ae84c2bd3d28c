//! The controllers' per-step costs: the push-only QP (the environment's "project" mode calls
//! it at every sub-step), a trim-LQR and a split-LQR control step, a cached controller, and a
//! control step of the planner, screened and planning.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use unirider::control::mpc::{Mpc, MpcSettings};
use unirider::control::orbit::{orbit, orbit_continued, orbit_from_trims, OrbitOptions};
use unirider::control::split_lqr::SplitLqr;
use unirider::control::trim_lqr::TrimLqr;
use unirider::control::Controller;
use unirider::physics::push_only::push_only;
use unirider::{Model, Params};

/// What a new orbit speed costs (issue 19's budget: 10 s on 2 cores): 25 rad/s continued from
/// the cached 20 rad/s rung, and the lowest rung from the trims.
fn bench_orbits(c: &mut Criterion) {
    let model = Model::new(Params::default()).unwrap();
    let o = OrbitOptions::default();
    let rung = orbit(&model, 20.0, &o).unwrap();
    let mut g = c.benchmark_group("orbit");
    g.sample_size(10);
    g.bench_function("25 rad/s from the 20 rad/s orbit", |b| {
        b.iter(|| orbit_continued(&model, &rung, black_box(25.0), &o).unwrap())
    });
    g.bench_function("5 rad/s from the trims", |b| {
        b.iter(|| orbit_from_trims(&model, black_box(5.0), &o).unwrap())
    });
    g.finish();
}

fn bench_control(c: &mut Criterion) {
    let model = Model::new(Params::default()).unwrap();
    let (q, qd) = ([0.4, -0.05, -0.04, 0.02], [4.0, 0.1, -0.2, 0.3]);
    let pedals = model.pedal_affine(q, qd).unwrap();
    let limit = [150.0; 3];
    let hessian = std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 / (150.0f64 * 150.0) } else { 0.0 }));
    c.bench_function("push_only, target feasible", |b| {
        b.iter(|| push_only(black_box(&hessian), black_box(&[1.0, 2.0, 3.0]), &pedals, 0.0, &limit))
    });
    // A thigh torque that lifts one foot: one or two pedal rows become active.
    let lifting = [0.0, -120.0, 80.0];
    println!(
        "active case: {:?}, P0 {:?}",
        push_only(&hessian, &lifting, &pedals, 0.0, &limit),
        pedals.p0
    );
    c.bench_function("push_only, pedal rows active", |b| {
        b.iter(|| push_only(black_box(&hessian), black_box(&lifting), &pedals, 0.0, &limit))
    });
    let infeasible = unirider::physics::pedals::PedalAffine {
        p0: [10.0, -190.0],
        g: [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]],
    };
    c.bench_function("push_only, infeasible", |b| {
        b.iter(|| push_only(black_box(&hessian), black_box(&lifting), &infeasible, 5.0, &limit))
    });
    let trim_lqr = TrimLqr::new(&model, 4.0).unwrap();
    c.bench_function("trim LQR control step (command + allocation)", |b| {
        b.iter(|| trim_lqr.torque(&model, black_box(&q), black_box(&qd), 0.01))
    });
    c.bench_function("TrimLqr::new, cached", |b| {
        b.iter(|| TrimLqr::new(&model, black_box(4.0)).unwrap())
    });
    let split = SplitLqr::new(&model, 4.0).unwrap();
    c.bench_function("split LQR control step", |b| {
        b.iter(|| split.torque(&model, black_box(&q), black_box(&qd), 0.01))
    });
    // The planner from a trim state: screened (the plain LQR rides, one 60-step check) and
    // planning every step (32 rollouts of 30 control steps, the cost while it rescues).
    let omega = 1.0 / model.params.r_w;
    let trim = unirider::control::trim::TrimTable::new(&model, omega, 72)
        .unwrap()
        .at(0.4);
    for (name, screen) in [
        ("MPC control step, screened", true),
        ("MPC control step, planning", false),
    ] {
        let settings = MpcSettings {
            screen,
            ..MpcSettings::DEFAULT
        };
        let mut mpc = Mpc::new(&model, omega, settings).unwrap();
        mpc.reset(trim.q);
        c.bench_function(name, |b| {
            b.iter(|| mpc.act(&model, black_box(trim.q), black_box(trim.qd), 0.0))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench_control, bench_orbits
}
criterion_main!(benches);
