//! Stages 04 (masks), 05 (densify), 06 (mesh), 07 (texture).

use std::collections::BTreeMap;

use sherd_raster::io::ply::{write_point_cloud_ply, PlyFormat};
use sherd_sfm::model::read_model;

use super::sfm_stages::{dense_inputs, HSI_IMAGE_NAME};
use super::stage::{Plan, StageOutput, StageReport};
use super::Ctx;

fn skip(ctx: &Ctx, stage: &str, plan: Plan) -> anyhow::Result<StageReport> {
    ctx.runner
        .run(stage, &(), BTreeMap::new(), plan, |_| Ok(StageOutput::default()))
}

pub fn masks(ctx: &Ctx) -> anyhow::Result<StageReport> {
    if dense_inputs(ctx).is_none() {
        return skip(ctx, "04_masks", Plan::Skip("no undistorted model".into()));
    }
    skip(
        ctx,
        "04_masks",
        Plan::NotAvailable("sherd_mvs::masks has not landed in this build".into()),
    )
}

/// The photos' views of a model (the HSI image is left out: it is not densified).
fn dense_scene(model: &std::path::Path) -> anyhow::Result<sherd_mvs::Scene> {
    let mut rec = read_model(model)?;
    rec.images.retain(|_, i| i.name != HSI_IMAGE_NAME);
    Ok(sherd_mvs::Scene::from_reconstruction(&rec)?)
}

pub fn densify(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let Some((model, images, from)) = dense_inputs(ctx) else {
        return skip(
            ctx,
            "05_densify",
            Plan::Skip("no undistorted (PINHOLE) model: see 03_undistort".into()),
        );
    };
    let cfg = &ctx.config().densify;
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(from, &mut inputs)?;
    if from == "02_sparse" {
        // The photos themselves are the images; the sparse stage hashed them.
        inputs.retain(|k, _| k.starts_with("02_sparse/model/"));
    }
    let mask_dir = ctx
        .output("04_masks", "masks.json")
        .filter(|_| cfg.use_masks)
        .map(|_| ctx.runner.folder("04_masks").join("masks"));
    if mask_dir.is_some() {
        ctx.runner.upstream("04_masks", &mut inputs)?;
    }
    ctx.runner.run("05_densify", cfg, inputs, Plan::Run, |dir| {
        let scene = dense_scene(&model)?;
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
        let dense = sherd_mvs::densify(&scene, &images, mask_dir.as_deref(), &options)?;
        if dense.cloud.is_empty() {
            anyhow::bail!("fusion kept no points from {} views", dense.views.len());
        }
        write_point_cloud_ply(
            &dir.join("fused.ply"),
            &dense.cloud,
            PlyFormat::BinaryLittleEndian,
        )?;
        Ok(StageOutput {
            files: vec!["fused.ply".into()],
            notes: serde_json::json!({
                "points": dense.cloud.len(),
                "views": dense.views.len(),
                "model": from,
                "masks": mask_dir.is_some(),
            }),
        })
    })
}

pub fn mesh(ctx: &Ctx) -> anyhow::Result<StageReport> {
    if ctx.config().mesh.skip {
        return skip(ctx, "06_mesh", Plan::Skip("mesh.skip = true".into()));
    }
    if ctx.output("05_densify", "fused.ply").is_none() {
        return skip(ctx, "06_mesh", Plan::Skip("no dense cloud".into()));
    }
    skip(
        ctx,
        "06_mesh",
        Plan::NotAvailable("sherd_mvs::mesh::reconstruct_surface has not landed in this build".into()),
    )
}

pub fn texture(ctx: &Ctx) -> anyhow::Result<StageReport> {
    if ctx.config().texture.skip {
        return skip(ctx, "07_texture", Plan::Skip("texture.skip = true".into()));
    }
    if ctx.output("06_mesh", "mesh.ply").is_none() {
        return skip(ctx, "07_texture", Plan::Skip("no mesh".into()));
    }
    skip(
        ctx,
        "07_texture",
        Plan::NotAvailable("sherd_mvs::texture::texture_mesh has not landed in this build".into()),
    )
}
