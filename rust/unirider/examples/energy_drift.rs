//! The integrator's documented accuracy: energy drift of passive motion (C_ws = 0, τ = 0)
//! against the RK4 step. Prints the table of docs/model.md, "Integrator accuracy":
//! `cargo run --release --example energy_drift`.

use unirider::{Model, Params, State};

fn main() {
    let model = Model::new(Params {
        C_ws: 0.0,
        ..Params::default()
    })
    .expect("valid parameters");
    let horizon = 0.5;
    println!("Passive motion from q = (0.3, -0.05, -0.05, 0), q̇ = (2, 0.3, -0.2, 0.1), {horizon} s:\n");
    println!("| dt | steps | max abs(E − E0) [J] | relative | ratio to previous |");
    println!("|---|---|---|---|---|");
    let mut previous: Option<f64> = None;
    for dt in [0.008f64, 0.004, 0.002, 0.001, 0.0005, 0.00025] {
        let mut s = State::new([0.3, -0.05, -0.05, 0.0], [2.0, 0.3, -0.2, 0.1]);
        let (t0, v0) = model.energy(s.q, s.qd).expect("valid start");
        let e0 = t0 + v0;
        let steps = (horizon / dt).round() as usize;
        let mut worst: f64 = 0.0;
        for _ in 0..steps {
            s = model
                .step(&s, [0.0; 3], dt)
                .expect("passive motion stays in reach for 0.5 s");
            let (t, v) = model.energy(s.q, s.qd).expect("valid state");
            worst = worst.max((t + v - e0).abs());
        }
        let ratio = previous
            .map(|p| format!("{:.1}", p / worst))
            .unwrap_or_else(|| "–".into());
        println!(
            "| {} ms | {steps} | {worst:.2e} | {:.1e} | {ratio} |",
            dt * 1e3,
            worst / e0.abs()
        );
        previous = Some(worst);
    }
}
