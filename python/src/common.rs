//! Small helpers every area uses: JSON values to Python objects, the thread count of a call,
//! choices given as strings.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::value_error;

/// A JSON value as the Python object `json.loads` would give (dict, list, str, int, float,
/// bool, None), so a report returned here equals the JSON file the CLI writes.
pub fn json_to_py<'py>(py: Python<'py>, value: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for v in items {
                list.append(json_to_py(py, v)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, json_to_py(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// A serialisable value as a Python object (through its JSON form).
pub fn to_py<'py, T: serde::Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(value)
        .map_err(|e| value_error(format!("internal: cannot convert to JSON: {e}")))?;
    json_to_py(py, &v)
}

/// Runs `f` on `threads` worker threads (a rayon pool of its own), or on the global pool
/// (one thread per core) when `None`. Call it inside `Python::detach`.
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> Result<T, String> {
    match threads {
        None => Ok(f()),
        Some(0) => Err("threads must be at least 1 (or None for one per core)".into()),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| format!("cannot start {n} threads: {e}")),
    }
}

/// Runs `f` with the GIL released, on `threads` threads; sherd's errors become Python's.
pub fn detached<T, E>(
    py: Python<'_>,
    threads: Option<usize>,
    f: impl FnOnce() -> Result<T, E> + Send,
) -> PyResult<T>
where
    T: Send,
    E: crate::errors::Classify + Send,
{
    use crate::errors::OrRaise;
    match py.detach(|| with_threads(threads, f)) {
        Ok(result) => result.or_raise(),
        Err(message) => Err(value_error(message)),
    }
}

/// One of `choices` (case-sensitive), or a `SherdValueError` that lists them.
pub fn choice<'a>(name: &str, value: &str, choices: &[&'a str]) -> PyResult<&'a str> {
    choices
        .iter()
        .find(|c| **c == value)
        .copied()
        .ok_or_else(|| {
            value_error(format!(
                "{name} must be one of {}, got {value:?}",
                choices
                    .iter()
                    .map(|c| format!("{c:?}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })
}
