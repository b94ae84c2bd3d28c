//! Criterion benchmarks of the environment: one control step of a batch (5 RK4 sub-steps per
//! rider with the pedal rule at each), sequential and on 2 threads, with random actions; and
//! the same step through SIMD lanes and one rider at a time (`batch_substeps`: RK4 sub-steps
//! per second, everything included).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::{Model, Params};

fn batch(n: usize, threads: usize, lanes: bool) -> (Batch, Buffers) {
    let p = Params::default();
    let cfg = EnvConfig::preset(Task::Ride, &p);
    let mut b = Batch::new(Model::new(p).unwrap(), cfg, n, 0, 0, threads, Autoreset::NextStep).unwrap();
    b.set_lanes(lanes);
    let mut buf = Buffers::new(n, unirider::physics::observation::BASE_SIZE);
    b.reset(Seeds::Keep, None, &mut buf.outputs()).unwrap();
    (b, buf)
}

/// Deterministic pseudo-random actions in [−1, 1] (scaled by `scale`).
fn actions(n: usize, seed: u64, scale: f64) -> Vec<f64> {
    let mut z = seed.wrapping_add(1);
    (0..3 * n)
        .map(|_| {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            scale * ((z >> 11) as f64 / (1u64 << 52) as f64 - 1.0)
        })
        .collect()
}

fn step_bench(c: &mut Criterion, group: &str, name: String, n: usize, threads: usize, lanes: bool, scale: f64) {
    let (mut b, mut buf) = batch(n, threads, lanes);
    let per_step = if group == "batch_substeps" {
        n * b.config().substeps()
    } else {
        n
    };
    let acts: Vec<Vec<f64>> = (0..8).map(|s| actions(n, s, scale)).collect();
    let mut k = 0;
    let mut g = c.benchmark_group(group);
    g.throughput(Throughput::Elements(per_step as u64));
    g.bench_function(name, |bench| {
        bench.iter_batched(
            || {
                k += 1;
                k % acts.len()
            },
            |i| b.step(black_box(&acts[i]), &mut buf.outputs()).unwrap(),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    for (n, threads) in [(1, 1), (64, 1), (64, 2), (1024, 2)] {
        step_bench(c, "batch_step", format!("n{n}_threads{threads}"), n, threads, true, 1.0);
    }
    // Sub-steps per second on one thread, lanes against one rider at a time, with the small
    // actions of `tools/benchmark.py` (episodes of ~40 steps, so resets weigh little).
    for lanes in [true, false] {
        let path = if lanes { "lanes" } else { "scalar" };
        step_bench(c, "batch_substeps", format!("{path}_n256_threads1"), 256, 1, lanes, 0.1);
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
