//! What crosses the boundary: numpy arrays checked into the library's types,
//! the library's errors into Python exceptions, Python values into TOML.

use std::error::Error;

use labelfuse::types::Measurement;
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// An error and its causes, one after the other, as the command line
/// prints them.
pub fn chain(e: &dyn Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let next = c.to_string();
        if !text.contains(&next) {
            text.push_str(": ");
            text.push_str(&next);
        }
        cause = c.source();
    }
    text
}

/// A `ValueError` carrying the library's message and its causes.
pub fn value_error(e: &dyn Error) -> PyErr {
    PyValueError::new_err(chain(e))
}

/// What `obj` is, for a message: its numpy dtype and shape, or its type.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    let dtype = obj.getattr("dtype").ok().map(|d| d.to_string());
    let shape = obj.getattr("shape").ok().map(|s| s.to_string());
    match (dtype, shape) {
        (Some(d), Some(s)) => format!("an array of dtype {d} and shape {s}"),
        _ => format!("a {}", obj.get_type().name().map_or("value".into(), |n| n.to_string())),
    }
}

/// A float64 array of shape (n, C), read row by row, every value finite;
/// `what` names it in an error.
pub fn rows<const C: usize>(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; C]>> {
    let Ok(array) = obj.extract::<PyReadonlyArray2<'_, f64>>() else {
        let expected = format!(
            "{what} must be a float64 numpy array of shape (n, {C}), found {}",
            describe(obj)
        );
        let dtype = obj.getattr("dtype").ok().map(|d| d.to_string());
        return Err(match dtype.as_deref() {
            // The right dtype: the shape is what is wrong.
            Some("float64") => PyValueError::new_err(expected),
            Some(_) => PyTypeError::new_err(format!("{expected}: convert it with np.asarray(..., dtype=np.float64)")),
            None => PyTypeError::new_err(format!("{expected}: wrap it in np.asarray(..., dtype=np.float64)")),
        });
    };
    let shape = array.shape();
    if shape[1] != C {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (n, {C}), found ({}, {})",
            shape[0], shape[1]
        )));
    }
    let view = array.as_array();
    let mut out = Vec::with_capacity(shape[0]);
    for (i, row) in view.rows().into_iter().enumerate() {
        let mut r = [0.0; C];
        for (j, v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "{what}[{i}, {j}] is {v}: every value must be finite"
                )));
            }
            r[j] = *v;
        }
        out.push(r);
    }
    Ok(out)
}

/// A scan's reports, (n, 2): positions (x, y) or, for a range–bearing
/// sensor, (range, bearing).
pub fn measurements(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Measurement>> {
    Ok(rows::<2>("z", obj)?
        .into_iter()
        .map(|[a, b]| Measurement::new(a, b))
        .collect())
}

/// A finite time (s).
pub fn time(t: f64) -> PyResult<f64> {
    if t.is_finite() {
        Ok(t)
    } else {
        Err(PyValueError::new_err(format!("time must be finite, found {t}")))
    }
}

/// A Python value (dict, list, tuple, str, bool, int, float) as TOML.
pub fn to_toml(key: &str, obj: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("{key}: keys must be strings")))?;
            let path = format!("{key}.{k}");
            table.insert(k, to_toml(&path, &v)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items = obj
            .try_iter()?
            .enumerate()
            .map(|(i, v)| to_toml(&format!("{key}[{i}]"), &v?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    if let Ok(v) = obj.call_method0("tolist") {
        return to_toml(key, &v); // a numpy scalar or array
    }
    Err(PyTypeError::new_err(format!(
        "{key}: expected a number, string, bool, list or dict, found {}",
        describe(obj)
    )))
}

/// `over` laid over `base`: tables merge key by key, anything else replaces.
pub fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
