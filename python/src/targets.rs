//! pXRF and Raman targets (sherd-targets): `select_targets`, as `sherd targets`.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyDict;
use sherd_targets::camera::CameraJson;
use sherd_targets::labels::cube_to_viewfinder_turns;
use sherd_targets::registration::{
    label_silhouette, register as register_camera, RegistrationOptions,
};
use sherd_targets::report::{raman_report, xrf_report, ReportContext, RobotFromModel};
use sherd_targets::{
    select_targets as select, HsiCamera, LabelImage, MeshDescriptors, TargetOptions, TargetsError,
};

use crate::arrays::{self, Shape};
use crate::common::{detached, to_py};
use crate::errors::{require_exists, value_error, OrRaise};
use crate::model::{pose_from_py, Camera, Reconstruction};
use crate::raycast::mesh_from_py;

/// Registers the functions of this module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(select_targets, m)?)?;
    Ok(())
}

fn labels_from_py(labels: &Bound<'_, PyAny>) -> PyResult<LabelImage> {
    if let Ok(path) = labels.extract::<PathBuf>() {
        require_exists(&path, "label image")?;
        return LabelImage::read(&path).or_raise();
    }
    let a = arrays::integers(
        labels,
        "labels",
        Shape::new(&[None, None], "(height, width)"),
        (0, u16::MAX as i64),
    )?;
    let (h, w) = (a.shape[0], a.shape[1]);
    let too_big = |n: usize| {
        u32::try_from(n).map_err(|_| value_error(format!("labels: {n} pixels is too large")))
    };
    LabelImage::new(
        too_big(w)?,
        too_big(h)?,
        a.data.into_iter().map(|v| v as u16).collect(),
    )
    .or_raise()
}

fn camera_from_model(
    model: &Bound<'_, PyAny>,
    image: &str,
    units_per_cm: f64,
    py: Python<'_>,
) -> PyResult<HsiCamera> {
    let owned;
    let rec = match model.cast::<Reconstruction>() {
        Ok(r) => &r.get().inner,
        Err(_) => {
            let path: PathBuf = model.extract().map_err(|_| {
                crate::errors::type_error("model must be a Reconstruction or a model folder path")
            })?;
            owned = Reconstruction::load(py, path)?;
            &owned.inner
        }
    };
    let img = rec
        .images
        .values()
        .find(|i| i.name == image)
        .ok_or_else(|| value_error(format!("the model has no image named {image}")))?;
    let cam = rec
        .cameras
        .get(&img.camera_id)
        .ok_or_else(|| value_error(format!("image {image} has no camera in the model")))?;
    HsiCamera::from_colmap(&cam.camera, &img.cam_from_world, units_per_cm).or_raise()
}

fn robot_from_py(obj: &Bound<'_, PyAny>) -> PyResult<RobotFromModel> {
    if let Ok(path) = obj.extract::<PathBuf>() {
        require_exists(&path, "robot_from_model JSON")?;
        return RobotFromModel::read(&path).or_raise();
    }
    let d = obj.cast::<PyDict>().map_err(|_| {
        crate::errors::type_error(
            "robot_from_model must be a path or a dict {scale, rotation_wxyz, translation}",
        )
    })?;
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(k)?
            .ok_or_else(|| value_error(format!("robot_from_model: missing key {k:?}")))
    };
    let t = RobotFromModel {
        scale: get("scale")?.extract()?,
        rotation_wxyz: get("rotation_wxyz")?.extract()?,
        translation: get("translation")?.extract()?,
    };
    let q = t.rotation_wxyz;
    if !(t.scale.is_finite() && t.scale > 0.0) || q.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
        return Err(value_error(
            "robot_from_model: scale must be positive and the rotation non-zero",
        ));
    }
    Ok(t)
}

/// Selects pXRF and Raman targets on a mesh seen by the HSI camera, as ``sherd targets``.
///
/// ``mesh``: a path (PLY, OBJ, glTF/GLB) or ``(vertices, faces)`` arrays. ``units_per_cm``:
/// model units in one centimetre (100 for metres, 1 for cm, 0.1 for mm). The HSI camera comes
/// from exactly one of: ``model`` (a ``Reconstruction`` or a model folder) with ``image`` (the
/// HSI image's name); ``camera_json`` (a path, as ``--camera-json``); ``camera`` (a
/// ``Camera``) with ``cam_from_world`` (3x4 array or ``Image``; translation in model units);
/// or, with ``register=True`` or none of these, silhouette registration on ``labels``
/// (``hsi_focal_px`` pins the focal length). ``labels``: the cluster label image, a PNG path or
/// an integer array ``(height, width)`` of ids (0 = none), in cube orientation turned by
/// ``datacube_angle``. ``robot_from_model``: a JSON path or a dict ``{scale, rotation_wxyz,
/// translation}``. ``reference_rules`` / ``graded_rim`` are the CLI flags.
///
/// Returns a dict with the JSON reports the CLI writes: ``xrf_report``
/// (``<artifact>_xrf_report.json``), ``raman_report`` (``<artifact>_raman_targets.json``,
/// ``None`` without labels) and ``hsi_camera`` (``<artifact>_hsi_camera.json``); the targets
/// are ``xrf_report["targets"]`` and ``raman_report["results"][i]["targets"]``, lists of
/// dicts. ``mesh_name`` is the report's ``mesh`` field (default: the path as given).
#[pyfunction]
#[pyo3(signature = (mesh, *, units_per_cm, model = None, image = None, camera_json = None,
    camera = None, cam_from_world = None, labels = None, datacube_angle = 0, register = false,
    hsi_focal_px = None, robot_from_model = None, standoff_cm = 2.0, artifact = None,
    graded_rim = false, reference_rules = false, mesh_name = None, threads = None))]
#[allow(clippy::too_many_arguments)]
fn select_targets<'py>(
    py: Python<'py>,
    mesh: &Bound<'py, PyAny>,
    units_per_cm: f64,
    model: Option<&Bound<'py, PyAny>>,
    image: Option<String>,
    camera_json: Option<PathBuf>,
    camera: Option<&Camera>,
    cam_from_world: Option<&Bound<'py, PyAny>>,
    labels: Option<&Bound<'py, PyAny>>,
    datacube_angle: i64,
    register: bool,
    hsi_focal_px: Option<f64>,
    robot_from_model: Option<&Bound<'py, PyAny>>,
    standoff_cm: f64,
    artifact: Option<String>,
    graded_rim: bool,
    reference_rules: bool,
    mesh_name: Option<String>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(units_per_cm.is_finite() && units_per_cm > 0.0) {
        return Err(value_error(format!(
            "units_per_cm must be positive (model units in one centimetre), got {units_per_cm}"
        )));
    }
    if !(standoff_cm.is_finite() && standoff_cm >= 0.0) {
        return Err(value_error(format!(
            "standoff_cm must be >= 0, got {standoff_cm}"
        )));
    }
    if datacube_angle.rem_euclid(90) != 0 {
        return Err(value_error(format!(
            "datacube_angle must be a multiple of 90 degrees, got {datacube_angle}"
        )));
    }
    if let Some(f) = hsi_focal_px {
        if !(f.is_finite() && f > 0.0) {
            return Err(value_error(format!(
                "hsi_focal_px must be positive, got {f}"
            )));
        }
    }
    let model = model.filter(|m| !m.is_none());
    let sources = [model.is_some(), camera_json.is_some(), camera.is_some()];
    if sources.iter().filter(|&&s| s).count() > 1 {
        return Err(value_error(
            "give one HSI camera: model + image, camera_json, or camera + cam_from_world",
        ));
    }
    if model.is_some() != image.is_some() {
        return Err(value_error(
            "model and image go together (the HSI image's name in the model)",
        ));
    }
    if camera.is_some() != cam_from_world.is_some() {
        return Err(value_error("camera and cam_from_world go together"));
    }
    let (m, path_name) = mesh_from_py(py, mesh)?;
    let desc = detached(py, threads, || MeshDescriptors::compute(&m, units_per_cm))?;
    drop(m);
    let labels = match labels.filter(|l| !l.is_none()) {
        Some(l) => Some(labels_from_py(l)?.rot90(cube_to_viewfinder_turns(datacube_angle))),
        None => None,
    };
    let (hsi_camera, source, iou) = match (model, &camera_json, camera, register) {
        (Some(model), _, _, false) => {
            let name = image.as_deref().unwrap_or_default();
            (
                camera_from_model(model, name, units_per_cm, py)?,
                "model",
                None,
            )
        }
        (None, Some(p), _, false) => {
            require_exists(p, "camera JSON")?;
            let (cam, pose) = CameraJson::read(p)
                .and_then(|c| c.to_colmap())
                .map_err(|e| match e {
                    TargetsError::InvalidCamera(m) => {
                        TargetsError::InvalidCamera(format!("{}: {m}", p.display()))
                    }
                    other => other,
                })
                .or_raise()?;
            (
                HsiCamera::from_colmap(&cam, &pose, units_per_cm).or_raise()?,
                "json",
                None,
            )
        }
        (None, None, Some(cam), false) => {
            let pose_arg = cam_from_world
                .ok_or_else(|| value_error("camera and cam_from_world go together"))?;
            let pose = pose_from_py(pose_arg, "cam_from_world")?;
            (
                HsiCamera::from_colmap(&cam.inner, &pose, units_per_cm).or_raise()?,
                "json",
                None,
            )
        }
        _ => {
            let Some(l) = &labels else {
                return Err(value_error(
                    "silhouette registration needs labels (no model/image, camera_json or camera given)",
                ));
            };
            let options = RegistrationOptions {
                known_focal_px: hsi_focal_px,
                ..RegistrationOptions::default()
            };
            let reg = detached(py, threads, || {
                register_camera(&desc, &label_silhouette(l), &options)
            })?;
            (reg.camera, "registration", Some(reg.iou))
        }
    };
    let mut options = if reference_rules {
        TargetOptions::reference()
    } else {
        TargetOptions::default()
    };
    if graded_rim {
        options.xrf.rim_policy = sherd_targets::xrf::RimPolicy::Graded;
    }
    let robot = robot_from_model
        .filter(|r| !r.is_none())
        .map(robot_from_py)
        .transpose()?;
    let has_labels = labels.is_some();
    let sel = detached(py, threads, || {
        select(desc, &hsi_camera, labels.as_ref(), None, &options)
    })?;
    let stem = artifact.unwrap_or_else(|| {
        mesh.extract::<PathBuf>()
            .ok()
            .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "artifact".into())
    });
    let ctx = ReportContext {
        artifact: stem,
        mesh: mesh_name.unwrap_or(path_name),
        silhouette_iou: iou,
        camera_source: source.into(),
        camera: hsi_camera.to_json(units_per_cm),
        units_per_cm,
        standoff_cm,
        robot_from_model: robot,
    };
    let out = PyDict::new(py);
    out.set_item("xrf_report", to_py(py, &xrf_report(&sel, &options, &ctx))?)?;
    let raman = if has_labels {
        Some(to_py(py, &raman_report(&sel, &options, &ctx))?)
    } else {
        None
    };
    out.set_item("raman_report", raman)?;
    out.set_item("hsi_camera", to_py(py, &hsi_camera.to_json(units_per_cm))?)?;
    Ok(out)
}
