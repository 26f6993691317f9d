//! The sparse chain: SIFT features, matching, two-view verification, incremental mapping.
//!
//! Images in, a reconstruction out; each step is timed and reports progress lines
//! ([`StepLog`]: features per photo, matching and verification per pair and round, mapping at
//! its start and end). Used by `sherd sparse`, `sherd run` and the demo.
//!
//! Memory model. Photos are given as files ([`ImageSource::Path`]) or as grey images already in
//! memory ([`ImageSource::Grey`], the demo and tests). Before anything is decoded, every file's
//! size is read from its header, so that a photo of another size fails at once, naming it. A
//! file is decoded inside the extraction, at the size SIFT needs
//! ([`sherd_sift::grey::read_grey_for_sift`]: a large JPEG with DCT scaling), its features
//! extracted and its pixels dropped: images are extracted in batches of as many images as the
//! thread pool has threads, so at most that many are decoded at once (nested parallelism inside
//! one image's extraction cannot start another image outside the batch). Per image in flight:
//! the file's bytes, the reduced decode and SIFT's scale space at `max_image_size` (the first
//! octave at twice that size dominates: for 3200x2133, about 110 MB per Gaussian level). What
//! stays for the whole chain is the features (keypoints 24 B and descriptors 128 B per feature:
//! about 1.3 MB for 8192 features, 270 MB for 216 photos), the matches of one round of pairs
//! and the verified inlier matches.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector2;
use rayon::prelude::*;
use sherd_io::{Cancelled, Control};
use sherd_raster::{Camera, GeometryError};
use sherd_sfm::ba::BaError;
use sherd_sfm::estimators::{
    estimate_two_view_geometry, EstimatorError, TwoViewConfig, TwoViewGeometryOptions,
};
use sherd_sfm::mapper::{
    run_mapper_models_with, MapperImage, MapperInput, MapperOptions, MapperPair,
};
use sherd_sfm::model::{ImageId, Reconstruction};
use sherd_sift::{
    FeatureMatch, Features, GreyImage, SiftError, SiftExtractionOptions, SiftMatchingOptions,
};

use crate::pipeline::progress::{line, StepLog};

/// Which image pairs are matched.
#[derive(Debug, Clone)]
pub enum PairStrategy {
    /// The default: exhaustive up to `max_exhaustive` images
    /// ([`sherd_sift::pairs::AUTO_MAX_EXHAUSTIVE`]); above, the turntable pairs when the photos'
    /// names give rings of equal size ([`sherd_sift::pairs::rings_from_names`]), else
    /// retrieval; [`SparseOptions::track_rounds`] then find the pairs these miss
    /// ([`sherd_sift::pairs::auto_pairs`]).
    Auto {
        /// Images matched exhaustively up to this many.
        max_exhaustive: usize,
        /// Turntable: neighbours per image in its ring.
        ring_overlap: usize,
        /// Turntable: pairs per image by global image similarity.
        retrieval_neighbors: usize,
    },
    /// All pairs (COLMAP's exhaustive matcher).
    Exhaustive,
    /// Each image with the next `overlap` ones, closing the loop.
    Sequential {
        /// Neighbours per image.
        overlap: usize,
    },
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
        /// Elevation rings, images stored ring by ring in azimuth order.
        rings: usize,
        /// Neighbours per image in its ring.
        ring_overlap: usize,
        /// Pairs per image by global image similarity.
        retrieval_neighbors: usize,
    },
}

impl Default for PairStrategy {
    fn default() -> Self {
        Self::Auto {
            max_exhaustive: sherd_sift::pairs::AUTO_MAX_EXHAUSTIVE,
            ring_overlap: 3,
            retrieval_neighbors: 5,
        }
    }
}

impl PairStrategy {
    /// The pairs to match and what was chosen (in words; "exhaustive" when every pair is
    /// matched); `in_rings[i]` is false for an image outside a turntable's rings.
    fn pairs(
        &self,
        features: &[Features],
        names: &[&str],
        in_rings: &[bool],
    ) -> (Vec<(usize, usize)>, String) {
        use sherd_sift::pairs;
        let n = features.len();
        let exhaustive = || (pairs::exhaustive_pairs(n), "exhaustive".to_string());
        match self {
            Self::Auto {
                max_exhaustive,
                ring_overlap,
                retrieval_neighbors,
            } => {
                let (p, choice) = pairs::auto_pairs(
                    features,
                    names,
                    Some(in_rings),
                    *max_exhaustive,
                    *ring_overlap,
                    *retrieval_neighbors,
                );
                match choice {
                    pairs::AutoChoice::Exhaustive => (p, "exhaustive".into()),
                    other => (p, format!("auto: {other}")),
                }
            }
            Self::Exhaustive => exhaustive(),
            Self::Sequential { overlap } => (
                pairs::sequential_pairs(n, *overlap, true),
                format!("sequential {overlap}"),
            ),
            Self::Retrieval(opts) => (pairs::retrieval_pairs(features, opts), "retrieval".into()),
            Self::List(list) => (
                list.iter()
                    .copied()
                    .filter(|&(a, b)| a != b && a < n && b < n)
                    .collect(),
                "list".into(),
            ),
            Self::Turntable {
                rings,
                ring_overlap,
                retrieval_neighbors,
            } => match pairs::turntable_retrieval_pairs(
                features,
                Some(in_rings),
                *rings,
                *ring_overlap,
                *retrieval_neighbors,
            ) {
                Some(p) => (p, format!("turntable of {rings} rings")),
                None => exhaustive(),
            },
        }
    }
}

/// Default of [`SparseOptions::track_pairs_per_image`].
pub const TRACK_PAIRS_PER_IMAGE: usize = sherd_sift::track_pairs::DEFAULT_PAIRS_PER_IMAGE;

/// Options of the sparse chain. Defaults are COLMAP's, with the automatic pair selection and
/// 3 track rounds of at least 15 shared tracks (as sherd.toml's defaults).
#[derive(Debug, Clone)]
pub struct SparseOptions {
    /// Which image pairs are matched.
    pub pairs: PairStrategy,
    /// SIFT feature extraction options.
    pub extraction: SiftExtractionOptions,
    /// SIFT descriptor matching options.
    pub matching: SiftMatchingOptions,
    /// Two-view geometric verification options.
    pub two_view: TwoViewGeometryOptions,
    /// Incremental mapper options.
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
    /// Predicted pairs per image and round at most: each image's strongest (0: all).
    pub track_pairs_per_image: usize,
}

impl Default for SparseOptions {
    fn default() -> Self {
        Self {
            pairs: PairStrategy::default(),
            extraction: SiftExtractionOptions::default(),
            matching: SiftMatchingOptions::default(),
            two_view: TwoViewGeometryOptions::default(),
            mapper: MapperOptions::default(),
            calibrated: false,
            track_rounds: 3,
            track_min_shared: 15,
            track_pairs_per_image: TRACK_PAIRS_PER_IMAGE,
        }
    }
}

/// Why the sparse chain (photos in, model out) stopped. Each variant keeps its cause as
/// [`std::error::Error::source`], and the message does not repeat it (print the chain, as
/// `{:#}` of an `anyhow::Error` does); a cancellation is [`SparseError::Cancelled`], also found
/// by [`sherd_io::is_cancelled_error`].
#[derive(Debug, thiserror::Error)]
pub enum SparseError {
    /// An option of the chain itself is out of range (the message names it).
    #[error("invalid sparse options: {0}")]
    InvalidOptions(String),
    /// SIFT extraction or matching options are out of range.
    #[error("{what} options")]
    SiftOptions {
        /// "SIFT extraction" or "matching".
        what: &'static str,
        /// What is wrong.
        #[source]
        source: SiftError,
    },
    /// Mapper options are out of range.
    #[error("mapper options")]
    MapperOptions(#[source] BaError),
    /// A camera is unusable (the common one or an image's own).
    #[error("{what}")]
    Camera {
        /// Which camera.
        what: String,
        /// What is wrong with it.
        #[source]
        source: GeometryError,
    },
    /// An image's size does not fit its camera, or changed between its header and its pixels.
    #[error("{image}: {message}")]
    ImageSize {
        /// The image's name.
        image: String,
        /// Both sizes.
        message: String,
    },
    /// Reading an image or extracting or matching its features failed.
    #[error("{what}")]
    Sift {
        /// The step and the image (or pair), e.g. "features of a.jpg".
        what: String,
        /// The cause.
        #[source]
        source: SiftError,
    },
    /// Two-view verification of a pair could not run.
    #[error("verifying {pair}")]
    Verification {
        /// The pair, "a.jpg - b.jpg".
        pair: String,
        /// The cause.
        #[source]
        source: EstimatorError,
    },
    /// Incremental mapping failed.
    #[error("incremental mapping")]
    Mapping(#[source] BaError),
    /// The photo folder could not be listed.
    #[error(transparent)]
    Folder(#[from] crate::pipeline::images::ListError),
    /// The photo folder has no photo, or none whose header can be read.
    #[error("{folder}: {message}")]
    NoPhotos {
        /// The folder.
        folder: String,
        /// What was found.
        message: String,
    },
    /// Stopped through the control ([`Control::cancel`]). Not transparent: the [`Cancelled`]
    /// stays a source, so [`sherd_io::is_cancelled_error`] finds it behind `dyn Error`.
    #[error("the sparse chain stopped")]
    Cancelled(#[from] Cancelled),
}

impl SparseOptions {
    /// Checks every option before any work (the SIFT, matching, two-view and mapper options
    /// included): `sherd sparse` and `sherd run` call it, and `sherd config check` through
    /// [`RunConfig::validate`](crate::pipeline::run::RunConfig::validate).
    pub fn validate(&self) -> Result<(), SparseError> {
        let bad = |m: &str| Err(SparseError::InvalidOptions(m.to_string()));
        self.extraction
            .validate()
            .map_err(|source| SparseError::SiftOptions {
                what: "SIFT extraction",
                source,
            })?;
        self.matching
            .validate()
            .map_err(|source| SparseError::SiftOptions {
                what: "matching",
                source,
            })?;
        self.mapper.validate().map_err(SparseError::MapperOptions)?;
        match &self.pairs {
            PairStrategy::Sequential { overlap } if *overlap == 0 => {
                return bad("sequential pairs need an overlap of at least 1")
            }
            PairStrategy::Turntable {
                rings,
                ring_overlap,
                ..
            } if *rings == 0 || *ring_overlap == 0 => {
                return bad("turntable pairs need at least 1 ring and a ring overlap of at least 1")
            }
            PairStrategy::Auto { ring_overlap, .. } if *ring_overlap == 0 => {
                return bad("auto pairs need a ring overlap of at least 1")
            }
            _ => {}
        }
        if self.track_rounds > 0 && self.track_min_shared == 0 {
            return bad("track_min_shared must be at least 1 when track rounds are run");
        }
        Ok(())
    }
}

/// Where an input image's pixels come from.
pub enum ImageSource {
    /// An image file, decoded when its features are extracted (at the size SIFT needs) and
    /// dropped after.
    Path(PathBuf),
    /// A grey image already in memory (rendered views, tests).
    Grey(GreyImage),
}

/// One input image.
pub struct SparseImage {
    /// The image's name in the model (for a file, its file name).
    pub name: String,
    /// Where its pixels come from.
    pub source: ImageSource,
    /// `None`: the image shares the common camera. `Some`: it has its own camera (e.g. the HSI
    /// pseudo-RGB image), with this initial estimate; its intrinsics are refined like the common
    /// camera's and written to the model as a separate camera.
    pub own_camera: Option<Camera>,
}

impl SparseImage {
    /// An image file, named by its file name, sharing the common camera.
    pub fn from_path(path: impl Into<PathBuf>) -> Self {
        let path = path.into();
        Self {
            name: file_name(&path),
            source: ImageSource::Path(path),
            own_camera: None,
        }
    }

    /// A grey image in memory, sharing the common camera.
    pub fn from_grey(name: impl Into<String>, grey: GreyImage) -> Self {
        Self {
            name: name.into(),
            source: ImageSource::Grey(grey),
            own_camera: None,
        }
    }

    /// The same image with its own camera (initial estimate `camera`).
    pub fn with_camera(mut self, camera: Camera) -> Self {
        self.own_camera = Some(camera);
        self
    }

    /// Width and height; for a file, from its header only.
    pub fn dimensions(&self) -> Result<(u32, u32), SiftError> {
        match &self.source {
            ImageSource::Path(p) => Ok(sherd_sift::grey::image_dimensions(p)?),
            ImageSource::Grey(g) => Ok((g.width as u32, g.height as u32)),
        }
    }

    /// Features, keypoints in the full-size pixel frame. An image with its own camera (the
    /// HSI pseudo-RGB image) keeps the fixed peak threshold: on the demo the adaptive one gave
    /// its dim image noise keypoints and the HSI pose 0.023 deg instead of 0.014.
    pub(crate) fn extract(
        &self,
        opts: &SiftExtractionOptions,
    ) -> Result<(Features, u32, u32), SiftError> {
        let fixed;
        let opts = if self.own_camera.is_some() && opts.adaptive_min_num_features > 0 {
            fixed = SiftExtractionOptions {
                adaptive_min_num_features: 0,
                ..opts.clone()
            };
            &fixed
        } else {
            opts
        };
        match &self.source {
            ImageSource::Path(p) => Ok(sherd_sift::extract_file_sized(p, None, opts)?),
            ImageSource::Grey(g) => Ok((
                sherd_sift::extract_grey(g, opts)?,
                g.width as u32,
                g.height as u32,
            )),
        }
    }
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Checks that the images sharing the common camera have its size, and the others their own
/// camera's, before anything is decoded; the error names the image and both sizes.
fn check_sizes(images: &[SparseImage], camera: &Camera) -> Result<Vec<(u32, u32)>, SparseError> {
    let sizes: Vec<(u32, u32)> = images
        .par_iter()
        .map(|img| {
            img.dimensions().map_err(|source| SparseError::Sift {
                what: format!("cannot read the size of {}", img.name),
                source,
            })
        })
        .collect::<Result<_, _>>()?;
    let reference = images
        .iter()
        .zip(&sizes)
        .find(|(img, &s)| img.own_camera.is_none() && s == (camera.width, camera.height))
        .map(|(img, _)| img.name.as_str())
        .unwrap_or("the initial camera");
    for (img, &(w, h)) in images.iter().zip(&sizes) {
        match &img.own_camera {
            None if (w, h) != (camera.width, camera.height) => {
                return Err(SparseError::ImageSize {
                    image: img.name.clone(),
                    message: format!(
                        "size {w}x{h} differs from {}x{} ({reference}); the photos of an \
                         artefact share one camera",
                        camera.width, camera.height
                    ),
                })
            }
            Some(own) if (w, h) != (own.width, own.height) => {
                return Err(SparseError::ImageSize {
                    image: img.name.clone(),
                    message: format!(
                        "size {w}x{h} differs from its camera's {}x{}",
                        own.width, own.height
                    ),
                })
            }
            _ => {}
        }
    }
    Ok(sizes)
}

/// Features of every image, in input order, decoding at most one image per thread at a time.
fn extract_all(
    images: &[SparseImage],
    sizes: &[(u32, u32)],
    opts: &SiftExtractionOptions,
    control: &Control,
) -> Result<Vec<Features>, SparseError> {
    let log = StepLog::controlled("sparse", "features", images.len(), control);
    let batch = rayon::current_num_threads().max(1);
    let mut features = Vec::with_capacity(images.len());
    for (chunk, chunk_sizes) in images.chunks(batch).zip(sizes.chunks(batch)) {
        let done: Vec<Features> = chunk
            .par_iter()
            .zip(chunk_sizes)
            .map(|(img, &size)| {
                control.check()?;
                let (f, w, h) = img.extract(opts).map_err(|source| SparseError::Sift {
                    what: format!("features of {}", img.name),
                    source,
                })?;
                // The header said otherwise (a file that changed under us).
                if (w, h) != size {
                    return Err(SparseError::ImageSize {
                        image: img.name.clone(),
                        message: format!(
                            "decoded to {w}x{h}, its header says {}x{}",
                            size.0, size.1
                        ),
                    });
                }
                log.tick(1);
                Ok(f)
            })
            .collect::<Result<_, SparseError>>()?;
        features.extend(done);
    }
    Ok(features)
}

/// Seconds spent in each step.
#[derive(Debug, Clone, Copy, Default)]
pub struct SparseTimings {
    /// Feature extraction, in seconds.
    pub extraction: f64,
    /// Descriptor matching, in seconds.
    pub matching: f64,
    /// Two-view verification, in seconds.
    pub verification: f64,
    /// Incremental mapping, in seconds.
    pub mapping: f64,
}

/// The result: the reconstruction, the features (in input order) and the timings.
pub struct SparseResult {
    /// The largest model (all images unregistered when nothing could be initialised).
    pub reconstruction: Reconstruction,
    /// Further models, largest first, when the view graph falls apart (COLMAP's multiple
    /// models); empty when one model holds everything.
    pub other_models: Vec<Reconstruction>,
    /// Every image's features, in input order (keypoints in full-size pixels).
    pub features: Vec<Features>,
    /// Image pairs matched.
    pub num_matched_pairs: usize,
    /// Matched pairs that passed two-view verification.
    pub num_verified_pairs: usize,
    /// The pair selection used, in words (what [`PairStrategy::Auto`] chose).
    pub pair_selection: String,
    /// Seconds spent in each step.
    pub timings: SparseTimings,
}

/// The photos of a folder as the chain's input, with the common camera's initial estimate.
pub struct FolderPhotos {
    /// One image per readable photo, in name order (decoded only when extracted).
    pub images: Vec<SparseImage>,
    /// COLMAP's initial camera for the first readable photo's size ([`default_camera`]).
    pub camera: Camera,
    /// Photos whose header could not be read (path and reason): skipped, the others go on.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Lists the photos of `dir` ([`crate::pipeline::images::list_photos`]) and reads their
/// headers only: `sherd sparse --images DIR` and the Python `reconstruct` start here. Errors
/// when the folder has no photo or none is readable.
pub fn photos_from_folder(dir: &Path) -> Result<FolderPhotos, SparseError> {
    let paths = crate::pipeline::images::list_photos(dir)?;
    let no_photos = |message: &str| SparseError::NoPhotos {
        folder: dir.display().to_string(),
        message: message.to_string(),
    };
    if paths.is_empty() {
        return Err(no_photos("no JPEG, PNG or TIFF images"));
    }
    let mut images = Vec::new();
    let mut skipped = Vec::new();
    let mut size = None;
    for path in &paths {
        match sherd_sift::grey::image_dimensions(path) {
            Ok(s) => {
                size.get_or_insert(s);
                images.push(SparseImage::from_path(path));
            }
            Err(e) => skipped.push((path.clone(), e.to_string())),
        }
    }
    let Some((w, h)) = size else {
        return Err(no_photos("no readable image"));
    };
    Ok(FolderPhotos {
        images,
        camera: default_camera(w, h),
        skipped,
    })
}

/// COLMAP's initial camera when nothing is known ([`Camera::colmap_default`]).
pub fn default_camera(width: u32, height: u32) -> Camera {
    Camera::colmap_default(width, height)
}

/// Runs the chain. Images share one camera (`camera` is its initial estimate) unless they carry
/// their own ([`SparseImage::own_camera`]).
pub fn run_sparse(
    images: &[SparseImage],
    camera: &Camera,
    opts: &SparseOptions,
) -> Result<SparseResult, SparseError> {
    run_sparse_with(images, camera, opts, &Control::default())
}

/// As [`run_sparse`], reporting progress events to `control` (features per image, pairs
/// matched and verified per round, images registered) and checking it between images, pairs
/// and registrations: once [`Control::cancel`] is called the chain returns
/// [`SparseError::Cancelled`] within about one unit of work (one image's extraction at most).
pub fn run_sparse_with(
    images: &[SparseImage],
    camera: &Camera,
    opts: &SparseOptions,
    control: &Control,
) -> Result<SparseResult, SparseError> {
    let mut timings = SparseTimings::default();
    opts.validate()?;
    camera.validate().map_err(|source| SparseError::Camera {
        what: "the photos' camera".into(),
        source,
    })?;
    let sizes = check_sizes(images, camera)?;
    let start = Instant::now();
    let features = extract_all(images, &sizes, &opts.extraction, control)?;
    timings.extraction = start.elapsed().as_secs_f64();

    // Camera 0 is the common one; each image with its own camera adds one.
    let mut cameras = vec![camera.clone()];
    let mut camera_of_image = Vec::with_capacity(images.len());
    for img in images {
        match &img.own_camera {
            Some(own) => {
                own.validate().map_err(|source| SparseError::Camera {
                    what: format!("camera of {}", img.name),
                    source,
                })?;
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

    let match_pairs =
        |pairs: &[(usize, usize)], round: usize| -> Result<Vec<Vec<FeatureMatch>>, SparseError> {
            let log = StepLog::controlled(
                "sparse",
                &format!("matching, round {round}"),
                pairs.len(),
                control,
            );
            // Pairs in parallel too: each pair's packing and merges are serial.
            pairs
                .par_iter()
                .map(|&(a, b)| {
                    control.check()?;
                    let m = sherd_sift::match_descriptors(
                        &features[a].descriptors,
                        &features[b].descriptors,
                        &opts.matching,
                    )
                    .map_err(|source| SparseError::Sift {
                        what: format!("matching {} - {}", images[a].name, images[b].name),
                        source,
                    });
                    log.tick(1);
                    m
                })
                .collect()
        };
    let verify_pairs = |pairs: &[(usize, usize)],
                        matches: &[Vec<FeatureMatch>],
                        round: usize|
     -> Result<Vec<MapperPair>, SparseError> {
        let log = StepLog::controlled(
            "sparse",
            &format!("verification, round {round}"),
            pairs.len(),
            control,
        );
        let verified: Vec<Option<MapperPair>> = pairs
            .par_iter()
            .zip(matches)
            .map(|(&(a, b), m)| {
                control.check()?;
                let v = verify_pair(
                    &cameras[camera_of_image[a]],
                    &mapper_images[a].keypoints,
                    &cameras[camera_of_image[b]],
                    &mapper_images[b].keypoints,
                    (a, b),
                    m,
                    opts,
                )
                .map_err(|source| SparseError::Verification {
                    pair: format!("{} - {}", images[a].name, images[b].name),
                    source,
                });
                log.tick(1);
                v
            })
            .collect::<Result<_, SparseError>>()?;
        Ok(verified.into_iter().flatten().collect())
    };

    let in_rings: Vec<bool> = images.iter().map(|i| i.own_camera.is_none()).collect();
    let names: Vec<&str> = images.iter().map(|i| i.name.as_str()).collect();
    let (mut batch, pair_selection) = opts.pairs.pairs(&features, &names, &in_rings);
    // Exhaustive matching has nothing left to predict.
    let track_rounds = if pair_selection == "exhaustive" {
        0
    } else {
        opts.track_rounds
    };
    line(&format!(
        "sparse: pairs: {pair_selection}, {} pairs, {track_rounds} track rounds",
        batch.len()
    ));
    let mut tested: HashSet<(usize, usize)> = batch.iter().copied().collect();
    let mut verified: Vec<MapperPair> = Vec::new();
    let num_features: Vec<usize> = features.iter().map(|f| f.keypoints.len()).collect();
    for round in 0..=track_rounds {
        let start = Instant::now();
        let matches = match_pairs(&batch, round)?;
        timings.matching += start.elapsed().as_secs_f64();
        let start = Instant::now();
        verified.extend(verify_pairs(&batch, &matches, round)?);
        drop(matches);
        timings.verification += start.elapsed().as_secs_f64();
        if round == track_rounds {
            break;
        }
        let predicted = sherd_sift::track_pairs::pairs_from_tracks(
            &num_features,
            verified
                .iter()
                .map(|p| ((p.image1, p.image2), p.matches.iter().copied())),
            &tested,
            opts.track_min_shared,
            opts.track_pairs_per_image,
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
    line(&format!(
        "sparse: mapping {} images, {num_verified_pairs} verified pairs",
        input.images.len()
    ));
    let models = match run_mapper_models_with(&input, &opts.mapper, control) {
        Ok(models) => models,
        Err(BaError::Cancelled(c)) => return Err(c.into()),
        Err(e) => return Err(SparseError::Mapping(e)),
    };
    if let Some(report) = models.first().and_then(|m| m.principal_point.as_ref()) {
        line(&format!("sparse: {report}"));
    }
    let mut models = models.into_iter().map(|m| m.reconstruction);
    let reconstruction = match models.next() {
        Some(first) => first,
        None => sherd_sfm::mapper::unregistered_reconstruction(&input),
    };
    timings.mapping = start.elapsed().as_secs_f64();
    line(&format!(
        "sparse: mapping registered {}/{} images ({})",
        reconstruction.num_registered_images(),
        reconstruction.images.len(),
        crate::pipeline::progress::format_seconds(timings.mapping)
    ));
    Ok(SparseResult {
        reconstruction,
        other_models: models.collect(),
        features,
        num_matched_pairs: tested.len(),
        num_verified_pairs,
        pair_selection,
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
    images: (usize, usize),
    matches: &[FeatureMatch],
    opts: &SparseOptions,
) -> Result<Option<MapperPair>, EstimatorError> {
    Ok(verify_pair_config(
        camera1, keypoints1, camera2, keypoints2, images, matches, opts,
    )?
    .map(|(_, pair)| pair))
}

/// As [`verify_pair`], with the configuration of the verified geometry (what a COLMAP database
/// stores beside the inliers).
pub(crate) fn verify_pair_config(
    camera1: &Camera,
    keypoints1: &[Vector2<f64>],
    camera2: &Camera,
    keypoints2: &[Vector2<f64>],
    (image1, image2): (usize, usize),
    matches: &[FeatureMatch],
    opts: &SparseOptions,
) -> Result<Option<(TwoViewConfig, MapperPair)>, EstimatorError> {
    if matches.len() < opts.two_view.min_num_inliers {
        return Ok(None);
    }
    let g = estimate_two_view_geometry(
        camera1,
        keypoints1,
        camera2,
        keypoints2,
        matches,
        opts.calibrated,
        &opts.two_view,
    )?;
    if matches!(
        g.config,
        TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
    ) {
        return Ok(None);
    }
    let pair = MapperPair {
        image1,
        image2,
        matches: g.inlier_matches.iter().map(|x| (x.idx1, x.idx2)).collect(),
    };
    Ok(Some((g.config, pair)))
}
