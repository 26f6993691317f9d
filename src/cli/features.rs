//! `sherd features` and `sherd match`: COLMAP-compatible SIFT features and matches in a
//! COLMAP database.db (via `sherd_sfm::database`), with COLMAP's two-view verification so that
//! `sherd sfm` or `colmap mapper` can run on the database directly.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use rayon::prelude::*;
use sherd::pipeline::sparse::default_camera;
use sherd_sfm::database::{Database, DbCamera, TwoViewGeometry};
use sherd_sfm::estimators::{estimate_two_view_geometry, TwoViewGeometryOptions};
use sherd_sfm::model::CameraId;
use sherd_sift::pairs::{
    exhaustive_pairs, read_pair_list, retrieval_pairs, sequential_pairs, turntable_retrieval_pairs,
    RetrievalOptions,
};
use sherd_sift::track_pairs::pairs_from_tracks;
use sherd_sift::{
    extract_file_sized, match_descriptors, Features, SiftExtractionOptions, SiftMatchingOptions,
};

#[derive(Args)]
pub struct FeaturesArgs {
    /// Folder of images (jpg, jpeg, png, tif, tiff; sorted by name).
    #[arg(long)]
    pub images: PathBuf,
    /// Database to write (COLMAP database.db layout); created if absent, else added to.
    #[arg(long)]
    pub database: PathBuf,
    /// Downscale images whose larger side exceeds this (keypoints are rescaled back).
    #[arg(long, default_value_t = 3200, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub max_image_size: u32,
    /// Keep whole DoG levels, coarsest first, until more than this many keypoints.
    #[arg(long, default_value_t = 8192, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub max_features: usize,
    /// Masks: `<DIR>/<image name>.png` (or `<DIR>/<image name>`), features where mask > 0.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// First octave (-1 doubles the image).
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    pub first_octave: i32,
    /// With first octave -1, double only images whose larger side is at most this; larger ones
    /// start at octave 0 (default: all, as COLMAP).
    #[arg(long, default_value_t = u32::MAX)]
    pub max_doubled_size: u32,
    /// DoG peak threshold.
    #[arg(long, default_value_t = 0.02 / 3.0, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub peak_threshold: f64,
    /// An image with fewer keypoints is detected again at halved peak thresholds, down to a
    /// sixteenth of the default, until it has 1000 (plain, dark or glossy surfaces); 0: the
    /// fixed threshold (COLMAP).
    #[arg(long, default_value_t = SiftExtractionOptions::default().adaptive_min_num_features)]
    pub min_features: usize,
    /// Edge threshold.
    #[arg(long, default_value_t = 10.0, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub edge_threshold: f64,
    /// Domain-size pooling of descriptors.
    #[arg(long)]
    pub domain_size_pooling: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Strategy {
    /// All pairs.
    Exhaustive,
    /// Each image (by name) with the next `--overlap` images, with loop closure.
    Sequential,
    /// The pairs listed in `--pairs FILE` (two image names per line).
    Pairs,
    /// Top `--neighbors` images by global-descriptor similarity, plus `--overlap` sequential.
    Retrieval,
    /// A turntable capture of `--rings` rings, images sorted ring by ring in azimuth order:
    /// each image with the next `--overlap` (default 3) of its ring and the 3 nearest azimuths
    /// of the next ring, plus the top `--neighbors` by retrieval (0: none).
    Turntable,
}

#[derive(Args)]
pub struct MatchArgs {
    /// Database with features.
    #[arg(long)]
    pub database: PathBuf,
    /// Pair selection.
    #[arg(long, value_enum, default_value_t = Strategy::Exhaustive)]
    pub strategy: Strategy,
    /// Sequential overlap (sequential: default 10; retrieval: default 2).
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub overlap: Option<usize>,
    /// No loop closure for the sequential strategy.
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Pair list for `--strategy pairs`.
    #[arg(long)]
    pub pairs: Option<PathBuf>,
    /// Retrieved neighbours per image for `--strategy retrieval` and `turntable`.
    #[arg(long, default_value_t = 10)]
    pub neighbors: usize,
    /// Elevation rings of `--strategy turntable` (the image count must be a multiple).
    #[arg(long, default_value_t = 8, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub rings: usize,
    /// Rounds of matching the untested pairs that share at least `--track-min-shared` feature
    /// tracks of the pairs verified so far (finds the weak pairs a neighbourhood misses).
    #[arg(long, default_value_t = 0)]
    pub track_rounds: usize,
    /// Shared tracks that make a predicted pair (`--track-rounds`; COLMAP verifies a pair from
    /// 15 inliers).
    #[arg(long, default_value_t = 15, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub track_min_shared: usize,
    /// Predicted pairs per image and track round at most, its strongest (0: all).
    #[arg(long, default_value_t = sherd::pipeline::sparse::TRACK_PAIRS_PER_IMAGE)]
    pub track_pairs_per_image: usize,
    /// Lowe's ratio.
    #[arg(long, default_value_t = 0.8, allow_hyphen_values = true)]
    pub max_ratio: f32,
    /// Maximum angular descriptor distance.
    #[arg(long, default_value_t = 0.7, allow_hyphen_values = true)]
    pub max_distance: f32,
    /// Keep one-way best matches too (no cross-check).
    #[arg(long)]
    pub no_cross_check: bool,
    /// Skip geometric verification (no two_view_geometries are written).
    #[arg(long)]
    pub no_verify: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn list_images(dir: &Path) -> anyhow::Result<Vec<String>> {
    // The lister refuses names that are not UTF-8, so the names are exact.
    Ok(sherd::pipeline::images::list_photos(dir)?
        .iter()
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()).map(str::to_string))
        .collect())
}

/// Features of one image and its full size, or why it could not be read.
type Extracted = Result<(Features, u32, u32), sherd_sift::SiftError>;

pub fn run_features(args: FeaturesArgs) -> anyhow::Result<()> {
    let opts = SiftExtractionOptions {
        max_image_size: args.max_image_size,
        max_num_features: args.max_features,
        first_octave: args.first_octave,
        max_doubled_size: args.max_doubled_size,
        peak_threshold: args.peak_threshold,
        adaptive_min_num_features: args.min_features,
        edge_threshold: args.edge_threshold,
        domain_size_pooling: args.domain_size_pooling,
        ..Default::default()
    };
    opts.validate()?;
    if let Some(dir) = &args.mask {
        anyhow::ensure!(dir.is_dir(), "--mask {}: not a folder", dir.display());
    }
    let names = list_images(&args.images)?;
    anyhow::ensure!(
        !names.is_empty(),
        "{}: no images (jpg, png, tif)",
        args.images.display()
    );
    let mask_of = |name: &str| -> Option<PathBuf> {
        let dir = args.mask.as_ref()?;
        let png = dir.join(format!("{name}.png"));
        if png.exists() {
            Some(png)
        } else {
            Some(dir.join(name))
        }
    };
    let t0 = Instant::now();
    let bar = super::progress(names.len() as u64, "features");
    // Images in batches of one per thread: the nested parallelism inside one extraction cannot
    // start decoding more images than there are threads (each one's SIFT scale space at
    // max_image_size is several hundred MB).
    let batch = rayon::current_num_threads().max(1);
    let mut results: Vec<(String, Extracted)> = Vec::with_capacity(names.len());
    for chunk in names.chunks(batch) {
        results.par_extend(chunk.par_iter().map(|name| {
            let mask = mask_of(name);
            let r = extract_file_sized(&args.images.join(name), mask.as_deref(), &opts);
            bar.inc(1);
            (name.clone(), r)
        }));
    }
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();

    // Nothing extracted: fail before the database is touched (no empty database is left).
    if results.iter().all(|(_, r)| r.is_err()) {
        let why: Vec<String> = results
            .iter()
            .filter_map(|(_, r)| r.as_ref().err().map(|e| e.to_string()))
            .collect();
        anyhow::bail!("no image could be processed:\n  {}", why.join("\n  "));
    }
    if args.database.exists() {
        // A file that is not a COLMAP database is refused before its working copy is made.
        drop(Database::open_read_only(&args.database)?);
    }
    let work = super::db_work::DbWork::start(&args.database)?;
    let db = Database::open_or_create(work.path()).map_err(|e| work.named(e.into()))?;
    let mut cameras: HashMap<(u32, u32), CameraId> = HashMap::new();
    let mut failed = Vec::new();
    let mut total = 0usize;
    let mut written = 0usize;
    db.transaction(|db| -> anyhow::Result<()> {
        for (name, r) in &results {
            match r {
                Ok((f, w, h)) => {
                    let cam = match cameras.get(&(*w, *h)) {
                        Some(&c) => c,
                        None => {
                            let c = db.add_camera(&default_camera(*w, *h), false)?;
                            cameras.insert((*w, *h), c);
                            c
                        }
                    };
                    // Re-running on the same database replaces an image's features.
                    let id = match db.image_by_name(name)? {
                        Some(image) => image.id,
                        None => db.add_image(name, cam)?,
                    };
                    db.write_keypoints(id, &f.keypoints)?;
                    db.write_descriptors(id, &f.descriptors)?;
                    total += f.keypoints.len();
                    written += 1;
                }
                Err(e) => failed.push(e.to_string()),
            }
        }
        Ok(())
    })
    .map_err(|e| work.named(e))?;
    drop(db);
    work.commit()?;
    for e in &failed {
        eprintln!("skipped: {e}");
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({"images": written, "failed": failed, "keypoints": total, "seconds": secs})
        );
    } else {
        println!(
            "{written} images, {total} keypoints ({:.0} per image) in {secs:.2} s; {} failed",
            total as f64 / written.max(1) as f64,
            failed.len()
        );
    }
    anyhow::ensure!(written > 0, "no image could be processed");
    Ok(())
}

pub fn run_match(args: MatchArgs) -> anyhow::Result<()> {
    let opts = SiftMatchingOptions {
        max_ratio: args.max_ratio,
        max_distance: args.max_distance,
        cross_check: !args.no_cross_check,
        ..Default::default()
    };
    opts.validate()?;
    anyhow::ensure!(
        args.database.exists(),
        "{}: no such database",
        args.database.display()
    );
    // The inputs are checked on the database itself, read-only, before its working copy is
    // made: a refused run leaves nothing beside it.
    {
        let db = Database::open_read_only(&args.database)?;
        let names: HashMap<String, usize> = db
            .images()?
            .into_iter()
            .enumerate()
            .map(|(i, image)| (image.name, i))
            .collect();
        anyhow::ensure!(
            names.len() >= 2,
            "{}: {} image(s); matching needs at least 2 (run `sherd features` first)",
            args.database.display(),
            names.len()
        );
        if args.strategy == Strategy::Pairs {
            let file = args
                .pairs
                .as_ref()
                .context("--strategy pairs needs --pairs FILE")?;
            read_pair_list(file, &names)?;
        }
    }
    let work = super::db_work::DbWork::start(&args.database)?;
    let db_path = work.path().to_path_buf();
    // Everything that touches the copy runs here, so its errors can name the user's database.
    let outcome = (|| -> anyhow::Result<_> {
        let db = Database::open(&db_path)?;
        let mut images = db.images()?;
        images.sort_by(|a, b| a.name.cmp(&b.name));
        let features: Vec<Features> = images
            .iter()
            .map(|image| {
                Ok(Features {
                    keypoints: db.read_keypoints(image.id)?,
                    descriptors: db.read_descriptors(image.id)?,
                })
            })
            .collect::<anyhow::Result<_>>()?;
        let cameras: HashMap<CameraId, DbCamera> =
            db.cameras()?.into_iter().map(|c| (c.id, c)).collect();
        let n = images.len();
        let initial_pairs = match args.strategy {
            Strategy::Exhaustive => exhaustive_pairs(n),
            Strategy::Sequential => {
                sequential_pairs(n, args.overlap.unwrap_or(10), !args.no_loop_closure)
            }
            Strategy::Pairs => {
                let file = args
                    .pairs
                    .as_ref()
                    .context("--strategy pairs needs --pairs FILE")?;
                let index: HashMap<String, usize> = images
                    .iter()
                    .enumerate()
                    .map(|(i, image)| (image.name.clone(), i))
                    .collect();
                read_pair_list(file, &index)?
            }
            Strategy::Retrieval => retrieval_pairs(
                &features,
                &RetrievalOptions {
                    num_neighbors: args.neighbors,
                    sequential_overlap: args.overlap.unwrap_or(2),
                    ..Default::default()
                },
            ),
            Strategy::Turntable => turntable_retrieval_pairs(
                &features,
                None,
                args.rings,
                args.overlap.unwrap_or(3),
                args.neighbors,
            )
            .with_context(|| {
                format!(
                    "--strategy turntable: {n} images are not {} rings of equal size",
                    args.rings
                )
            })?,
        };
        anyhow::ensure!(
            args.track_rounds == 0 || !args.no_verify,
            "--track-rounds needs verified pairs: drop --no-verify"
        );
        let camera_of = |i: usize| {
            cameras.get(&images[i].camera_id).with_context(|| {
                format!(
                    "{}: image {} has no camera {}",
                    args.database.display(),
                    images[i].name,
                    images[i].camera_id.0
                )
            })
        };
        let two_view = TwoViewGeometryOptions::default();
        let (mut secs, mut verify_secs) = (0.0, 0.0);
        let mut pairs = initial_pairs;
        let mut tested: std::collections::HashSet<(usize, usize)> = pairs.iter().copied().collect();
        let mut matches: Vec<Vec<sherd_sift::FeatureMatch>> = Vec::new();
        let mut geometries: Option<Vec<TwoViewGeometry>> = (!args.no_verify).then(Vec::new);
        let mut batch = pairs.clone();
        let num_features: Vec<usize> = features.iter().map(|f| f.keypoints.len()).collect();
        // Keypoint positions as verification reads them, once per image.
        let pixels: Vec<Vec<nalgebra::Vector2<f64>>> = if args.no_verify {
            Vec::new()
        } else {
            features
                .iter()
                .map(|f| {
                    f.keypoints
                        .iter()
                        .map(|k| nalgebra::Vector2::new(k.x as f64, k.y as f64))
                        .collect()
                })
                .collect()
        };
        for round in 0..=args.track_rounds {
            let t0 = Instant::now();
            let bar = super::progress(batch.len() as u64, "matching");
            let results: Vec<_> = batch
                .par_iter()
                .map(|&(a, b)| {
                    let r = match_descriptors(
                        &features[a].descriptors,
                        &features[b].descriptors,
                        &opts,
                    );
                    bar.inc(1);
                    r.with_context(|| format!("matching {} - {}", images[a].name, images[b].name))
                })
                .collect();
            bar.finish_and_clear();
            let batch_matches: Vec<Vec<sherd_sift::FeatureMatch>> =
                results.into_iter().collect::<anyhow::Result<_>>()?;
            secs += t0.elapsed().as_secs_f64();

            if let Some(geometries) = geometries.as_mut() {
                let t1 = Instant::now();
                let bar = super::progress(batch.len() as u64, "verifying");
                let g: Vec<TwoViewGeometry> = batch
                    .par_iter()
                    .zip(&batch_matches)
                    .map(|(&(a, b), m)| {
                        let r = verify_pair(
                            camera_of(a)?,
                            &pixels[a],
                            camera_of(b)?,
                            &pixels[b],
                            m,
                            &two_view,
                        )
                        .with_context(|| {
                            format!("verifying {} - {}", images[a].name, images[b].name)
                        });
                        bar.inc(1);
                        r
                    })
                    .collect::<anyhow::Result<_>>()?;
                bar.finish_and_clear();
                geometries.extend(g);
                verify_secs += t1.elapsed().as_secs_f64();
            }
            matches.extend(batch_matches);
            if round == args.track_rounds {
                break;
            }
            let Some(geometries) = geometries.as_ref() else {
                break;
            };
            let predicted = pairs_from_tracks(
                &num_features,
                pairs
                    .iter()
                    .zip(geometries)
                    .filter(|(_, g)| is_usable(g))
                    .map(|(&p, g)| (p, g.inlier_matches.iter().map(|m| (m.idx1, m.idx2)))),
                &tested,
                args.track_min_shared,
                args.track_pairs_per_image,
            );
            if predicted.is_empty() {
                break;
            }
            batch = predicted.into_iter().map(|(p, _)| p).collect();
            batch.sort_unstable();
            tested.extend(batch.iter().copied());
            pairs.extend(batch.iter().copied());
        }

        let total: usize = matches.iter().map(Vec::len).sum();
        db.transaction(|db| -> anyhow::Result<()> {
            for (i, (&(a, b), m)) in pairs.iter().zip(&matches).enumerate() {
                db.write_matches(images[a].id, images[b].id, m)?;
                if let Some(g) = &geometries {
                    db.write_two_view_geometry(images[a].id, images[b].id, &g[i])?;
                }
            }
            Ok(())
        })?;
        drop(db);
        let verified = geometries.as_ref().map(|g| {
            let usable: Vec<&TwoViewGeometry> = g.iter().filter(|g| is_usable(g)).collect();
            let inliers: usize = usable.iter().map(|g| g.inlier_matches.len()).sum();
            (usable.len(), inliers)
        });
        Ok((pairs.len(), total, secs, verify_secs, verified))
    })();
    let (n_pairs, total, secs, verify_secs, verified) = outcome.map_err(|e| work.named(e))?;
    work.commit()?;
    if args.json {
        let mut summary = serde_json::json!({"pairs": n_pairs, "matches": total, "seconds": secs});
        if let Some((pairs, inliers)) = verified {
            summary["verified_pairs"] = pairs.into();
            summary["inlier_matches"] = inliers.into();
            summary["verification_seconds"] = verify_secs.into();
        }
        println!("{summary}");
    } else {
        println!("{} pairs, {total} matches in {secs:.2} s", n_pairs);
        if let Some((n, inliers)) = verified {
            println!("{n} verified pairs, {inliers} inlier matches in {verify_secs:.2} s");
        }
    }
    Ok(())
}

/// Pairs the mapper uses (as `sherd_sfm::mapper::input_from_database` and COLMAP do).
fn is_usable(g: &TwoViewGeometry) -> bool {
    use sherd_sfm::database::TwoViewConfig;
    !matches!(
        g.config,
        TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
    )
}

/// COLMAP's two-view verification of one pair: uncalibrated (F and H) unless both cameras
/// have a prior focal length; fewer than `min_num_inliers` matches give an undefined geometry,
/// which COLMAP stores too.
fn verify_pair(
    camera1: &DbCamera,
    keypoints1: &[nalgebra::Vector2<f64>],
    camera2: &DbCamera,
    keypoints2: &[nalgebra::Vector2<f64>],
    matches: &[sherd_sift::FeatureMatch],
    options: &TwoViewGeometryOptions,
) -> anyhow::Result<TwoViewGeometry> {
    if matches.len() < options.min_num_inliers {
        return Ok(TwoViewGeometry::undefined());
    }
    let calibrated = camera1.prior_focal_length && camera2.prior_focal_length;
    Ok(estimate_two_view_geometry(
        &camera1.camera,
        keypoints1,
        &camera2.camera,
        keypoints2,
        matches,
        calibrated,
        options,
    )?)
}
