//! The planner's cost on real episodes: `episodes` 10-s episodes of the in-batch planner
//! (zero actions, the task's test-like starts) in one batch, with the wall time per episode and
//! the control steps its rollouts simulated (what pruning saves), read off each episode's own
//! planner as its episode ends.
//!
//!     cargo run -p unirider --release --example mpc_episodes -- ride 8 2
//!     cargo run -p unirider --release --example mpc_episodes -- push 8 2

use std::time::Instant;

use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::{Model, Params};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task = args.first().map_or("ride", String::as_str);
    let task = Task::ALL
        .into_iter()
        .find(|t| t.name() == task)
        .unwrap_or_else(|| panic!("unknown task {task:?}"));
    let episodes: usize = args.get(1).map_or(8, |a| a.parse().expect("episodes: a count"));
    let threads: usize = args.get(2).map_or(2, |a| a.parse().expect("threads: a count"));
    let params = Params::default();
    let overrides = serde_json::json!({"controller": "mpc"});
    let cfg = EnvConfig::with_overrides(task, &params, &overrides).expect("a valid configuration");
    let steps = cfg.max_steps();
    let mut batch = Batch::new(
        Model::new(params).unwrap(),
        cfg,
        episodes,
        0,
        0,
        threads,
        Autoreset::NextStep,
    )
    .expect("a batch");
    let mut buf = Buffers::new(episodes, batch.obs_size());
    batch.reset(Seeds::One(1), None, &mut buf.outputs()).unwrap();
    let zero = vec![0.0; 3 * episodes];
    let (mut alive, mut rode, mut simulated) = (vec![true; episodes], 0, 0);
    let start = Instant::now();
    for _ in 0..steps {
        batch.step(&zero, &mut buf.outputs()).unwrap();
        for i in 0..episodes {
            if alive[i] && (buf.terminated[i] || buf.truncated[i]) {
                alive[i] = false;
                rode += buf.truncated[i] as usize;
                // Next-step autoreset: the rider keeps its episode's planner until the next step.
                simulated += batch.riders()[i].controller().map_or(0, |c| c.rollout_steps());
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{} × {episodes} episodes of {steps} control steps, {threads} threads: rode {rode}, {wall:.2} s \
         ({:.3} s per episode), rollout control steps {simulated} ({:.0} per episode)",
        task.name(),
        wall / episodes as f64,
        simulated as f64 / episodes as f64
    );
}
