//! A fixed batch workload for profiling (`perf record`, `valgrind --tool=callgrind`): 256
//! riders of the ride task, one thread, the small random actions of `benches/env.rs`, through
//! SIMD lanes or (with the argument `scalar`) one rider at a time.

use std::hint::black_box;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::{Model, Params};

fn main() {
    let lanes = std::env::args().nth(1).as_deref() != Some("scalar");
    let steps: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(400);
    let n = 256;
    let p = Params::default();
    let cfg = EnvConfig::preset(Task::Ride, &p);
    let mut b = Batch::new(
        Model::new(p).expect("valid parameters"),
        cfg,
        n,
        0,
        0,
        1,
        Autoreset::NextStep,
    )
    .expect("a valid batch");
    b.set_lanes(lanes);
    let mut buf = Buffers::new(n, unirider::physics::observation::BASE_SIZE);
    b.reset(Seeds::Keep, None, &mut buf.outputs()).expect("reset");
    let mut z = 1u64;
    let mut actions = vec![0.0; 3 * n];
    let start = std::time::Instant::now();
    for _ in 0..steps {
        for a in actions.iter_mut() {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            *a = 0.1 * ((z >> 11) as f64 / (1u64 << 52) as f64 - 1.0);
        }
        b.step(black_box(&actions), &mut buf.outputs()).expect("step");
    }
    let s = start.elapsed().as_secs_f64();
    let substeps = (steps * n * b.config().substeps()) as f64;
    println!("lanes={lanes}: {:.0} sub-steps/s ({:.3} s)", substeps / s, s);
}
