//! Model parameters across the boundary (a dict of overrides in, every parameter out) and the
//! `Model` class's data, `PyModel`: everything that takes `model=` (the controllers, the batch)
//! needs it, and `Model.simulate` needs the controllers, so the class's data sits below both and
//! its methods (`model.rs`) above.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use unirider::{Model, Params};

use crate::convert::{boolean, value_error};

/// The Iwase-Åström rider model (spec MODEL.md). `Model(overrides=None)` takes a dict of
/// parameter overrides; `Model.from_file(path)` reads TOML or JSON.
#[pyclass(name = "Model", module = "unirider._core", frozen)]
#[derive(Clone)]
pub struct PyModel {
    pub inner: Model,
}

/// Parameters from a dict of overrides, through serde so that unknown keys are refused.
pub fn params_from_dict(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Params> {
    Params::with_overrides(&overrides_json(overrides)?).map_err(value_error)
}

/// A dict of parameter overrides as a JSON object (numbers and strings; non-finite refused).
pub fn overrides_json(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<serde_json::Value> {
    let mut map = serde_json::Map::new();
    if let Some(d) = overrides {
        for (key, value) in d.iter() {
            let key: String = key
                .extract()
                .map_err(|_| PyValueError::new_err(format!("parameter names must be strings, got {key}")))?;
            let json = if let Ok(s) = value.cast::<PyString>() {
                serde_json::Value::String(s.to_str()?.to_owned())
            } else if boolean(&value)?.is_some() {
                return Err(PyValueError::new_err(format!(
                    "parameter {key} must be a number, not a boolean ({value})"
                )));
            } else {
                let x: f64 = value.extract().map_err(|_| {
                    PyValueError::new_err(format!("parameter {key} must be a number or a string, got {value}"))
                })?;
                serde_json::Number::from_f64(x)
                    .map(serde_json::Value::Number)
                    .ok_or_else(|| PyValueError::new_err(format!("invalid parameters: {key} = {x} is not finite")))?
            };
            map.insert(key, json);
        }
    }
    Ok(serde_json::Value::Object(map))
}

pub fn params_to_dict<'py>(py: Python<'py>, p: &Params) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, value) in p.numeric() {
        d.set_item(name, value)?;
    }
    let json = p.to_json();
    d.set_item("mbp_force", json["mbp_force"].as_str())?;
    Ok(d)
}

/// The model of an optional `model=` argument (default parameters when None).
pub fn model_of(model: Option<&Bound<'_, PyModel>>) -> PyResult<Model> {
    match model {
        Some(m) => Ok(m.get().inner.clone()),
        None => Model::new(Params::default()).map_err(value_error),
    }
}
