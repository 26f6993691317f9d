//! Dense reconstruction from Python: `densify`, `mesh`, `texture` (files in, arrays and files
//! out, the options of `sherd.toml`'s `[densify]`, `[mesh]`, `[texture]` sections) and `run`,
//! the whole pipeline on an artefact folder.

use std::path::{Path, PathBuf};

use anyhow::Context;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sherd::pipeline::progress::StageProgress;
use sherd::pipeline::run::mvs_stages::{camera_centres, densify_options, mesh_cloud, texture_with};
use sherd::pipeline::run::{run_artefact_with, Progress as RunProgress};
use sherd_io::Control;
use sherd_raster::io::ply::{write_point_cloud_ply, PlyFormat};
use sherd_raster::Mesh;

use crate::arrays::to_numpy;
use crate::cancel::run_cancellable;
use crate::common::{json_to_py, to_py};
use crate::errors::require_exists;
use crate::options::run_config;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(densify, m)?)?;
    m.add_function(wrap_pyfunction!(mesh, m)?)?;
    m.add_function(wrap_pyfunction!(texture, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    Ok(())
}

/// `(N, 3)` float32 positions, normals and `(N, 3)` uint8 colours of a cloud or mesh.
fn points_dict<'py>(
    py: Python<'py>,
    positions: &[nalgebra::Point3<f32>],
    normals: &[nalgebra::Vector3<f32>],
    colors: &[[u8; 4]],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = positions.len();
    let xyz: Vec<f32> = positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    d.set_item("xyz", to_numpy(py, xyz, &[n, 3])?)?;
    if normals.len() == n {
        let nrm: Vec<f32> = normals.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        d.set_item("normals", to_numpy(py, nrm, &[n, 3])?)?;
    }
    if colors.len() == n {
        let rgb: Vec<u8> = colors.iter().flat_map(|c| [c[0], c[1], c[2]]).collect();
        d.set_item("colors", to_numpy(py, rgb, &[n, 3])?)?;
    }
    Ok(d)
}

fn mesh_dict<'py>(py: Python<'py>, mesh: &Mesh) -> PyResult<Bound<'py, PyDict>> {
    let d = points_dict(py, &mesh.positions, &mesh.normals, &mesh.colors)?;
    let f = mesh.faces.len();
    let faces: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
    d.set_item("faces", to_numpy(py, faces, &[f, 3])?)?;
    Ok(d)
}

fn create_parent(path: &Path) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    Ok(())
}

/// Densifies an undistorted (PINHOLE) COLMAP model: PatchMatch depth maps, geometric
/// consistency and fusion, as ``sherd densify`` and ``sherd run``'s stage 05.
///
/// ``options``: ``sherd.toml`` sections (``{"densify": {...}}``) or a ``sherd.toml`` path.
/// ``masks``: a folder of ``<image name>.png`` masks (non-zero = densify). ``output``: also
/// write the fused cloud there (binary PLY). Returns a dict of ``xyz`` (N, 3) float32,
/// ``normals`` (N, 3) float32 and ``colors`` (N, 3) uint8. Ctrl-C stops it at the next view.
#[pyfunction]
#[pyo3(signature = (model, images_dir, *, output=None, masks=None, options=None, threads=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn densify<'py>(
    py: Python<'py>,
    model: PathBuf,
    images_dir: PathBuf,
    output: Option<PathBuf>,
    masks: Option<PathBuf>,
    options: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    require_exists(&model, "model folder")?;
    require_exists(&images_dir, "image folder")?;
    if let Some(m) = &masks {
        require_exists(m, "mask folder")?;
    }
    let config = run_config(py, options.as_ref())?;
    let out = output.clone();
    let cloud = run_cancellable(py, threads, progress.as_ref(), move |control| {
        let scene = sherd_mvs::read_scene(&model)?;
        let opts = densify_options(&config.densify);
        let source =
            sherd_mvs::FolderImages::for_densify(&scene, &images_dir, masks.as_deref(), &opts);
        let scratch = std::env::temp_dir().join(format!(
            "sherd-python-densify-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let dense = sherd_mvs::densify_from(
            &scene,
            &source,
            &opts,
            &scratch,
            &StageProgress::controlled("densify", control),
        )?;
        control.check()?;
        if let Some(out) = &out {
            create_parent(out)?;
            write_point_cloud_ply(out, &dense.cloud, PlyFormat::BinaryLittleEndian)?;
        }
        Ok(dense.cloud)
    })?;
    points_dict(py, &cloud.positions, &cloud.normals, &cloud.colors)
}

/// Meshes a point cloud (PLY) by screened Poisson reconstruction with trimming, as ``sherd
/// run``'s stage 06 (``options``: the ``[mesh]`` section). Normals are estimated (oriented
/// towards the cameras of ``model``, when given) if the cloud has none. ``output``: also
/// write the mesh (PLY, OBJ or GLB by extension). Returns a dict of ``xyz`` (V, 3),
/// ``normals`` and ``faces`` (F, 3) uint32.
#[pyfunction]
#[pyo3(signature = (cloud, *, output=None, model=None, options=None, threads=None))]
fn mesh<'py>(
    py: Python<'py>,
    cloud: PathBuf,
    output: Option<PathBuf>,
    model: Option<PathBuf>,
    options: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    require_exists(&cloud, "point cloud")?;
    if let Some(m) = &model {
        require_exists(m, "model folder")?;
    }
    let config = run_config(py, options.as_ref())?;
    let mesh = run_cancellable(py, threads, None, move |control| {
        let mut points = sherd_raster::io::ply::read_point_cloud(&cloud)?;
        let centres = match &model {
            Some(dir) => camera_centres(&sherd_mvs::read_scene(dir)?),
            None => Vec::new(),
        };
        let (mesh, _notes) = mesh_cloud(&mut points, &config.mesh, &centres, control)
            .with_context(|| format!("meshing {}", cloud.display()))?;
        if let Some(out) = &output {
            create_parent(out)?;
            sherd_raster::io::write_mesh(out, &mesh)?;
        }
        Ok(mesh)
    })?;
    mesh_dict(py, &mesh)
}

/// Textures a mesh from an undistorted model's images, as ``sherd run``'s stage 07
/// (``options``: the ``[texture]`` section), and writes it to ``output`` (``.glb`` or
/// ``.obj``). Returns the facts of the texturing (charts, unseen faces, atlas size).
#[pyfunction]
#[pyo3(signature = (mesh, model, images_dir, output, *, options=None, threads=None))]
fn texture<'py>(
    py: Python<'py>,
    mesh: PathBuf,
    model: PathBuf,
    images_dir: PathBuf,
    output: PathBuf,
    options: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    require_exists(&mesh, "mesh file")?;
    require_exists(&model, "model folder")?;
    require_exists(&images_dir, "image folder")?;
    let config = run_config(py, options.as_ref())?;
    let notes = run_cancellable(py, threads, None, move |control| {
        let extension = output
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if extension != "glb" && extension != "obj" {
            anyhow::bail!("{}: the output must be .glb or .obj", output.display());
        }
        let input = sherd_raster::io::read_mesh(&mesh)?;
        let scene = sherd_mvs::read_scene(&model)?;
        let (textured, notes) =
            texture_with(&input, &scene, &images_dir, &config.texture, control)?;
        create_parent(&output)?;
        if extension == "glb" {
            sherd_raster::io::write_glb(&output, &textured, &Default::default())?;
        } else {
            sherd_raster::io::write_obj(&output, &textured)?;
        }
        Ok(notes)
    })?;
    to_py(py, &notes)
}

/// Reports `sherd run`'s stages to the call's control.
struct RunEvents(Control);

impl RunProgress for RunEvents {
    fn stage_started(&self, _artefact: &str, stage: &str) {
        self.0.progress("run", stage, 0, 1);
    }
    fn stage_finished(&self, _artefact: &str, report: &sherd::pipeline::run::StageReport) {
        self.0.progress("run", &report.name, 1, 1);
    }
    fn control(&self) -> Option<Control> {
        Some(self.0.clone())
    }
}

/// The whole pipeline on an artefact folder (``images/``, optional ``hsi/``, ``sherd.toml``),
/// as ``sherd run ARTEFACT -o OUT``: resumes what is already done in ``out``. ``options``:
/// ``sherd.toml`` sections or path (default: the artefact's ``sherd.toml``). ``progress`` gets
/// the stages and their steps. Returns the run's summary (stages, seconds, output paths).
#[pyfunction]
#[pyo3(signature = (artefact, out, *, options=None, threads=None, progress=None))]
fn run<'py>(
    py: Python<'py>,
    artefact: PathBuf,
    out: PathBuf,
    options: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    require_exists(&artefact, "artefact folder")?;
    let config = match &options {
        Some(o) if !o.is_none() => Some(run_config(py, Some(o))?),
        _ => None,
    };
    let summary = run_cancellable(py, threads, progress.as_ref(), move |control| {
        run_artefact_with(
            &artefact,
            &out,
            config.as_ref(),
            &RunEvents(control.clone()),
        )
    })?;
    json_to_py(py, &summary.to_json())
}
