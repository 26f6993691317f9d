//! Options of the pipeline calls: the schema of `sherd.toml` (`sherd config defaults` prints
//! it), given as a dict of sections (`{"sparse": {"pairs": "exhaustive"}, "densify": {...}}`)
//! or as the path of a `sherd.toml`. One schema for the CLI's `run`, the config file and
//! Python; unknown keys and out-of-range values are refused with the key named.

use std::path::PathBuf;

use pyo3::prelude::*;
use sherd::pipeline::run::RunConfig;

use crate::cancel::raise_anyhow;
use crate::errors::{require_exists, type_error, value_error};

/// The configuration of `options`: None (the defaults), a dict of sections, or a path to a
/// `sherd.toml`; checked as `sherd config check` checks it.
pub fn run_config(py: Python<'_>, options: Option<&Bound<'_, PyAny>>) -> PyResult<RunConfig> {
    let config = match options {
        None => RunConfig::default(),
        Some(o) if o.is_none() => RunConfig::default(),
        Some(o) if o.cast::<pyo3::types::PyDict>().is_ok() => {
            let json: String = py
                .import("json")?
                .call_method1("dumps", (o,))
                .and_then(|s| s.extract())
                .map_err(|e| {
                    type_error(format!(
                        "options must be JSON-like (dicts of numbers, strings, lists): {e}"
                    ))
                })?;
            serde_json::from_str(&json).map_err(|e| value_error(format!("options: {e}")))?
        }
        Some(o) => {
            let path: PathBuf = o.extract().map_err(|_| {
                type_error(
                    "options must be a dict of sherd.toml sections or the path of a sherd.toml",
                )
            })?;
            require_exists(&path, "sherd.toml")?;
            RunConfig::read(&path).map_err(|e| raise_anyhow(&e))?
        }
    };
    config
        .validate()
        .map_err(|e| value_error(format!("options: {e:#}")))?;
    Ok(config)
}
