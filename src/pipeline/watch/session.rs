//! A sparse model grown photo by photo, its work kept on disk as it is done.
//!
//! State on disk (`OUT/watch/`), each write atomic:
//! - `database.db`: a COLMAP database, one transaction per photo: its image row, keypoints,
//!   descriptors, the raw matches of every pair tested with it (what is tested) and the
//!   two-view geometries of those that verified. A photo is in it whole or not at all.
//! - `photos.json`: each photo's file fingerprint (size, modification time, SHA-256), to tell
//!   a replaced photo from one seen before; `failed.json`: photos that could not be read.
//! - `model/` + `growth.json`: the model after the last photo and where its growth stands.
//!   Written after the database; on a restart a model older than the database is simply grown
//!   with the photos it lacks (no extraction or matching is redone).
//!
//! Pairs of a new photo: the previous `sequential` arrivals (a turntable's neighbours), then
//! the photos that share tracks with it through those (track rounds, as the batch chain), and
//! once it is registered, the registered photos looking the same way (the next ring at the same
//! azimuth, the loop closure). A photo that does not register waits and is tried again after
//! every later photo; at the end, each one still waiting is matched with every registered photo.
//!
//! Memory: the features of every photo (about 1.3 MB per photo at 8192 features), the verified
//! matches and the model; photos are decoded one at a time, at the size SIFT needs.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::Vector2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sherd_io::Control;
use sherd_raster::Camera;
use sherd_sfm::ba::BaError;
use sherd_sfm::database::{Database, DbCamera, DbImage, TwoViewConfig, TwoViewGeometry};
use sherd_sfm::mapper::{continue_model, MapperImage, MapperInput, MapperPair, ModelGrowth};
use sherd_sfm::model::{read_model, write_model, CameraId, ImageId, ModelFormat, Reconstruction};
use sherd_sift::{FeatureMatch, Features};

use crate::pipeline::sparse::{verify_pair_config, SparseImage, SparseOptions};

/// Previous arrivals each new photo is matched with.
pub const SEQUENTIAL_OVERLAP: usize = 3;
/// Registered photos, nearest in viewing direction, a registered photo is matched with.
pub const VIEW_NEIGHBOURS: usize = 6;
/// Largest angle between viewing directions of a view neighbour (degrees).
pub const VIEW_NEIGHBOUR_MAX_DEG: f64 = 40.0;

/// A photo's file fingerprint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// Bytes.
    pub len: u64,
    /// Modification time, nanoseconds since the epoch.
    pub modified_ns: u128,
    /// SHA-256 of the content, hex.
    pub sha256: String,
}

impl Fingerprint {
    /// Size and time only (cheap; the hash is read when they change).
    pub fn quick(path: &Path) -> anyhow::Result<(u64, u128)> {
        let meta =
            std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
        let modified_ns = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        Ok((meta.len(), modified_ns))
    }

    /// Size, time and content hash.
    pub fn of(path: &Path) -> anyhow::Result<Self> {
        let (len, modified_ns) = Self::quick(path)?;
        Ok(Self {
            len,
            modified_ns,
            sha256: crate::pipeline::run::stage::hash_file(path)?,
        })
    }
}

/// What became of one photo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PhotoState {
    /// In the model.
    Registered,
    /// Extracted and matched, not registered yet.
    Waiting,
}

/// One photo of the session.
pub struct Photo {
    /// File name (the model's image name).
    pub name: String,
    /// Where it was read.
    pub path: PathBuf,
    /// Camera index (0: the common camera).
    pub camera: usize,
    /// Its features (keypoints in full-size pixels).
    pub features: Features,
}

/// Seconds spent on one photo.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PhotoTimings {
    /// Decoding and SIFT.
    pub features: f64,
    /// Matching and verification of all its pairs.
    pub matching: f64,
    /// Growing the model.
    pub mapping: f64,
    /// Writing the database, model and status.
    pub saving: f64,
}

impl PhotoTimings {
    /// All of it.
    pub fn total(&self) -> f64 {
        self.features + self.matching + self.mapping + self.saving
    }
}

/// What adding a photo did.
#[derive(Debug, Clone)]
pub enum Added {
    /// Extracted, matched, the model grown (or waiting for neighbours).
    New {
        /// Pairs tested and verified with it.
        tested: usize,
        /// Of which verified.
        verified: usize,
        /// Images registered by this step (the photo itself and waiting ones).
        registered: Vec<String>,
        /// Time per step.
        timings: PhotoTimings,
    },
    /// Seen before with the same content: nothing to do.
    Unchanged,
}

#[derive(Serialize, Deserialize, Default)]
struct GrowthFile {
    order: Vec<u32>,
    initial_pair: Option<(u32, u32)>,
    last_global: (usize, usize),
    /// Photos in the database when the model was written.
    photos: usize,
}

/// The session: photos, matches and the model, backed by `OUT/watch/`.
pub struct WatchSession {
    dir: PathBuf,
    db: Database,
    opts: SparseOptions,
    cameras: Vec<Camera>,
    prior_focal: Vec<bool>,
    photos: Vec<Photo>,
    by_name: HashMap<String, usize>,
    fingerprints: BTreeMap<String, Fingerprint>,
    failed: BTreeMap<String, (Fingerprint, String)>,
    verified: BTreeMap<(usize, usize), Vec<(u32, u32)>>,
    /// Per photo: the photos it has verified pairs with.
    partners: Vec<BTreeSet<usize>>,
    tested: HashSet<(usize, usize)>,
    model: Reconstruction,
    growth: ModelGrowth,
}

/// A tested pair and its verified inlier matches (`None`: it did not verify).
type PairResult = ((usize, usize), Option<Vec<(u32, u32)>>);

fn id_of(index: usize) -> ImageId {
    ImageId(index as u32 + 1)
}

fn key(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

impl WatchSession {
    /// Opens (or starts) the session in `dir` for photos of the common camera `camera` (its
    /// initial estimate; `known`: treat its intrinsics as known). A session started with
    /// another camera is refused: its features and model belong to other photos.
    pub fn open(
        dir: &Path,
        camera: &Camera,
        opts: &SparseOptions,
        control: &Control,
    ) -> anyhow::Result<Self> {
        opts.validate()?;
        camera.validate().context("the photos' camera")?;
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let db_path = dir.join("database.db");
        let db = Database::open_or_create(&db_path)?;
        let mut session = Self {
            dir: dir.to_path_buf(),
            db,
            opts: opts.clone(),
            cameras: vec![camera.clone()],
            prior_focal: vec![true],
            photos: Vec::new(),
            by_name: HashMap::new(),
            fingerprints: read_json(&dir.join("photos.json"))?.unwrap_or_default(),
            failed: read_json(&dir.join("failed.json"))?.unwrap_or_default(),
            verified: BTreeMap::new(),
            partners: Vec::new(),
            tested: HashSet::new(),
            model: Reconstruction::new(),
            growth: ModelGrowth::default(),
        };
        session.load(camera, control)?;
        Ok(session)
    }

    /// Reads back what an earlier run of the session stored.
    fn load(&mut self, camera: &Camera, control: &Control) -> anyhow::Result<()> {
        let db_path = self.dir.join("database.db");
        let cameras = self.db.cameras()?;
        match cameras.first() {
            None => {
                self.db.write_camera(&DbCamera {
                    id: CameraId(1),
                    camera: camera.clone(),
                    prior_focal_length: true,
                })?;
                return Ok(());
            }
            Some(first) if first.camera != *camera => anyhow::bail!(
                "{}: this watch session was started for a {}x{} {} camera with parameters \
                 {:?}, not {}x{} {:?}; use another output folder or remove {}",
                db_path.display(),
                first.camera.width,
                first.camera.height,
                first.camera.model.name(),
                first.camera.params,
                camera.width,
                camera.height,
                camera.params,
                self.dir.display()
            ),
            Some(_) => {}
        }
        for c in cameras.iter().skip(1) {
            self.cameras.push(c.camera.clone());
            self.prior_focal
                .push(c.prior_focal_length || self.opts.calibrated);
        }
        let mut images = self.db.images()?;
        images.sort_by_key(|i| i.id.0);
        for (index, image) in images.iter().enumerate() {
            if image.id != id_of(index) {
                anyhow::bail!(
                    "{}: image ids are not 1..{} as this session writes them",
                    db_path.display(),
                    images.len()
                );
            }
            let features = Features {
                keypoints: self.db.read_keypoints(image.id)?,
                descriptors: self.db.read_descriptors(image.id)?,
            };
            let camera = image.camera_id.0 as usize - 1;
            if camera >= self.cameras.len() {
                anyhow::bail!("{}: image {} has no camera", db_path.display(), image.name);
            }
            self.by_name.insert(image.name.clone(), index);
            self.photos.push(Photo {
                name: image.name.clone(),
                path: PathBuf::new(),
                camera,
                features,
            });
        }
        for (a, b) in self.db.match_pairs()? {
            self.tested.insert(key(a.0 as usize - 1, b.0 as usize - 1));
        }
        self.partners = vec![BTreeSet::new(); self.photos.len()];
        let mut stored = Vec::new();
        for (a, b, g) in self.db.two_view_geometries()? {
            if usable(g.config) {
                let pair = (a.0 as usize - 1, b.0 as usize - 1);
                if pair.1 >= self.photos.len() {
                    anyhow::bail!("{}: a pair refers to a missing image", db_path.display());
                }
                let m = g.inlier_matches.iter().map(|m| (m.idx1, m.idx2)).collect();
                stored.push((pair, Some(m)));
            }
        }
        self.record(&stored);
        // The model as last saved, if it is of these photos; else grown anew from the matches.
        let growth: Option<GrowthFile> = read_json(&self.dir.join("growth.json"))?;
        if let Some(g) = growth.filter(|g| g.photos <= self.photos.len()) {
            if let Ok(model) = read_model(&self.dir.join("model")) {
                self.model = model;
                self.growth = ModelGrowth {
                    order: g.order.into_iter().map(ImageId).collect(),
                    initial_pair: g.initial_pair.map(|(a, b)| (ImageId(a), ImageId(b))),
                    last_global: g.last_global,
                };
            }
        }
        if !self.photos.is_empty() {
            self.grow(control, false)?;
        }
        Ok(())
    }

    /// The common camera's initial estimate.
    pub fn common_camera(&self) -> &Camera {
        &self.cameras[0]
    }

    /// The options, as text (to tell whether a run asks for the same ones).
    pub fn options_text(&self) -> String {
        format!("{:?}", self.opts)
    }

    /// The photos so far, in arrival order.
    pub fn photos(&self) -> &[Photo] {
        &self.photos
    }

    /// Photos that could not be read, with the reason.
    pub fn failed(&self) -> impl Iterator<Item = (&str, &str)> {
        self.failed
            .iter()
            .map(|(n, (_, why))| (n.as_str(), why.as_str()))
    }

    /// The current model (every photo listed, registered or not).
    pub fn model(&self) -> &Reconstruction {
        &self.model
    }

    /// Each photo's state, in arrival order.
    pub fn states(&self) -> Vec<(&str, PhotoState)> {
        self.photos
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let registered = self
                    .model
                    .images
                    .get(&id_of(i))
                    .is_some_and(|im| im.registered);
                let state = if registered {
                    PhotoState::Registered
                } else {
                    PhotoState::Waiting
                };
                (p.name.as_str(), state)
            })
            .collect()
    }

    /// Whether `path` (named `name`) holds what the session already has under that name.
    pub fn is_known(&self, name: &str, path: &Path) -> bool {
        let Ok((len, modified_ns)) = Fingerprint::quick(path) else {
            return false;
        };
        let same = |f: &Fingerprint| f.len == len && f.modified_ns == modified_ns;
        self.fingerprints.get(name).is_some_and(same)
            || self.failed.get(name).is_some_and(|(f, _)| same(f))
    }

    /// Records a photo that could not be read before it reached [`add`](Self::add) (its
    /// header, say): reported in the status, not read again until its file changes.
    pub fn mark_failed(&mut self, name: &str, path: &Path, reason: &str) -> anyhow::Result<()> {
        let fingerprint = Fingerprint::of(path)?;
        self.failed
            .insert(name.to_string(), (fingerprint, reason.to_string()));
        write_json(&self.dir.join("failed.json"), &self.failed)
    }

    /// Adds a photo (or the new content of a photo seen before): features, pairs, the model
    /// grown. `own_camera`: the photo's own camera (other intrinsics), else the common one.
    /// A photo that cannot be read is recorded as failed (retried when its file changes) and
    /// the error returned; the session goes on.
    pub fn add(
        &mut self,
        image: &SparseImage,
        path: &Path,
        control: &Control,
    ) -> anyhow::Result<Added> {
        let fingerprint = Fingerprint::of(path)?;
        if self.fingerprints.get(&image.name) == Some(&fingerprint) {
            return Ok(Added::Unchanged);
        }
        if let Some((f, why)) = self.failed.get(&image.name) {
            if *f == fingerprint {
                anyhow::bail!("{why} (the file has not changed since)");
            }
        }
        let mut timings = PhotoTimings::default();
        let start = Instant::now();
        let extracted = self.extract(image);
        let (features, camera) = match extracted {
            Ok(x) => x,
            Err(e) => {
                self.failed
                    .insert(image.name.clone(), (fingerprint, format!("{e:#}")));
                write_json(&self.dir.join("failed.json"), &self.failed)?;
                return Err(e);
            }
        };
        timings.features = start.elapsed().as_secs_f64();
        self.failed.remove(&image.name);
        let index = match self.by_name.get(&image.name) {
            Some(&i) => {
                self.forget(i);
                self.photos[i] = Photo {
                    name: image.name.clone(),
                    path: path.to_path_buf(),
                    camera,
                    features,
                };
                i
            }
            None => {
                let i = self.photos.len();
                self.by_name.insert(image.name.clone(), i);
                self.partners.push(BTreeSet::new());
                self.photos.push(Photo {
                    name: image.name.clone(),
                    path: path.to_path_buf(),
                    camera,
                    features,
                });
                i
            }
        };
        let start = Instant::now();
        let pairs = self.first_pairs(index);
        let mut results = self.match_and_verify(&pairs, control)?;
        self.record(&results);
        for _ in 0..self.opts.track_rounds {
            let predicted = self.track_pairs(index);
            if predicted.is_empty() {
                break;
            }
            let more = self.match_and_verify(&predicted, control)?;
            self.record(&more);
            results.extend(more);
        }
        timings.matching = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let before: HashSet<ImageId> = self.growth.order.iter().copied().collect();
        self.grow(control, false)?;
        timings.mapping = start.elapsed().as_secs_f64();
        // Registered: its view neighbours too (pairs no ordering or track predicted). Their
        // matches join the model at the next photo's growth (or the finish): growing twice
        // per photo doubled the mapping time.
        if self.is_registered(index) {
            let start = Instant::now();
            let near = self.view_neighbours(index);
            let more = self.match_and_verify(&near, control)?;
            self.record(&more);
            results.extend(more);
            timings.matching += start.elapsed().as_secs_f64();
        }
        let start = Instant::now();
        self.save_photo(index, &results, fingerprint)?;
        timings.saving = start.elapsed().as_secs_f64();
        let registered = self
            .growth
            .order
            .iter()
            .filter(|id| !before.contains(id))
            .filter_map(|id| self.photos.get(id.0 as usize - 1).map(|p| p.name.clone()))
            .collect();
        Ok(Added::New {
            tested: results.len(),
            verified: results.iter().filter(|(_, v)| v.is_some()).count(),
            registered,
            timings,
        })
    }

    /// Features of a photo, and its camera (a new one when it has its own).
    fn extract(&mut self, image: &SparseImage) -> anyhow::Result<(Features, usize)> {
        let (w, h) = image
            .dimensions()
            .with_context(|| format!("cannot read the size of {}", image.name))?;
        let camera = match &image.own_camera {
            None => {
                let common = &self.cameras[0];
                if (w, h) != (common.width, common.height) {
                    anyhow::bail!(
                        "{}: size {w}x{h} differs from the capture's {}x{}; give it its own camera",
                        image.name,
                        common.width,
                        common.height
                    );
                }
                0
            }
            Some(own) => {
                if (w, h) != (own.width, own.height) {
                    anyhow::bail!(
                        "{}: size {w}x{h} differs from its camera's {}x{}",
                        image.name,
                        own.width,
                        own.height
                    );
                }
                own.validate()
                    .with_context(|| format!("camera of {}", image.name))?;
                // A replaced photo keeps its camera slot when it is the same camera.
                match self
                    .by_name
                    .get(&image.name)
                    .map(|&i| self.photos[i].camera)
                    .filter(|&c| c > 0 && self.cameras[c] == *own)
                {
                    Some(c) => c,
                    None => {
                        self.cameras.push(own.clone());
                        self.prior_focal.push(self.opts.calibrated);
                        self.cameras.len() - 1
                    }
                }
            }
        };
        let (features, fw, fh) = image
            .extract(&self.opts.extraction)
            .with_context(|| format!("features of {}", image.name))?;
        if (fw, fh) != (w, h) {
            anyhow::bail!(
                "{}: decoded to {fw}x{fh}, its header says {w}x{h}",
                image.name
            );
        }
        Ok((features, camera))
    }

    /// Drops what the session knew of photo `i` (its content changed).
    fn forget(&mut self, i: usize) {
        self.verified.retain(|&(a, b), _| a != i && b != i);
        for j in std::mem::take(&mut self.partners[i]) {
            self.partners[j].remove(&i);
        }
        self.tested.retain(|&(a, b)| a != i && b != i);
        let id = id_of(i);
        if let Some(image) = self.model.images.get_mut(&id) {
            image.registered = false;
            image.points2d.clear();
        }
        for point in self.model.points3d.values_mut() {
            point.track.retain(|e| e.image_id != id);
        }
        self.model.points3d.retain(|_, p| p.track.len() >= 2);
        self.growth.order.retain(|x| *x != id);
        if self
            .growth
            .initial_pair
            .is_some_and(|(a, b)| a == id || b == id)
        {
            self.growth.initial_pair = None;
        }
    }

    fn is_registered(&self, i: usize) -> bool {
        self.model
            .images
            .get(&id_of(i))
            .is_some_and(|im| im.registered)
    }

    /// The previous arrivals of photo `i` (all photos for one with its own camera, which is no
    /// part of the turntable's order).
    fn first_pairs(&self, i: usize) -> Vec<(usize, usize)> {
        let others = (0..self.photos.len()).filter(|&j| j != i);
        let chosen: Vec<usize> = if self.photos[i].camera > 0 {
            others.collect()
        } else {
            others
                .filter(|&j| j < i || self.photos[j].camera > 0)
                .filter(|&j| j + SEQUENTIAL_OVERLAP >= i || self.photos[j].camera > 0)
                .collect()
        };
        chosen
            .into_iter()
            .map(|j| key(i, j))
            .filter(|p| !self.tested.contains(p))
            .collect()
    }

    /// Untested pairs of photo `i` with the photos that share at least `track_min_shared` of
    /// its features through one verified photo in between (`i - j - k`: k sees the same
    /// tracks), strongest first, at most `track_pairs_per_image`. Linear in the matches of
    /// i's partners, not in all matches (the whole track graph at every photo grew with the
    /// capture: 3 s a photo at 190 photos).
    fn track_pairs(&self, i: usize) -> Vec<(usize, usize)> {
        let mut shared: HashMap<usize, HashSet<u32>> = HashMap::new();
        for &j in &self.partners[i] {
            // j's feature -> i's feature.
            let through: HashMap<u32, u32> =
                self.matches_of(i, j).map(|(fi, fj)| (fj, fi)).collect();
            for &k in &self.partners[j] {
                if k == i || self.tested.contains(&key(i, k)) {
                    continue;
                }
                let seen = shared.entry(k).or_default();
                for (fj, _) in self.matches_of(j, k) {
                    if let Some(&fi) = through.get(&fj) {
                        seen.insert(fi);
                    }
                }
            }
        }
        let mut ranked: Vec<(usize, usize)> = shared
            .into_iter()
            .map(|(k, f)| (f.len(), k))
            .filter(|(n, _)| *n >= self.opts.track_min_shared.max(1))
            .collect();
        ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        ranked
            .into_iter()
            .take(self.opts.track_pairs_per_image.max(1))
            .map(|(_, k)| key(i, k))
            .collect()
    }

    /// The verified matches of `a` and `b` as (feature of a, feature of b).
    fn matches_of(&self, a: usize, b: usize) -> impl Iterator<Item = (u32, u32)> + '_ {
        let flip = a > b;
        self.verified
            .get(&key(a, b))
            .into_iter()
            .flatten()
            .map(move |&(x, y)| if flip { (y, x) } else { (x, y) })
    }

    /// Registered photos whose viewing direction is nearest to photo `i`'s, untested with it.
    fn view_neighbours(&self, i: usize) -> Vec<(usize, usize)> {
        let axis = |j: usize| {
            self.model
                .images
                .get(&id_of(j))
                .filter(|im| im.registered)
                .map(|im| im.cam_from_world.rotation.inverse() * nalgebra::Vector3::z())
        };
        let Some(own) = axis(i) else {
            return Vec::new();
        };
        let max = VIEW_NEIGHBOUR_MAX_DEG.to_radians();
        let mut near: Vec<(f64, usize)> = (0..self.photos.len())
            .filter(|&j| j != i && !self.tested.contains(&key(i, j)))
            .filter_map(|j| Some((own.angle(&axis(j)?), j)))
            .filter(|(angle, _)| *angle <= max)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.into_iter()
            .take(VIEW_NEIGHBOURS)
            .map(|(_, j)| key(i, j))
            .collect()
    }

    /// Matches and verifies pairs in parallel: per pair the raw matches' inliers, or `None`.
    fn match_and_verify(
        &self,
        pairs: &[(usize, usize)],
        control: &Control,
    ) -> anyhow::Result<Vec<PairResult>> {
        let (photos, cameras, opts) = (&self.photos, &self.cameras, &self.opts);
        let keypoints = |i: usize| -> Vec<Vector2<f64>> {
            photos[i]
                .features
                .keypoints
                .iter()
                .map(|k| Vector2::new(k.x as f64, k.y as f64))
                .collect()
        };
        pairs
            .par_iter()
            .map(|&(a, b)| {
                control.check()?;
                let (pa, pb) = (&photos[a], &photos[b]);
                let m = sherd_sift::match_descriptors(
                    &pa.features.descriptors,
                    &pb.features.descriptors,
                    &opts.matching,
                )
                .with_context(|| format!("matching {} - {}", pa.name, pb.name))?;
                let v = verify_pair_config(
                    &cameras[pa.camera],
                    &keypoints(a),
                    &cameras[pb.camera],
                    &keypoints(b),
                    (a, b),
                    &m,
                    opts,
                )
                .with_context(|| format!("verifying {} - {}", pa.name, pb.name))?;
                Ok(((a, b), v.map(|(_, p)| p.matches)))
            })
            .collect()
    }

    /// Takes tested pairs into the session (not yet on disk).
    fn record(&mut self, results: &[PairResult]) {
        for (pair, verified) in results {
            self.tested.insert(*pair);
            if let Some(m) = verified {
                self.verified.insert(*pair, m.clone());
                self.partners[pair.0].insert(pair.1);
                self.partners[pair.1].insert(pair.0);
            }
        }
    }

    /// The mapper's input: every photo, the verified pairs (in pair order, as the batch chain).
    fn input(&self) -> MapperInput {
        MapperInput {
            cameras: self.cameras.clone(),
            images: self
                .photos
                .iter()
                .enumerate()
                .map(|(i, p)| MapperImage {
                    id: id_of(i),
                    name: p.name.clone(),
                    camera: p.camera,
                    keypoints: p
                        .features
                        .keypoints
                        .iter()
                        .map(|k| Vector2::new(k.x as f64, k.y as f64))
                        .collect(),
                })
                .collect(),
            pairs: self
                .verified
                .iter()
                .map(|(&(a, b), m)| MapperPair {
                    image1: a,
                    image2: b,
                    matches: m.clone(),
                })
                .collect(),
            prior_focal_length: self.prior_focal.clone(),
        }
    }

    /// Grows the model with what registers now; `finish`: the batch mapper's last refinements.
    fn grow(&mut self, control: &Control, finish: bool) -> anyhow::Result<()> {
        let input = self.input();
        let grown = continue_model(
            &input,
            &self.model,
            &self.growth,
            &self.opts.mapper,
            control,
            finish,
        );
        let grown = match grown {
            Ok(g) => g,
            Err(BaError::Cancelled(c)) => return Err(c.into()),
            Err(e) => return Err(anyhow::Error::new(e).context("incremental mapping")),
        };
        self.model = grown.reconstruction;
        self.growth = grown.growth;
        Ok(())
    }

    /// Stores photo `i` and its pairs in one transaction, then the model and fingerprints.
    fn save_photo(
        &mut self,
        i: usize,
        results: &[PairResult],
        fingerprint: Fingerprint,
    ) -> anyhow::Result<()> {
        let photo = &self.photos[i];
        let camera_id = CameraId(photo.camera as u32 + 1);
        let own = (photo.camera > 0).then(|| self.cameras[photo.camera].clone());
        self.db.transaction(|db| -> anyhow::Result<()> {
            if let Some(camera) = &own {
                db.write_camera(&DbCamera {
                    id: camera_id,
                    camera: camera.clone(),
                    prior_focal_length: self.opts.calibrated,
                })?;
            }
            db.clear_image_data(id_of(i))?;
            db.write_image(&DbImage {
                id: id_of(i),
                name: photo.name.clone(),
                camera_id,
                prior_cam_from_world: None,
            })?;
            db.write_keypoints(id_of(i), &photo.features.keypoints)?;
            db.write_descriptors(id_of(i), &photo.features.descriptors)?;
            write_pairs(db, results, self.opts.calibrated)
        })?;
        self.fingerprints.insert(photo.name.clone(), fingerprint);
        write_json(&self.dir.join("photos.json"), &self.fingerprints)?;
        self.save_model()
    }

    fn save_model(&self) -> anyhow::Result<()> {
        let model_dir = self.dir.join("model");
        std::fs::create_dir_all(&model_dir)
            .with_context(|| format!("cannot create {}", model_dir.display()))?;
        write_model(&self.model, &model_dir, ModelFormat::Binary)?;
        write_json(
            &self.dir.join("growth.json"),
            &GrowthFile {
                order: self.growth.order.iter().map(|i| i.0).collect(),
                initial_pair: self.growth.initial_pair.map(|(a, b)| (a.0, b.0)),
                last_global: self.growth.last_global,
                photos: self.photos.len(),
            },
        )
    }

    /// Ends the capture: each photo still waiting is matched with every other photo, then the
    /// model gets the batch mapper's last refinements. Returns the model (images numbered in
    /// arrival order).
    pub fn finish(&mut self, control: &Control) -> anyhow::Result<Reconstruction> {
        let waiting: Vec<usize> = (0..self.photos.len())
            .filter(|&i| !self.is_registered(i))
            .collect();
        if !waiting.is_empty() {
            let pairs: Vec<(usize, usize)> = waiting
                .iter()
                .flat_map(|&w| (0..self.photos.len()).map(move |j| key(w, j)))
                .filter(|(a, b)| a != b && !self.tested.contains(&(*a, *b)))
                .collect::<HashSet<_>>()
                .into_iter()
                .collect();
            let results = self.match_and_verify(&pairs, control)?;
            self.record(&results);
            self.db
                .transaction(|db| write_pairs(db, &results, self.opts.calibrated))?;
        }
        self.grow(control, true)?;
        self.save_model()?;
        Ok(self.model.clone())
    }

    /// Mean reprojection error of the model (pixels; 0 without points).
    pub fn mean_reprojection_error(&self) -> f64 {
        self.model.reprojection_stats().mean
    }

    /// The photo's features, by name.
    pub fn features(&self, name: &str) -> Option<&Features> {
        self.by_name.get(name).map(|&i| &self.photos[i].features)
    }

    /// Tested and verified pairs so far.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.tested.len(), self.verified.len())
    }
}

/// Writes tested pairs: a matches row for each (its inliers; the raw matches are not kept, the
/// row says the pair was tested) and a two-view geometry for each that verified.
fn write_pairs(db: &Database, results: &[PairResult], calibrated: bool) -> anyhow::Result<()> {
    for ((a, b), verified) in results {
        let inliers: Vec<FeatureMatch> = verified
            .iter()
            .flatten()
            .map(|&(idx1, idx2)| FeatureMatch { idx1, idx2 })
            .collect();
        db.write_matches(id_of(*a), id_of(*b), &inliers)?;
        if verified.is_some() {
            let mut g = TwoViewGeometry::undefined();
            g.config = if calibrated {
                TwoViewConfig::Calibrated
            } else {
                TwoViewConfig::Uncalibrated
            };
            g.inlier_matches = inliers;
            db.write_two_view_geometry(id_of(*a), id_of(*b), &g)?;
        }
    }
    Ok(())
}

fn usable(config: TwoViewConfig) -> bool {
    !matches!(
        config,
        TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
    )
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<Option<T>> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(serde_json::from_slice(&bytes).ok()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow::Error::new(e).context(format!("cannot read {}", path.display()))),
    }
}

/// Writes `value` as JSON under its final name atomically.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let bytes = serde_json::to_vec_pretty(value)?;
    sherd_io::atomic::write_atomic(path, &bytes)?;
    Ok(())
}
