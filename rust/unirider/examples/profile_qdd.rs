//! A fixed workload for instruction counting (`valgrind --tool=callgrind`): 100 000 q̈.

use std::hint::black_box;
use unirider::{Model, Params};

fn main() {
    let model = Model::new(Params::default()).expect("valid parameters");
    let mut sum = 0.0;
    for i in 0..100_000 {
        let q = [0.7 + i as f64 * 1e-6, -0.05, -0.04, 0.02];
        sum += model
            .accelerations(
                black_box(q),
                black_box([4.0, 0.1, -0.2, 0.3]),
                black_box([3.0, 10.0, 2.0]),
            )
            .unwrap()[0];
    }
    println!("{sum}");
}
