//! The refinement's before/after table on a finished demo folder (`sherd demo -o DIR`): the
//! run's fused cloud is meshed as the demo's stage 06 meshes it (without refinement), refined
//! from the run's undistorted photos and masks, and both meshes, aligned to the truth by the
//! cameras, are scored as the demo's mesh check scores them: the share of mesh samples within
//! 0.1, 0.2, 0.5 and 1 % of the object size of the true surface (and completeness).
//!
//! `cargo run --release --example refine_demo -- DIR [OUT_REFINED.ply]`
//! (environment: REFINE_SCALES, REFINE_ITERATIONS, REFINE_SMOOTHNESS, REFINE_DAMPING,
//! REFINE_SEARCH_PIXELS, REFINE_MAX_MOVE_EDGES, REFINE_MIN_SCORE, REFINE_PATCH_RADIUS,
//! REFINE_MAX_VIEWS, REFINE_MIN_VIEW_COSINE, REFINE_NO_MASKS override those options; REFINE_TRUE_CAMERAS refines in the
//! truth's frame with the true cameras)

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use sherd::pipeline::run::config::RunConfig;
use sherd::pipeline::run::mvs_stages::{camera_centres, mesh_cloud};
use sherd_mvs::refine::{refine_mesh_controlled, RefineOptions};
use sherd_sfm::model::{compare, read_model, CompareOptions};

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .context("usage: refine_demo DIR [OUT.ply]")?,
    );
    let out = std::env::args().nth(2);
    let run = dir.join("run");
    // As the demo configures stage 06 (`demo_run_config`).
    let mut cfg = RunConfig::default().mesh;
    cfg.trim_cells = 0.5;
    cfg.trim_spacings = 0.0;

    // As `sherd run` picks them: the undistorted model and images, or the sparse model and the
    // photos themselves when their cameras are PINHOLE already (the demo's).
    let (model, images) = if run.join("03_undistort/sparse").is_dir() {
        (
            run.join("03_undistort/sparse"),
            run.join("03_undistort/images"),
        )
    } else {
        (run.join("02_sparse/model"), dir.join("artefact/images"))
    };
    let mut rec = read_model(&model)?;
    rec.images.retain(|_, i| i.name != "hsi_rgb.png");
    let scene = sherd_mvs::Scene::from_reconstruction(&rec)?;
    let mut cloud = sherd_raster::io::ply::read_point_cloud(run.join("05_densify/fused.ply"))?;
    let (mesh, _) = mesh_cloud(
        &mut cloud,
        &cfg,
        &camera_centres(&scene),
        &sherd_io::Control::default(),
    )?;

    let env = |name: &str| std::env::var(name).ok().and_then(|s| s.parse::<f64>().ok());
    let d = RefineOptions::default();
    let options = RefineOptions {
        scales: env("REFINE_SCALES").map_or(d.scales, |v| v as u32),
        iterations: env("REFINE_ITERATIONS").map_or(d.iterations, |v| v as u32),
        smoothness: env("REFINE_SMOOTHNESS").unwrap_or(d.smoothness),
        damping: env("REFINE_DAMPING").unwrap_or(d.damping),
        search_pixels: env("REFINE_SEARCH_PIXELS").unwrap_or(d.search_pixels),
        max_move_edges: env("REFINE_MAX_MOVE_EDGES").unwrap_or(d.max_move_edges),
        min_score: env("REFINE_MIN_SCORE").unwrap_or(d.min_score),
        patch_radius: env("REFINE_PATCH_RADIUS").map_or(d.patch_radius, |v| v as u32),
        max_views: env("REFINE_MAX_VIEWS").map_or(d.max_views, |v| v as u32),
        min_view_cosine: env("REFINE_MIN_VIEW_COSINE").unwrap_or(d.min_view_cosine),
        ..d
    };
    let truth_mesh = sherd_raster::io::read_mesh(dir.join("checks/truth/mesh.ply"))?;
    let mut truth_model = read_model(&dir.join("checks/truth/sparse"))?;
    let ours = read_model(&run.join("02_sparse/model"))?;
    let cmp = compare(&truth_model, &ours, &CompareOptions::default())?;
    let aligned = |m: &sherd_raster::Mesh| {
        let mut m = m.clone();
        for p in &mut m.positions {
            *p = cmp
                .alignment
                .transform_point(&p.cast::<f64>())
                .cast::<f32>();
        }
        m
    };
    // REFINE_TRUE_CAMERAS: the mesh moved into the truth's frame and refined with the true
    // cameras, which tells the refinement's own error from what the estimated cameras cost.
    let true_cameras = std::env::var("REFINE_TRUE_CAMERAS").is_ok();
    let (mesh, scene) = if true_cameras {
        truth_model.images.retain(|_, i| i.name != "hsi_rgb.png");
        (
            aligned(&mesh),
            sherd_mvs::Scene::from_reconstruction(&truth_model)?,
        )
    } else {
        (mesh, scene)
    };
    let masks = run.join("04_masks/masks");
    let masks = (masks.is_dir() && std::env::var("REFINE_NO_MASKS").is_err()).then_some(masks);
    let source = sherd_mvs::FolderImages::for_refine(&scene, &images, masks.as_deref(), &options);
    let start = Instant::now();
    let (refined, report) = refine_mesh_controlled(
        &mesh,
        &scene,
        &source,
        &options,
        &sherd_io::Control::default(),
    )?;
    println!(
        "{} vertices, masks {}, refined in {:.1} s; mean NCC per iteration: {:?}",
        mesh.num_vertices(),
        masks.is_some(),
        start.elapsed().as_secs_f64(),
        report
            .iterations
            .iter()
            .map(|i| format!("L{} {:.3}", i.level, i.mean_score))
            .collect::<Vec<_>>()
    );
    if let Some(out) = out {
        sherd_raster::io::write_mesh(&out, &refined)?;
    }

    let (before, after) = if true_cameras {
        (mesh, refined)
    } else {
        (aligned(&mesh), aligned(&refined))
    };
    println!("| within | before | after |\n|---|---|---|");
    for tol in [0.001, 0.002, 0.005, 0.01] {
        let b = sherd::demo::mesh_accuracy(&before, &truth_mesh, tol)?;
        let a = sherd::demo::mesh_accuracy(&after, &truth_mesh, tol)?;
        println!(
            "| {:.1} % | {:.1} % (completeness {:.1} %) | {:.1} % (completeness {:.1} %) |",
            100.0 * tol,
            100.0 * b.within,
            100.0 * b.completeness.unwrap_or(0.0),
            100.0 * a.within,
            100.0 * a.completeness.unwrap_or(0.0)
        );
    }
    Ok(())
}
