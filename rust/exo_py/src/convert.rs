//! Conversion of Python objects into the core's [`Value`], and of core errors into Python
//! exceptions. Nothing here knows what an option means: the core reads the values and names
//! the offending key in every error.

use exo_core::options::{Settings, Value};
use exo_core::params;
use exo_core::Error;
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyMapping, PyString};

/// Maps a core error to the Python exception for it.
pub fn to_py(err: Error) -> PyErr {
    match err {
        Error::State(msg) => PyRuntimeError::new_err(msg),
        Error::Interrupted => crate::interrupt::take(),
        Error::OutOfMemory { .. } => PyMemoryError::new_err(err.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// Nesting deeper than this is refused (a self-containing list would never end).
const MAX_DEPTH: usize = 32;

/// The value of a Python object: `None`, a bool (also numpy's), an integer (anything with
/// `__index__`), a float (anything with `__float__`), a string, a mapping with string keys, or
/// any other iterable as a list.
pub fn value(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Value> {
    value_at(obj, name, 0)
}

fn value_at(obj: &Bound<'_, PyAny>, name: &str, depth: usize) -> PyResult<Value> {
    if depth > MAX_DEPTH {
        return Err(PyValueError::new_err(format!(
            "{name} is nested more than {MAX_DEPTH} levels deep"
        )));
    }
    if obj.is_none() {
        return Ok(Value::None);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract::<bool>()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(Value::Int(i)),
            // Beyond i64: as a float (infinite beyond a float's range), so that range checks
            // report it.
            Err(_) => Ok(Value::Float(obj.extract::<f64>().unwrap_or_else(|_| {
                let negative = obj.lt(0i64).unwrap_or(false);
                if negative {
                    f64::NEG_INFINITY
                } else {
                    f64::INFINITY
                }
            }))),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::Str(s.to_string()));
    }
    // numpy's bool is neither a Python bool nor an int (checked after the common types, so
    // that a plain float, as every step's action is, costs no type-name lookup).
    if matches!(type_name(obj).as_str(), "bool" | "bool_") {
        return Ok(Value::Bool(obj.extract::<bool>()?));
    }
    if let Ok(m) = obj.cast::<PyDict>() {
        return map(m.as_any(), name, depth);
    }
    if obj.cast::<PyMapping>().is_ok() {
        return map(obj, name, depth);
    }
    // numpy scalars and other numbers: integers have `__index__`, reals `__float__`.
    if obj.hasattr("__index__")? && !obj.hasattr("__len__")? {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::Int(i));
        }
    }
    if obj.hasattr("__float__")? && !obj.hasattr("__len__")? {
        if let Ok(x) = obj.extract::<f64>() {
            return Ok(Value::Float(x));
        }
    }
    if let Ok(items) = obj.try_iter() {
        let mut out = Vec::new();
        for (i, item) in items.enumerate() {
            out.push(value_at(&item?, &format!("{name}[{i}]"), depth + 1)?);
        }
        return Ok(Value::List(out));
    }
    Err(PyValueError::new_err(format!(
        "{name} must be a number, a string, a list or a dict, got {}",
        type_name(obj)
    )))
}

fn map(obj: &Bound<'_, PyAny>, name: &str, depth: usize) -> PyResult<Value> {
    let items = obj.call_method0("items")?;
    let mut out = Vec::new();
    for pair in items.try_iter()? {
        let (k, v): (Bound<'_, PyAny>, Bound<'_, PyAny>) = pair?.extract()?;
        let k: String = k.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "{name} keys must be strings, got {}",
                type_name(&k)
            ))
        })?;
        let label = format!("{name}['{k}']");
        out.push((k, value_at(&v, &label, depth + 1)?));
    }
    Ok(Value::Map(out))
}

/// Keyword arguments as `(name, value)` pairs, in the order given.
pub fn keywords(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    let mut out = Vec::new();
    if let Some(d) = kwargs {
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            let v = value(&v, &k)?;
            out.push((k, v));
        }
    }
    Ok(out)
}

/// A float from a Python number (bools are rejected: `True` is not a stiffness).
pub fn number(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    value(obj, name)?.number(name).map_err(to_py)
}

/// A whole number in `[0, max]` (any Python or numpy integer; a bool is not one).
pub fn whole(obj: &Bound<'_, PyAny>, name: &str, max: f64) -> PyResult<u64> {
    exo_core::error::check_integer(name, number(obj, name)?, 0.0, max).map_err(to_py)
}

/// A seed: `None` or a whole number in `[0, 2**64)`.
pub fn seed(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<u64>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if obj.is_instance_of::<PyInt>() {
        if let Ok(s) = obj.extract::<u64>() {
            return Ok(Some(s));
        }
    }
    let v = value(obj, name)?;
    Err(PyValueError::new_err(match v {
        Value::Int(_) | Value::Float(_) => {
            format!(
                "{name} = {} is out of range: allowed 0 <= {name} < 2**64",
                obj.str()?
            )
        }
        _ => format!(
            "{name} must be an integer in [0, 2**64) or None, got {}",
            type_name(obj)
        ),
    }))
}

/// `(index, value)` pairs from a dict of parameter names to numbers.
pub fn param_overrides(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<(usize, f64)>> {
    params::overrides(name, &value(obj, name)?).map_err(to_py)
}

/// `(name, value)` pairs from a dict of controller settings.
pub fn settings_list(obj: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, f64)>> {
    let Some(d) = obj else {
        return Ok(Vec::new());
    };
    let settings = Value::Map(keywords(Some(d))?);
    <Settings as exo_core::options::OptionValue>::from_value("settings", &settings)
        .map(|s| s.0)
        .map_err(to_py)
}
