//! The one mapping from sherd's error types to Python exceptions.
//!
//! Every exception raised by the package derives from `sherd.SherdError` and carries sherd's
//! message (which names the file or argument and the problem). Where a builtin exception fits,
//! the class derives from it too, so `except FileNotFoundError` works as Python users expect:
//!
//! | class | also a | raised for |
//! |---|---|---|
//! | `SherdError` | `Exception` | anything else (no signal in a cube, nothing visible, ...) |
//! | `SherdFileNotFoundError` | `FileNotFoundError` | a missing input file or folder |
//! | `SherdOSError` | `OSError` | other I/O errors, outputs that cannot be written (disk full) |
//! | `SherdValueError` | `ValueError` | malformed files, invalid options, bad array shapes |
//! | `SherdTypeError` | `TypeError` | an argument of the wrong type or dtype |
//! | `SherdMemoryError` | `MemoryError` | a size over `sherd_io::limits` (the size guard) |

use std::path::Path;

use pyo3::create_exception;
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyMemoryError, PyOSError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

create_exception!(
    sherd,
    SherdError,
    PyException,
    "Base class of every error raised by sherd; the message names the file or argument and the problem."
);

/// The kinds of failure, each raised as one Python class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Anything without a closer builtin.
    Other,
    NotFound,
    Os,
    Value,
    Type,
    Memory,
}

/// The subclasses of `SherdError` that also derive from a builtin, created once at import.
struct Classes {
    not_found: Py<PyType>,
    os: Py<PyType>,
    value: Py<PyType>,
    type_: Py<PyType>,
    memory: Py<PyType>,
}

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

/// `class NAME(SherdError, BUILTIN)` with a docstring, in module `sherd`.
fn subclass<'py>(
    py: Python<'py>,
    name: &str,
    builtin: Bound<'py, PyType>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let bases = PyTuple::new(py, [py.get_type::<SherdError>(), builtin])?;
    let attrs = PyDict::new(py);
    attrs.set_item("__module__", "sherd")?;
    attrs.set_item("__doc__", doc)?;
    let cls = py
        .get_type::<PyType>()
        .call1((name, bases, attrs))?
        .cast_into::<PyType>()?;
    Ok(cls.unbind())
}

fn classes(py: Python<'_>) -> PyResult<&Classes> {
    CLASSES.get_or_try_init(py, || {
        Ok(Classes {
            not_found: subclass(
                py,
                "SherdFileNotFoundError",
                py.get_type::<PyFileNotFoundError>(),
                "An input file or folder does not exist.",
            )?,
            os: subclass(
                py,
                "SherdOSError",
                py.get_type::<PyOSError>(),
                "An I/O error: an input that cannot be read, an output that cannot be written.",
            )?,
            value: subclass(
                py,
                "SherdValueError",
                py.get_type::<PyValueError>(),
                "A malformed file, an invalid option, or an array of the wrong shape.",
            )?,
            type_: subclass(
                py,
                "SherdTypeError",
                py.get_type::<PyTypeError>(),
                "An argument of the wrong type or dtype.",
            )?,
            memory: subclass(
                py,
                "SherdMemoryError",
                py.get_type::<PyMemoryError>(),
                "A size over sherd's size guard (raise it with SHERD_MAX_ALLOC_BYTES or SHERD_MAX_IMAGE_PIXELS).",
            )?,
        })
    })
}

/// Adds `SherdError` and its subclasses to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SherdError", py.get_type::<SherdError>())?;
    let c = classes(py)?;
    for cls in [&c.not_found, &c.os, &c.value, &c.type_, &c.memory] {
        let cls = cls.bind(py);
        m.add(cls.name()?, cls)?;
    }
    Ok(())
}

/// The Python exception of `kind` with `message`.
pub fn raise(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| {
        let cls = match (kind, classes(py)) {
            (Kind::Other, _) => return SherdError::new_err(message),
            (_, Err(e)) => return e,
            (Kind::NotFound, Ok(c)) => &c.not_found,
            (Kind::Os, Ok(c)) => &c.os,
            (Kind::Value, Ok(c)) => &c.value,
            (Kind::Type, Ok(c)) => &c.type_,
            (Kind::Memory, Ok(c)) => &c.memory,
        };
        PyErr::from_type(cls.bind(py).clone(), message)
    })
}

/// `SherdValueError(message)`.
pub fn value_error(message: impl Into<String>) -> PyErr {
    raise(Kind::Value, message)
}

/// `SherdTypeError(message)`.
pub fn type_error(message: impl Into<String>) -> PyErr {
    raise(Kind::Type, message)
}

/// `SherdFileNotFoundError` unless `path` exists: checked before a reader runs, so a missing
/// input is always a `FileNotFoundError` whatever the reader would say about it.
pub fn require_exists(path: &Path, what: &str) -> PyResult<()> {
    if path.exists() {
        Ok(())
    } else {
        Err(raise(
            Kind::NotFound,
            format!("{}: no such {what}", path.display()),
        ))
    }
}

fn io_kind(e: &std::io::Error) -> Kind {
    match e.kind() {
        std::io::ErrorKind::NotFound => Kind::NotFound,
        std::io::ErrorKind::OutOfMemory => Kind::Memory,
        _ => Kind::Os,
    }
}

/// A sherd error type with a Python class for each of its variants.
pub trait Classify: std::fmt::Display {
    fn kind(&self) -> Kind;
}

impl Classify for sherd_io::SizeError {
    fn kind(&self) -> Kind {
        Kind::Memory
    }
}

impl Classify for sherd_io::WriteError {
    fn kind(&self) -> Kind {
        Kind::Os
    }
}

impl Classify for sherd_segment::SegmentError {
    fn kind(&self) -> Kind {
        use sherd_segment::SegmentError as E;
        match self {
            E::Write(_) => Kind::Os,
            E::Size(_) => Kind::Memory,
            E::Io { source, .. } => io_kind(source),
            E::File { .. } | E::Image { .. } | E::InvalidInput(_) | E::InvalidOptions(_) => {
                Kind::Value
            }
            E::NoSignal(_) => Kind::Other,
        }
    }
}

impl Classify for sherd_sfm::model::ModelError {
    fn kind(&self) -> Kind {
        use sherd_sfm::model::ModelError as E;
        match self {
            E::Write(_) => Kind::Os,
            E::Size(_) => Kind::Memory,
            E::Io { source, .. } => io_kind(source),
            E::Parse { .. } | E::Format { .. } | E::Invalid(_) => Kind::Value,
        }
    }
}

impl Classify for sherd_sift::SiftError {
    fn kind(&self) -> Kind {
        use sherd_sift::SiftError as E;
        match self {
            E::Write(_) => Kind::Os,
            E::Size(_) => Kind::Memory,
            E::Io { source, .. } => io_kind(source),
            _ => Kind::Value,
        }
    }
}

impl Classify for sherd_raster::RasterError {
    fn kind(&self) -> Kind {
        use sherd_raster::RasterError as E;
        match self {
            E::Write(_) => Kind::Os,
            E::Size(_) => Kind::Memory,
            E::Io { source, .. } => io_kind(source),
            E::Geometry(e) => e.kind(),
            E::InvalidCamera(_) | E::InvalidMesh(_) | E::File { .. } => Kind::Value,
        }
    }
}

impl Classify for sherd_raster::GeometryError {
    fn kind(&self) -> Kind {
        match self {
            sherd_raster::GeometryError::InvalidCamera(_) => Kind::Value,
        }
    }
}

impl Classify for sherd_targets::TargetsError {
    fn kind(&self) -> Kind {
        use sherd_targets::TargetsError as E;
        match self {
            E::Write(_) => Kind::Os,
            E::Size(_) => Kind::Memory,
            E::Io { source, .. } => io_kind(source),
            E::InvalidMesh(_)
            | E::InvalidCamera(_)
            | E::InvalidLabels(_)
            | E::InvalidOptions(_)
            | E::File { .. } => Kind::Value,
            E::NothingVisible(_) | E::Registration(_) => Kind::Other,
        }
    }
}

/// `result.or_raise()?`: a sherd error becomes its Python exception, message unchanged.
pub trait OrRaise<T> {
    fn or_raise(self) -> PyResult<T>;
}

impl<T, E: Classify> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> PyResult<T> {
        self.map_err(|e| raise(e.kind(), e.to_string()))
    }
}
