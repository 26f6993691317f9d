//! The sparse chain: SIFT features, matching, two-view verification, incremental mapping.
//!
//! Images in, a reconstruction out; each step is timed. Used by `sherd sparse` and the demo.

use std::time::Instant;

use anyhow::Context;
use nalgebra::Vector2;
use rayon::prelude::*;
use sherd_raster::{Camera, CameraModelId};
use sherd_sfm::geometry::{estimate_two_view_geometry, TwoViewConfig, TwoViewGeometryOptions};
use sherd_sfm::mapper::{run_mapper_models, MapperImage, MapperInput, MapperOptions, MapperPair};
use sherd_sfm::model::{ImageId, Reconstruction};
use sherd_sift::{Features, SiftExtractionOptions, SiftMatchingOptions};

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
}

impl PairStrategy {
    fn pairs(&self, features: &[Features]) -> Vec<(usize, usize)> {
        use sherd_sift::pairs;
        match self {
            Self::Exhaustive => pairs::exhaustive_pairs(features.len()),
            Self::Sequential { overlap } => pairs::sequential_pairs(features.len(), *overlap, true),
            Self::Retrieval(opts) => pairs::retrieval_pairs(features, opts),
            Self::List(list) => list
                .iter()
                .copied()
                .filter(|&(a, b)| a != b && a < features.len() && b < features.len())
                .collect(),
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

    let start = Instant::now();
    let pairs = opts.pairs.pairs(&features);
    let matches: Vec<Vec<sherd_sift::FeatureMatch>> = pairs
        .iter()
        .map(|&(a, b)| {
            sherd_sift::match_descriptors(
                &features[a].descriptors,
                &features[b].descriptors,
                &opts.matching,
            )
            .with_context(|| format!("matching {} - {}", images[a].name, images[b].name))
        })
        .collect::<anyhow::Result<_>>()?;
    timings.matching = start.elapsed().as_secs_f64();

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

    let start = Instant::now();
    let verified: Vec<Option<MapperPair>> = pairs
        .par_iter()
        .zip(&matches)
        .map(|(&(a, b), m)| {
            if m.len() < opts.two_view.min_num_inliers {
                return Ok(None);
            }
            let p1: Vec<_> = m
                .iter()
                .map(|x| mapper_images[a].keypoints[x.idx1 as usize])
                .collect();
            let p2: Vec<_> = m
                .iter()
                .map(|x| mapper_images[b].keypoints[x.idx2 as usize])
                .collect();
            let g = estimate_two_view_geometry(
                &cameras[camera_of_image[a]],
                &p1,
                &cameras[camera_of_image[b]],
                &p2,
                opts.calibrated,
                &opts.two_view,
            )
            .with_context(|| format!("verifying {} - {}", images[a].name, images[b].name))?;
            if matches!(
                g.config,
                TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
            ) {
                return Ok(None);
            }
            Ok(Some(MapperPair {
                image1: a,
                image2: b,
                matches: m
                    .iter()
                    .zip(&g.inlier_mask)
                    .filter(|(_, keep)| **keep)
                    .map(|(x, _)| (x.idx1, x.idx2))
                    .collect(),
            }))
        })
        .collect::<anyhow::Result<_>>()?;
    let verified: Vec<MapperPair> = verified.into_iter().flatten().collect();
    timings.verification = start.elapsed().as_secs_f64();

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
        num_matched_pairs: pairs.len(),
        num_verified_pairs,
        timings,
    })
}
