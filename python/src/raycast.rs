//! Ray casting (sherd-raster's BVH): depth, face ids and normals of a mesh seen by a camera.
//!
//! Memory: the mesh and its BVH, plus the three output images (4 + 4 + 12 bytes per pixel).

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use sherd_raster::raycast::{Hit, PerspectiveView, RayCaster as BvhCaster};
use sherd_raster::{Mesh, RasterError};

use crate::arrays::{self, Shape};
use crate::common::{choice, detached};
use crate::errors::{require_exists, type_error, value_error, OrRaise};
use crate::model::{pose_from_py, Camera};

/// Registers the class and functions of this module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RayCaster>()?;
    m.add_function(wrap_pyfunction!(raycast, m)?)?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    Ok(())
}

/// A mesh from Python: a path (PLY, OBJ, glTF/GLB) or ``(vertices, faces)`` /
/// ``(vertices, faces, vertex_normals)`` arrays. Returns the mesh and a name for messages.
pub fn mesh_from_py(py: Python<'_>, mesh: &Bound<'_, PyAny>) -> PyResult<(Mesh, String)> {
    if let Ok(path) = mesh.extract::<PathBuf>() {
        require_exists(&path, "mesh file")?;
        let m = detached(py, None, || sherd_raster::io::read_mesh(&path))?;
        return Ok((m, path.display().to_string()));
    }
    let Ok(parts) = mesh.cast::<PyTuple>() else {
        return Err(type_error(format!(
            "mesh must be a path or a tuple (vertices, faces[, normals]), got {}",
            mesh.get_type().name()?
        )));
    };
    if !(2..=3).contains(&parts.len()) {
        return Err(value_error(format!(
            "mesh must be (vertices, faces) or (vertices, faces, normals), got a tuple of {}",
            parts.len()
        )));
    }
    let v = arrays::floats(
        &parts.get_item(0)?,
        "vertices",
        Shape::new(&[None, Some(3)], "(n_vertices, 3)"),
        |x| x as f32,
    )?;
    let n_vertices = v.shape[0];
    let max_index = (n_vertices as i64 - 1).max(0);
    let f = arrays::integers(
        &parts.get_item(1)?,
        "faces",
        Shape::new(&[None, Some(3)], "(n_faces, 3)"),
        (0, max_index),
    )?;
    let mut out = Mesh {
        positions: v
            .data
            .chunks_exact(3)
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect(),
        faces: f
            .data
            .chunks_exact(3)
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
            .collect(),
        ..Mesh::default()
    };
    if parts.len() == 3 {
        let shape = [Some(n_vertices), Some(3)];
        let n = arrays::floats(
            &parts.get_item(2)?,
            "normals",
            Shape::new(&shape, "(n_vertices, 3)"),
            |x| x as f32,
        )?;
        out.normals = n
            .data
            .chunks_exact(3)
            .map(|p| Vector3::new(p[0], p[1], p[2]))
            .collect();
    }
    out.validate().or_raise()?;
    Ok((out, "<arrays>".into()))
}

/// A BVH over a triangle mesh, built once and cast into any number of views.
///
/// ``RayCaster(mesh)``: ``mesh`` is a path (PLY, OBJ, glTF/GLB) or ``(vertices, faces)`` /
/// ``(vertices, faces, vertex_normals)`` arrays (float ``(n, 3)``, integer ``(m, 3)``).
#[pyclass(module = "sherd", frozen)]
pub struct RayCaster {
    caster: BvhCaster,
    name: String,
}

#[pymethods]
impl RayCaster {
    #[new]
    fn new(py: Python<'_>, mesh: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (m, name) = mesh_from_py(py, mesh)?;
        let caster = detached(py, None, || BvhCaster::new(&m))?;
        Ok(Self { caster, name })
    }

    /// Number of faces in the BVH.
    #[getter]
    fn num_faces(&self) -> usize {
        self.caster.num_faces()
    }

    /// Casts one ray through the centre of every pixel of ``camera`` posed at
    /// ``cam_from_world`` (a 3x4 ``[R | t]`` or 4x4 array, or an ``Image``).
    ///
    /// Returns ``(depth, face_ids, normals)``: camera-frame depth (z) float32 ``(h, w)``, NaN
    /// where no face is hit; face index int32 ``(h, w)``, -1 where none; unit normals float32
    /// ``(h, w, 3)``, zero where none. ``normal_frame``: ``"world"`` or ``"camera"``;
    /// ``normal_kind``: ``"shading"`` (vertex normals interpolated, where the mesh has them)
    /// or ``"face"``. ``scale`` renders at that fraction of the camera's resolution
    /// (COLMAP's ``Camera::Rescale``, as ``sherd raster --scale``).
    #[pyo3(signature = (camera, cam_from_world, *, scale = 1.0, normal_frame = "world",
        normal_kind = "shading", threads = None))]
    #[allow(clippy::too_many_arguments)]
    fn cast<'py>(
        &self,
        py: Python<'py>,
        camera: &Camera,
        cam_from_world: &Bound<'py, PyAny>,
        scale: f64,
        normal_frame: &str,
        normal_kind: &str,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let pose = pose_from_py(cam_from_world, "cam_from_world")?;
        let camera_frame = choice("normal_frame", normal_frame, &["world", "camera"])? == "camera";
        let face_normals = choice("normal_kind", normal_kind, &["shading", "face"])? == "face";
        if !(scale.is_finite() && scale > 0.0) {
            return Err(value_error(format!("scale must be positive, got {scale}")));
        }
        let cam = if scale == 1.0 {
            camera.inner.clone()
        } else {
            camera.inner.rescaled(scale, scale).or_raise()?
        };
        let caster = &self.caster;
        let buffers = detached(py, threads, || -> Result<_, RasterError> {
            let view = PerspectiveView::new(&cam, pose)?;
            let fb = caster.face_buffer(&view);
            let rotation = pose.rotation;
            let normals: Vec<f32> = fb
                .face
                .iter()
                .zip(&fb.barycentric)
                .flat_map(|(&f, b)| {
                    if f < 0 {
                        return [0.0; 3];
                    }
                    let face = f as u32;
                    let n = if face_normals {
                        caster.face_normal(face)
                    } else {
                        let hit = Hit {
                            face,
                            t: 0.0,
                            u: b[0] as f64,
                            v: b[1] as f64,
                        };
                        caster.shading_normal(&hit)
                    };
                    let n = if camera_frame { rotation * n } else { n };
                    [n.x as f32, n.y as f32, n.z as f32]
                })
                .collect();
            let depth: Vec<f32> = fb
                .face
                .iter()
                .zip(&fb.depth)
                .map(|(&f, &d)| if f < 0 { f32::NAN } else { d })
                .collect();
            Ok((
                fb.width as usize,
                fb.height as usize,
                depth,
                fb.face,
                normals,
            ))
        })?;
        let (w, h, depth, faces, normals) = buffers;
        let out = [
            arrays::to_numpy(py, depth, &[h, w])?,
            arrays::to_numpy(py, faces, &[h, w])?,
            arrays::to_numpy(py, normals, &[h, w, 3])?,
        ];
        PyTuple::new(py, out)
    }

    fn __repr__(&self) -> String {
        format!(
            "RayCaster(mesh={:?}, num_faces={})",
            self.name,
            self.caster.num_faces()
        )
    }
}

/// Ray casts ``mesh`` into one view: ``RayCaster(mesh).cast(camera, cam_from_world, ...)``.
///
/// Returns ``(depth, face_ids, normals)`` (see ``RayCaster.cast``). Build a ``RayCaster``
/// once to cast the same mesh into several views.
#[pyfunction]
#[pyo3(signature = (mesh, camera, cam_from_world, *, scale = 1.0, normal_frame = "world",
    normal_kind = "shading", threads = None))]
#[allow(clippy::too_many_arguments)]
fn raycast<'py>(
    py: Python<'py>,
    mesh: &Bound<'py, PyAny>,
    camera: &Camera,
    cam_from_world: &Bound<'py, PyAny>,
    scale: f64,
    normal_frame: &str,
    normal_kind: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyTuple>> {
    let caster = RayCaster::new(py, mesh)?;
    caster.cast(
        py,
        camera,
        cam_from_world,
        scale,
        normal_frame,
        normal_kind,
        threads,
    )
}

/// Reads a mesh file (PLY, OBJ, glTF/GLB) as arrays.
///
/// Returns a dict: ``vertices`` float32 ``(n, 3)``, ``faces`` int64 ``(m, 3)``, and where the
/// file has them ``normals`` float32 ``(n, 3)``, ``colors`` uint8 RGBA ``(n, 4)``, ``uvs``
/// float32 ``(n, 2)``.
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    require_exists(&path, "mesh file")?;
    let m = detached(py, None, || sherd_raster::io::read_mesh(&path))?;
    let d = PyDict::new(py);
    let n = m.positions.len();
    let v: Vec<f32> = m.positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    d.set_item("vertices", arrays::to_numpy(py, v, &[n, 3])?)?;
    let f: Vec<i64> = m.faces.iter().flatten().map(|&i| i as i64).collect();
    d.set_item("faces", arrays::to_numpy(py, f, &[m.faces.len(), 3])?)?;
    if !m.normals.is_empty() {
        let v: Vec<f32> = m.normals.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        d.set_item("normals", arrays::to_numpy(py, v, &[n, 3])?)?;
    }
    if !m.colors.is_empty() {
        let v: Vec<u8> = m.colors.iter().flatten().copied().collect();
        d.set_item("colors", arrays::to_numpy(py, v, &[n, 4])?)?;
    }
    if !m.uvs.is_empty() {
        let v: Vec<f32> = m.uvs.iter().flat_map(|p| [p.x, p.y]).collect();
        d.set_item("uvs", arrays::to_numpy(py, v, &[n, 2])?)?;
    }
    Ok(d)
}
