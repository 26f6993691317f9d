//! Stages 01 (pseudo-RGB), 08 (clustering), 09 (HSI camera and projection), 10 (targets).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use sherd_segment::envi::{EnviCube, OpenOptions};
use sherd_segment::specim::{datacube_angle, find_capture, open_preferred, CubeKind};
use sherd_sfm::model::{read_model, write_model, CameraRecord, ModelFormat, Reconstruction};

use super::artefact::HsiInput;
use super::hsi_mask::{derived_mask, mesh_silhouette, supplied_mask, HsiMask, MaskSource};
use super::sfm_stages::HSI_IMAGE_NAME;
use super::stage::{hash_file, Plan, Stage, StageOutput, StageReport};
use super::Ctx;

fn skip(ctx: &Ctx, stage: Stage, plan: Plan) -> anyhow::Result<StageReport> {
    ctx.runner.run(stage, &(), BTreeMap::new(), plan, |_| {
        Ok(StageOutput::default())
    })
}

/// An opened cube, its values (BIP f32), what it is, and its datacube_angle.
pub struct Cube {
    /// The cube file read (the reflectance, or the raw cube reflectance was computed from).
    pub cube: EnviCube,
    /// Its values, band-interleaved by pixel.
    pub bip: Vec<f32>,
    /// Reflectance, reflectance computed from the raw cube, or the cube as given.
    pub kind: CubeKind,
    /// The capture's datacube_angle in degrees (0 without metadata).
    pub angle: i64,
}

/// Opens an HSI input: the one resolver of `sherd run`'s stages and `sherd hsi rgb|cluster
/// --cube` (a Specim IQ capture folder, reflectance preferred, or an ENVI header).
pub fn open_cube(hsi: &HsiInput, options: &OpenOptions) -> anyhow::Result<Cube> {
    match hsi {
        HsiInput::Specim(dir) => {
            let files = find_capture(dir)?;
            let (cube, bip, kind) = open_preferred(&files)?;
            let angle = files.metadata_xml.as_deref().map_or(0, datacube_angle);
            Ok(Cube {
                cube,
                bip,
                kind,
                angle,
            })
        }
        HsiInput::Envi(hdr) => {
            let cube = EnviCube::open(hdr, options)?;
            let bip = cube.to_bip_f32();
            Ok(Cube {
                cube,
                bip,
                kind: CubeKind::Raw,
                angle: 0,
            })
        }
    }
}

/// The files of the HSI input, hashed (header and data of the cube actually used).
fn hsi_inputs(hsi: &HsiInput) -> anyhow::Result<BTreeMap<String, String>> {
    let mut inputs = BTreeMap::new();
    let mut add = |p: &Path| -> anyhow::Result<()> {
        inputs.insert(format!("hsi/{}", p.display()), hash_file(p)?);
        Ok(())
    };
    match hsi {
        HsiInput::Specim(dir) => {
            let f = find_capture(dir)?;
            for p in [&f.reflectance, &f.raw, &f.dark, &f.white, &f.metadata_xml]
                .into_iter()
                .flatten()
            {
                add(p)?;
            }
        }
        HsiInput::Envi(hdr) => {
            add(hdr)?;
            let cube = EnviCube::open(hdr, &OpenOptions::default())?;
            add(&cube.data_path)?;
        }
    }
    Ok(inputs)
}

/// The optional artefact mask beside the capture, `mask.png` (white where the artefact is, in
/// the viewfinder's orientation). Without one every pixel is clustered, the background too,
/// and the background cluster gets Raman targets along the mesh's edge.
fn hsi_mask(hsi: &HsiInput) -> Option<std::path::PathBuf> {
    let dir = match hsi {
        HsiInput::Specim(dir) => dir.as_path(),
        HsiInput::Envi(hdr) => hdr.parent()?,
    };
    let p = dir.join("mask.png");
    p.is_file().then_some(p)
}

pub fn pseudo_rgb(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let Some(hsi) = &ctx.artefact.hsi else {
        return skip(
            ctx,
            Stage::PseudoRgb,
            Plan::Skip("no HSI capture in hsi/".into()),
        );
    };
    let inputs = hsi_inputs(hsi)?;
    let hsi_cfg = &ctx.config().hsi;
    let (wavelengths, halfwidth) = (hsi_cfg.rgb_wavelengths_nm, hsi_cfg.rgb_band_halfwidth_nm);
    let options =
        serde_json::json!({"wavelengths_nm": wavelengths, "band_halfwidth_nm": halfwidth});
    ctx.runner
        .run(Stage::PseudoRgb, &options, inputs, Plan::Run, |dir| {
            let c = open_cube(hsi, &OpenOptions::default())?;
            let opts = sherd_segment::rgb::RgbOptions {
                wavelengths_nm: wavelengths,
                band_halfwidth_nm: halfwidth,
                ..Default::default()
            };
            let (rgb, bands) = sherd_segment::rgb::pseudo_rgb(&c.cube, &opts)?;
            let img = image::RgbImage::from_raw(c.cube.samples() as u32, c.cube.lines() as u32, rgb)
                .context("pseudo-RGB buffer size")?;
            let path = dir.join(HSI_IMAGE_NAME);
            sherd_io::write_image(&path, &image::DynamicImage::ImageRgb8(img))?;
            Ok(StageOutput {
                files: vec![HSI_IMAGE_NAME.into()],
                notes: serde_json::json!({"bands": bands, "cube": c.cube.header_path.display().to_string()}),
            })
        })
}

pub fn clustering(ctx: &Ctx) -> anyhow::Result<StageReport> {
    use sherd_segment::output::{write_colour_png, write_label_png, write_summary, Summary};
    use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
    let Some(hsi) = &ctx.artefact.hsi else {
        return skip(
            ctx,
            Stage::Clustering,
            Plan::Skip("no HSI capture in hsi/".into()),
        );
    };
    let mut inputs = hsi_inputs(hsi)?;
    let mask_path = hsi_mask(hsi);
    if let Some(p) = &mask_path {
        inputs.insert("hsi/mask.png".into(), hash_file(p)?);
    }
    let hsi_cfg = ctx.config().hsi.clone();
    // Without a supplied mask, the mesh and the HSI camera give one (see `hsi_mask`).
    let mesh_path = ctx.output(Stage::Mesh, "mesh.ply");
    let camera_dir = ctx
        .output(Stage::HsiCamera, "colmap/cameras.txt")
        .and_then(|p| p.parent().map(Path::to_path_buf));
    let geometry = match (&mask_path, &mesh_path, &camera_dir) {
        (None, Some(m), Some(c)) if matches!(hsi_cfg.mask.as_str(), "auto" | "mesh") => {
            ctx.runner.upstream(Stage::Mesh, &mut inputs)?;
            ctx.runner.upstream(Stage::HsiCamera, &mut inputs)?;
            Some((m.clone(), c.clone()))
        }
        _ => None,
    };
    let recipe = hsi_cfg.recipe.clone();
    let options = serde_json::json!({"recipe": recipe, "mask": hsi_cfg.mask, "mask_erosion_px": hsi_cfg.mask_erosion_px});
    ctx.runner
        .run(Stage::Clustering, &options, inputs, Plan::Run, |dir| {
            let c = open_cube(hsi, &OpenOptions::default())?;
            let opts = ClusterOptions::for_recipe(if recipe == "reference" {
                Recipe::Reference
            } else {
                Recipe::Default
            });
            let data = CubeData {
                bip: &c.bip,
                lines: c.cube.lines(),
                samples: c.cube.samples(),
                bands: c.cube.bands(),
                bbl: c.cube.header.bbl.as_deref(),
                ignore_value: c.cube.header.data_ignore_value,
            };
            let (lines, samples) = (c.cube.lines(), c.cube.samples());
            let derived = match &mask_path {
                Some(p) => HsiMask {
                    mask: Some(supplied_mask(
                        p,
                        sherd_segment::mask::quarter_turns(c.angle),
                        lines,
                        samples,
                    )?),
                    source: MaskSource::Supplied,
                    removed_as_background: 0,
                    warnings: Vec::new(),
                },
                None => {
                    let silhouette = geometry.as_ref().map(|(mesh, camera)| {
                        let mesh = sherd_raster::io::read_mesh(mesh)?;
                        let (cam, pose) = single_camera(camera)?;
                        mesh_silhouette(&mesh, &cam, &pose, lines, samples)
                    });
                    derived_mask(&data, silhouette, &hsi_cfg.mask, hsi_cfg.mask_erosion_px)?
                }
            };
            for w in &derived.warnings {
                tracing::warn!("09_clustering: {w}");
            }
            let mask = derived.mask;
            let mut files = Vec::new();
            if let Some(m) = &mask {
                sherd_segment::mask::write_mask_png(&dir.join("mask.png"), m)?;
                files.push("mask.png".to_string());
            }
            let mut warnings = derived.warnings.clone();
            let mut notes = serde_json::json!({
                "datacube_angle": c.angle,
                "mask": derived.source.label(),
                "mask_pixels": mask.as_ref().map(|m| m.count()),
                "mask_removed_as_background": derived.removed_as_background,
            });
            let out = match cluster_cube(&data, mask.as_ref(), &opts) {
                Ok(out) => out,
                // A cube of noise has no materials: said in the notes (and the report), no
                // label image, and the targets stage keeps to pXRF.
                Err(sherd_segment::SegmentError::NoSignal(why)) => {
                    tracing::warn!("09_clustering: no clusters: {why}");
                    warnings.push(format!("no clusters: {why}"));
                    notes["clusters"] = 0.into();
                    notes["warnings"] = serde_json::json!(warnings);
                    return Ok(StageOutput { files, notes });
                }
                Err(e) => return Err(e.into()),
            };
            for w in &out.warnings {
                tracing::warn!("09_clustering: {w}");
            }
            warnings.extend(out.warnings.iter().cloned());
            write_label_png(&dir.join("labels.png"), &out.post, lines, samples)?;
            write_colour_png(&dir.join("clusters.png"), &out.post, lines, samples)?;
            let summary = Summary::of_outcome(
                &c.cube,
                format!("{:?}", c.kind),
                recipe.clone(),
                &out,
                &c.bip,
            );
            write_summary(&dir.join("summary.json"), &summary)?;
            files.extend([
                "labels.png".into(),
                "clusters.png".into(),
                "summary.json".into(),
            ]);
            notes["clusters"] = out.post.n_clusters.into();
            notes["warnings"] = serde_json::json!(warnings);
            Ok(StageOutput { files, notes })
        })
}

/// The one camera and pose of a COLMAP model folder (the HSI camera of stage 08).
pub(crate) fn single_camera(
    dir: &Path,
) -> anyhow::Result<(sherd_raster::Camera, sherd_raster::Rigid3)> {
    let rec = read_model(dir)?;
    rec.images
        .values()
        .next()
        .and_then(|i| {
            rec.cameras
                .get(&i.camera_id)
                .map(|c| (c.camera.clone(), i.cam_from_world))
        })
        .with_context(|| format!("{}: no camera with an image", dir.display()))
}

/// The HSI image's camera and pose from the sparse model, if SfM registered it.
fn hsi_from_model(model: &Path) -> anyhow::Result<Option<Reconstruction>> {
    let rec = read_model(model)?;
    let Some(image) = rec
        .images
        .values()
        .find(|i| i.name == HSI_IMAGE_NAME && i.registered)
    else {
        return Ok(None);
    };
    let camera = rec
        .cameras
        .get(&image.camera_id)
        .with_context(|| format!("{}: the HSI image has no camera", model.display()))?;
    let mut out = Reconstruction::new();
    let mut image = image.clone();
    // Only the camera and its pose: the COLMAP text files D5.3 §3.5 lists for the HSI camera.
    image.points2d.clear();
    out.cameras.insert(
        camera.id,
        CameraRecord {
            id: camera.id,
            camera: camera.camera.clone(),
        },
    );
    out.images.insert(image.id, image);
    Ok(Some(out))
}

pub fn hsi_camera(ctx: &Ctx) -> anyhow::Result<StageReport> {
    if ctx.artefact.hsi.is_none() {
        return skip(ctx, Stage::HsiCamera, Plan::Skip("no HSI capture".into()));
    }
    let Some(model) = ctx.model_dir() else {
        return skip(ctx, Stage::HsiCamera, Plan::Skip("no sparse model".into()));
    };
    let Some(hsi_rec) = hsi_from_model(&model)? else {
        return skip(
            ctx,
            Stage::HsiCamera,
            Plan::Skip(
                "SfM did not register the HSI image; 10_targets registers it from the cluster silhouette"
                    .into(),
            ),
        );
    };
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(Stage::Sparse, &mut inputs)?;
    inputs.retain(|k, _| k.starts_with("02_sparse/model/"));
    // With a mesh, a band range of the cube is projected onto it (D5.3 §3.5).
    let mesh_path = ctx.output(Stage::Mesh, "mesh.ply");
    let hsi = ctx.artefact.hsi.clone();
    if mesh_path.is_some() {
        ctx.runner.upstream(Stage::Mesh, &mut inputs)?;
        if let Some(h) = &hsi {
            inputs.extend(hsi_inputs(h)?);
        }
    }
    let range = ctx.config().hsi.projection_range_nm;
    // Guided re-registration needs the mesh, the pseudo-RGB image and the photos.
    let hsi_rgb = ctx.output(Stage::PseudoRgb, HSI_IMAGE_NAME);
    let guided = match (&mesh_path, &hsi_rgb) {
        (Some(_), Some(_)) if ctx.config().hsi.guided_registration => {
            ctx.runner.upstream(Stage::PseudoRgb, &mut inputs)?;
            ctx.runner.photo_inputs(&mut inputs);
            Some(super::hsi_register::GuidedOptions::default())
        }
        _ => None,
    };
    let options = serde_json::json!({"projection_range_nm": range, "guided": guided.as_ref().map(|o| format!("{o:?}"))});
    let mut hsi_rec = hsi_rec;
    ctx.runner.run(Stage::HsiCamera, &options, inputs, Plan::Run, |dir| {
        let mut guided_notes = serde_json::Value::Null;
        if let (Some(opts), Some(mesh_path), Some(rgb)) = (&guided, &mesh_path, &hsi_rgb) {
            let mesh = sherd_raster::io::read_mesh(mesh_path)?;
            let full = read_model(&model)?;
            let refined = super::hsi_register::refine_in_model(
                &full,
                HSI_IMAGE_NAME,
                rgb,
                &ctx.artefact.photos,
                &mesh,
                opts,
            )?;
            guided_notes = match refined {
                Some((r, photos)) => {
                    for image in hsi_rec.images.values_mut() {
                        image.cam_from_world = r.cam_from_world;
                    }
                    serde_json::json!({
                        "photos": photos,
                        "keypoints": r.keypoints,
                        "on_mesh": r.on_mesh,
                        "triangulated": r.triangulated,
                        "inliers": r.inliers,
                        "rms_px_sfm_pose": r.rms_px_before,
                        "rms_px_refined": r.rms_px_after,
                        "rotation_change_deg": r.rotation_change_deg,
                        "centre_change": r.centre_change,
                        "patches": r.patches.as_ref().map(|p| serde_json::json!({
                            "candidates": p.candidates,
                            "matched": p.matched,
                            "inliers": p.inliers,
                            "rms_px": p.rms_px,
                        })),
                    })
                }
                None => serde_json::json!("too few correspondences: SfM pose kept"),
            };
        }
        let colmap = dir.join("colmap");
        std::fs::create_dir_all(&colmap)
            .with_context(|| format!("cannot create {}", colmap.display()))?;
        write_model(&hsi_rec, &colmap, ModelFormat::Text)?;
        let (image, camera) = hsi_rec
            .images
            .values()
            .next()
            .and_then(|i| hsi_rec.cameras.get(&i.camera_id).map(|c| (i, c)))
            .context("HSI model without its image")?;
        let q = image.cam_from_world.rotation;
        let t = image.cam_from_world.translation;
        let json = serde_json::json!({
            "model": camera.camera.model.name(),
            "width": camera.camera.width,
            "height": camera.camera.height,
            "params": camera.camera.params,
            "cam_from_world": {"rotation_wxyz": [q.w, q.i, q.j, q.k], "translation": [t.x, t.y, t.z]},
            "datacube_angle": 0,
        });
        sherd_io::write_atomic(&dir.join("hsi_camera.json"), &serde_json::to_vec_pretty(&json)?)?;
        let mut files = vec![
            "colmap/cameras.txt".to_string(),
            "colmap/images.txt".into(),
            "colmap/points3D.txt".into(),
            "hsi_camera.json".into(),
        ];
        let source = if guided_notes.is_object() { "sfm + guided registration" } else { "sfm" };
        let mut notes = serde_json::json!({"source": source, "guided_registration": guided_notes});
        if let (Some(mesh_path), Some(h)) = (&mesh_path, &hsi) {
            use super::projection::{bands_in_range, coloured, project_bands};
            let mesh = sherd_raster::io::read_mesh(mesh_path)?;
            let caster = sherd_raster::raycast::RayCaster::new(&mesh)?;
            let c = open_cube(h, &OpenOptions::default())?;
            let bands = bands_in_range(
                c.cube.header.wavelength.as_deref(),
                c.cube.bands(),
                range[0],
                range[1],
            );
            let p = project_bands(
                &mesh,
                &caster,
                &camera.camera,
                &image.cam_from_world,
                &c.bip,
                c.cube.samples(),
                c.cube.lines(),
                c.cube.bands(),
                &bands,
            );
            sherd_raster::io::write_mesh(dir.join("hsi_projection.ply"), &coloured(&mesh, &p.values))?;
            let values = serde_json::json!({
                "bands": p.bands,
                "wavelengths_nm": c.cube.header.wavelength.as_ref().map(|w| p.bands.iter().filter_map(|&b| w.get(b).copied()).collect::<Vec<_>>()),
                "vertices_seen": p.seen,
                "values": p.values.iter().map(|v| if v.is_finite() { Some(*v) } else { None }).collect::<Vec<_>>(),
            });
            sherd_io::write_atomic(&dir.join("hsi_projection.json"), &serde_json::to_vec(&values)?)?;
            files.push("hsi_projection.ply".into());
            files.push("hsi_projection.json".into());
            notes["projected_vertices"] = p.seen.into();
            notes["bands"] = serde_json::json!(p.bands);
        }
        Ok(StageOutput { files, notes })
    })
}

pub fn targets(ctx: &Ctx) -> anyhow::Result<StageReport> {
    use sherd_targets::export::{write_plys, write_pngs};
    use sherd_targets::registration::{label_silhouette, register, RegistrationOptions};
    use sherd_targets::report::{
        raman_report, write_json, xrf_report, ReportContext, RobotFromModel,
    };
    use sherd_targets::{select_targets, HsiCamera, LabelImage, MeshDescriptors, TargetOptions};

    if ctx.artefact.hsi.is_none() {
        return skip(ctx, Stage::Targets, Plan::Skip("no HSI capture".into()));
    }
    let Some(mesh_path) = ctx.output(Stage::Mesh, "mesh.ply") else {
        return skip(ctx, Stage::Targets, Plan::Skip("no mesh".into()));
    };
    let cfg = ctx.config().targets.clone();
    if cfg.units_per_cm <= 0.0 {
        return skip(
            ctx,
            Stage::Targets,
            Plan::Skip("model scale unknown: set targets.units_per_cm in sherd.toml".into()),
        );
    }
    let camera_dir = ctx
        .output(Stage::HsiCamera, "colmap/cameras.txt")
        .and_then(|p| p.parent().map(Path::to_path_buf));
    let labels_path = ctx.output(Stage::Clustering, "labels.png");
    if camera_dir.is_none() && labels_path.is_none() {
        return skip(
            ctx,
            Stage::Targets,
            Plan::Skip("no HSI camera and no cluster labels to register it".into()),
        );
    }
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(Stage::Mesh, &mut inputs)?;
    for stage in [Stage::Clustering, Stage::HsiCamera] {
        if ctx.runner.record(stage).is_some() {
            ctx.runner.upstream(stage, &mut inputs)?;
        }
    }
    if let Some(p) = &ctx.artefact.robot_path {
        inputs.insert("robot.json".into(), hash_file(p)?);
    }
    let name = ctx.artefact.name.clone();
    let robot_path = ctx.artefact.robot_path.clone();
    ctx.runner
        .run(Stage::Targets, &cfg, inputs, Plan::Run, |dir| {
            let mesh = sherd_raster::io::read_mesh(&mesh_path)
                .with_context(|| format!("reading {}", mesh_path.display()))?;
            let desc = MeshDescriptors::compute(&mesh, cfg.units_per_cm)?;
            // Labels and the SfM camera are both in cube orientation (the pseudo-RGB image is).
            let labels = labels_path.as_deref().map(LabelImage::read).transpose()?;
            let (camera, source, iou) = match (&camera_dir, &labels) {
                (Some(d), _) => {
                    let (cam, pose) = single_camera(d)?;
                    (
                        HsiCamera::from_colmap(&cam, &pose, cfg.units_per_cm)?,
                        "model",
                        None,
                    )
                }
                (None, Some(l)) => {
                    let options = RegistrationOptions {
                        known_focal_px: (cfg.hsi_focal_px > 0.0).then_some(cfg.hsi_focal_px),
                        ..RegistrationOptions::default()
                    };
                    let reg = register(&desc, &label_silhouette(l), &options)?;
                    (reg.camera, "registration", Some(reg.iou))
                }
                (None, None) => anyhow::bail!("no HSI camera"),
            };
            let mut options = TargetOptions::default();
            let (margin, margin_source) = if cfg.raman_margin_px >= 0.0 {
                (cfg.raman_margin_px, "targets.raman_margin_px".to_string())
            } else {
                raman_margin(source, ctx.runner.record(Stage::HsiCamera).map(|r| r.notes))
            };
            options.raman.margin_px = margin;
            let robot_from_model = robot_path
                .as_deref()
                .map(RobotFromModel::read)
                .transpose()?;
            let sel = select_targets(desc, &camera, labels.as_ref(), None, &options)?;
            let rctx = ReportContext {
                artifact: name.clone(),
                mesh: mesh_path.display().to_string(),
                silhouette_iou: iou,
                camera_source: source.into(),
                camera: camera.to_json(cfg.units_per_cm),
                units_per_cm: cfg.units_per_cm,
                standoff_cm: cfg.standoff_cm,
                robot_from_model,
            };
            let mut files = vec![format!("{name}_xrf_report.json")];
            write_json(&dir.join(&files[0]), &xrf_report(&sel, &options, &rctx))?;
            if labels.is_some() {
                let f = format!("{name}_raman_targets.json");
                write_json(&dir.join(&f), &raman_report(&sel, &options, &rctx))?;
                files.push(f);
            }
            let f = format!("{name}_hsi_camera.json");
            write_json(&dir.join(&f), &camera.to_json(cfg.units_per_cm))?;
            files.push(f);
            for p in write_plys(&sel, dir, &name)?
                .into_iter()
                .chain(write_pngs(&sel, &camera, dir, &name)?)
            {
                if let Some(n) = p.file_name() {
                    files.push(n.to_string_lossy().into_owned());
                }
            }
            let kept = sel.raman.iter().filter(|c| !c.skipped).count();
            Ok(StageOutput {
                files,
                notes: serde_json::json!({
                    "xrf_targets": sel.xrf.len(),
                    "clusters": sel.raman.len(),
                    "clusters_with_targets": kept,
                    "visible_faces": sel.num_visible_faces,
                    "camera_source": source,
                    "silhouette_iou": iou,
                    "raman_margin_px": margin,
                    "raman_margin_source": margin_source,
                }),
            })
        })
}

/// The margin (HSI pixels) Raman targets and pXRF claims keep inside their cluster: it covers
/// the HSI registration's uncertainty, estimated from its residuals. A guided registration
/// (keypoints through the mesh, sub-pixel) gives three times its inlier RMS, at least the
/// default; an SfM pose without it 3 px; a silhouette registration (IoU-driven, a few pixels
/// off at best) 5 px.
fn raman_margin(camera_source: &str, hsi_notes: Option<serde_json::Value>) -> (f64, String) {
    use sherd_targets::raman::DEFAULT_MARGIN_PX;
    if camera_source != "model" {
        return (5.0, "silhouette registration".into());
    }
    let rms = hsi_notes.as_ref().and_then(|n| {
        n["guided_registration"]["rms_px_refined"]
            .as_f64()
            .filter(|v| v.is_finite() && *v >= 0.0)
    });
    match rms {
        Some(rms) => (
            (3.0 * rms).max(DEFAULT_MARGIN_PX),
            format!(
                "3 x the guided registration's RMS of {rms:.3} px, at least {DEFAULT_MARGIN_PX}"
            ),
        ),
        None => (3.0, "SfM pose without guided registration".into()),
    }
}
