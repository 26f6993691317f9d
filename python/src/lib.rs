//! The `sherd` Python package's native module, `sherd._sherd`: module registration only.
//! Each area is one module with its own `register`; `python/sherd/__init__.py` re-exports.
//!
//! Conventions of every binding: arguments are validated with errors that name them; arrays
//! are copied in (any dtype, strides and byte order accepted, see `arrays`) and handed out
//! without a copy; the GIL is released around every call that takes more than milliseconds;
//! sherd's errors become the exceptions of `errors`, with sherd's messages.

mod arrays;
mod cancel;
mod common;
mod dense;
mod errors;
mod hsi;
mod model;
mod options;
mod raycast;
mod sparse;
mod targets;

use pyo3::prelude::*;

/// sherd's native module (import `sherd`, not this).
#[pymodule]
fn _sherd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    hsi::register(m)?;
    model::register(m)?;
    raycast::register(m)?;
    targets::register(m)?;
    sparse::register(m)?;
    dense::register(m)?;
    Ok(())
}
