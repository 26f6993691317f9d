//! Stages 04 (masks), 05 (densify), 06 (mesh), 07 (texture).

use std::collections::BTreeMap;

use sherd_raster::io::ply::{write_point_cloud_ply, PlyFormat};
use sherd_sfm::model::read_model;

use super::config::{DensifySection, MeshSection, TextureSection};
use super::sfm_stages::{dense_inputs, HSI_IMAGE_NAME};
use super::stage::{Plan, Stage, StageOutput, StageReport};
use super::Ctx;
use crate::pipeline::progress::{StageProgress, StepLog};

fn skip(ctx: &Ctx, stage: Stage, plan: Plan) -> anyhow::Result<StageReport> {
    ctx.runner.run(stage, &(), BTreeMap::new(), plan, |_| {
        Ok(StageOutput::default())
    })
}

pub(crate) fn masks(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let Some((model, _, from)) = dense_inputs(ctx) else {
        return skip(ctx, Stage::Masks, Plan::Skip("no undistorted model".into()));
    };
    if !ctx.config().densify.use_masks {
        return skip(
            ctx,
            Stage::Masks,
            Plan::Skip("densify.use_masks is off".into()),
        );
    }
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(from, &mut inputs)?;
    if from == Stage::Sparse {
        inputs.retain(|k, _| k.starts_with("02_sparse/model/"));
    }
    // The box (bbox.json, or estimated from the points) is the stage's option.
    let bbox = ctx.artefact.bbox;
    // Masks are rendered at the size densification reads its images at: the same pixels,
    // a fraction of the rays at large photos. Those sizes are part of the stage's options.
    let densify = densify_options(&ctx.config().densify);
    let resolution = (
        densify.resolution_level,
        densify.max_resolution,
        densify.min_resolution,
        densify.max_megapixels,
    );
    ctx.runner.run(
        Stage::Masks,
        &(bbox, resolution),
        inputs,
        Plan::Run,
        |dir| {
            let mut rec = read_model(&model)?;
            rec.images.retain(|_, i| i.name != HSI_IMAGE_NAME);
            let options = sherd_mvs::masks::MaskOptions {
                bbox: bbox.map(|b| (b.min, b.max)),
                ..Default::default()
            };
            let input = sherd_mvs::masks::MaskInput::from_reconstruction(&rec)?;
            let coarse = sherd_mvs::masks::coarse_mesh(&input, &options)?;
            let full: Vec<(u32, u32)> = input
                .views
                .iter()
                .map(|v| (v.camera.width, v.camera.height))
                .collect();
            let sizes: std::collections::HashMap<&str, (u32, u32)> = input
                .views
                .iter()
                .map(|v| v.name.as_str())
                .zip(densify.working_sizes(&full))
                .collect();
            let mask_dir = dir.join("masks");
            let log = StepLog::new("masks", "images", input.views.len());
            let mut coverage_sum = 0.0;
            let mut files = vec!["masks.json".to_string()];
            sherd_mvs::masks::render_masks(
                &input,
                &coarse.mesh,
                options.dilate_px,
                |view| sizes.get(view.name.as_str()).copied().unwrap_or((1, 1)),
                |name, mask| {
                    coverage_sum += mask.data.iter().filter(|&&v| v != 0).count() as f64
                        / mask.data.len().max(1) as f64;
                    sherd_mvs::masks::write_mask(&mask_dir, name, &mask)?;
                    files.push(format!("masks/{name}.png"));
                    log.tick(1);
                    Ok(())
                },
            )?;
            let count = input.views.len();
            let notes = serde_json::json!({
                "bbox": {"min": coarse.bbox.0, "max": coarse.bbox.1},
                "bbox_given": bbox.is_some(),
                "points_kept": coarse.points_kept,
                "points_total": coarse.points_total,
                "masks": count,
                "mean_coverage": coverage_sum / count.max(1) as f64,
            });
            // Inside the stage's partial folder, renamed into place with it.
            sherd_io::write_atomic(&dir.join("masks.json"), &serde_json::to_vec_pretty(&notes)?)?;
            Ok(StageOutput { files, notes })
        },
    )
}

/// The photos' views of a model (the HSI image is left out: it is not densified).
fn dense_scene(model: &std::path::Path) -> anyhow::Result<sherd_mvs::Scene> {
    let mut rec = read_model(model)?;
    rec.images.retain(|_, i| i.name != HSI_IMAGE_NAME);
    Ok(sherd_mvs::Scene::from_reconstruction(&rec)?)
}

pub(crate) fn densify(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let Some((model, images, from)) = dense_inputs(ctx) else {
        return skip(
            ctx,
            Stage::Densify,
            Plan::Skip("no undistorted (PINHOLE) model: see 03_undistort".into()),
        );
    };
    let cfg = &ctx.config().densify;
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(from, &mut inputs)?;
    if from == Stage::Sparse {
        // The photos themselves are the images; the sparse stage hashed them.
        inputs.retain(|k, _| k.starts_with("02_sparse/model/"));
    }
    let mask_dir = ctx
        .output(Stage::Masks, "masks.json")
        .filter(|_| cfg.use_masks)
        .map(|_| ctx.runner.folder(Stage::Masks).join("masks"));
    if mask_dir.is_some() {
        ctx.runner.upstream(Stage::Masks, &mut inputs)?;
    }
    ctx.runner
        .run(Stage::Densify, cfg, inputs, Plan::Run, |dir| {
            let scene = dense_scene(&model)?;
            let options = densify_options(cfg);
            let source = sherd_mvs::FolderImages::for_densify(
                &scene,
                &images,
                mask_dir.as_deref(),
                &options,
            );
            // Working images and depth maps spill into the stage's partial folder (removed with
            // the result; a crashed run's leftovers go with the partial folder).
            let dense = sherd_mvs::densify_from(
                &scene,
                &source,
                &options,
                &dir.join("scratch"),
                &StageProgress::controlled("densify", &ctx.control),
            )?;
            if dense.cloud.is_empty() {
                anyhow::bail!("fusion kept no points from {} views", dense.views.len());
            }
            write_point_cloud_ply(
                dir.join("fused.ply"),
                &dense.cloud,
                PlyFormat::BinaryLittleEndian,
            )?;
            Ok(StageOutput {
                files: vec!["fused.ply".into()],
                notes: serde_json::json!({
                    "points": dense.cloud.len(),
                    "views": dense.views.len(),
                    "model": from.folder_name(),
                    "masks": mask_dir.is_some(),
                    "working_size": dense.views.first().map(|v| [v.camera.width, v.camera.height]),
                    "cache_peak_mb": dense.cache_peak_bytes as f64 / 1048576.0,
                }),
            })
        })
}

/// DensifyOptions from the `[densify]` section (what `sherd run` densifies with and what
/// [`RunConfig::validate`](super::RunConfig::validate) checks).
pub fn densify_options(cfg: &DensifySection) -> sherd_mvs::DensifyOptions {
    let mut options = sherd_mvs::DensifyOptions {
        resolution_level: cfg.resolution_level,
        max_resolution: cfg.max_resolution,
        min_resolution: cfg.min_resolution,
        coarse_iterations: cfg.coarse_iterations,
        ..Default::default()
    };
    options.view_selection.num_sources = cfg.num_views;
    options.patch_match.iterations = cfg.iterations;
    options.patch_match.geometric_iterations = cfg.geometric_iterations;
    options.patch_match.seed = cfg.seed;
    options.fusion.min_views = cfg.min_views;
    options.cache_mb = cfg.cache_mb;
    options.max_fusion_neighbors = cfg.max_fusion_neighbors;
    options.max_megapixels = cfg.max_megapixels;
    // Checked by `RunConfig::validate`; an unknown name keeps OpenMVS's grid.
    options.patch_match.window_pattern =
        sherd_mvs::WindowPattern::from_name(&cfg.window).unwrap_or_default();
    options
}

/// MeshOptions from the `[mesh]` section (what `sherd run` meshes with and what
/// [`RunConfig::validate`](super::RunConfig::validate) checks).
pub fn mesh_options(cfg: &MeshSection) -> sherd_mvs::mesh::MeshOptions {
    use sherd_mvs::mesh::{MeshOptions, Trim};
    MeshOptions {
        depth: cfg.depth,
        point_weight: cfg.point_weight,
        trim: if cfg.trim_cells > 0.0 {
            Trim::Distance {
                max_cells: cfg.trim_cells,
            }
        } else {
            Trim::None
        },
        trim_spacings: cfg.trim_spacings,
        keep_largest_components: (cfg.keep_largest_components > 0)
            .then_some(cfg.keep_largest_components),
        min_component_share: cfg.min_component_share,
        ..Default::default()
    }
}

/// RefineOptions from the `[mesh]` section's `refine_*` keys (what `sherd run` refines with).
pub fn refine_options(cfg: &MeshSection) -> sherd_mvs::refine::RefineOptions {
    sherd_mvs::refine::RefineOptions {
        scales: cfg.refine_scales,
        iterations: cfg.refine_iterations,
        smoothness: cfg.refine_smoothness,
        ..Default::default()
    }
}

/// Refines a mesh from the scene's images (and masks, when given) with the `[mesh]` section's
/// refinement options, reporting to and stopping through `control`. Returns the mesh and
/// facts about the refinement (its timings among them).
pub fn refine_with(
    mesh: &sherd_raster::Mesh,
    scene: &sherd_mvs::Scene,
    image_dir: &std::path::Path,
    mask_dir: Option<&std::path::Path>,
    cfg: &MeshSection,
    control: &sherd_io::Control,
) -> anyhow::Result<(sherd_raster::Mesh, serde_json::Value)> {
    let start = std::time::Instant::now();
    let options = refine_options(cfg);
    let source = sherd_mvs::FolderImages::for_refine(scene, image_dir, mask_dir, &options);
    let (refined, report) =
        sherd_mvs::refine::refine_mesh_controlled(mesh, scene, &source, &options, control)?;
    let score = |i: Option<&sherd_mvs::refine::IterationReport>| i.map(|i| i.mean_score);
    let notes = serde_json::json!({
        "seconds": start.elapsed().as_secs_f64(),
        "iterations": report.iterations.len(),
        "mean_ncc_first": score(report.iterations.first()),
        "mean_ncc_last": score(report.iterations.last()),
        "image_megabytes": report.image_bytes as f64 / 1e6,
        "note": report.note,
    });
    Ok((refined, notes))
}

/// TextureOptions from the `[texture]` section (what `sherd run` textures with and what
/// [`RunConfig::validate`](super::RunConfig::validate) checks).
pub fn texture_options(cfg: &TextureSection) -> sherd_mvs::texture::TextureOptions {
    sherd_mvs::texture::TextureOptions {
        resolution_level: cfg.resolution_level,
        max_texture_size: cfg.max_texture_size,
        ..Default::default()
    }
}

/// Meshes a fused cloud with the `[mesh]` section's options; normals are estimated (oriented
/// towards `camera_centres`) when the cloud has none. Returns the mesh and facts about it;
/// reports to and stops through `control` (`Cancelled`).
pub fn mesh_cloud(
    cloud: &mut sherd_mvs::PointCloud,
    cfg: &MeshSection,
    camera_centres: &[nalgebra::Vector3<f64>],
    control: &sherd_io::Control,
) -> anyhow::Result<(sherd_raster::Mesh, serde_json::Value)> {
    use sherd_mvs::mesh::{estimate_normals, reconstruct_surface_controlled};
    let mut estimated = false;
    if cloud.normals.len() != cloud.positions.len() {
        control.check()?;
        control.progress("mesh", "normals", 0, 1);
        estimate_normals(cloud, 16, camera_centres)?;
        estimated = true;
    }
    let options = mesh_options(cfg);
    let (mesh, report) = reconstruct_surface_controlled(cloud, &options, control)?;
    if mesh.faces.is_empty() {
        anyhow::bail!("surface reconstruction kept no faces");
    }
    let notes = serde_json::json!({
        "vertices": mesh.positions.len(),
        "faces": mesh.faces.len(),
        "normals_estimated": estimated,
        "grid": report.grid_dims,
        "cycles": report.cycles,
    });
    Ok((mesh, notes))
}

/// Textures a mesh from the scene's images with the `[texture]` section's options, reporting
/// to and stopping through `control`.
pub fn texture_with(
    mesh: &sherd_raster::Mesh,
    scene: &sherd_mvs::Scene,
    image_dir: &std::path::Path,
    cfg: &TextureSection,
    control: &sherd_io::Control,
) -> anyhow::Result<(sherd_raster::Mesh, serde_json::Value)> {
    use sherd_mvs::texture::texture_mesh_controlled;
    let options = texture_options(cfg);
    // One view per thread at a time: texturing from full-size photos stays in bounded memory.
    let source = sherd_mvs::FolderImages::for_texture(scene, image_dir, &options);
    let (textured, report) = texture_mesh_controlled(mesh, scene, &source, &options, control)?;
    let notes = serde_json::json!({
        "charts": report.num_charts,
        "unseen_faces": report.unseen_faces,
        "atlas": [report.atlas_width, report.atlas_height],
    });
    Ok((textured, notes))
}

/// Camera centres of a scene's views (world frame).
pub fn camera_centres(scene: &sherd_mvs::Scene) -> Vec<nalgebra::Vector3<f64>> {
    scene
        .views
        .iter()
        .map(|v| -(v.rotation_cam_from_world.transpose() * v.translation_cam_from_world))
        .collect()
}

pub(crate) fn mesh(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let cfg = ctx.config().mesh.clone();
    if cfg.skip {
        return skip(ctx, Stage::Mesh, Plan::Skip("mesh.skip = true".into()));
    }
    let Some(cloud_path) = ctx.output(Stage::Densify, "fused.ply") else {
        return skip(ctx, Stage::Mesh, Plan::Skip("no dense cloud".into()));
    };
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(Stage::Densify, &mut inputs)?;
    let dense = dense_inputs(ctx);
    // Refinement reads the photos (and the masks densification used): they are inputs then.
    let mut mask_dir = None;
    if let (true, Some((_, _, from))) = (cfg.refine, &dense) {
        ctx.runner.upstream(*from, &mut inputs)?;
        if *from == Stage::Sparse {
            inputs.retain(|k, _| !k.starts_with("02_sparse/") || k.starts_with("02_sparse/model/"));
        }
        mask_dir = ctx
            .output(Stage::Masks, "masks.json")
            .filter(|_| ctx.config().densify.use_masks)
            .map(|_| ctx.runner.folder(Stage::Masks).join("masks"));
        if mask_dir.is_some() {
            ctx.runner.upstream(Stage::Masks, &mut inputs)?;
        }
    }
    ctx.runner.run(Stage::Mesh, &cfg, inputs, Plan::Run, |dir| {
        let mut cloud = sherd_raster::io::ply::read_point_cloud(&cloud_path)?;
        let scene = match &dense {
            Some((m, _, _)) => Some(dense_scene(m)?),
            None => None,
        };
        let centres = scene.as_ref().map(camera_centres).unwrap_or_default();
        let start = std::time::Instant::now();
        let (mut mesh, mut notes) = mesh_cloud(&mut cloud, &cfg, &centres, &ctx.control)?;
        notes["seconds_mesh"] = serde_json::json!(start.elapsed().as_secs_f64());
        if let (true, Some(scene), Some((_, images, _))) = (cfg.refine, &scene, &dense) {
            let (refined, refine_notes) = refine_with(
                &mesh,
                scene,
                images,
                mask_dir.as_deref(),
                &cfg,
                &ctx.control,
            )?;
            mesh = refined;
            // Flat, so that the report's stage table shows it beside the meshing time.
            notes["seconds_refine"] = refine_notes["seconds"].clone();
            notes["refine"] = refine_notes;
        }
        sherd_raster::io::write_mesh(dir.join("mesh.ply"), &mesh)?;
        Ok(StageOutput {
            files: vec!["mesh.ply".into()],
            notes,
        })
    })
}

pub(crate) fn texture(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let cfg = ctx.config().texture.clone();
    if cfg.skip {
        return skip(
            ctx,
            Stage::Texture,
            Plan::Skip("texture.skip = true".into()),
        );
    }
    let Some(mesh_path) = ctx.output(Stage::Mesh, "mesh.ply") else {
        return skip(ctx, Stage::Texture, Plan::Skip("no mesh".into()));
    };
    let Some((model, images, from)) = dense_inputs(ctx) else {
        return skip(
            ctx,
            Stage::Texture,
            Plan::Skip("no undistorted model".into()),
        );
    };
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(Stage::Mesh, &mut inputs)?;
    ctx.runner.upstream(from, &mut inputs)?;
    ctx.runner
        .run(Stage::Texture, &cfg, inputs, Plan::Run, |dir| {
            let mesh = sherd_raster::io::read_mesh(&mesh_path)?;
            let scene = dense_scene(&model)?;
            let (textured, notes) = texture_with(&mesh, &scene, &images, &cfg, &ctx.control)?;
            sherd_raster::io::write_glb(
                dir.join("textured.glb"),
                &textured,
                &sherd_raster::io::GlbOptions::default(),
            )?;
            Ok(StageOutput {
                files: vec!["textured.glb".into()],
                notes,
            })
        })
}
