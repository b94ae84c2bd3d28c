//! Conversions between Python objects and the core's fixed-size arrays, with the checks that
//! make bad input a clear `ValueError` instead of a panic or a silent NaN.

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBool;

/// Every core error reaches Python as `ValueError` with the core's message.
pub fn value_error(e: unirider::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Any array-like of floats (list, tuple, numpy array of any real dtype): values and shape.
pub fn float_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj
        .extract()
        .map_err(|_| PyValueError::new_err(format!("{name} must be an array of numbers, got {}", describe(obj))))?;
    let shape = arr.shape().to_vec();
    let values = arr.as_array().iter().copied().collect::<Vec<f64>>();
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} must be finite: entry {i} (flat index) is {}",
            values[i]
        )));
    }
    Ok((values, shape))
}

pub fn describe(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an unknown object".into())
}

/// A shape as Python prints it: (3,), (2, 3).
fn tuple(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// A finite vector of exactly N numbers.
pub fn vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let (values, shape) = float_array(obj, name)?;
    if shape != [N] {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({N},), got {}",
            tuple(&shape)
        )));
    }
    Ok(std::array::from_fn(|i| values[i]))
}

/// A finite (n, N) matrix, as rows.
pub fn rows<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[f64; N]>> {
    let (values, shape) = float_array(obj, name)?;
    if shape.len() != 2 || shape[1] != N {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (n, {N}), got {}",
            tuple(&shape)
        )));
    }
    Ok(values.chunks_exact(N).map(|c| std::array::from_fn(|i| c[i])).collect())
}

/// A finite float scalar.
pub fn scalar(value: f64, name: &str) -> PyResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PyValueError::new_err(format!("{name} must be finite, got {value}")))
    }
}

/// The value of a Python or numpy boolean (`True`, `np.True_`), None for anything else: a
/// boolean is never read as a number.
pub fn boolean(obj: &Bound<'_, PyAny>) -> PyResult<Option<bool>> {
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Some(b.is_true()));
    }
    let numpy_bool = obj.py().import("numpy")?.getattr("bool_")?;
    if obj.is_instance(&numpy_bool)? {
        return Ok(Some(obj.is_truthy()?));
    }
    Ok(None)
}

/// A real number argument (a Python or numpy int or float), never a boolean.
pub fn number(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if boolean(obj)?.is_some() {
        return Err(PyValueError::new_err(format!(
            "{name} must be a number, not a boolean ({obj})"
        )));
    }
    obj.extract::<f64>()
        .map_err(|_| PyTypeError::new_err(format!("{name} must be a number, got {} {obj}", describe(obj))))
}

/// A Rust integer type an argument converts to, with its range as the messages state it.
pub trait Integer: TryFrom<i128> {
    const RANGE: &'static str;
}

impl Integer for u64 {
    const RANGE: &'static str = "[0, 2**64)";
}

impl Integer for usize {
    const RANGE: &'static str = if usize::BITS == 64 { "[0, 2**64)" } else { "[0, 2**32)" };
}

/// An integer argument: a Python or numpy int (anything with `__index__`), never a float (which
/// would be truncated) or a bool, and within the range of `T`; every refusal is a `ValueError`
/// that names the argument ("horizon = -1 must be an int in [0, 2**64)").
pub fn integer<T: Integer>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<T> {
    let not_int = || PyValueError::new_err(format!("{name} must be an int, got {} {obj}", describe(obj)));
    if boolean(obj)?.is_some() {
        return Err(not_int());
    }
    let index = obj.call_method0("__index__").map_err(|_| not_int())?;
    let out_of_range = || PyValueError::new_err(format!("{name} = {index} must be an int in {}", T::RANGE));
    let wide: i128 = index.extract().map_err(|_| out_of_range())?;
    T::try_from(wide).map_err(|_| out_of_range())
}

/// `#[pyo3(from_py_with = arg::NAME)]` extractors of the binding's integer arguments, one per
/// argument name (PyO3 tells an extractor nothing of the argument it extracts): each is
/// [`integer`] with its name, so that the literal default stays in the signature and the
/// refusal names the argument.
pub mod arg {
    use pyo3::prelude::*;

    macro_rules! integer_arguments {
        ($($name:ident: $t:ty),* $(,)?) => {
            $(
                pub fn $name(obj: &Bound<'_, PyAny>) -> PyResult<$t> {
                    super::integer(obj, stringify!($name))
                }
            )*
        };
    }

    integer_arguments!(
        num_envs: usize,
        first_rider: u64,
        num_threads: usize,
        i: usize,
        n: usize,
        horizon: usize,
        samples: usize,
        knots: usize,
        seed: u64,
        substeps: usize,
        max_iterations: usize,
        steps: usize,
    );
}

/// `#[pyo3(from_py_with = real::NAME)]` extractors of the binding's real-number arguments, one
/// per argument name: each is [`number`] with its name, so that a boolean is refused as it is
/// in the parameters and the configuration (`orbit(True)` is not ω = 1).
pub mod real {
    use pyo3::prelude::*;

    macro_rules! real_arguments {
        ($($name:ident),* $(,)?) => {
            $(
                pub fn $name(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
                    super::number(obj, stringify!($name))
                }
            )*
        };
    }

    real_arguments!(omega, theta_w, sigma, relax, pedal_min, saddle_min, cp_max, reach_max, cp_weight);
}
