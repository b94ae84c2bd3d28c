//! Profiling target: 1,500 planning steps of the MPC from a trim, screen off (what the
//! "MPC control step, planning" bench times), for `perf record`:
//!
//!     RAYON_NUM_THREADS=1 perf record -g target/release/examples/profile_mpc

use unirider::control::mpc::{Mpc, MpcSettings};
use unirider::control::Controller;
use unirider::{Model, Params};

fn main() {
    let model = Model::new(Params::default()).unwrap();
    let omega = 1.0 / model.params.r_w;
    let trim = unirider::control::trim::TrimTable::new(&model, omega, 72)
        .unwrap()
        .at(0.4);
    let settings = MpcSettings {
        screen: false,
        ..MpcSettings::DEFAULT
    };
    let mut mpc = Mpc::new(&model, omega, settings).unwrap();
    mpc.reset(trim.q);
    let mut acc = 0.0;
    for _ in 0..1500 {
        acc += mpc.act(&model, trim.q, trim.qd, 0.0).unwrap()[0];
    }
    println!("{acc}");
}
