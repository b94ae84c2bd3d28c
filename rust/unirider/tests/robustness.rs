//! Bad input gets a clear error and loses nothing: the defects a hostile probe found, each
//! pinned by a test that failed before its fix.

use unirider::env::{Autoreset, Batch, Buffers, EnvConfig, Seeds, Task};
use unirider::{Model, Params};

fn temp_file(name: &str, contents: &[u8]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("unirider-robustness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

fn batch(config: serde_json::Value, n: usize, first_rider: u64, threads: usize) -> unirider::Result<Batch> {
    let p = Params::default();
    let cfg = EnvConfig::with_overrides(Task::Ride, &p, &config)?;
    Batch::new(Model::new(p)?, cfg, n, 1, first_rider, threads, Autoreset::NextStep)
}

#[test]
fn parameter_files_must_be_small_regular_files_holding_an_object() {
    // A JSON array used to fill the parameters by position: [1.0] set g = 1.
    let array = temp_file("array.json", b"[1.0]");
    let err = Params::from_file(&array).unwrap_err().to_string();
    assert!(err.contains("must hold an object") && err.contains("an array"), "{err}");
    assert!(Params::with_overrides(&serde_json::json!([1.0])).is_err());

    let object = temp_file("object.json", br#"{"m_b": 30.0}"#);
    assert_eq!(Params::from_file(&object).unwrap().m_b, 30.0);

    let big = temp_file("big.toml", &vec![b'#'; 2 << 20]);
    assert!(Params::from_file(&big).unwrap_err().to_string().contains("at most"));

    // /dev/zero used to be read until memory ran out.
    let err = Params::from_file("/dev/zero").unwrap_err().to_string();
    assert!(err.contains("not a regular file"), "{err}");

    // A FIFO used to block for ever (on open, waiting for a writer).
    let fifo = std::env::temp_dir().join(format!("unirider-fifo-{}.toml", std::process::id()));
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let err = Params::from_file(&fifo).unwrap_err().to_string();
        std::fs::remove_file(&fifo).ok();
        assert!(err.contains("not a regular file"), "{err}");
    }
}

#[test]
fn huge_parameters_are_refused_instead_of_giving_infinite_energy() {
    let err = Params::with_overrides(&serde_json::json!({"J_w": 1e308}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("J_w") && err.contains("at most"), "{err}");
    let model = Model::new(Params::default()).unwrap();
    // Valid but absurd rates: the energy overflows, which is an error, not inf.
    let err = model.energy([0.0; 4], [1e300, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
}

#[test]
fn angles_beyond_their_precision_are_refused_everywhere() {
    let model = Model::new(Params::default()).unwrap();
    // pedal_affine at θw = 1e17 used to return NaN where pedal_forces raised.
    for theta_w in [1e17, -1e10] {
        let q = [theta_w, 0.0, 0.0, 0.0];
        let err = model.pedal_affine(q, [0.0; 4]).unwrap_err().to_string();
        assert!(err.contains("precision"), "{err}");
        assert!(model.evaluate(q, [0.0; 4], [0.0; 3]).is_err());
        assert!(model.frame(q).is_err());
    }
    let a = model.pedal_affine([1e6, 0.0, 0.0, 0.0], [0.0; 4]).unwrap();
    assert!(a.p0.iter().chain(a.g.as_flattened()).all(|v| v.is_finite()));
}

#[test]
fn thread_counts_and_rider_indices_are_bounded() {
    let none = serde_json::Value::Null;
    let err = batch(none.clone(), 4, 0, 3000).err().unwrap().to_string();
    assert!(err.contains("num_threads = 3000") && err.contains("256"), "{err}");
    // No more threads than riders are started.
    assert_eq!(batch(none.clone(), 2, 0, 8).unwrap().num_threads(), 2);
    // first_rider = 2⁶⁴ − 1 used to wrap rider 1 onto rider 0's random stream.
    let err = batch(none.clone(), 2, u64::MAX, 1).err().unwrap().to_string();
    assert!(err.contains("wrap"), "{err}");
    assert!(batch(none, 1, u64::MAX, 1).is_ok());
}

#[test]
fn a_snapshot_must_fit_its_batch() {
    let mut b = batch(serde_json::Value::Null, 2, 0, 1).unwrap();
    let mut buf = Buffers::new(2, unirider::physics::observation::BASE_SIZE);
    b.reset(Seeds::One(5), None, &mut buf.outputs()).unwrap();
    b.step(&[0.0; 6], &mut buf.outputs()).unwrap();
    let good = b.snapshot();
    let state_before = b.state(0);

    // steps = 2⁶⁴ − 1 used to wrap the clock on the next step.
    let mut wrapped = good.clone();
    wrapped[1].steps = u64::MAX;
    let err = b.restore(&wrapped).unwrap_err().to_string();
    assert!(
        err.contains("rider 1") && err.contains("past the episode's end"),
        "{err}"
    );
    // A bad snapshot changes nothing, not even the riders before the bad one.
    assert_eq!(b.state(0), state_before);

    let mut nan = good.clone();
    nan[0].qd[2] = f64::NAN;
    assert!(b.restore(&nan).unwrap_err().to_string().contains("non-finite"));
    let mut speed = good.clone();
    speed[0].omega_ref += 1.0;
    assert!(b.restore(&speed).unwrap_err().to_string().contains("omega_ref"));
    let mut unreachable = good.clone();
    unreachable[0].q[1] = 1.5;
    assert!(b.restore(&unreachable).is_err());
    b.restore(&good).unwrap();
}
