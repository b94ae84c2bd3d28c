//! SIMD lanes against the scalar path: q̈ of four riders in lanes equals each rider's own
//! `Model::accelerations` bit for bit on random states, and a batch stepped through lanes equals
//! the batch stepped one rider at a time, for any thread count and any split of the riders
//! between batches (which moves a rider to another lane). On a CPU without AVX2 the batch steps
//! one rider at a time either way, and only the q̈ check has something to compare.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::simd::lanes::{accelerations_x4, avx2};
use unirider::{Model, Params};

fn uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
}

#[test]
fn lanes_give_each_riders_scalar_accelerations_bit_for_bit() {
    let model = Model::new(Params::default()).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
    let mut compared = 0;
    for _ in 0..2000 {
        let q: [[f64; 4]; 4] = std::array::from_fn(|_| {
            [
                uniform(&mut rng, -50.0, 50.0),
                uniform(&mut rng, -0.3, 0.3),
                uniform(&mut rng, -0.4, 0.4),
                uniform(&mut rng, -0.5, 0.5),
            ]
        });
        let qd: [[f64; 4]; 4] = std::array::from_fn(|_| std::array::from_fn(|_| uniform(&mut rng, -8.0, 8.0)));
        let tau: [[f64; 3]; 4] = std::array::from_fn(|_| std::array::from_fn(|_| uniform(&mut rng, -60.0, 60.0)));
        let scalar: Vec<_> = (0..4).map(|j| model.accelerations(q[j], qd[j], tau[j])).collect();
        match accelerations_x4(&model, q, qd, tau) {
            Ok(lanes) => {
                for j in 0..4 {
                    let s = scalar[j].as_ref().expect("lanes succeed only where every rider does");
                    assert_eq!(
                        lanes[j].map(f64::to_bits),
                        s.map(f64::to_bits),
                        "rider {j} at q = {:?}",
                        q[j]
                    );
                }
                compared += 1;
            }
            // Out of reach in some lane: so is that rider alone.
            Err(_) => assert!(scalar.iter().any(|s| s.is_err())),
        }
    }
    assert!(compared > 1000, "only {compared} groups within reach");
}

/// Every output of `steps` steps of riders `first..first + n`, as bits.
fn trace(overrides: &str, n: usize, first: u64, threads: usize, lanes: bool, steps: usize) -> Vec<Vec<u64>> {
    let params = Params::default();
    let overrides: serde_json::Value = serde_json::from_str(overrides).unwrap();
    let cfg = EnvConfig::with_overrides(Task::Ride, &params, &overrides).unwrap();
    let mut batch = Batch::new(
        Model::new(params).unwrap(),
        cfg,
        n,
        4,
        first,
        threads,
        Autoreset::SameStep,
    )
    .unwrap();
    batch.set_lanes(lanes);
    assert_eq!(batch.lanes(), lanes && avx2());
    let w = batch.obs_size();
    let mut buf = Buffers::new(n, w);
    batch.reset(Seeds::One(9), None, &mut buf.outputs()).unwrap();
    let mut rows = vec![Vec::new(); n];
    for s in 0..steps {
        let actions: Vec<f64> = (0..3 * n)
            .map(|j| 0.8 * (0.37 * s as f64 + 1.3 * (first as usize + j / 3) as f64 + 2.1 * (j % 3) as f64).sin())
            .collect();
        batch.step(&actions, &mut buf.outputs()).unwrap();
        for (i, row) in rows.iter_mut().enumerate() {
            row.extend(buf.obs[i * w..(i + 1) * w].iter().map(|v| v.to_bits() as u64));
            row.push(buf.reward[i].to_bits());
            row.extend(
                buf.info[i * unirider::env::INFO_SIZE..(i + 1) * unirider::env::INFO_SIZE]
                    .iter()
                    .map(|v| v.to_bits()),
            );
            row.push(buf.terminated[i] as u64 | (buf.truncated[i] as u64) << 1);
        }
    }
    let snapshot = serde_json::to_string(&batch.snapshot()).unwrap();
    rows.push(snapshot.bytes().map(u64::from).collect());
    rows
}

#[test]
fn a_batch_in_lanes_is_the_scalar_batch_for_any_threads_and_split() {
    // Large actions: pedal projections, terminations and same-step resets inside lane groups;
    // the muscles and the clip rule take the other branches of the sub-step; pushes (stepped
    // alone, beside lanes of the unpushed) and changes of speed the push and track tasks'.
    for overrides in [
        "{}",
        r#"{"actuator": "muscle", "pedal_mode": "clip"}"#,
        r#"{"push_impulse_min": 5.0, "push_impulse_max": 30.0, "push_start": 0.3, "push_interval": 0.4}"#,
        r#"{"speed_min": 0.0, "speed_max": 1.5, "speed_profile": "both", "speed_change_interval": 0.3}"#,
    ] {
        let steps = 120;
        let scalar = trace(overrides, 11, 0, 1, false, steps);
        for threads in [1, 2] {
            assert_eq!(
                trace(overrides, 11, 0, threads, true, steps),
                scalar,
                "{overrides}, {threads} threads"
            );
        }
        // Riders 3..10 alone: rider 3 moves from lane 3 to lane 0, rider 9 from lane 1 to lane 2.
        let part = trace(overrides, 7, 3, 2, true, steps);
        assert_eq!(part[..7], scalar[3..10], "{overrides}: riders 3..10 in their own batch");
    }
}
