//! `unirider._core`: the PyO3 binding. It converts types, releases the GIL around long
//! calls (polling Python's signal handlers, so Ctrl-C works), turns every core error into
//! `ValueError` and every panic into `RuntimeError` (`guard.rs`); all logic lives in the core.

use pyo3::prelude::*;

mod baseline;
mod control;
mod convert;
mod env;
mod guard;
mod model;
mod mpc;
mod orbit;
mod params;
mod predict;
mod schema;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    model::register(m)?;
    control::register(m)?;
    mpc::register(m)?;
    orbit::register(m)?;
    env::register(m)?;
    schema::register(m)?;
    Ok(())
}
