//! One q̈ evaluation, one RK4 step, one evaluation of the saddle and pedal quantities.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use unirider::{Model, Params, State};

fn bench_model(c: &mut Criterion) {
    let model = Model::new(Params::default()).unwrap();
    let (q, qd, tau) = ([0.7, -0.05, -0.04, 0.02], [4.0, 0.1, -0.2, 0.3], [3.0, 10.0, 2.0]);
    c.bench_function("accelerations (q̈)", |b| {
        b.iter(|| {
            model
                .accelerations(black_box(q), black_box(qd), black_box(tau))
                .unwrap()
        })
    });
    let s = State::new(q, qd);
    c.bench_function("rk4 step", |b| {
        b.iter(|| model.step(black_box(&s), black_box(tau), 0.001).unwrap())
    });
    c.bench_function("saddle + pedal quantities (with q̈)", |b| {
        b.iter(|| model.evaluate(black_box(q), black_box(qd), black_box(tau)).unwrap())
    });
    c.bench_function("pedal affine P0 + Gτ", |b| {
        b.iter(|| model.pedal_affine(black_box(q), black_box(qd)).unwrap())
    });
    // Four riders' q̈: one at a time, and in SIMD lanes (AVX2 where the CPU has it).
    let states: [[f64; 4]; 4] = std::array::from_fn(|j| std::array::from_fn(|i| q[i] + 0.01 * j as f64));
    c.bench_function("accelerations (q̈) x4, scalar", |b| {
        b.iter(|| {
            states.map(|q| {
                model
                    .accelerations(black_box(q), black_box(qd), black_box(tau))
                    .unwrap()
            })
        })
    });
    c.bench_function("accelerations (q̈) x4, lanes", |b| {
        b.iter(|| {
            unirider::simd::lanes::accelerations_x4(&model, black_box(states), black_box([qd; 4]), black_box([tau; 4]))
                .unwrap()
        })
    });
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
