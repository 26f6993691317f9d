//! Stages 02 (sparse: features, matching, SfM) and 03 (undistortion).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use sherd_raster::{Camera, CameraModelId};
use sherd_sfm::mapper::PrincipalPointRefinement;
use sherd_sfm::model::{read_model, write_model, ModelFormat};

use super::artefact::exif_focal_px;
use super::stage::{hash_file, Plan, Stage, StageOutput, StageReport};
use super::Ctx;
use crate::pipeline::sparse::{
    default_camera, run_sparse_with, PairStrategy, SparseImage, SparseOptions,
};

/// Name of the HSI pseudo-RGB image inside the sparse model.
pub const HSI_IMAGE_NAME: &str = "hsi_rgb.png";

fn file_name(p: &std::path::Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

pub fn sparse(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let a = ctx.artefact;
    let cfg = ctx.config();
    let mut inputs = BTreeMap::new();
    for p in &a.photos {
        inputs.insert(format!("images/{}", file_name(p)), hash_file(p)?);
    }
    let hsi_rgb = ctx.output(Stage::PseudoRgb, HSI_IMAGE_NAME);
    if hsi_rgb.is_some() {
        ctx.runner.upstream(Stage::PseudoRgb, &mut inputs)?;
    }
    let options = (&cfg.camera, &cfg.sparse, cfg.targets.hsi_focal_px);
    ctx.runner
        .run(Stage::Sparse, &options, inputs, Plan::Run, |dir| {
            // Only the headers are read here: run_sparse checks every photo's size before it
            // extracts anything, then decodes each one at the size SIFT needs and drops it.
            let mut images: Vec<SparseImage> =
                a.photos.iter().map(SparseImage::from_path).collect();
            let Some(first) = a.photos.first() else {
                anyhow::bail!("no photos");
            };
            let (w, h) = sherd_sift::grey::image_dimensions(first)
                .with_context(|| format!("cannot read {}", first.display()))?;
            let (camera, known, focal_source) = initial_camera(ctx, w, h)?;
            if let Some(path) = &hsi_rgb {
                images.push(hsi_sparse_image(cfg, path)?);
            }
            let opts = sparse_options(cfg, known);
            let result = match ctx.sparse_source {
                Some(source) => source.sparse(&images, &camera, &opts, &ctx.control)?,
                None => run_sparse_with(&images, &camera, &opts, &ctx.control)?,
            };
            let rec = &result.reconstruction;
            if rec.num_registered_images() < 2 {
                anyhow::bail!(
                    "SfM registered {} of {} images; nothing to densify",
                    rec.num_registered_images(),
                    images.len()
                );
            }
            let model = dir.join("model");
            let model_txt = dir.join("model_txt");
            for (d, f) in [
                (&model, ModelFormat::Binary),
                (&model_txt, ModelFormat::Text),
            ] {
                std::fs::create_dir_all(d)
                    .with_context(|| format!("cannot create {}", d.display()))?;
                write_model(rec, d, f)?;
            }
            let hsi_registered = rec
                .images
                .values()
                .any(|i| i.name == HSI_IMAGE_NAME && i.registered);
            let stats = rec.reprojection_stats();
            let t = result.timings;
            let files = files_in(dir, &["model", "model_txt"])?;
            Ok(StageOutput {
                files,
                notes: serde_json::json!({
                    "images": images.len(),
                    "registered": rec.num_registered_images(),
                    "points": rec.points3d.len(),
                    "mean_reprojection_error_px": stats.mean,
                    "initial_focal_px": camera.params[0],
                    "initial_focal_from": focal_source,
                    "hsi_image_in_sfm": hsi_rgb.is_some(),
                    "hsi_image_registered": hsi_registered,
                    "pair_selection": result.pair_selection,
                    "matched_pairs": result.num_matched_pairs,
                    "verified_pairs": result.num_verified_pairs,
                    "seconds": {"extraction": t.extraction, "matching": t.matching,
                                "verification": t.verification, "mapping": t.mapping},
                }),
            })
        })
}

/// The HSI pseudo-RGB image (stage 01's output) as an input of the sparse chain: named
/// [`HSI_IMAGE_NAME`], with its own camera (COLMAP's initial guess for its size, or the focal
/// length `[targets] hsi_focal_px` when given).
pub fn hsi_sparse_image(cfg: &super::RunConfig, path: &Path) -> anyhow::Result<SparseImage> {
    let (hw, hh) = sherd_sift::grey::image_dimensions(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut own = default_camera(hw, hh);
    // Known HSI optics give its focal length; the photos' fixed intrinsics would otherwise
    // hold the HSI camera at the default guess too.
    if cfg.targets.hsi_focal_px > 0.0 {
        own.params[0] = cfg.targets.hsi_focal_px;
    }
    let mut hsi = SparseImage::from_path(path).with_camera(own);
    hsi.name = HSI_IMAGE_NAME.into();
    Ok(hsi)
}

/// SparseOptions from sherd.toml's `[camera]` and `[sparse]` sections (what the sparse stage
/// runs with and what [`RunConfig::validate`](super::RunConfig::validate) checks); `known`:
/// the initial intrinsics count as known (given in `[camera]`).
pub fn sparse_options(cfg: &super::RunConfig, known: bool) -> SparseOptions {
    SparseOptions {
        pairs: match cfg.sparse.pairs.as_str() {
            "auto" => PairStrategy::Auto {
                max_exhaustive: cfg.sparse.max_exhaustive,
                ring_overlap: cfg.sparse.ring_overlap,
                retrieval_neighbors: cfg.sparse.retrieval_neighbors,
            },
            "sequential" => PairStrategy::Sequential {
                overlap: cfg.sparse.overlap,
            },
            "turntable" => PairStrategy::Turntable {
                rings: cfg.sparse.rings,
                ring_overlap: cfg.sparse.ring_overlap,
                retrieval_neighbors: cfg.sparse.retrieval_neighbors,
            },
            _ => PairStrategy::Exhaustive,
        },
        // Exhaustive matching (chosen or automatic) has nothing left to predict.
        track_rounds: if cfg.sparse.pairs == "exhaustive" {
            0
        } else {
            cfg.sparse.track_rounds
        },
        track_min_shared: cfg.sparse.track_min_shared,
        track_pairs_per_image: cfg.sparse.track_pairs_per_image,
        extraction: sherd_sift::SiftExtractionOptions {
            max_doubled_size: cfg.sparse.max_doubled_size,
            adaptive_min_num_features: sift_min_features(&cfg.sparse),
            ..Default::default()
        },
        calibrated: known,
        mapper: sherd_sfm::mapper::MapperOptions {
            abs_pose_min_num_inliers: cfg.sparse.abs_pose_min_num_inliers,
            ba_refine_focal_length: !cfg.camera.fix_intrinsics,
            ba_refine_extra_params: !cfg.camera.fix_intrinsics,
            ba_refine_principal_point: match cfg.sparse.principal_point.as_str() {
                _ if cfg.camera.fix_intrinsics => PrincipalPointRefinement::Fixed,
                "auto" if cfg.sparse.colmap_compatible => PrincipalPointRefinement::Fixed,
                "auto" => PrincipalPointRefinement::Auto,
                "final" => PrincipalPointRefinement::Final,
                "always" => PrincipalPointRefinement::Always,
                _ => PrincipalPointRefinement::Fixed,
            },
            ..if cfg.sparse.colmap_compatible {
                sherd_sfm::mapper::MapperOptions::colmap()
            } else {
                sherd_sfm::mapper::MapperOptions::default()
            }
        },
        ..Default::default()
    }
}

/// `[sparse] min_features` as SIFT runs it: with `colmap_compatible`, COLMAP's fixed threshold
/// (0) unless the key was set to something other than its default.
fn sift_min_features(sparse: &super::config::SparseSection) -> usize {
    let default = sherd_sift::SiftExtractionOptions::default().adaptive_min_num_features;
    if sparse.colmap_compatible && sparse.min_features == default {
        sherd_sift::SiftExtractionOptions::colmap().adaptive_min_num_features
    } else {
        sparse.min_features
    }
}

/// The photos' initial camera: from sherd.toml, else EXIF focal, else COLMAP's guess. Returns
/// whether the intrinsics count as known, and where the focal length came from.
fn initial_camera(ctx: &Ctx, w: u32, h: u32) -> anyhow::Result<(Camera, bool, &'static str)> {
    initial_camera_for(&ctx.config().camera, &ctx.artefact.photos[0], w, h)
}

/// The initial camera of photos of `w` x `h` pixels from a `[camera]` section: its model and
/// parameters when given (known intrinsics), else COLMAP's guess with the focal length of
/// `first_photo`'s EXIF when `exif_focal` is set and the file has one (a prior, not known).
/// Returns the camera, whether its intrinsics count as known, and where the focal came from.
pub fn initial_camera_for(
    cfg: &super::config::CameraSection,
    first_photo: &Path,
    w: u32,
    h: u32,
) -> anyhow::Result<(Camera, bool, &'static str)> {
    if !cfg.model.is_empty() {
        let model = CameraModelId::from_name(&cfg.model)
            .with_context(|| format!("unknown camera model {}", cfg.model))?;
        let camera = Camera::new(model, w, h, cfg.params.clone())?;
        camera.validate()?;
        return Ok((camera, true, "sherd.toml"));
    }
    let mut camera = default_camera(w, h);
    if cfg.exif_focal {
        if let Some(f) = exif_focal_px(first_photo, w, h) {
            camera.params[0] = f;
            // COLMAP keeps an EXIF focal as a prior, not as known intrinsics.
            return Ok((camera, false, "exif"));
        }
    }
    Ok((camera, false, "default 1.2 max(w, h)"))
}

/// Where densification finds its model and images: the undistorted ones when stage 03 ran,
/// else the sparse model itself (it must then be pinhole) and the artefact's photos.
pub fn dense_inputs(ctx: &Ctx) -> Option<(PathBuf, PathBuf, Stage)> {
    if let Some(model) = ctx
        .output(Stage::Undistort, "sparse/images.bin")
        .and_then(|p| p.parent().map(|d| d.to_path_buf()))
    {
        let images = ctx.runner.folder(Stage::Undistort).join("images");
        return Some((model, images, Stage::Undistort));
    }
    let model = ctx.model_dir()?;
    pinhole_only(&model)
        .unwrap_or(false)
        .then(|| (model, ctx.artefact.image_dir.clone(), Stage::Sparse))
}

/// The files of a stage's sub-folders, as `sub/name`, sorted.
fn files_in(dir: &std::path::Path, subs: &[&str]) -> anyhow::Result<Vec<String>> {
    let mut files = Vec::new();
    for sub in subs {
        for e in std::fs::read_dir(dir.join(sub))? {
            files.push(format!("{sub}/{}", e?.file_name().to_string_lossy()));
        }
    }
    files.sort();
    Ok(files)
}

fn pinhole_only(model: &std::path::Path) -> anyhow::Result<bool> {
    let rec = read_model(model)?;
    // The HSI image is not densified: only the photos' cameras matter.
    Ok(rec
        .images
        .values()
        .filter(|i| i.name != HSI_IMAGE_NAME)
        .filter_map(|i| rec.cameras.get(&i.camera_id))
        .all(|c| {
            matches!(
                c.camera.model,
                CameraModelId::Pinhole | CameraModelId::SimplePinhole
            )
        }))
}

pub fn undistort(ctx: &Ctx) -> anyhow::Result<StageReport> {
    let Some(model) = ctx.model_dir() else {
        return ctx.runner.run(
            Stage::Undistort,
            &(),
            BTreeMap::new(),
            Plan::Skip("no sparse model".into()),
            |_| Ok(StageOutput::default()),
        );
    };
    if pinhole_only(&model)? {
        return ctx.runner.run(
            Stage::Undistort,
            &(),
            BTreeMap::new(),
            Plan::Skip("the model's cameras are already PINHOLE".into()),
            |_| Ok(StageOutput::default()),
        );
    }
    let mut inputs = BTreeMap::new();
    ctx.runner.upstream(Stage::Sparse, &mut inputs)?;
    inputs.retain(|k, _| k.starts_with("02_sparse/model/"));
    ctx.runner.photo_inputs(&mut inputs);
    let image_dir = ctx.artefact.image_dir.clone();
    ctx.runner
        .run(Stage::Undistort, &(), inputs, Plan::Run, |dir| {
            let mut rec = read_model(&model)?;
            // The HSI image is not densified (and its pseudo-RGB file is not among the photos).
            rec.images.retain(|_, i| i.name != HSI_IMAGE_NAME);
            let options = sherd_mvs::undistort::UndistortOptions::default();
            let summary = sherd_mvs::undistort::undistort_folder(&rec, &image_dir, dir, &options)?;
            let files = files_in(dir, &["images", "sparse"])?;
            Ok(StageOutput {
                files,
                notes: serde_json::json!({"images": summary.images, "cameras": summary.cameras}),
            })
        })
}
