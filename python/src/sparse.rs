//! Features, matches and reconstruction from photos: `extract_features`, `match`,
//! `reconstruct` (pycolmap's `extract_features` + `match_exhaustive` + `incremental_mapping`
//! in one call, through sherd's sparse chain as `sherd sparse` runs it).

use std::path::PathBuf;

use pyo3::prelude::*;
use sherd::pipeline::run::{initial_camera_for, sparse_options};
use sherd::pipeline::sparse::{photos_from_folder, run_sparse_with, ImageSource, SparseImage};
use sherd_sfm::model::{write_model, ModelFormat};
use sherd_sift::{Descriptor, Features, GreyImage, SiftExtractionOptions, SiftMatchingOptions};

use crate::arrays::{integers, to_numpy, Shape};
use crate::cancel::{raise_anyhow, run_cancellable};
use crate::common::detached;
use crate::errors::require_exists;
use crate::model::Reconstruction;
use crate::options::run_config;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(extract_features, m)?)?;
    m.add_function(wrap_pyfunction!(match_features, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct, m)?)?;
    Ok(())
}

fn extraction_options(max_image_size: u32, max_num_features: usize) -> SiftExtractionOptions {
    SiftExtractionOptions {
        max_image_size,
        max_num_features,
        ..Default::default()
    }
}

/// An 8-bit grey image from a 2-D array (values 0..=255) or a path.
fn grey_from_array(image: &Bound<'_, PyAny>) -> PyResult<GreyImage> {
    let a = integers(
        image,
        "image",
        Shape::new(&[None, None], "(height, width)"),
        (0, 255),
    )?;
    Ok(GreyImage {
        height: a.shape[0],
        width: a.shape[1],
        data: a.data.into_iter().map(|v| v as u8).collect(),
    })
}

/// Keypoints (N x 4: x, y, scale, orientation in radians, as pycolmap) and descriptors
/// (N x 128 uint8) as numpy arrays.
fn features_to_numpy<'py>(
    py: Python<'py>,
    f: Features,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let n = f.keypoints.len();
    let keypoints: Vec<f32> = f
        .keypoints
        .iter()
        .flat_map(|k| [k.x, k.y, k.scale(), k.orientation()])
        .collect();
    let descriptors: Vec<u8> = f.descriptors.into_iter().flatten().collect();
    Ok((
        to_numpy(py, keypoints, &[n, 4])?,
        to_numpy(py, descriptors, &[n, 128])?,
    ))
}

/// SIFT features of one image, as COLMAP extracts them.
///
/// ``image``: a path (JPEG, PNG, TIFF; decoded at the size SIFT needs) or a 2-D array of grey
/// values 0..255 (any integer or float dtype). Returns ``(keypoints, descriptors)``: keypoints
/// ``(N, 4)`` float32 as ``x, y, scale, orientation`` in the full-size pixel frame, descriptors
/// ``(N, 128)`` uint8.
#[pyfunction]
#[pyo3(signature = (image, *, max_image_size=3200, max_num_features=8192))]
fn extract_features<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    max_image_size: u32,
    max_num_features: usize,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let opts = extraction_options(max_image_size, max_num_features);
    let features = if let Ok(path) = image.extract::<PathBuf>() {
        require_exists(&path, "image file")?;
        detached(py, None, || sherd_sift::extract_file(&path, None, &opts))?
    } else {
        let grey = grey_from_array(image)?;
        detached(py, None, || sherd_sift::extract_grey(&grey, &opts))?
    };
    features_to_numpy(py, features)
}

/// `(N, 128)` descriptors (values 0..255) as SIFT descriptors.
fn descriptors(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Descriptor>> {
    let a = integers(
        obj,
        name,
        Shape::new(&[None, Some(128)], "(n, 128)"),
        (0, 255),
    )?;
    Ok(a.data
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            for (o, v) in d.iter_mut().zip(c) {
                *o = *v as u8;
            }
            d
        })
        .collect())
}

/// Matches two images' descriptors as COLMAP's SIFT matcher does (nearest neighbour with the
/// ratio test, a maximum distance and a cross check). Returns ``(M, 2)`` uint32 indices
/// ``(index in descriptors1, index in descriptors2)``.
#[pyfunction(name = "match")]
#[pyo3(signature = (descriptors1, descriptors2, *, max_ratio=0.8, max_distance=0.7, cross_check=true))]
fn match_features<'py>(
    py: Python<'py>,
    descriptors1: &Bound<'py, PyAny>,
    descriptors2: &Bound<'py, PyAny>,
    max_ratio: f32,
    max_distance: f32,
    cross_check: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let d1 = descriptors(descriptors1, "descriptors1")?;
    let d2 = descriptors(descriptors2, "descriptors2")?;
    let opts = SiftMatchingOptions {
        max_ratio,
        max_distance,
        cross_check,
        ..Default::default()
    };
    let matches = detached(py, None, || sherd_sift::match_descriptors(&d1, &d2, &opts))?;
    let n = matches.len();
    let flat: Vec<u32> = matches.iter().flat_map(|m| [m.idx1, m.idx2]).collect();
    to_numpy(py, flat, &[n, 2])
}

/// Reconstructs the photos of a folder: SIFT, matching, two-view verification and
/// incremental mapping, with the defaults and the options of ``sherd run``'s sparse stage.
///
/// ``options``: a dict of ``sherd.toml`` sections (``{"camera": {...}, "sparse": {...}}``,
/// see ``sherd config defaults``) or the path of a ``sherd.toml``. The photos share one camera:
/// ``[camera]``'s model and parameters when given (known intrinsics), else COLMAP's guess
/// with the EXIF focal length of the first photo as a prior (``exif_focal``). ``output``: also
/// write the model there (COLMAP binary). ``progress``: called as ``progress(stage, step,
/// done, total)`` on this thread. The GIL is released; Ctrl-C stops the call within about one
/// image's extraction with ``KeyboardInterrupt``, and nothing is written then.
#[pyfunction]
#[pyo3(signature = (images_dir, *, options=None, output=None, threads=None, progress=None))]
fn reconstruct(
    py: Python<'_>,
    images_dir: PathBuf,
    options: Option<Bound<'_, PyAny>>,
    output: Option<PathBuf>,
    threads: Option<usize>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Reconstruction> {
    require_exists(&images_dir, "photo folder")?;
    let config = run_config(py, options.as_ref())?;
    let folder = photos_from_folder(&images_dir).map_err(|e| raise_anyhow(&e.into()))?;
    for (path, reason) in &folder.skipped {
        warn(py, &format!("skipping {}: {reason}", path.display()))?;
    }
    let images: Vec<SparseImage> = folder.images;
    let first = match &images[0].source {
        ImageSource::Path(p) => p.clone(),
        ImageSource::Grey(_) => PathBuf::new(),
    };
    let (w, h) = (folder.camera.width, folder.camera.height);
    let (camera, known, _) =
        initial_camera_for(&config.camera, &first, w, h).map_err(|e| raise_anyhow(&e))?;
    let opts = sparse_options(&config, known);
    let out = output.clone();
    let reconstruction = run_cancellable(py, threads, progress.as_ref(), move |control| {
        let r = run_sparse_with(&images, &camera, &opts, control)?;
        // Interrupted after the chain's last check: nothing is written.
        control.check()?;
        if let Some(dir) = &out {
            std::fs::create_dir_all(dir)
                .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
            write_model(&r.reconstruction, dir, ModelFormat::Binary)?;
        }
        Ok(r.reconstruction)
    })?;
    Ok(Reconstruction {
        inner: reconstruction,
        path: output,
    })
}

/// A `UserWarning` with `message`.
fn warn(py: Python<'_>, message: &str) -> PyResult<()> {
    let text = std::ffi::CString::new(message.replace('\0', " ")).unwrap_or_default();
    PyErr::warn(
        py,
        &py.get_type::<pyo3::exceptions::PyUserWarning>(),
        &text,
        1,
    )
}
