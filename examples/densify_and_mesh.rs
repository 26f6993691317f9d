//! A sparse model in, a fused cloud and a mesh out, through the library alone: undistort the
//! photos to a PINHOLE model, densify (PatchMatch + fusion), mesh (screened Poisson), with a
//! progress bar from the densification's events.
//!
//! `cargo run --release --example densify_and_mesh -- sceaux_model ../shared/data/sceaux_castle/images sceaux_dense`

use indicatif::{ProgressBar, ProgressStyle};
use sherd::pipeline::progress::StageProgress;
use sherd::pipeline::run::mvs_stages::{camera_centres, densify_options, mesh_cloud};
use sherd::pipeline::run::RunConfig;
use sherd_io::Control;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, photos, out] = &args[..] else {
        anyhow::bail!("usage: densify_and_mesh MODEL_FOLDER PHOTO_FOLDER OUT_FOLDER");
    };
    let (out, config) = (Path::new(out), RunConfig::default());
    let sparse = sherd::sfm::model::read_model(model.as_ref())?;
    let undistorted = out.join("undistorted");
    sherd_mvs::undistort_folder(&sparse, photos.as_ref(), &undistorted, &Default::default())?;
    let (scene, image_dir) = (
        sherd_mvs::read_scene(&undistorted.join("sparse"))?,
        undistorted.join("images"),
    );
    let bar = ProgressBar::new(0).with_style(ProgressStyle::with_template(
        "{msg:12} {bar:40} {pos}/{len}",
    )?);
    let events = bar.clone();
    sherd::pipeline::progress::set_sink(|_| {}); // the bar instead of the log lines
    let control = Control::with_observer(move |p| {
        events.set_message(p.step.to_string());
        events.set_length(p.total as u64);
        events.set_position(p.done as u64);
    });
    let options = densify_options(&config.densify);
    let images = sherd_mvs::FolderImages::for_densify(&scene, &image_dir, None, &options);
    let mut dense = sherd_mvs::densify_from(
        &scene,
        &images,
        &options,
        &out.join("scratch"),
        &StageProgress::controlled("densify", &control),
    )?;
    bar.finish();
    let (mesh, _) = mesh_cloud(
        &mut dense.cloud,
        &config.mesh,
        &camera_centres(&scene),
        &sherd_io::Control::default(),
    )?;
    sherd_raster::io::write_mesh(out.join("mesh.ply"), &mesh)?;
    println!(
        "{} points, {} faces -> {}",
        dense.cloud.len(),
        mesh.faces.len(),
        out.join("mesh.ply").display()
    );
    Ok(())
}
