//! The core's record tables exported to Python: `INFO_FIELDS`, `OBSERVATION_FIELDS`,
//! `EPISODE_FIELDS` (tuples of dicts with name, dtype, unit and doc; observation entries also
//! name their block) and `TERMINATION_NAMES`.
//! The Python front, the training scripts and the docs read them from here.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use unirider::env::{EPISODE_FIELDS, INFO_FIELDS, TERMINATION_NAMES};
use unirider::schema::Field;

fn row<'py>(py: Python<'py>, f: &Field) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", f.name)?;
    d.set_item("dtype", f.dtype.name())?;
    d.set_item("unit", f.unit)?;
    d.set_item("doc", f.doc.trim())?;
    Ok(d)
}

fn table<'py>(py: Python<'py>, fields: &[Field]) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(py, fields.iter().map(|f| row(py, f)).collect::<PyResult<Vec<_>>>()?)
}

/// Every observation entry, each with the block it belongs to ("base": always present).
fn observation_table<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let blocks = [
        ("base", unirider::observation::FIELDS),
        ("activation", unirider::observation::activation::ACTIVATION_FIELDS),
    ];
    let mut rows = Vec::new();
    for (block, fields) in blocks {
        for f in fields {
            let d = row(py, f)?;
            d.set_item("block", block)?;
            rows.push(d);
        }
    }
    PyTuple::new(py, rows)
}

pub fn names(fields: &[Field]) -> Vec<&'static str> {
    fields.iter().map(|f| f.name).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("INFO_FIELDS", table(py, INFO_FIELDS)?)?;
    m.add("OBSERVATION_FIELDS", observation_table(py)?)?;
    m.add("EPISODE_FIELDS", table(py, EPISODE_FIELDS)?)?;
    m.add("TERMINATION_NAMES", PyTuple::new(py, TERMINATION_NAMES)?)?;
    Ok(())
}
