//! `sherd targets`: pXRF and Raman targets on a mesh seen by the HSI camera.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use sherd_targets::camera::CameraJson;
use sherd_targets::export::{write_plys, write_pngs};
use sherd_targets::labels::cube_to_viewfinder_turns;
use sherd_targets::registration::{label_silhouette, register, RegistrationOptions};
use sherd_targets::report::{raman_report, write_json, xrf_report, ReportContext, RobotFromModel};
use sherd_targets::{select_targets, HsiCamera, LabelImage, MeshDescriptors, TargetOptions};

#[derive(Args)]
pub struct TargetsArgs {
    /// The artefact mesh (.ply, .obj, .gltf, .glb).
    #[arg(long)]
    pub mesh: PathBuf,
    /// COLMAP model (text or binary) holding the HSI camera; use with --image.
    #[arg(long, requires = "image")]
    pub model: Option<PathBuf>,
    /// Name of the HSI image in the COLMAP model.
    #[arg(long)]
    pub image: Option<String>,
    /// The HSI camera as JSON ({model, width, height, params, cam_from_world}).
    #[arg(long, conflicts_with = "model")]
    pub camera_json: Option<PathBuf>,
    /// Cluster label image (8/16-bit single-channel PNG of cluster ids, 0 = none).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Model units per centimetre (100 for metres, 1 for cm, 0.1 for mm). Required: the
    /// footprints and rim distances are metric.
    #[arg(long, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub units_per_cm: Option<f64>,
    /// The HSI datacube_angle (degrees): the label image is in cube orientation and the camera
    /// in viewfinder orientation; the labels are turned to match.
    #[arg(long, default_value_t = 0, value_parser = super::num::right_angle, allow_hyphen_values = true)]
    pub datacube_angle: i64,
    /// Register the HSI camera from the label silhouette even if a camera is given.
    #[arg(long)]
    pub register: bool,
    /// Registration: the HSI camera's focal length in pixels of the label image, when known
    /// (fixed optics). It pins the distance the silhouette barely constrains.
    #[arg(long, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub hsi_focal_px: Option<f64>,
    /// robot_from_model JSON ({scale, rotation_wxyz, translation}, model units in): adds robot-frame poses.
    #[arg(long)]
    pub robot_from_model: Option<PathBuf>,
    /// Approach standoff from the surface along the normal (cm).
    #[arg(long, default_value_t = 2.0, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub standoff_cm: f64,
    /// Artefact name for the reports and file names (default: the mesh file stem).
    #[arg(long)]
    pub artifact: Option<String>,
    /// Use the reference's pure graded rim penalty for pXRF (default: safe places first).
    #[arg(long)]
    pub graded_rim: bool,
    /// The Python reference's rim and pXRF rules exactly, bugs included (for comparisons).
    #[arg(long)]
    pub reference_rules: bool,
    /// Output folder.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn camera_from_model(dir: &Path, name: &str, units_per_cm: f64) -> anyhow::Result<HsiCamera> {
    let model = sherd_sfm::model::read_model(dir)
        .with_context(|| format!("reading COLMAP model {}", dir.display()))?;
    let image = model
        .images
        .values()
        .find(|i| i.name == name)
        .with_context(|| format!("{}: no image named {name}", dir.display()))?;
    let cam = model
        .cameras
        .get(&image.camera_id)
        .with_context(|| format!("{}: image {name} has no camera", dir.display()))?;
    Ok(HsiCamera::from_colmap(
        &cam.camera,
        &image.cam_from_world,
        units_per_cm,
    )?)
}

pub fn run(args: TargetsArgs) -> anyhow::Result<()> {
    let Some(units_per_cm) = args.units_per_cm else {
        bail!("missing scale: pass --units-per-cm (model units in one centimetre: 100 for a mesh in metres, 1 for cm, 0.1 for mm)");
    };
    let mesh = sherd_raster::io::read_mesh(&args.mesh)
        .with_context(|| format!("reading mesh {}", args.mesh.display()))?;
    let desc = MeshDescriptors::compute(&mesh, units_per_cm)
        .with_context(|| format!("{}", args.mesh.display()))?;
    let labels = match &args.labels {
        Some(p) => Some(LabelImage::read(p)?.rot90(cube_to_viewfinder_turns(args.datacube_angle))),
        None => None,
    };
    let (camera, source, iou) = match (&args.model, &args.camera_json, args.register) {
        (Some(dir), None, false) => {
            let name = args.image.as_deref().unwrap_or_default();
            (camera_from_model(dir, name, units_per_cm)?, "model", None)
        }
        (None, Some(p), false) => {
            let (cam, pose) = CameraJson::read(p)?
                .to_colmap()
                .with_context(|| format!("{}", p.display()))?;
            (
                HsiCamera::from_colmap(&cam, &pose, units_per_cm)
                    .with_context(|| format!("{}", p.display()))?,
                "json",
                None,
            )
        }
        _ => {
            let Some(l) = &labels else {
                bail!("silhouette registration needs --labels (no --model/--image or --camera-json given)");
            };
            let reg_options = RegistrationOptions {
                known_focal_px: args.hsi_focal_px,
                ..RegistrationOptions::default()
            };
            let reg = register(&desc, &label_silhouette(l), &reg_options)?;
            tracing::info!("registered: IoU {:.4}, mirrored {}", reg.iou, reg.mirrored);
            (reg.camera, "registration", Some(reg.iou))
        }
    };
    let mut options = if args.reference_rules {
        TargetOptions::reference()
    } else {
        TargetOptions::default()
    };
    if args.graded_rim {
        options.xrf.rim_policy = sherd_targets::xrf::RimPolicy::Graded;
    }
    let robot_from_model = args
        .robot_from_model
        .as_deref()
        .map(RobotFromModel::read)
        .transpose()?;
    let sel = select_targets(desc, &camera, labels.as_ref(), None, &options)?;
    // Reports, meshes and pictures together or none: staged, moved into place at the end.
    let staged = sherd_io::StagedDir::create(&args.output)?;
    let dir = staged.path().to_path_buf();
    let stem = args
        .artifact
        .clone()
        .or_else(|| {
            args.mesh
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "artifact".into());
    let ctx = ReportContext {
        artifact: stem.clone(),
        mesh: args.mesh.display().to_string(),
        silhouette_iou: iou,
        camera_source: source.into(),
        camera: camera.to_json(units_per_cm),
        units_per_cm,
        standoff_cm: args.standoff_cm,
        robot_from_model,
    };
    let files = (|| -> anyhow::Result<Vec<String>> {
        let xr = xrf_report(&sel, &options, &ctx);
        write_json(&dir.join(format!("{stem}_xrf_report.json")), &xr)?;
        let mut written = vec![format!("{stem}_xrf_report.json")];
        if labels.is_some() {
            let rr = raman_report(&sel, &options, &ctx);
            write_json(&dir.join(format!("{stem}_raman_targets.json")), &rr)?;
            written.push(format!("{stem}_raman_targets.json"));
        }
        write_json(
            &dir.join(format!("{stem}_hsi_camera.json")),
            &camera.to_json(units_per_cm),
        )?;
        for p in write_plys(&sel, &dir, &stem)?
            .into_iter()
            .chain(write_pngs(&sel, &camera, &dir, &stem)?)
        {
            written.push(
                p.file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            );
        }
        Ok(written)
    })();
    let written = files.map_err(|e| anyhow::anyhow!(staged.named(&format!("{e:#}"))))?;
    staged.commit()?;
    let kept = sel.raman.iter().filter(|c| !c.skipped).count();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "xrf_targets": sel.xrf.len(),
                "clusters": sel.raman.len(),
                "clusters_with_targets": kept,
                "visible_faces": sel.num_visible_faces,
                "camera_source": source,
                "silhouette_iou": iou,
                "files": written,
            })
        );
    } else {
        println!(
            "{} pXRF targets, {kept}/{} clusters with Raman targets, {} visible faces; wrote {} files to {}",
            sel.xrf.len(),
            sel.raman.len(),
            sel.num_visible_faces,
            written.len(),
            args.output.display()
        );
    }
    Ok(())
}
