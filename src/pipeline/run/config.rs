//! `sherd.toml`: the options of `sherd run`, with documented defaults.
//!
//! Every section and key is optional in a file; missing ones take the defaults below. Unknown
//! keys are an error (a typo must not silently fall back to a default).

use serde::{Deserialize, Serialize};

/// All options of `sherd run` (the schema of `sherd.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// `[run]`: threads.
    pub run: RunSection,
    /// `[camera]`: the photos' camera model and intrinsics.
    pub camera: CameraSection,
    /// `[sparse]`: pair selection, matching and the mapper.
    pub sparse: SparseSection,
    /// `[densify]`: PatchMatch depth maps and fusion.
    pub densify: DensifySection,
    /// `[mesh]`: Poisson meshing and trimming.
    pub mesh: MeshSection,
    /// `[texture]`: texturing.
    pub texture: TextureSection,
    /// `[hsi]`: pseudo-RGB, projection, clustering and the HSI mask.
    pub hsi: HsiSection,
    /// `[targets]`: pXRF and Raman targets.
    pub targets: TargetsSection,
    /// `[report]`: the pictures of report.html.
    pub report: ReportSection,
    /// Test hook, never read from a file: the named stage fails after its work, before its
    /// output is committed (simulates a crash in the middle of that stage).
    #[serde(skip)]
    pub fail_stage: Option<String>,
}

/// `[run]` options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RunSection {
    /// Worker threads for this artefact (0: all cores, or the batch share).
    pub threads: usize,
}

/// `[camera]` options: the COLMAP camera model of the photos.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSection {
    /// COLMAP camera model of the photos ("" = SIMPLE_RADIAL with COLMAP's initial guess).
    pub model: String,
    /// Its parameters in COLMAP's order (with `model`); treated as known in verification.
    pub params: Vec<f64>,
    /// Initial focal length from the photos' EXIF when no parameters are given.
    pub exif_focal: bool,
    /// Keep the intrinsics fixed in bundle adjustment.
    pub fix_intrinsics: bool,
}

/// `[sparse]` options: features, pair selection, matching and the incremental mapper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SparseSection {
    /// "auto" (default), "exhaustive", "sequential" or "turntable" pair selection. "auto":
    /// exhaustive up to `max_exhaustive` photos; above, turntable when the photo names give the
    /// rings (`el03_az012.jpg`), else retrieval, with `track_rounds` for what they miss.
    pub pairs: String,
    /// "auto": photos matched exhaustively up to this many.
    pub max_exhaustive: usize,
    /// Neighbours per image for sequential matching.
    pub overlap: usize,
    /// Turntable: elevation rings, photos sorted ring by ring in azimuth order.
    pub rings: usize,
    /// Turntable: neighbours per image in its ring.
    pub ring_overlap: usize,
    /// Turntable: pairs per image by global image similarity.
    pub retrieval_neighbors: usize,
    /// Rounds of matching the pairs that share feature tracks with verified ones (0: none).
    pub track_rounds: usize,
    /// Shared tracks that make a predicted pair.
    pub track_min_shared: usize,
    /// Predicted pairs per photo and track round at most, its strongest (0: all).
    pub track_pairs_per_image: usize,
    /// Mapper: minimum inliers to register an image (COLMAP: 30).
    pub abs_pose_min_num_inliers: usize,
    /// SIFT doubles (first octave -1) only photos whose larger side is at most this many
    /// pixels (default 4294967295: all, as COLMAP; 3200 halves sparse on 12 MP photos).
    pub max_doubled_size: u32,
    /// SIFT: a photo with fewer keypoints than this is detected again at halved peak
    /// thresholds, down to a sixteenth, until it has 1000 (plain, dark or glossy surfaces);
    /// 0: COLMAP's fixed threshold.
    pub min_features: usize,
    /// Principal point: "auto" (the default: "final", kept only when the cost drops
    /// significantly and the point stays within 5 % of the image diagonal of the centre),
    /// "fixed" (COLMAP's default), "final" (refined in a last global refinement once every
    /// image is registered) or "always" (in every bundle adjustment).
    pub principal_point: String,
    /// COLMAP's behaviour, for cross-validation against COLMAP: the principal point fixed,
    /// COLMAP's mapper thresholds (no relaxed registration round) and COLMAP's fixed SIFT
    /// threshold. A `principal_point` other than "auto" or a `min_features` other than 250
    /// set alongside still applies.
    pub colmap_compatible: bool,
}

/// `[densify]` options: PatchMatch depth maps and their fusion into a point cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DensifySection {
    /// Depth maps at 1/2^level of the image size (OpenMVS default 1).
    pub resolution_level: u32,
    /// Larger side of the depth maps at most this many pixels.
    pub max_resolution: u32,
    /// ... and at least this many (unless the image is smaller).
    pub min_resolution: u32,
    /// Source views per reference view.
    pub num_views: usize,
    /// Photometric PatchMatch iterations at the working size.
    pub iterations: u32,
    /// Photometric iterations at half the working size first.
    pub coarse_iterations: u32,
    /// Iterations with geometric consistency.
    pub geometric_iterations: u32,
    /// Fusion: views that must agree, reference included.
    pub min_views: usize,
    /// Random seed of PatchMatch.
    pub seed: u64,
    /// Use per-image masks from the coarse mesh when the masks stage produced them.
    pub use_masks: bool,
    /// Megabytes of working images and depth maps kept in memory between uses.
    pub cache_mb: usize,
    /// Fusion: views each reference pixel is checked against, at most.
    pub max_fusion_neighbors: usize,
    /// Megapixels of all depth maps together at most (0: no limit).
    pub max_megapixels: f64,
    /// Matching window samples: "grid" (OpenMVS's 25 of a 9x9 window) or "sparse" (16).
    pub window: String,
}

/// `[mesh]` options: screened Poisson surface reconstruction and trimming.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshSection {
    /// Skip meshing (and everything after it that needs a mesh).
    pub skip: bool,
    /// Poisson grid: 2^depth cells along the longest side.
    pub depth: u32,
    /// Screening weight (PoissonRecon --pointWeight).
    pub point_weight: f64,
    /// Drop faces farther than this many grid cells from the samples (0: keep all)...
    pub trim_cells: f64,
    /// ... unless within this many local sample spacings of them (0: the cells alone).
    pub trim_spacings: f64,
    /// Keep only the largest N connected components (0: all).
    pub keep_largest_components: usize,
    /// Drop components with fewer faces than this share of the largest one's (0: keep all).
    pub min_component_share: f64,
    /// Refine the mesh photometrically from the photos (and masks) after meshing.
    pub refine: bool,
    /// Refinement: image scales, coarse to fine (each half the next).
    pub refine_scales: u32,
    /// Refinement: iterations per scale.
    pub refine_iterations: u32,
    /// Refinement: Taubin smoothing weight after each iteration (0: none).
    pub refine_smoothness: f64,
}

/// `[texture]` options: the texture atlas.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextureSection {
    /// Skip texturing.
    pub skip: bool,
    /// Texture from the images at 1/2^level of their size.
    pub resolution_level: u32,
    /// Largest atlas side in pixels.
    pub max_texture_size: u32,
}

impl Default for MeshSection {
    fn default() -> Self {
        // sherd_mvs::mesh::MeshOptions defaults.
        Self {
            skip: false,
            depth: 8,
            point_weight: 4.0,
            trim_cells: 2.0,
            trim_spacings: 2.0,
            keep_largest_components: 0,
            min_component_share: 0.05,
            // sherd_mvs::refine::RefineOptions defaults.
            // Off: on the demo it gains 0.6 points of samples within 0.1 % of the size for 15 s
            // (see the README), not enough to make it the default.
            refine: false,
            refine_scales: 1,
            refine_iterations: 2,
            refine_smoothness: 0.3,
        }
    }
}

impl Default for TextureSection {
    fn default() -> Self {
        // sherd_mvs::texture::TextureOptions defaults.
        Self {
            skip: false,
            resolution_level: 0,
            max_texture_size: 8192,
        }
    }
}

/// `[hsi]` options: the hyperspectral cube's pseudo-RGB, projection, clustering and mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HsiSection {
    /// Pseudo-RGB wavelengths R, G, B in nm (D5.3: 598.60 / 548.55 / 449.35).
    pub rgb_wavelengths_nm: [f64; 3],
    /// Each pseudo-RGB channel averages the bands within this many nm (0: one band, as D5.3).
    pub rgb_band_halfwidth_nm: f64,
    /// Band range [min, max] in nm averaged into the HSI texture projected on the mesh.
    pub projection_range_nm: [f64; 2],
    /// Clustering recipe: "default" or "reference".
    pub recipe: String,
    /// datacube_angle in degrees (-1: from the capture metadata, else 0).
    pub datacube_angle: i64,
    /// Once the mesh exists, refine the HSI camera's pose on keypoints matched to the nearest
    /// photos through the mesh and triangulated from them (stage 09).
    pub guided_registration: bool,
    /// Artefact mask for clustering when `hsi/mask.png` is absent: "auto" (the mesh's
    /// silhouette in the HSI camera, refined by a spectral background model; without a mesh
    /// or HSI camera the spectral model on the frame border), "mesh", "spectral" or "none"
    /// (every pixel).
    pub mask: String,
    /// Extra cross-erosion (pixels) of a mask made from the mesh or the spectra, before the
    /// recipe's own erosion (edge pixels mix artefact and background spectra).
    pub mask_erosion_px: usize,
}

/// `[targets]` options: pXRF and Raman targets on the mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetsSection {
    /// Model units per centimetre (0: unknown, targets are skipped; 100 for metres).
    pub units_per_cm: f64,
    /// Approach standoff from the surface along the normal (cm).
    pub standoff_cm: f64,
    /// HSI focal length in pixels of the cube (0: unknown), for the silhouette registration used
    /// when SfM did not register the HSI image: fixed optics pin the distance.
    pub hsi_focal_px: f64,
    /// HSI pixels Raman targets and pXRF claims keep inside their cluster; negative: from the
    /// HSI registration's residuals (see stage 10's notes).
    pub raman_margin_px: f64,
}

/// `[report]` options: the pictures rendered for report.html.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReportSection {
    /// Size (pixels, larger side) of the pictures rendered for report.html.
    pub picture_size: u32,
    /// Number of views of the model rendered around it.
    pub views: usize,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            model: String::new(),
            params: Vec::new(),
            exif_focal: true,
            fix_intrinsics: false,
        }
    }
}

impl Default for SparseSection {
    fn default() -> Self {
        Self {
            pairs: "auto".into(),
            max_exhaustive: sherd_sift::pairs::AUTO_MAX_EXHAUSTIVE,
            overlap: 10,
            rings: 8,
            ring_overlap: 3,
            retrieval_neighbors: 5,
            track_rounds: 3,
            track_min_shared: 15,
            track_pairs_per_image: crate::pipeline::sparse::TRACK_PAIRS_PER_IMAGE,
            abs_pose_min_num_inliers: 30,
            max_doubled_size: sherd_sift::SiftExtractionOptions::default().max_doubled_size,
            min_features: sherd_sift::SiftExtractionOptions::default().adaptive_min_num_features,
            principal_point: "auto".into(),
            colmap_compatible: false,
        }
    }
}

impl Default for DensifySection {
    fn default() -> Self {
        // The same defaults as `sherd densify` (OpenMVS DensifyPointCloud's where they exist).
        Self {
            resolution_level: 1,
            max_resolution: 3200,
            min_resolution: 640,
            num_views: 5,
            iterations: 2,
            coarse_iterations: 4,
            geometric_iterations: 1,
            min_views: 3,
            seed: 0,
            use_masks: true,
            cache_mb: 1024,
            max_fusion_neighbors: 24,
            max_megapixels: 120.0,
            window: "grid".into(),
        }
    }
}

impl Default for HsiSection {
    fn default() -> Self {
        Self {
            rgb_wavelengths_nm: [598.60, 548.55, 449.35],
            rgb_band_halfwidth_nm: 10.0,
            projection_range_nm: [540.0, 560.0],
            recipe: "default".into(),
            datacube_angle: -1,
            guided_registration: true,
            mask: "auto".into(),
            mask_erosion_px: 0,
        }
    }
}

impl Default for TargetsSection {
    fn default() -> Self {
        Self {
            units_per_cm: 0.0,
            standoff_cm: 2.0,
            hsi_focal_px: 0.0,
            raman_margin_px: -1.0,
        }
    }
}

impl Default for ReportSection {
    fn default() -> Self {
        Self {
            picture_size: 480,
            views: 4,
        }
    }
}

/// One line of documentation per key, printed above it by `sherd config --print-defaults`
/// (the doc comments above, kept in one table so the printed file stays self-describing).
const KEY_DOCS: &[(&str, &str, &str)] = &[
    (
        "run",
        "threads",
        "Worker threads for this artefact (0: all cores, or the batch share). Range: 0..=1024.",
    ),
    (
        "camera",
        "model",
        "COLMAP camera model of the photos (\"\": SIMPLE_RADIAL, f = 1.2 max(w, h) or EXIF).",
    ),
    (
        "camera",
        "params",
        "Its parameters in COLMAP's order (with model); treated as known in verification. Range: finite numbers, as many as the model has.",
    ),
    (
        "camera",
        "exif_focal",
        "Initial focal length from the photos' EXIF when no parameters are given.",
    ),
    (
        "camera",
        "fix_intrinsics",
        "Keep the intrinsics fixed in bundle adjustment.",
    ),
    (
        "sparse",
        "pairs",
        "\"auto\" (exhaustive up to max_exhaustive photos, else turntable when the names give the rings, else retrieval), \"exhaustive\", \"sequential\" or \"turntable\".",
    ),
    (
        "sparse",
        "max_exhaustive",
        "\"auto\": photos matched exhaustively up to this many. Range: 0 or more.",
    ),
    (
        "sparse",
        "overlap",
        "Neighbours per image for sequential matching. Range: 1 or more.",
    ),
    (
        "sparse",
        "rings",
        "Turntable: elevation rings, photos sorted ring by ring in azimuth order. Range: 1..=1000.",
    ),
    (
        "sparse",
        "ring_overlap",
        "Turntable: neighbours per image in its ring. Range: 1 or more.",
    ),
    (
        "sparse",
        "retrieval_neighbors",
        "Turntable: pairs per image by global image similarity. Range: 0 or more.",
    ),
    (
        "sparse",
        "track_rounds",
        "Rounds of matching the pairs that share feature tracks with verified ones (0: none). Range: 0..=100.",
    ),
    (
        "sparse",
        "track_min_shared",
        "Shared tracks that make a predicted pair. Range: 1 or more.",
    ),
    (
        "sparse",
        "track_pairs_per_image",
        "Predicted pairs per photo and track round at most, its strongest (0: all). Range: 0 or more.",
    ),
    (
        "sparse",
        "abs_pose_min_num_inliers",
        "Mapper: minimum inliers to register an image (COLMAP: 30). Range: 4 or more.",
    ),
    (
        "sparse",
        "max_doubled_size",
        "SIFT doubles (first octave -1) only photos whose larger side is at most this many pixels (4294967295: all, as COLMAP; 3200 halves sparse on 12 MP photos at some accuracy). Range: 0..=4294967295.",
    ),
    (
        "sparse",
        "min_features",
        "SIFT: a photo with fewer keypoints is detected again at halved peak thresholds, down to a sixteenth, until it has 1000 (plain, dark or glossy surfaces); 0: COLMAP's fixed threshold. Range: 0 or more.",
    ),
    (
        "sparse",
        "principal_point",
        "Principal point: \"auto\" (refined once every image is registered, kept only when the cost drops significantly and it stays within 5 % of the image diagonal of the centre), \"fixed\" (COLMAP's default), \"final\" (refined once every image is registered) or \"always\".",
    ),
    (
        "sparse",
        "colmap_compatible",
        "COLMAP's behaviour, for cross-validation against COLMAP: principal point fixed, COLMAP's mapper thresholds (no relaxed registration round), COLMAP's fixed SIFT threshold. A principal_point other than \"auto\" or a min_features other than 250 still applies.",
    ),
    (
        "densify",
        "resolution_level",
        "Depth maps at 1/2^level of the image size (OpenMVS default 1). Range: 0..=8.",
    ),
    (
        "densify",
        "max_resolution",
        "Larger side of the depth maps at most this many pixels. Range: 1 or more.",
    ),
    (
        "densify",
        "min_resolution",
        "... and at least this many (unless the image is smaller). Range: 0..=max_resolution.",
    ),
    (
        "densify",
        "num_views",
        "Source views per reference view. Range: 1..=16.",
    ),
    (
        "densify",
        "iterations",
        "Photometric PatchMatch iterations at the working size. Range: 1..=100.",
    ),
    (
        "densify",
        "coarse_iterations",
        "Photometric iterations at half the working size first. Range: 0..=100.",
    ),
    (
        "densify",
        "geometric_iterations",
        "Iterations with geometric consistency. Range: 0..=100.",
    ),
    (
        "densify",
        "min_views",
        "Fusion: views that must agree, reference included. Range: 1..=1000.",
    ),
    (
        "densify",
        "seed",
        "Random seed of PatchMatch. Range: any.",
    ),
    (
        "densify",
        "use_masks",
        "Use the per-image masks of the masks stage when it produced them.",
    ),
    (
        "densify",
        "cache_mb",
        "Megabytes of working images and depth maps kept in memory between uses (the rest \
         is read back from the stage's scratch folder). Range: 0 or more.",
    ),
    (
        "densify",
        "max_fusion_neighbors",
        "Fusion: views each reference pixel is checked against, at most (those sharing the \
         most sparse points). Range: 1 or more.",
    ),
    (
        "densify",
        "max_megapixels",
        "Megapixels of all depth maps together at most (0: no limit): a larger capture gets \
         its working sizes scaled down by one factor, as a larger resolution_level would. Range: 0..=1e6.",
    ),
    (
        "densify",
        "window",
        "Matching window samples: \"grid\" (every second pixel of a 9x9 window, 25 samples, as \
         OpenMVS) or \"sparse\" (offsets -4, -1, 1, 4 along each axis, 16 samples: about 0.8 \
         of the time, slightly less accurate on Sceaux).",
    ),
    (
        "mesh",
        "skip",
        "Skip meshing (and the stages that need a mesh).",
    ),
    (
        "mesh",
        "depth",
        "Poisson grid: 2^depth cells along the longest side. Range: 4..=11.",
    ),
    (
        "mesh",
        "point_weight",
        "Screening weight (PoissonRecon --pointWeight). Range: 0..=1e6.",
    ),
    (
        "mesh",
        "trim_cells",
        "Drop faces farther than this many grid cells from the samples (0: keep all)... Range: 0..=1e6.",
    ),
    (
        "mesh",
        "trim_spacings",
        "... unless within this many local sample spacings of them (0: the cells alone). Range: 0..=1e6.",
    ),
    (
        "mesh",
        "keep_largest_components",
        "Keep only the largest N connected components (0: all). Range: 0 or more.",
    ),
    (
        "mesh",
        "min_component_share",
        "Drop components with fewer faces than this share of the largest one's (0: keep all). Range: 0..=1.",
    ),
    (
        "mesh",
        "refine",
        "Refine the mesh photometrically from the photos (and masks): vertices move along their normals to the most photo-consistent position, coarse to fine.",
    ),
    (
        "mesh",
        "refine_scales",
        "Refinement: image scales, coarse to fine (each half the next). Range: 1..=6.",
    ),
    (
        "mesh",
        "refine_iterations",
        "Refinement: iterations per scale. Range: 1..=20.",
    ),
    (
        "mesh",
        "refine_smoothness",
        "Refinement: Taubin smoothing weight after each iteration (0: none). Range: 0..=0.9.",
    ),
    ("texture", "skip", "Skip texturing."),
    (
        "texture",
        "resolution_level",
        "Texture from the images at 1/2^level of their size. Range: 0..=8.",
    ),
    (
        "texture",
        "max_texture_size",
        "Largest atlas side in pixels. Range: 64..=32768.",
    ),
    (
        "hsi",
        "rgb_wavelengths_nm",
        "Pseudo-RGB wavelengths R, G, B in nm (D5.3: 598.60 / 548.55 / 449.35). Range: each 1..=1e5.",
    ),
    (
        "hsi",
        "rgb_band_halfwidth_nm",
        "Each pseudo-RGB channel averages the bands within this many nm (0: one band, as D5.3). Range: 0..=1e5.",
    ),
    (
        "hsi",
        "projection_range_nm",
        "Band range [min, max] in nm averaged into the HSI image projected on the mesh. Range: min <= max, finite.",
    ),
    (
        "hsi",
        "recipe",
        "Clustering recipe: \"default\" or \"reference\" (automata_crosshair's).",
    ),
    (
        "hsi",
        "datacube_angle",
        "datacube_angle in degrees (-1: from the capture metadata, else 0). Range: -1, 0, 90, 180 or 270.",
    ),
    (
        "hsi",
        "guided_registration",
        "Refine the HSI camera's pose on keypoints matched to the nearest photos through the mesh.",
    ),
    (
        "hsi",
        "mask",
        "Clustering mask without hsi/mask.png: \"auto\", \"mesh\", \"spectral\" or \"none\".",
    ),
    (
        "hsi",
        "mask_erosion_px",
        "Extra erosion (pixels) of a mask made from the mesh or the spectra. Range: 0..=256.",
    ),
    (
        "targets",
        "units_per_cm",
        "Model units per centimetre (0: unknown, targets are skipped; 100 for metres). Range: 0..=1e9.",
    ),
    (
        "targets",
        "standoff_cm",
        "Approach standoff from the surface along the normal (cm). Range: 0..=1e4.",
    ),
    (
        "targets",
        "hsi_focal_px",
        "HSI focal length in cube pixels for silhouette registration (0: unknown). Range: 0..=1e9.",
    ),
    (
        "targets",
        "raman_margin_px",
        "HSI pixels Raman targets keep inside their cluster (negative: from the registration). Range: at most 1e4.",
    ),
    (
        "report",
        "picture_size",
        "Size in pixels (larger side) of the pictures rendered for report.html. Range: 16..=4096.",
    ),
    (
        "report",
        "views",
        "Number of views of the model rendered around it. Range: 0..=64.",
    ),
];

impl RunConfig {
    /// Reads a `sherd.toml`; the error names the file and the problem.
    pub fn read(path: &std::path::Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let config: Self =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        config
            .validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(config)
    }

    /// Checks values that serde cannot.
    pub fn validate(&self) -> anyhow::Result<()> {
        if !matches!(
            self.sparse.principal_point.as_str(),
            "auto" | "fixed" | "final" | "always"
        ) {
            anyhow::bail!(
                "sparse.principal_point is {:?}; expected \"auto\", \"fixed\", \"final\" or \"always\"",
                self.sparse.principal_point
            );
        }
        let m = &self.mesh;
        if !(m.trim_spacings.is_finite() && m.trim_spacings >= 0.0) {
            anyhow::bail!("mesh.trim_spacings is {}; expected >= 0", m.trim_spacings);
        }
        if !(0.0..=1.0).contains(&m.min_component_share) {
            anyhow::bail!(
                "mesh.min_component_share is {}; expected 0..=1",
                m.min_component_share
            );
        }
        let halfwidth = self.hsi.rgb_band_halfwidth_nm;
        if !(halfwidth.is_finite() && halfwidth >= 0.0) {
            anyhow::bail!("hsi.rgb_band_halfwidth_nm is {halfwidth}; expected >= 0");
        }
        if !matches!(
            self.sparse.pairs.as_str(),
            "auto" | "exhaustive" | "sequential" | "turntable"
        ) {
            anyhow::bail!(
                "sparse.pairs is {:?}; expected \"auto\", \"exhaustive\", \"sequential\" or \"turntable\"",
                self.sparse.pairs
            );
        }
        if self.sparse.pairs == "turntable" && self.sparse.rings == 0 {
            anyhow::bail!("sparse.rings is 0; a turntable capture has at least one ring");
        }
        if !matches!(
            self.hsi.mask.as_str(),
            "auto" | "mesh" | "spectral" | "none"
        ) {
            anyhow::bail!(
                "hsi.mask is {:?}; expected \"auto\", \"mesh\", \"spectral\" or \"none\"",
                self.hsi.mask
            );
        }
        if !matches!(self.hsi.recipe.as_str(), "default" | "reference") {
            anyhow::bail!(
                "hsi.recipe is {:?}; expected \"default\" or \"reference\"",
                self.hsi.recipe
            );
        }
        if self.camera.model.is_empty() != self.camera.params.is_empty() {
            anyhow::bail!("camera.model and camera.params go together (both or neither)");
        }
        if !self.camera.model.is_empty()
            && sherd_raster::CameraModelId::from_name(&self.camera.model).is_none()
        {
            anyhow::bail!(
                "camera.model {:?} is not a COLMAP camera model",
                self.camera.model
            );
        }
        let [lo, hi] = self.hsi.projection_range_nm;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            anyhow::bail!("hsi.projection_range_nm [{lo}, {hi}] is not [min, max]");
        }
        if !(self.targets.units_per_cm >= 0.0 && self.targets.units_per_cm.is_finite()) {
            anyhow::bail!("targets.units_per_cm must be 0 (unknown) or positive");
        }
        if !self.targets.raman_margin_px.is_finite() {
            anyhow::bail!("targets.raman_margin_px must be a number (negative: automatic)");
        }
        if !(self.targets.hsi_focal_px >= 0.0 && self.targets.hsi_focal_px.is_finite()) {
            anyhow::bail!("targets.hsi_focal_px must be 0 (unknown) or positive");
        }
        if self.report.picture_size < 16 || self.report.picture_size > 4096 {
            anyhow::bail!("report.picture_size must be within 16..=4096");
        }
        self.validate_ranges()?;
        self.validate_stage_options()
    }

    /// The documented range of every numeric key (see [`KEY_DOCS`]); NaN and infinities are
    /// outside every range.
    fn validate_ranges(&self) -> anyhow::Result<()> {
        fn int(key: &str, v: u64, lo: u64, hi: u64) -> anyhow::Result<()> {
            if !(lo..=hi).contains(&v) {
                anyhow::bail!("{key} is {v}; expected {lo}..={hi}");
            }
            Ok(())
        }
        fn real(key: &str, v: f64, lo: f64, hi: f64) -> anyhow::Result<()> {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                anyhow::bail!("{key} is {v}; expected a number in [{lo}, {hi}]");
            }
            Ok(())
        }
        let big = u32::MAX as u64;
        let (sp, d, m, t, h, tg, r) = (
            &self.sparse,
            &self.densify,
            &self.mesh,
            &self.texture,
            &self.hsi,
            &self.targets,
            &self.report,
        );
        int("run.threads", self.run.threads as u64, 0, 1024)?;
        if let Some(i) = self.camera.params.iter().position(|p| !p.is_finite()) {
            anyhow::bail!(
                "camera.params[{i}] is {}; expected a number",
                self.camera.params[i]
            );
        }
        int("sparse.overlap", sp.overlap as u64, 1, big)?;
        int("sparse.rings", sp.rings as u64, 1, 1000)?;
        int("sparse.ring_overlap", sp.ring_overlap as u64, 1, big)?;
        int("sparse.track_rounds", sp.track_rounds as u64, 0, 100)?;
        int(
            "sparse.track_min_shared",
            sp.track_min_shared as u64,
            1,
            big,
        )?;
        int(
            "sparse.abs_pose_min_num_inliers",
            sp.abs_pose_min_num_inliers as u64,
            4,
            big,
        )?;
        int("densify.resolution_level", d.resolution_level as u64, 0, 8)?;
        int("densify.max_resolution", d.max_resolution as u64, 1, big)?;
        int(
            "densify.min_resolution",
            d.min_resolution as u64,
            0,
            d.max_resolution as u64,
        )?;
        int("densify.num_views", d.num_views as u64, 1, 16)?;
        int("densify.iterations", d.iterations as u64, 1, 100)?;
        int(
            "densify.coarse_iterations",
            d.coarse_iterations as u64,
            0,
            100,
        )?;
        int(
            "densify.geometric_iterations",
            d.geometric_iterations as u64,
            0,
            100,
        )?;
        int("densify.min_views", d.min_views as u64, 1, 1000)?;
        int(
            "densify.max_fusion_neighbors",
            d.max_fusion_neighbors as u64,
            1,
            big,
        )?;
        real("densify.max_megapixels", d.max_megapixels, 0.0, 1e6)?;
        if sherd_mvs::WindowPattern::from_name(&d.window).is_none() {
            anyhow::bail!(
                "densify.window is {:?}; expected \"grid\" or \"sparse\"",
                d.window
            );
        }
        int("mesh.depth", m.depth as u64, 4, 11)?;
        real("mesh.point_weight", m.point_weight, 0.0, 1e6)?;
        real("mesh.trim_cells", m.trim_cells, 0.0, 1e6)?;
        real("mesh.trim_spacings", m.trim_spacings, 0.0, 1e6)?;
        real("mesh.min_component_share", m.min_component_share, 0.0, 1.0)?;
        int("mesh.refine_scales", m.refine_scales as u64, 1, 6)?;
        int("mesh.refine_iterations", m.refine_iterations as u64, 1, 20)?;
        real("mesh.refine_smoothness", m.refine_smoothness, 0.0, 0.9)?;
        int("texture.resolution_level", t.resolution_level as u64, 0, 8)?;
        int(
            "texture.max_texture_size",
            t.max_texture_size as u64,
            64,
            32768,
        )?;
        for (i, w) in h.rgb_wavelengths_nm.iter().enumerate() {
            real(&format!("hsi.rgb_wavelengths_nm[{i}]"), *w, 1.0, 1e5)?;
        }
        real(
            "hsi.rgb_band_halfwidth_nm",
            h.rgb_band_halfwidth_nm,
            0.0,
            1e5,
        )?;
        if !matches!(h.datacube_angle, -1 | 0 | 90 | 180 | 270) {
            anyhow::bail!(
                "hsi.datacube_angle is {}; expected -1 (from the metadata), 0, 90, 180 or 270",
                h.datacube_angle
            );
        }
        int("hsi.mask_erosion_px", h.mask_erosion_px as u64, 0, 256)?;
        real("targets.units_per_cm", tg.units_per_cm, 0.0, 1e9)?;
        real("targets.standoff_cm", tg.standoff_cm, 0.0, 1e4)?;
        real("targets.hsi_focal_px", tg.hsi_focal_px, 0.0, 1e9)?;
        real("targets.raman_margin_px", tg.raman_margin_px, f64::MIN, 1e4)?;
        int("report.views", r.views as u64, 0, 64)?;
        Ok(())
    }

    /// The library options `sherd run` builds from these sections, checked by their own
    /// `validate()`: what `sherd config check` accepts, `sherd run` accepts.
    fn validate_stage_options(&self) -> anyhow::Result<()> {
        use super::{mvs_stages, sfm_stages};
        if let Some(model) = sherd_raster::CameraModelId::from_name(&self.camera.model) {
            // The photos' size is not known here; any size checks the parameters.
            sherd_raster::Camera::new(model, 1, 1, self.camera.params.clone())
                .map_err(|e| anyhow::anyhow!("camera.params: {e}"))?;
        }
        let known = !self.camera.params.is_empty();
        sfm_stages::sparse_options(self, known)
            .validate()
            .map_err(|e| anyhow::anyhow!("[sparse]: {e:#}"))?;
        mvs_stages::densify_options(&self.densify)
            .validate()
            .map_err(|e| anyhow::anyhow!("[densify]: {e}"))?;
        mvs_stages::mesh_options(&self.mesh)
            .validate()
            .map_err(|e| anyhow::anyhow!("[mesh]: {e}"))?;
        mvs_stages::refine_options(&self.mesh)
            .validate()
            .map_err(|e| anyhow::anyhow!("[mesh]: {e}"))?;
        mvs_stages::texture_options(&self.texture)
            .validate()
            .map_err(|e| anyhow::anyhow!("[texture]: {e}"))?;
        Ok(())
    }

    /// The default `sherd.toml`, every key preceded by its documentation.
    pub fn defaults_toml() -> String {
        let plain = toml::to_string(&Self::default()).unwrap_or_default();
        let mut out = String::from(
            "# sherd.toml: options of `sherd run` (put it in the artefact folder).\n\
             # Every key is optional; these are the defaults.\n",
        );
        let mut section = String::new();
        for line in plain.lines() {
            let trimmed = line.trim();
            if let Some(name) = trimmed.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                section = name.to_string();
                out.push('\n');
            } else if let Some((key, _)) = trimmed.split_once('=') {
                let key = key.trim();
                if let Some((_, _, doc)) =
                    KEY_DOCS.iter().find(|(s, k, _)| *s == section && *k == key)
                {
                    out.push_str(&format!("# {doc}\n"));
                }
            }
            if !trimmed.is_empty() {
                out.push_str(line);
                out.push('\n');
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printed_defaults_parse_back_to_the_defaults_and_every_key_is_documented() {
        let text = RunConfig::defaults_toml();
        let back: RunConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, RunConfig::default());
        let keys = text
            .lines()
            .filter(|l| !l.starts_with('#') && l.contains('='))
            .count();
        let docs = text.lines().filter(|l| l.starts_with("# ")).count();
        // Two header lines, then one doc line per key.
        assert_eq!(docs, keys + 2, "{text}");
        assert_eq!(keys, KEY_DOCS.len());
    }

    #[test]
    fn partial_files_fill_defaults_and_typos_are_errors() {
        let c: RunConfig = toml::from_str("[densify]\nnum_views = 3\n").unwrap();
        assert_eq!(c.densify.num_views, 3);
        assert_eq!(c.densify.min_views, DensifySection::default().min_views);
        assert!(toml::from_str::<RunConfig>("[densify]\nnum_view = 3\n").is_err());
        let bad = RunConfig {
            sparse: SparseSection {
                pairs: "all".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad_pp = RunConfig {
            sparse: SparseSection {
                principal_point: "free".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        let err = format!("{:#}", bad_pp.validate().unwrap_err());
        assert!(err.contains("sparse.principal_point"), "{err}");
    }

    #[test]
    fn colmap_compatible_sets_colmap_s_defaults_and_explicit_keys_still_apply() {
        use super::super::sfm_stages::sparse_options;
        use sherd_sfm::mapper::PrincipalPointRefinement as P;
        let mapper = |toml_text: &str| {
            let c: RunConfig = toml::from_str(toml_text).unwrap();
            c.validate().unwrap();
            let o = sparse_options(&c, false);
            (
                o.mapper.ba_refine_principal_point,
                o.mapper.abs_pose_relaxed_min_num_inliers,
                o.extraction.adaptive_min_num_features,
            )
        };
        let default_sift = sherd_sift::SiftExtractionOptions::default().adaptive_min_num_features;
        let relaxed = sherd_sfm::mapper::MapperOptions::default().abs_pose_relaxed_min_num_inliers;
        assert_eq!(mapper(""), (P::Auto, relaxed, default_sift));
        assert_eq!(
            mapper("[sparse]\ncolmap_compatible = true\n"),
            (P::Fixed, 0, 0)
        );
        assert_eq!(
            mapper("[sparse]\ncolmap_compatible = true\nprincipal_point = \"final\"\nmin_features = 500\n"),
            (P::Final, 0, 500)
        );
        // Held intrinsics hold the principal point whatever the setting.
        assert_eq!(
            mapper("[camera]\nfix_intrinsics = true\n[sparse]\nprincipal_point = \"always\"\n").0,
            P::Fixed
        );
    }
}
