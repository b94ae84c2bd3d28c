//! The core's record tables exported to Python: `INFO_FIELDS`, `OBSERVATION_FIELDS`,
//! `EPISODE_FIELDS` (tuples of dicts with name, dtype, unit and doc; observation entries also
//! name their block), `TERMINATION_NAMES`, and the configuration's declaration
//! `CONFIG_FIELDS` (name, type, names, bound, unit, doc and each task's default).
//! The Python front, the training scripts and the docs read them from here.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use unirider::env::task::CONFIG_FIELDS;
use unirider::env::{EnvConfig, Task, EPISODE_FIELDS, INFO_FIELDS, TERMINATION_NAMES};
use unirider::schema::{Field, Kind};
use unirider::Params;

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
        ("base", unirider::physics::observation::FIELDS),
        (
            "activation",
            unirider::physics::observation::activation::ACTIVATION_FIELDS,
        ),
        ("body", unirider::physics::observation::body::BODY_FIELDS),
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

/// Every configuration field: its declaration, and its default in each task's preset (for the
/// default model; the paper's speed follows the model's wheel radius).
fn config_table<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let json = py.import("json")?;
    let params = Params::default();
    let presets = Task::ALL.map(|t| (t.name(), EnvConfig::preset(t, &params).to_json()));
    let mut rows = Vec::new();
    for f in CONFIG_FIELDS {
        let d = PyDict::new(py);
        d.set_item("name", f.name)?;
        d.set_item("type", f.kind.name())?;
        let names = match f.kind {
            Kind::Name { names, .. } => Some(names.to_vec()),
            _ => None,
        };
        d.set_item("names", names)?;
        d.set_item("bound", f.bound.map(|b| b.text()))?;
        d.set_item("low", f.bound.map(|b| (b.lo, b.lo_open)))?;
        d.set_item("high", f.bound.map(|b| (b.hi, b.hi_open)))?;
        d.set_item("unit", f.unit)?;
        d.set_item("doc", f.doc.split_whitespace().collect::<Vec<_>>().join(" "))?;
        let defaults = PyDict::new(py);
        for (task, preset) in &presets {
            defaults.set_item(*task, json.call_method1("loads", (preset[f.name].to_string(),))?)?;
        }
        d.set_item("default", defaults)?;
        rows.push(d);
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
    m.add("CONFIG_FIELDS", config_table(py)?)?;
    m.add("TASKS", PyTuple::new(py, Task::ALL.map(Task::name))?)?;
    Ok(())
}
