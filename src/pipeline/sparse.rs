//! The sparse chain: SIFT features, matching, two-view verification, incremental mapping.
//!
//! Images in, a reconstruction out; each step is timed. Used by `sherd sparse` and the demo.

use std::collections::HashSet;
use std::time::Instant;

use anyhow::Context;
use nalgebra::Vector2;
use rayon::prelude::*;
use sherd_raster::{Camera, CameraModelId};
use sherd_sfm::geometry::{estimate_two_view_geometry, TwoViewConfig, TwoViewGeometryOptions};
use sherd_sfm::mapper::{run_mapper_models, MapperImage, MapperInput, MapperOptions, MapperPair};
use sherd_sfm::model::{ImageId, Reconstruction};
use sherd_sift::{FeatureMatch, Features, SiftExtractionOptions, SiftMatchingOptions};

/// Which image pairs are matched.
#[derive(Debug, Clone, Default)]
pub enum PairStrategy {
    /// All pairs (COLMAP's exhaustive matcher).
    #[default]
    Exhaustive,
    /// Each image with the next `overlap` ones, closing the loop.
    Sequential { overlap: usize },
    /// Nearest neighbours by global descriptor similarity plus a sequential band.
    Retrieval(sherd_sift::pairs::RetrievalOptions),
    /// Given pairs of input indices.
    List(Vec<(usize, usize)>),
    /// A turntable capture stored ring by ring ([`sherd_sift::pairs::turntable_pairs`]: each
    /// image with the next `ring_overlap` of its ring and the nearest azimuths of the next ring),
    /// plus `retrieval_neighbors` pairs per image by global similarity. Images with their own
    /// camera (the HSI image) are not part of the rings: they are paired with every photo.
    /// Falls back to exhaustive when the photos are not `rings` rings of equal size.
    Turntable {
        rings: usize,
        ring_overlap: usize,
        retrieval_neighbors: usize,
    },
}

impl PairStrategy {
    /// The pairs to match; `in_rings[i]` is false for an image outside a turntable's rings.
    fn pairs(&self, features: &[Features], in_rings: &[bool]) -> Vec<(usize, usize)> {
        use sherd_sift::pairs;
        let n = features.len();
        match self {
            Self::Exhaustive => pairs::exhaustive_pairs(n),
            Self::Sequential { overlap } => pairs::sequential_pairs(n, *overlap, true),
            Self::Retrieval(opts) => pairs::retrieval_pairs(features, opts),
            Self::List(list) => list
                .iter()
                .copied()
                .filter(|&(a, b)| a != b && a < n && b < n)
                .collect(),
            Self::Turntable {
                rings,
                ring_overlap,
                retrieval_neighbors,
            } => pairs::turntable_retrieval_pairs(
                features,
                Some(in_rings),
                *rings,
                *ring_overlap,
                *retrieval_neighbors,
            )
            .unwrap_or_else(|| pairs::exhaustive_pairs(n)),
        }
    }
}

/// Options of the sparse chain. Defaults are COLMAP's.
#[derive(Debug, Clone, Default)]
pub struct SparseOptions {
    pub pairs: PairStrategy,
    pub extraction: SiftExtractionOptions,
    pub matching: SiftMatchingOptions,
    pub two_view: TwoViewGeometryOptions,
    pub mapper: MapperOptions,
    /// Treat the initial focal lengths as known (COLMAP: a prior focal length from EXIF). When
    /// false, an image with its own camera searches its focal length when it registers.
    pub calibrated: bool,
    /// Rounds of matching the untested pairs that share at least `track_min_shared` tracks of
    /// the pairs verified so far ([`sherd_sift::track_pairs::pairs_from_tracks`]); 0: only the
    /// strategy's pairs. Finds the weak pairs a neighbourhood strategy misses.
    pub track_rounds: usize,
    /// Shared tracks that make a predicted pair (at least 1).
    pub track_min_shared: usize,
}

/// One input image, already decoded to grey.
pub struct SparseImage {
    pub name: String,
    pub grey: sherd_sift::GreyImage,
    /// `None`: the image shares the common camera. `Some`: it has its own camera (e.g. the HSI
    /// pseudo-RGB image), with this initial estimate; its intrinsics are refined like the common
    /// camera's and written to the model as a separate camera.
    pub own_camera: Option<Camera>,
}

/// Seconds spent in each step.
#[derive(Debug, Clone, Copy, Default)]
pub struct SparseTimings {
    pub extraction: f64,
    pub matching: f64,
    pub verification: f64,
    pub mapping: f64,
}

/// The result: the reconstruction, the features (in input order) and the timings.
pub struct SparseResult {
    /// The largest model (all images unregistered when nothing could be initialised).
    pub reconstruction: Reconstruction,
    /// Further models, largest first, when the view graph falls apart (COLMAP's multiple
    /// models); empty when one model holds everything.
    pub other_models: Vec<Reconstruction>,
    pub features: Vec<Features>,
    pub num_matched_pairs: usize,
    pub num_verified_pairs: usize,
    pub timings: SparseTimings,
}

/// COLMAP's initial camera when nothing is known: SIMPLE_RADIAL, f = 1.2 max(w, h), principal
/// point at the centre, no distortion.
pub fn default_camera(width: u32, height: u32) -> Camera {
    Camera {
        model: CameraModelId::SimpleRadial,
        width,
        height,
        params: vec![
            1.2 * width.max(height) as f64,
            width as f64 / 2.0,
            height as f64 / 2.0,
            0.0,
        ],
    }
}

/// Runs the chain. Images share one camera (`camera` is its initial estimate) unless they carry
/// their own ([`SparseImage::own_camera`]).
pub fn run_sparse(
    images: &[SparseImage],
    camera: &Camera,
    opts: &SparseOptions,
) -> anyhow::Result<SparseResult> {
    let mut timings = SparseTimings::default();
    let start = Instant::now();
    let features: Vec<Features> = images
        .par_iter()
        .map(|img| {
            sherd_sift::extract_grey(&img.grey, &opts.extraction)
                .with_context(|| format!("features of {}", img.name))
        })
        .collect::<anyhow::Result<_>>()?;
    timings.extraction = start.elapsed().as_secs_f64();

    // Camera 0 is the common one; each image with its own camera adds one.
    let mut cameras = vec![camera.clone()];
    let mut camera_of_image = Vec::with_capacity(images.len());
    for img in images {
        match &img.own_camera {
            Some(own) => {
                own.validate()
                    .with_context(|| format!("camera of {}", img.name))?;
                camera_of_image.push(cameras.len());
                cameras.push(own.clone());
            }
            None => camera_of_image.push(0),
        }
    }
    let mapper_images: Vec<MapperImage> = images
        .iter()
        .zip(&features)
        .enumerate()
        .map(|(i, (img, f))| MapperImage {
            id: ImageId(i as u32 + 1),
            name: img.name.clone(),
            camera: camera_of_image[i],
            keypoints: f
                .keypoints
                .iter()
                .map(|k| Vector2::new(k.x as f64, k.y as f64))
                .collect(),
        })
        .collect();

    let match_pairs = |pairs: &[(usize, usize)]| -> anyhow::Result<Vec<Vec<FeatureMatch>>> {
        // Pairs in parallel too: each pair's packing and merges are serial.
        pairs
            .par_iter()
            .map(|&(a, b)| {
                sherd_sift::match_descriptors(
                    &features[a].descriptors,
                    &features[b].descriptors,
                    &opts.matching,
                )
                .with_context(|| format!("matching {} - {}", images[a].name, images[b].name))
            })
            .collect()
    };
    let verify_pairs = |pairs: &[(usize, usize)],
                        matches: &[Vec<FeatureMatch>]|
     -> anyhow::Result<Vec<MapperPair>> {
        let verified: Vec<Option<MapperPair>> = pairs
            .par_iter()
            .zip(matches)
            .map(|(&(a, b), m)| {
                verify_pair(
                    &cameras[camera_of_image[a]],
                    &mapper_images[a].keypoints,
                    &cameras[camera_of_image[b]],
                    &mapper_images[b].keypoints,
                    (a, b),
                    m,
                    opts,
                )
                .with_context(|| format!("verifying {} - {}", images[a].name, images[b].name))
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(verified.into_iter().flatten().collect())
    };

    let in_rings: Vec<bool> = images.iter().map(|i| i.own_camera.is_none()).collect();
    let mut batch = opts.pairs.pairs(&features, &in_rings);
    let mut tested: HashSet<(usize, usize)> = batch.iter().copied().collect();
    let mut verified: Vec<MapperPair> = Vec::new();
    let num_features: Vec<usize> = features.iter().map(|f| f.keypoints.len()).collect();
    for round in 0..=opts.track_rounds {
        let start = Instant::now();
        let matches = match_pairs(&batch)?;
        timings.matching += start.elapsed().as_secs_f64();
        let start = Instant::now();
        verified.extend(verify_pairs(&batch, &matches)?);
        timings.verification += start.elapsed().as_secs_f64();
        if round == opts.track_rounds {
            break;
        }
        let predicted = sherd_sift::track_pairs::pairs_from_tracks(
            &num_features,
            verified
                .iter()
                .map(|p| ((p.image1, p.image2), p.matches.iter().copied())),
            &tested,
            opts.track_min_shared,
        );
        if predicted.is_empty() {
            break;
        }
        batch = predicted.into_iter().map(|(pair, _)| pair).collect();
        batch.sort_unstable();
        tested.extend(batch.iter().copied());
    }
    // The mapper's result does not depend on the order the rounds found the pairs in.
    verified.sort_by_key(|p| (p.image1, p.image2));

    let num_verified_pairs = verified.len();
    // The common camera's focal length is fixed by the initial pair; an own camera's is searched
    // at its first registration unless the calibration is known.
    let prior_focal_length = (0..cameras.len())
        .map(|c| c == 0 || opts.calibrated)
        .collect();
    let input = MapperInput {
        cameras,
        images: mapper_images,
        pairs: verified,
        prior_focal_length,
    };
    let start = Instant::now();
    let models = run_mapper_models(&input, &opts.mapper).context("incremental mapping")?;
    let mut models = models.into_iter().map(|m| m.reconstruction);
    let reconstruction = match models.next() {
        Some(first) => first,
        None => sherd_sfm::mapper::unregistered_reconstruction(&input),
    };
    timings.mapping = start.elapsed().as_secs_f64();
    Ok(SparseResult {
        reconstruction,
        other_models: models.collect(),
        features,
        num_matched_pairs: tested.len(),
        num_verified_pairs,
        timings,
    })
}

/// Two-view verification of one matched pair: its inlier matches, or `None` when the pair has
/// too few matches or no usable geometry.
fn verify_pair(
    camera1: &Camera,
    keypoints1: &[Vector2<f64>],
    camera2: &Camera,
    keypoints2: &[Vector2<f64>],
    (image1, image2): (usize, usize),
    matches: &[FeatureMatch],
    opts: &SparseOptions,
) -> anyhow::Result<Option<MapperPair>> {
    if matches.len() < opts.two_view.min_num_inliers {
        return Ok(None);
    }
    let p1: Vec<_> = matches
        .iter()
        .map(|x| keypoints1[x.idx1 as usize])
        .collect();
    let p2: Vec<_> = matches
        .iter()
        .map(|x| keypoints2[x.idx2 as usize])
        .collect();
    let g =
        estimate_two_view_geometry(camera1, &p1, camera2, &p2, opts.calibrated, &opts.two_view)?;
    if matches!(
        g.config,
        TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
    ) {
        return Ok(None);
    }
    Ok(Some(MapperPair {
        image1,
        image2,
        matches: matches
            .iter()
            .zip(&g.inlier_mask)
            .filter(|(_, keep)| **keep)
            .map(|(x, _)| (x.idx1, x.idx2))
            .collect(),
    }))
}
