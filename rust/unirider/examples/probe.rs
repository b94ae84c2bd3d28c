use unirider::*;
fn main() {
    let mut p = Params::default();
    let m = Model::new(p.clone()).unwrap();
    for ts in [0.0, -0.05] {
        let e = m.evaluate([std::f64::consts::FRAC_PI_2, ts, ts, 0.0], [0.0; 4], [0.0; 3]).unwrap();
        println!("θs={ts} qdd={:?}\n saddle={:?}\n P={:?}", e.qdd, e.saddle, e.pedal_forces);
    }
    p.C_ws = 0.0;
    let m = Model::new(p).unwrap();
    for dt in [0.004, 0.002, 0.001, 0.0005] {
        let mut s = State::new([0.3, -0.05, -0.05, 0.0], [2.0, 0.0, 0.0, 0.0]);
        let (t0, v0) = m.energy(s.q, s.qd).unwrap();
        let n = (0.5 / dt) as usize;
        let mut maxd: f64 = 0.0;
        let mut steps = 0;
        for _ in 0..n { match m.step(&s, [0.0;3], dt) { Ok(ns) => { s = ns; steps += 1; } Err(e) => { println!("{e}"); break; } }
            let (t, v) = m.energy(s.q, s.qd).unwrap(); maxd = maxd.max(((t+v)-(t0+v0)).abs()); }
        println!("dt={dt} steps={steps} maxdrift={maxd:e} E0={} q={:?}", t0+v0, s.q);
    }
}
