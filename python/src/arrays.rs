//! numpy in and out. Inputs are validated (type, dtype, ndim, shape) with messages that name the
//! argument, then copied into owned Rust buffers in C order: any strides (non-contiguous
//! slices, transposes, negative steps) and either byte order are accepted, and the copy is what
//! lets the long calls release the GIL without another thread changing the data under them.
//! Outputs are handed to numpy without a copy (`PyArray::from_vec`).

use numpy::{
    Element, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{type_error, value_error};

/// An array copied out of numpy: values in C order and the shape.
#[derive(Debug, Clone)]
pub struct Owned<T> {
    pub data: Vec<T>,
    pub shape: Vec<usize>,
}

/// The shape an argument must have: one entry per axis (`None`: any length) and how the
/// axes are called in messages, e.g. `"(n_points, n_features)"`.
#[derive(Debug, Clone, Copy)]
pub struct Shape<'a> {
    pub dims: &'a [Option<usize>],
    pub names: &'a str,
}

impl<'a> Shape<'a> {
    pub const fn new(dims: &'a [Option<usize>], names: &'a str) -> Self {
        Self { dims, names }
    }
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a numpy array: an ndarray as it is, anything else through `numpy.asarray`
/// (lists, tuples, objects with `__array__`).
fn ndarray<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let type_name = obj
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into());
    let converted = obj
        .py()
        .import("numpy")?
        .call_method1("asarray", (obj,))
        .map_err(|e| {
            type_error(format!(
                "{name} must be a numpy array or convertible to one, got {type_name} ({e})"
            ))
        })?;
    converted
        .cast_into::<PyUntypedArray>()
        .map_err(|_| type_error(format!("{name}: numpy.asarray did not return an array")))
}

fn check_shape(array: &Bound<'_, PyUntypedArray>, name: &str, shape: Shape<'_>) -> PyResult<()> {
    let got = array.shape();
    let dims = shape.dims;
    if got.len() != dims.len() {
        return Err(value_error(format!(
            "{name} must be {}-D {}, got a {}-D array of shape {}",
            dims.len(),
            shape.names,
            got.len(),
            shape_text(got)
        )));
    }
    for (axis, (&g, want)) in got.iter().zip(dims).enumerate() {
        if let Some(w) = *want {
            if g != w {
                return Err(value_error(format!(
                    "{name} must have shape {}, got {} (axis {axis} is {g}, not {w})",
                    shape.names,
                    shape_text(got)
                )));
            }
        }
    }
    Ok(())
}

fn dtype_name(array: &Bound<'_, PyUntypedArray>) -> String {
    array
        .dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The array with the native byte order (a copy when it was byte-swapped), so that its dtype
/// matches a Rust element type.
fn native_order<'py>(array: &Bound<'py, PyUntypedArray>) -> PyResult<Bound<'py, PyUntypedArray>> {
    let dtype = array.getattr("dtype")?;
    let native = dtype.call_method1("newbyteorder", ("=",))?;
    if dtype.eq(&native)? {
        return Ok(array.clone());
    }
    Ok(array
        .call_method1("astype", (native,))?
        .cast_into::<PyUntypedArray>()?)
}

/// Copies an array of element type `T` (already checked to be its dtype) in C order.
fn copy_as<T, O>(
    array: &Bound<'_, PyUntypedArray>,
    name: &str,
    conv: &impl Fn(T) -> PyResult<O>,
) -> PyResult<Option<Vec<O>>>
where
    T: Element + Copy,
{
    let Ok(typed) = array.cast::<PyArrayDyn<T>>() else {
        return Ok(None);
    };
    let view = typed
        .try_readonly()
        .map_err(|e| value_error(format!("{name}: cannot read the array ({e})")))?;
    let values = view.as_array();
    let mut out = Vec::new();
    out.try_reserve_exact(values.len()).map_err(|_| {
        crate::errors::raise(
            crate::errors::Kind::Memory,
            format!("{name}: cannot copy {} values", values.len()),
        )
    })?;
    for &v in values.iter() {
        out.push(conv(v)?);
    }
    Ok(Some(out))
}

/// What an element type may become.
trait Num: Element + Copy {
    fn f64(self) -> f64;
    /// The value as an integer, `None` for floats.
    fn int(self) -> Option<i128>;
}

macro_rules! num_int {
    ($($t:ty),*) => {$(
        impl Num for $t {
            fn f64(self) -> f64 { self as f64 }
            fn int(self) -> Option<i128> { Some(self as i128) }
        }
    )*};
}
num_int!(i8, i16, i32, i64, u8, u16, u32, u64);

impl Num for f32 {
    fn f64(self) -> f64 {
        self as f64
    }
    fn int(self) -> Option<i128> {
        None
    }
}

impl Num for f64 {
    fn f64(self) -> f64 {
        self
    }
    fn int(self) -> Option<i128> {
        None
    }
}

/// Tries each numeric element type in turn; `$f` maps a `Num` value to the output.
macro_rules! each_numeric {
    ($array:expr, $name:expr, $f:expr) => {{
        let a = $array;
        let mut found = None;
        macro_rules! try_type {
            ($t:ty) => {
                if found.is_none() {
                    found = copy_as::<$t, _>(a, $name, &|v: $t| $f(v))?;
                }
            };
        }
        try_type!(f64);
        try_type!(f32);
        try_type!(i64);
        try_type!(i32);
        try_type!(i16);
        try_type!(i8);
        try_type!(u64);
        try_type!(u32);
        try_type!(u16);
        try_type!(u8);
        found
    }};
}

/// A real-valued array of the given shape, converted to `O` (any integer or float dtype).
pub fn floats<O>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shape: Shape<'_>,
    conv: impl Fn(f64) -> O,
) -> PyResult<Owned<O>> {
    let array = native_order(&ndarray(obj, name)?)?;
    check_shape(&array, name, shape)?;
    let data = each_numeric!(&array, name, |v| -> PyResult<O> { Ok(conv(Num::f64(v))) });
    match data {
        Some(data) => Ok(Owned {
            data,
            shape: array.shape().to_vec(),
        }),
        None => Err(type_error(format!(
            "{name} must be a numeric (integer or float) array, got dtype {}",
            dtype_name(&array)
        ))),
    }
}

/// An integer array of the given shape with every value in `min..=max`.
pub fn integers(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shape: Shape<'_>,
    (min, max): (i64, i64),
) -> PyResult<Owned<i64>> {
    let array = native_order(&ndarray(obj, name)?)?;
    check_shape(&array, name, shape)?;
    let to_int = |v: i128| -> PyResult<i64> {
        if v < min as i128 || v > max as i128 {
            return Err(value_error(format!(
                "{name} has the value {v}, outside {min}..={max}"
            )));
        }
        Ok(v as i64)
    };
    let kind = array.dtype().kind();
    let data = if kind == b'i' || kind == b'u' {
        each_numeric!(&array, name, |v| -> PyResult<i64> {
            match Num::int(v) {
                Some(i) => to_int(i),
                None => Err(type_error(format!("{name} must be an integer array"))),
            }
        })
    } else {
        None
    };
    match data {
        Some(data) => Ok(Owned {
            data,
            shape: array.shape().to_vec(),
        }),
        None => Err(type_error(format!(
            "{name} must be an integer array, got dtype {}",
            dtype_name(&array)
        ))),
    }
}

/// A boolean array (or integers: non-zero is true) of the given shape.
pub fn booleans(obj: &Bound<'_, PyAny>, name: &str, shape: Shape<'_>) -> PyResult<Owned<bool>> {
    let array = native_order(&ndarray(obj, name)?)?;
    check_shape(&array, name, shape)?;
    let data = match copy_as::<bool, bool>(&array, name, &|v| Ok(v))? {
        Some(d) => Some(d),
        None if matches!(array.dtype().kind(), b'i' | b'u') => {
            each_numeric!(&array, name, |v| -> PyResult<bool> {
                Ok(Num::int(v).is_some_and(|i| i != 0))
            })
        }
        None => None,
    };
    match data {
        Some(data) => Ok(Owned {
            data,
            shape: array.shape().to_vec(),
        }),
        None => Err(type_error(format!(
            "{name} must be a boolean or integer array, got dtype {}",
            dtype_name(&array)
        ))),
    }
}

/// A new numpy array of `shape` owning `data` (no copy).
pub fn to_numpy<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(value_error(format!(
            "internal: {} values for shape {}",
            data.len(),
            shape_text(shape)
        )));
    }
    Ok(numpy::PyArray1::from_vec(py, data)
        .reshape(shape.to_vec())?
        .into_any())
}
