//! COLMAP models (sherd-sfm): `Reconstruction`, `Camera`, `Image`, `Point3D`, `read_model`.
//!
//! Names follow pycolmap where they overlap (`cameras`, `images`, `points3D`, `num_images`,
//! `num_reg_images()`, `projection_center()`, `write_text`, `write_binary`). The objects
//! returned by `cameras`, `images` and `points3D` are copies: a `Reconstruction` is read-only
//! from Python in this version.

// pycolmap's method names (`points3D`, `num_points3D`, `point3D_ids`) are kept as they are.
#![allow(non_snake_case)]

use std::path::PathBuf;

use nalgebra::{Matrix3, Matrix3x4};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sherd_raster::{Camera as RasterCamera, CameraModelId, Rigid3};
use sherd_sfm::model::{
    compare, read_any, write_model, CompareOptions, ImageId, ModelFormat, Point3d,
    Reconstruction as SfmReconstruction,
};

use crate::arrays::{self, Shape};
use crate::common::{detached, json_to_py};
use crate::errors::{require_exists, type_error, value_error, OrRaise};

/// Registers the classes and functions of this module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Camera>()?;
    m.add_class::<Image>()?;
    m.add_class::<Point3D>()?;
    m.add_class::<Reconstruction>()?;
    m.add_function(wrap_pyfunction!(read_model, m)?)?;
    Ok(())
}

/// A camera: COLMAP model name, image size and parameters in COLMAP order.
///
/// ``Camera(model, width, height, params, camera_id=None)`` builds one (the model must be one
/// sherd can project: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, ...).
#[pyclass(module = "sherd", frozen)]
#[derive(Clone)]
pub struct Camera {
    /// The id in its reconstruction, if it came from one.
    pub id: Option<u32>,
    pub inner: RasterCamera,
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (model, width, height, params, camera_id = None))]
    fn new(
        model: &str,
        width: u32,
        height: u32,
        params: &Bound<'_, PyAny>,
        camera_id: Option<u32>,
    ) -> PyResult<Self> {
        let id = CameraModelId::from_name(model)
            .ok_or_else(|| value_error(format!("unknown camera model {model:?}")))?;
        let p = arrays::floats(params, "params", Shape::new(&[None], "(n_params,)"), |v| v)?;
        let inner = RasterCamera::new(id, width, height, p.data).or_raise()?;
        Ok(Self {
            id: camera_id,
            inner,
        })
    }

    /// The id of the camera in its reconstruction (``None`` for a camera built in Python).
    #[getter]
    fn camera_id(&self) -> Option<u32> {
        self.id
    }

    /// The COLMAP model name, e.g. ``"SIMPLE_RADIAL"``.
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model.name()
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    /// The parameters in COLMAP order (float64 array, a copy).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = self.inner.params.clone();
        let n = p.len();
        arrays::to_numpy(py, p, &[n])
    }

    /// What the parameters are, e.g. ``"f, cx, cy, k"``.
    #[getter]
    fn params_info(&self) -> &'static str {
        self.inner.model.params_info()
    }

    /// The 3x3 calibration matrix K (focal lengths and principal point; distortion left out).
    fn calibration_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.inner.validate().or_raise()?;
        let k = self.inner.calibration_matrix();
        arrays::to_numpy(py, row_major3(&k), &[3, 3])
    }

    fn __repr__(&self) -> String {
        format!(
            "Camera(camera_id={}, model={}, width={}, height={}, params={:?})",
            self.id.map_or("None".into(), |i| i.to_string()),
            self.inner.model.name(),
            self.inner.width,
            self.inner.height,
            self.inner.params
        )
    }
}

fn row_major3(m: &Matrix3<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
        .collect()
}

fn row_major34(m: &Matrix3x4<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|i| (0..4).map(move |j| m[(i, j)]))
        .collect()
}

/// A registered or unregistered image: its name, camera and pose, and its 2D points.
#[pyclass(module = "sherd", frozen)]
#[derive(Clone)]
pub struct Image {
    pub inner: sherd_sfm::model::Image,
}

#[pymethods]
impl Image {
    /// The image id in its reconstruction.
    #[getter]
    fn image_id(&self) -> u32 {
        self.inner.id.0
    }

    /// The file name relative to the image folder.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// The id of the image's camera.
    #[getter]
    fn camera_id(&self) -> u32 {
        self.inner.camera_id.0
    }

    /// Whether the image has a pose in the reconstruction.
    #[getter]
    fn registered(&self) -> bool {
        self.inner.registered
    }

    /// The pose ``[R | t]`` (3x4 float64): ``x_cam = R x_world + t``.
    #[getter]
    fn cam_from_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        arrays::to_numpy(
            py,
            row_major34(&self.inner.cam_from_world.to_matrix3x4()),
            &[3, 4],
        )
    }

    /// The rotation of ``cam_from_world`` as a unit quaternion (w, x, y, z), COLMAP's order.
    #[getter]
    fn rotation_wxyz(&self) -> [f64; 4] {
        sherd_raster::pose::quaternion_to_wxyz(&self.inner.cam_from_world.rotation)
    }

    /// The translation of ``cam_from_world``.
    #[getter]
    fn translation(&self) -> [f64; 3] {
        let t = self.inner.cam_from_world.translation;
        [t.x, t.y, t.z]
    }

    /// The camera centre in the world frame (``-R^T t``).
    fn projection_center(&self) -> [f64; 3] {
        let c = self.inner.centre();
        [c.x, c.y, c.z]
    }

    /// Pixel positions of the 2D points ``(n, 2)`` (COLMAP: the top-left pixel's centre is
    /// (0.5, 0.5)).
    #[getter]
    fn points2D_xy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = &self.inner.points2d;
        let xy: Vec<f64> = p.iter().flat_map(|q| [q.xy.x, q.xy.y]).collect();
        arrays::to_numpy(py, xy, &[p.len(), 2])
    }

    /// The 3D point each 2D point observes, ``-1`` for none (int64, ``(n,)``).
    #[getter]
    fn point3D_ids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let ids: Vec<i64> = self
            .inner
            .points2d
            .iter()
            .map(|q| q.point3d_id.map_or(-1, |i| i.0 as i64))
            .collect();
        let n = ids.len();
        arrays::to_numpy(py, ids, &[n])
    }

    /// Number of 2D points.
    #[getter]
    fn num_points2D(&self) -> usize {
        self.inner.points2d.len()
    }

    /// Number of 2D points that observe a 3D point.
    #[getter]
    fn num_points3D(&self) -> usize {
        self.inner.num_points3d()
    }

    fn __repr__(&self) -> String {
        format!(
            "Image(image_id={}, camera_id={}, name={:?}, registered={}, num_points2D={}, num_points3D={})",
            self.inner.id.0,
            self.inner.camera_id.0,
            self.inner.name,
            self.inner.registered,
            self.inner.points2d.len(),
            self.inner.num_points3d()
        )
    }
}

/// A triangulated 3D point: position, colour, mean reprojection error and track.
#[pyclass(module = "sherd", frozen)]
pub struct Point3D {
    id: u64,
    inner: Point3d,
}

#[pymethods]
impl Point3D {
    /// The point id.
    #[getter]
    fn point3D_id(&self) -> u64 {
        self.id
    }

    /// Position in the world frame.
    #[getter]
    fn xyz(&self) -> [f64; 3] {
        let p = self.inner.xyz;
        [p.x, p.y, p.z]
    }

    /// RGB colour.
    #[getter]
    fn color(&self) -> [u8; 3] {
        self.inner.color
    }

    /// Mean reprojection error in pixels, as stored.
    #[getter]
    fn error(&self) -> f64 {
        self.inner.error
    }

    /// The track ``(m, 2)`` int64: rows of (image_id, point2D_idx).
    #[getter]
    fn track<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = &self.inner.track;
        let v: Vec<i64> = t
            .iter()
            .flat_map(|e| [e.image_id.0 as i64, e.point2d_idx as i64])
            .collect();
        arrays::to_numpy(py, v, &[t.len(), 2])
    }

    fn __repr__(&self) -> String {
        let p = self.inner.xyz;
        format!(
            "Point3D(point3D_id={}, xyz=[{}, {}, {}], track_length={})",
            self.id,
            p.x,
            p.y,
            p.z,
            self.inner.track.len()
        )
    }
}

/// A COLMAP reconstruction: cameras, images and 3D points.
///
/// ``Reconstruction(path)`` (or ``Reconstruction.read(path)``, ``sherd.read_model(path)``)
/// reads a COLMAP model folder, text or binary (binary wins when both are there), or a
/// ground-truth set as ``sherd model`` does (a Middlebury ``*_par.txt``, a folder of Strecha
/// ``.camera`` files).
#[pyclass(module = "sherd", frozen)]
pub struct Reconstruction {
    pub inner: SfmReconstruction,
    /// Where it was read from (reported by `compare`).
    pub path: Option<PathBuf>,
}

impl Reconstruction {
    /// Reads `path` with the GIL released.
    pub fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        require_exists(&path, "model file or folder")?;
        let inner = detached(py, None, || read_any(&path))?;
        Ok(Self {
            inner,
            path: Some(path),
        })
    }

    fn write_format(&self, py: Python<'_>, path: PathBuf, format: ModelFormat) -> PyResult<()> {
        detached(py, None, || write_model(&self.inner, &path, format))
    }

    fn point_values<T, const K: usize>(&self, f: impl Fn(&Point3d) -> [T; K]) -> Vec<T> {
        self.inner.points3d.values().flat_map(f).collect()
    }
}

#[pymethods]
impl Reconstruction {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Self::load(py, path)
    }

    /// Reads a model (see the class docstring).
    #[staticmethod]
    fn read(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Self::load(py, path)
    }

    /// Writes the model to the folder ``path`` (created if missing) as COLMAP binary
    /// (``binary=True``) or text files, through sherd's atomic writer: the files of the model
    /// are all written or none is replaced.
    #[pyo3(signature = (path, binary = true))]
    fn write(&self, py: Python<'_>, path: PathBuf, binary: bool) -> PyResult<()> {
        let format = if binary {
            ModelFormat::Binary
        } else {
            ModelFormat::Text
        };
        self.write_format(py, path, format)
    }

    /// Writes ``cameras.txt``, ``images.txt``, ``points3D.txt`` to the folder ``path``.
    fn write_text(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        self.write_format(py, path, ModelFormat::Text)
    }

    /// Writes ``cameras.bin``, ``images.bin``, ``points3D.bin`` to the folder ``path``.
    fn write_binary(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        self.write_format(py, path, ModelFormat::Binary)
    }

    /// ``{camera_id: Camera}`` (copies).
    #[getter]
    fn cameras<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (id, c) in &self.inner.cameras {
            let cam = Camera {
                id: Some(id.0),
                inner: c.camera.clone(),
            };
            d.set_item(id.0, cam)?;
        }
        Ok(d)
    }

    /// ``{image_id: Image}`` (copies), registered or not.
    #[getter]
    fn images<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (id, i) in &self.inner.images {
            d.set_item(id.0, Image { inner: i.clone() })?;
        }
        Ok(d)
    }

    /// ``{point3D_id: Point3D}`` (copies). For large models the array accessors
    /// (``point3D_ids``, ``xyz``, ``color``, ``error``, ``tracks``) are faster.
    #[getter]
    fn points3D<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (id, p) in &self.inner.points3d {
            d.set_item(
                id.0,
                Point3D {
                    id: id.0,
                    inner: p.clone(),
                },
            )?;
        }
        Ok(d)
    }

    /// The 3D point ids in ascending order (uint64, ``(n,)``): the row order of ``xyz``,
    /// ``color``, ``error`` and ``tracks``.
    #[getter]
    fn point3D_ids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let ids: Vec<u64> = self.inner.points3d.keys().map(|k| k.0).collect();
        let n = ids.len();
        arrays::to_numpy(py, ids, &[n])
    }

    /// Point positions ``(n, 3)`` float64.
    #[getter]
    fn xyz<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.point_values(|p| [p.xyz.x, p.xyz.y, p.xyz.z]);
        arrays::to_numpy(py, v, &[self.inner.points3d.len(), 3])
    }

    /// Point colours ``(n, 3)`` uint8.
    #[getter]
    fn color<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.point_values(|p| p.color);
        arrays::to_numpy(py, v, &[self.inner.points3d.len(), 3])
    }

    /// Stored mean reprojection errors ``(n,)`` float64, in pixels.
    #[getter]
    fn error<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.point_values(|p| [p.error]);
        arrays::to_numpy(py, v, &[self.inner.points3d.len()])
    }

    /// One ``(m, 2)`` int64 array of (image_id, point2D_idx) per point, in ``point3D_ids``
    /// order.
    #[getter]
    fn tracks<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.inner
            .points3d
            .values()
            .map(|p| {
                let v: Vec<i64> = p
                    .track
                    .iter()
                    .flat_map(|e| [e.image_id.0 as i64, e.point2d_idx as i64])
                    .collect();
                arrays::to_numpy(py, v, &[p.track.len(), 2])
            })
            .collect()
    }

    /// Number of cameras.
    #[getter]
    fn num_cameras(&self) -> usize {
        self.inner.cameras.len()
    }

    /// Number of images, registered or not.
    #[getter]
    fn num_images(&self) -> usize {
        self.inner.images.len()
    }

    /// Number of registered images.
    fn num_reg_images(&self) -> usize {
        self.inner.num_registered_images()
    }

    /// Number of 3D points.
    #[getter]
    fn num_points3D(&self) -> usize {
        self.inner.points3d.len()
    }

    /// The image called ``name``, or ``None``.
    fn find_image_with_name(&self, name: &str) -> Option<Image> {
        self.inner
            .image_by_name(name)
            .map(|i| Image { inner: i.clone() })
    }

    /// The camera of ``image`` (an ``Image`` or an image id).
    fn camera_of(&self, image: &Bound<'_, PyAny>) -> PyResult<Camera> {
        let id = match image.cast::<Image>() {
            Ok(i) => i.get().inner.camera_id,
            Err(_) => {
                let image_id: u32 = image
                    .extract()
                    .map_err(|_| type_error("image must be an Image or an image id"))?;
                self.inner
                    .images
                    .get(&ImageId(image_id))
                    .ok_or_else(|| value_error(format!("no image with id {image_id}")))?
                    .camera_id
            }
        };
        let c = self
            .inner
            .cameras
            .get(&id)
            .ok_or_else(|| value_error(format!("no camera with id {id}")))?;
        Ok(Camera {
            id: Some(id.0),
            inner: c.camera.clone(),
        })
    }

    /// Counts and errors as ``sherd model info --json`` prints them (without ``model``).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rec = &self.inner;
        let v = py.detach(|| sherd::report::model_json::info_json(rec));
        json_to_py(py, &v)
    }

    /// Aligns ``other`` onto this model (the reference) by image name with a similarity
    /// (Umeyama on the camera centres; LO-RANSAC with ``robust=True``, inlier threshold
    /// ``inlier_threshold`` of the reference extent) and measures the pose errors.
    ///
    /// Returns the dict ``sherd model compare --json A B`` prints: counts, ``missing`` and
    /// ``extra`` names, ``alignment`` (scale, R, t, residual_rms), ``centre_error`` (and
    /// relative to the extent and radius), ``rotation_error_deg`` (each mean, median, max),
    /// reprojection errors and ``per_image`` errors. ``reference`` and ``other`` are the
    /// paths the models were read from (``None`` when unknown).
    #[pyo3(signature = (other, robust = false, inlier_threshold = 0.01))]
    fn compare<'py>(
        &self,
        py: Python<'py>,
        other: &Reconstruction,
        robust: bool,
        inlier_threshold: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let options = CompareOptions {
            robust,
            inlier_threshold_rel: inlier_threshold,
            ..CompareOptions::default()
        };
        let c = detached(py, None, || compare(&self.inner, &other.inner, &options))?;
        json_to_py(
            py,
            &sherd::report::model_json::comparison_json(
                self.path.as_deref(),
                other.path.as_deref(),
                &c,
            ),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Reconstruction(num_cameras={}, num_images={}, num_reg_images={}, num_points3D={})",
            self.inner.cameras.len(),
            self.inner.images.len(),
            self.inner.num_registered_images(),
            self.inner.points3d.len()
        )
    }
}

/// Reads a COLMAP model (text or binary) or a ground-truth set: ``Reconstruction.read``.
#[pyfunction]
fn read_model(py: Python<'_>, path: PathBuf) -> PyResult<Reconstruction> {
    Reconstruction::load(py, path)
}

/// A `cam_from_world` pose from Python: an `Image` (its pose), or a 3x4 ``[R | t]`` or 4x4
/// matrix whose rotation block is orthonormal with determinant +1 (within 1e-6).
pub fn pose_from_py(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Rigid3> {
    if let Ok(image) = obj.cast::<Image>() {
        return Ok(image.get().inner.cam_from_world);
    }
    let rows = match obj.cast::<numpy::PyUntypedArray>() {
        Ok(a) if numpy::PyUntypedArrayMethods::shape(a).first() == Some(&4) => 4,
        _ => 3,
    };
    let shape = [Some(rows), Some(4)];
    let m = arrays::floats(
        obj,
        name,
        Shape::new(&shape, "(3, 4) [R | t] or (4, 4)"),
        |v| v,
    )?;
    let v = &m.data;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{name}: entry {i} is not finite ({})",
            v[i]
        )));
    }
    let m34 = Matrix3x4::from_fn(|i, j| v[i * 4 + j]);
    let r: Matrix3<f64> = m34.fixed_view::<3, 3>(0, 0).into_owned();
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off > 1e-6 || r.determinant() < 0.0 {
        return Err(value_error(format!(
            "{name}: the rotation block is not a rotation (|R^T R - I| = {off:.2e}, det {:.6})",
            r.determinant()
        )));
    }
    Rigid3::from_matrix3x4(&m34)
        .ok_or_else(|| value_error(format!("{name}: the rotation block is degenerate")))
}
