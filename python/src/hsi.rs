//! Hyperspectral cubes: `read_envi`, `cluster_hsi` and `hdbscan` (sherd-segment).
//!
//! Memory: `read_envi` holds the mapped file and one output array of the cube's size;
//! `cluster_hsi` copies an array cube to float32 (lines x samples x bands) before releasing the
//! GIL, then needs what `sherd hsi cluster` needs (about three times the cube in float32).

use std::path::{Path, PathBuf};

use numpy::Element;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sherd_segment::envi::{ByteOrder, DataType, EnviCube, EnviHeader, OpenOptions};
use sherd_segment::hdbscan::{HdbscanParams, MstAlgorithm, Selection};
use sherd_segment::mask::{load_mask_png, mask_from_array, quarter_turns, Mask};
use sherd_segment::recipe::{cluster_cube, ClusterOptions, ClusterOutcome, CubeData, Recipe};
use sherd_segment::specim::{datacube_angle, find_capture, open_preferred, CubeKind};
use sherd_segment::SegmentError;

use crate::arrays::{self, Shape};
use crate::common::{choice, detached};
use crate::errors::{require_exists, type_error, value_error, OrRaise};

/// Registers the functions of this module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_envi, m)?)?;
    m.add_function(wrap_pyfunction!(cluster_hsi, m)?)?;
    m.add_function(wrap_pyfunction!(hdbscan, m)?)?;
    Ok(())
}

fn byte_order(value: Option<&str>) -> PyResult<Option<ByteOrder>> {
    Ok(match value {
        None => None,
        Some(v) => Some(match choice("byte_order", v, &["little", "big"])? {
            "little" => ByteOrder::Little,
            _ => ByteOrder::Big,
        }),
    })
}

/// The size guard before a whole cube is decoded: `elem_bytes` per value.
fn check_cube_size(header: &EnviHeader, path: &Path, elem_bytes: u64) -> PyResult<()> {
    let count = header
        .value_count()
        .ok_or_else(|| value_error(format!("{}: cube size overflows", path.display())))?;
    sherd_io::check_buffer(
        count as u64,
        elem_bytes,
        &format!("{}: cube", path.display()),
    )
    .or_raise()?;
    Ok(())
}

/// A cube opened as `sherd hsi` opens `--cube`: a Specim IQ capture folder (reflectance
/// preferred) or an ENVI header. Values in (line, sample, band) order, float32.
struct Opened {
    cube: EnviCube,
    bip: Vec<f32>,
    kind: CubeKind,
    angle: i64,
}

/// Runs without the GIL (errors attach briefly to be created).
fn open_cube(path: &Path, order: Option<ByteOrder>) -> PyResult<Opened> {
    require_exists(path, "file or folder")?;
    if path.is_dir() {
        let files = find_capture(path).or_raise()?;
        if let Some(h) = files.reflectance.as_ref().or(files.raw.as_ref()) {
            check_cube_size(&EnviHeader::read(h).or_raise()?, h, 4)?;
        }
        let (cube, bip, kind) = open_preferred(&files).or_raise()?;
        let angle = files.metadata_xml.as_deref().map_or(0, datacube_angle);
        return Ok(Opened {
            cube,
            bip,
            kind,
            angle,
        });
    }
    let opts = OpenOptions {
        byte_order: order,
        data_path: None,
    };
    let cube = EnviCube::open(path, &opts).or_raise()?;
    check_cube_size(&cube.header, path, 4)?;
    let bip = cube.to_bip_f32();
    Ok(Opened {
        cube,
        bip,
        kind: CubeKind::Raw,
        angle: 0,
    })
}

fn kind_name(kind: CubeKind) -> &'static str {
    match kind {
        CubeKind::Reflectance => "reflectance",
        CubeKind::ComputedReflectance => "computed_reflectance",
        CubeKind::Raw => "raw",
    }
}

/// The header as a dict: the interpreted keys, then every key as written (`fields`).
fn header_dict<'py>(
    py: Python<'py>,
    cube: &EnviCube,
    kind: CubeKind,
    angle: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let h = &cube.header;
    let d = PyDict::new(py);
    d.set_item("header_path", cube.header_path.display().to_string())?;
    d.set_item("data_path", cube.data_path.display().to_string())?;
    d.set_item("samples", h.samples)?;
    d.set_item("lines", h.lines)?;
    d.set_item("bands", h.bands)?;
    d.set_item("data_type", h.data_type.code())?;
    d.set_item("interleave", h.interleave.name())?;
    d.set_item(
        "byte_order",
        match cube.byte_order {
            ByteOrder::Little => "little",
            ByteOrder::Big => "big",
        },
    )?;
    d.set_item("byte_order_in_header", h.byte_order.is_some())?;
    d.set_item("header_offset", h.header_offset)?;
    d.set_item("wavelength", h.wavelength.clone())?;
    d.set_item("wavelength_units", h.wavelength_units.clone())?;
    d.set_item("fwhm", h.fwhm.clone())?;
    d.set_item("bbl", h.bbl.clone())?;
    d.set_item("data_ignore_value", h.data_ignore_value)?;
    d.set_item("default_bands", h.default_bands.clone())?;
    d.set_item("description", h.description.clone())?;
    d.set_item("kind", kind_name(kind))?;
    d.set_item("datacube_angle", angle)?;
    d.set_item("warnings", cube.warnings.clone())?;
    let fields = PyDict::new(py);
    for (k, v) in &h.fields {
        fields.set_item(k, v)?;
    }
    d.set_item("fields", fields)?;
    Ok(d)
}

/// The cube decoded line by line into `T` (values as f64, then cast: exact for every ENVI
/// type except 64-bit integers beyond 2^53).
fn decode_as<T: Copy + Send>(cube: &EnviCube, conv: impl Fn(f64) -> T) -> Vec<T> {
    let per_line = cube.samples() * cube.bands();
    let mut out = Vec::with_capacity(per_line * cube.lines());
    for l in 0..cube.lines() {
        if let Some(line) = cube.line(l) {
            out.extend(line.into_iter().map(&conv));
        }
    }
    out
}

fn native_array<'py, T: Element + Copy + Send>(
    py: Python<'py>,
    cube: &EnviCube,
    shape: &[usize],
    conv: impl Fn(f64) -> T + Send,
) -> PyResult<Bound<'py, PyAny>> {
    let data = py.detach(|| decode_as(cube, conv));
    arrays::to_numpy(py, data, shape)
}

/// Reads an ENVI cube (or a Specim IQ capture folder, reflectance preferred) into memory.
///
/// Returns ``(cube, header)``: ``cube`` has shape ``(lines, samples, bands)`` whatever the
/// file's interleave; ``header`` is a dict of the interpreted header keys (``samples``,
/// ``lines``, ``bands``, ``data_type``, ``interleave``, ``byte_order``, ``wavelength``,
/// ``fwhm``, ``bbl``, ``data_ignore_value``, ``default_bands``, ...), the reader's
/// ``warnings`` and every key as written in ``fields``.
///
/// ``dtype``: ``"float32"`` (the default; what ``sherd hsi`` clusters), ``"float64"``, or
/// ``"native"`` (the file's own type: uint8, int16, uint16, int32, uint32, float32, float64,
/// int64, uint64). ``byte_order`` (``"little"`` or ``"big"``) overrides or supplies the
/// header's. A cube over the size guard (8 GiB by default, ``SHERD_MAX_ALLOC_BYTES``) raises
/// ``SherdMemoryError``.
#[pyfunction]
#[pyo3(signature = (path, *, dtype = "float32", byte_order = None))]
fn read_envi<'py>(
    py: Python<'py>,
    path: PathBuf,
    dtype: &str,
    byte_order: Option<&str>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let dtype = choice("dtype", dtype, &["float32", "float64", "native"])?;
    let order = self::byte_order(byte_order)?;
    if dtype == "float32" || path.is_dir() {
        if path.is_dir() && dtype != "float32" {
            return Err(value_error(format!(
                "{}: a Specim capture folder is read as float32 reflectance only",
                path.display()
            )));
        }
        let opened = py.detach(|| open_cube(&path, order));
        let o = opened?;
        let shape = [o.cube.lines(), o.cube.samples(), o.cube.bands()];
        let header = header_dict(py, &o.cube, o.kind, o.angle)?;
        return Ok((arrays::to_numpy(py, o.bip, &shape)?, header));
    }
    require_exists(&path, "file")?;
    let opts = OpenOptions {
        byte_order: order,
        data_path: None,
    };
    let cube = EnviCube::open(&path, &opts).or_raise()?;
    let dt = if dtype == "float64" {
        DataType::F64
    } else {
        cube.header.data_type
    };
    check_cube_size(&cube.header, &path, dt.size() as u64)?;
    let shape = [cube.lines(), cube.samples(), cube.bands()];
    let array = match dt {
        DataType::U8 => native_array(py, &cube, &shape, |v| v as u8)?,
        DataType::I16 => native_array(py, &cube, &shape, |v| v as i16)?,
        DataType::U16 => native_array(py, &cube, &shape, |v| v as u16)?,
        DataType::I32 => native_array(py, &cube, &shape, |v| v as i32)?,
        DataType::U32 => native_array(py, &cube, &shape, |v| v as u32)?,
        DataType::F32 => native_array(py, &cube, &shape, |v| v as f32)?,
        DataType::F64 => native_array(py, &cube, &shape, |v| v)?,
        DataType::I64 => native_array(py, &cube, &shape, |v| v as i64)?,
        DataType::U64 => native_array(py, &cube, &shape, |v| v as u64)?,
    };
    let header = header_dict(py, &cube, CubeKind::Raw, 0)?;
    Ok((array, header))
}

/// The cube argument of `cluster_hsi`: a path (opened as the CLI does) or an array.
struct CubeInput {
    bip: Vec<f32>,
    lines: usize,
    samples: usize,
    bands: usize,
    bbl: Option<Vec<f64>>,
    ignore_value: Option<f64>,
    angle: i64,
}

fn cube_input(
    py: Python<'_>,
    cube: &Bound<'_, PyAny>,
    header: Option<&Bound<'_, PyDict>>,
    bbl: Option<Vec<f64>>,
    ignore_value: Option<f64>,
    order: Option<ByteOrder>,
) -> PyResult<CubeInput> {
    if let Ok(path) = cube.extract::<PathBuf>() {
        let o = py.detach(|| open_cube(&path, order))?;
        return Ok(CubeInput {
            lines: o.cube.lines(),
            samples: o.cube.samples(),
            bands: o.cube.bands(),
            bbl: bbl.or_else(|| o.cube.header.bbl.clone()),
            ignore_value: ignore_value.or(o.cube.header.data_ignore_value),
            angle: o.angle,
            bip: o.bip,
        });
    }
    let a = arrays::floats(
        cube,
        "cube",
        Shape::new(&[None, None, None], "(lines, samples, bands)"),
        |v| v as f32,
    )?;
    let (lines, samples, bands) = (a.shape[0], a.shape[1], a.shape[2]);
    if bands == 0 {
        return Err(value_error(format!(
            "cube has no bands (shape ({lines}, {samples}, 0))"
        )));
    }
    let from_header = |key: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        match header {
            Some(h) => Ok(h.get_item(key)?.filter(|v| !v.is_none())),
            None => Ok(None),
        }
    };
    let bbl = match bbl {
        Some(b) => Some(b),
        None => from_header("bbl")?.map(|v| v.extract()).transpose()?,
    };
    let ignore_value = match ignore_value {
        Some(v) => Some(v),
        None => from_header("data_ignore_value")?
            .map(|v| v.extract())
            .transpose()?,
    };
    let angle = from_header("datacube_angle")?
        .map(|v| v.extract())
        .transpose()?
        .unwrap_or(0);
    Ok(CubeInput {
        bip: a.data,
        lines,
        samples,
        bands,
        bbl,
        ignore_value,
        angle,
    })
}

fn mask_input(
    mask: Option<&Bound<'_, PyAny>>,
    c: &CubeInput,
    angle: Option<i64>,
) -> PyResult<Option<Mask>> {
    let Some(mask) = mask.filter(|m| !m.is_none()) else {
        return Ok(None);
    };
    if let Ok(path) = mask.extract::<PathBuf>() {
        require_exists(&path, "mask file")?;
        let turns = quarter_turns(angle.unwrap_or(c.angle));
        return load_mask_png(&path, turns, c.lines, c.samples)
            .or_raise()
            .map(Some);
    }
    let shape = [Some(c.lines), Some(c.samples)];
    let m = arrays::booleans(
        mask,
        "mask",
        Shape::new(&shape, "(lines, samples) of the cube"),
    )?;
    mask_from_array(&m.data, c.lines, c.samples)
        .or_raise()
        .map(Some)
}

fn mst_algorithm(name: &str, arg: &str) -> PyResult<MstAlgorithm> {
    Ok(match choice(arg, name, &["auto", "prim", "boruvka"])? {
        "auto" => MstAlgorithm::Auto,
        "prim" => MstAlgorithm::Prim,
        _ => MstAlgorithm::Boruvka,
    })
}

fn outcome_info<'py>(py: Python<'py>, out: &ClusterOutcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("n_clusters", out.post.n_clusters)?;
    d.set_item("n_masked", out.n_masked)?;
    d.set_item("n_specular", out.n_specular)?;
    d.set_item("pca_components", out.pca_components)?;
    d.set_item("feature_dim", out.feature_dim)?;
    d.set_item("hdbscan_clusters", out.hdbscan_clusters)?;
    d.set_item("hdbscan_points", out.hdbscan_points)?;
    d.set_item("hdbscan_tree", out.hdbscan_tree.name())?;
    d.set_item(
        "regime",
        out.regime.map(|r| format!("{r:?}").to_lowercase()),
    )?;
    d.set_item("warnings", out.warnings.clone())?;
    let t = &out.timings;
    let timings = PyDict::new(py);
    for (k, v) in [
        ("select", t.select),
        ("features", t.features),
        ("hdbscan", t.hdbscan),
        ("merge", t.merge),
        ("post", t.post),
    ] {
        timings.set_item(k, v)?;
    }
    d.set_item("timings", timings)?;
    d.set_item(
        "mask",
        arrays::to_numpy(py, out.mask.data.clone(), &[out.mask.rows, out.mask.cols])?,
    )?;
    Ok(d)
}

/// Clusters a hyperspectral cube into spectrally distinct regions, as ``sherd hsi cluster``.
///
/// ``cube``: an array ``(lines, samples, bands)`` of any numeric dtype (copied to float32), or
/// the path of an ENVI header or Specim IQ capture folder (opened as the CLI opens
/// ``--cube``; its ``bbl`` and ``data ignore value`` are then used). With an array, give the
/// ``header`` dict of :func:`read_envi` (or ``bbl`` / ``ignore_value``) to get the CLI's
/// labels for the same file. ``mask``: ``None`` (every valid pixel), a boolean array
/// ``(lines, samples)`` in cube orientation, or a PNG path in viewfinder orientation (turned by
/// ``angle`` or the capture's datacube_angle, as ``--mask``). ``auto_mask=True`` fits the
/// spectral background model on the frame border (``--auto-mask``). ``recipe``:
/// ``"default"`` or ``"reference"``; ``pca_variance``, ``smooth`` and ``hdbscan_mst``
/// (``"auto"``, ``"prim"``, ``"boruvka"``) override the recipe as the CLI flags do.
///
/// Returns int32 labels ``(lines, samples)``: ``0..k-1`` for the clusters, ``-1`` for noise,
/// background and pixels outside the mask (the CLI's ``labels.png`` holds ``label + 1``).
/// With ``return_info=True`` returns ``(labels, info)``, ``info`` a dict of counts, timings,
/// warnings and the eroded ``mask`` that was clustered.
#[pyfunction]
#[pyo3(signature = (cube, mask = None, recipe = "default", *, header = None, bbl = None,
    ignore_value = None, byte_order = None, angle = None, auto_mask = false, pca_variance = None,
    smooth = None, hdbscan_mst = None, threads = None, return_info = false))]
#[allow(clippy::too_many_arguments)]
fn cluster_hsi<'py>(
    py: Python<'py>,
    cube: &Bound<'py, PyAny>,
    mask: Option<&Bound<'py, PyAny>>,
    recipe: &str,
    header: Option<&Bound<'py, PyDict>>,
    bbl: Option<Vec<f64>>,
    ignore_value: Option<f64>,
    byte_order: Option<&str>,
    angle: Option<i64>,
    auto_mask: bool,
    pca_variance: Option<f64>,
    smooth: Option<f64>,
    hdbscan_mst: Option<&str>,
    threads: Option<usize>,
    return_info: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let recipe = match choice("recipe", recipe, &["default", "reference"])? {
        "default" => Recipe::Default,
        _ => Recipe::Reference,
    };
    let mut opts = ClusterOptions::for_recipe(recipe);
    if let Some(v) = pca_variance {
        opts.pca_variance = v;
    }
    if let Some(s) = smooth {
        opts.smoothing_sigma = s;
    }
    if let Some(m) = hdbscan_mst {
        opts.hdbscan_mst = mst_algorithm(m, "hdbscan_mst")?;
    }
    opts.validate().or_raise()?;
    if let Some(a) = angle {
        if a.rem_euclid(90) != 0 {
            return Err(value_error(format!(
                "angle must be a multiple of 90 degrees, got {a}"
            )));
        }
    }
    let order = self::byte_order(byte_order)?;
    let c = cube_input(py, cube, header, bbl, ignore_value, order)?;
    if let Some(b) = &c.bbl {
        if b.len() != c.bands {
            return Err(value_error(format!(
                "bbl has {} values, the cube has {} bands",
                b.len(),
                c.bands
            )));
        }
    }
    let given_mask = mask_input(mask, &c, angle)?;
    if auto_mask && given_mask.is_some() {
        return Err(value_error("give either mask or auto_mask=True, not both"));
    }
    let (rows, cols) = (c.lines, c.samples);
    let out = detached(py, threads, || -> Result<ClusterOutcome, SegmentError> {
        let data = CubeData {
            bip: &c.bip,
            lines: c.lines,
            samples: c.samples,
            bands: c.bands,
            bbl: c.bbl.as_deref(),
            ignore_value: c.ignore_value,
        };
        let m = if auto_mask {
            let options = sherd_segment::background::BackgroundOptions::default();
            Some(sherd_segment::background::auto_mask(&data, &options)?.mask)
        } else {
            given_mask
        };
        cluster_cube(&data, m.as_ref(), &opts)
    })?;
    let labels: Vec<i32> = out
        .post
        .labels
        .iter()
        .map(|l| match l {
            Some(k) if *k >= 0 => *k,
            _ => -1,
        })
        .collect();
    let labels = arrays::to_numpy(py, labels, &[rows, cols])?;
    if return_info {
        let info = outcome_info(py, &out)?;
        Ok((labels, info).into_pyobject(py)?.into_any())
    } else {
        Ok(labels)
    }
}

/// HDBSCAN clustering of points, with the semantics of the Python ``hdbscan`` package 0.8.x
/// (Euclidean metric): a drop-in for ``hdbscan.HDBSCAN(...).fit_predict(X)``.
///
/// ``X``: ``(n_samples, n_features)``, any numeric dtype (copied to float64), finite.
/// ``min_cluster_size``, ``min_samples`` (``None``: equal to ``min_cluster_size``),
/// ``cluster_selection_epsilon``, ``cluster_selection_method`` (``"eom"`` or ``"leaf"``) and
/// ``allow_single_cluster`` mean what they mean there. ``algorithm``: ``"best"`` (the
/// default: the exact Prim tree up to 40,000 points, Boruvka above), ``"prims_kdtree"``
/// (labels identical to the package's ``prims_kdtree``, tie order included, O(n^2)) or
/// ``"boruvka_kdtree"`` (fast; ties between equal-weight edges ordered by index, so labels
/// can differ from the package's at exactly tied splits). The spanning tree is always exact
/// (the package's ``approx_min_span_tree=False``); ``approx_min_span_tree``,
/// ``core_dist_n_jobs`` and ``leaf_size`` are accepted for compatibility and have no effect.
/// ``threads``: worker threads (``None``: one per core).
///
/// Returns int64 labels ``(n_samples,)``: ``-1`` noise, else ``0..k-1`` numbered as the
/// package numbers them.
#[pyfunction]
#[pyo3(signature = (X, min_cluster_size = 5, min_samples = None, cluster_selection_epsilon = 0.0,
    allow_single_cluster = false, *, cluster_selection_method = "eom", metric = "euclidean",
    alpha = 1.0, algorithm = "best", approx_min_span_tree = true, core_dist_n_jobs = None,
    leaf_size = None, max_cluster_size = 0, threads = None))]
#[allow(clippy::too_many_arguments, non_snake_case)]
fn hdbscan<'py>(
    py: Python<'py>,
    X: &Bound<'py, PyAny>,
    min_cluster_size: i64,
    min_samples: Option<i64>,
    cluster_selection_epsilon: f64,
    allow_single_cluster: bool,
    cluster_selection_method: &str,
    metric: &str,
    alpha: f64,
    algorithm: &str,
    approx_min_span_tree: bool,
    core_dist_n_jobs: Option<i64>,
    leaf_size: Option<i64>,
    max_cluster_size: i64,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let _ = (approx_min_span_tree, core_dist_n_jobs, leaf_size);
    choice("metric", metric, &["euclidean"])?;
    if alpha != 1.0 {
        return Err(value_error(format!(
            "alpha must be 1.0 (the package's default; other values are not implemented), got {alpha}"
        )));
    }
    if max_cluster_size != 0 {
        return Err(value_error(format!(
            "max_cluster_size must be 0 (no limit; a limit is not implemented), got {max_cluster_size}"
        )));
    }
    if min_cluster_size < 2 {
        return Err(value_error(format!(
            "min_cluster_size must be at least 2, got {min_cluster_size}"
        )));
    }
    let min_samples = match min_samples {
        None => None,
        Some(m) if m >= 1 => Some(m as usize),
        Some(m) => {
            return Err(value_error(format!(
                "min_samples must be at least 1, got {m}"
            )))
        }
    };
    let selection = match choice(
        "cluster_selection_method",
        cluster_selection_method,
        &["eom", "leaf"],
    )? {
        "eom" => Selection::Eom,
        _ => Selection::Leaf,
    };
    let tree = match choice(
        "algorithm",
        algorithm,
        &["best", "prims_kdtree", "boruvka_kdtree"],
    )? {
        "best" => MstAlgorithm::Auto,
        "prims_kdtree" => MstAlgorithm::Prim,
        _ => MstAlgorithm::Boruvka,
    };
    let params = HdbscanParams {
        min_cluster_size: min_cluster_size as usize,
        min_samples,
        selection,
        cluster_selection_epsilon,
        allow_single_cluster,
        algorithm: tree,
    };
    params.validate().or_raise()?;
    if X.is_instance_of::<pyo3::types::PyString>() {
        return Err(type_error(
            "X must be an array (n_samples, n_features), got str",
        ));
    }
    let x = arrays::floats(
        X,
        "X",
        Shape::new(&[None, None], "(n_samples, n_features)"),
        |v| v,
    )?;
    let dim = x.shape[1];
    let labels = detached(py, threads, || {
        sherd_segment::hdbscan::hdbscan(&x.data, dim, &params)
    })?;
    let labels: Vec<i64> = labels.into_iter().map(i64::from).collect();
    let n = labels.len();
    arrays::to_numpy(py, labels, &[n])
}
