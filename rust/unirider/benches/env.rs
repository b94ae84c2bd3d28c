//! Criterion benchmarks of the environment: one control step of a batch (5 RK4 sub-steps per
//! rider with the pedal rule at each), sequential and on 2 threads, with random actions.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::{Model, Params};

fn batch(n: usize, threads: usize) -> (Batch, Buffers) {
    let p = Params::default();
    let cfg = EnvConfig::preset(Task::Ride, &p);
    let mut b = Batch::new(Model::new(p).unwrap(), cfg, n, 0, 0, threads, Autoreset::NextStep).unwrap();
    let mut buf = Buffers::new(n, unirider::observation::BASE_SIZE);
    b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
    (b, buf)
}

/// Deterministic pseudo-random actions in [−1, 1].
fn actions(n: usize, seed: u64) -> Vec<f64> {
    let mut z = seed.wrapping_add(1);
    (0..3 * n)
        .map(|_| {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for (n, threads) in [(1, 1), (64, 1), (64, 2), (1024, 2)] {
        let (mut b, mut buf) = batch(n, threads);
        let acts: Vec<Vec<f64>> = (0..8).map(|s| actions(n, s)).collect();
        let mut k = 0;
        let mut group = c.benchmark_group("batch_step");
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("n{n}_threads{threads}"), |bench| {
            bench.iter_batched(
                || {
                    k += 1;
                    k % acts.len()
                },
                |i| b.step(black_box(&acts[i]), &mut buf.outputs()).unwrap(),
                BatchSize::SmallInput,
            )
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
