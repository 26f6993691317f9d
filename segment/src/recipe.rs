//! The clustering recipes: the reference's (automata_crosshair A.run_clustering, §2.1-2.6),
//! kept exact, and our default.
//!
//! The default uses the bad-band list, builds noise-aware features (`default_features`),
//! runs HDBSCAN with leaf selection on a regular subsample of at most 40k pixels (the others
//! take their nearest subsampled pixel's label), gives unclustered pixels their nearest
//! cluster centroid, and then depends on the regime `default_features` detects:
//!
//! - **Noise regime** (neighbouring pixels differ by sensor noise: close-range captures).
//!   Features: shapes invariant to shading, dark level and flat highlights, whitened by the
//!   noise of every band estimated from the cube (MNF), components kept by signal-to-noise
//!   ratio, plus log contrast. The clusters are then joined while their mean shapes are
//!   equal within the noise and their brightness ranges meet (`noise_merge`: Mahalanobis
//!   distance of the means in per-pixel noise units below 2), the pixels HDBSCAN left out
//!   are reassigned to the nearest cluster by shape, and Ward merging runs only when more
//!   than 10 clusters remain. The pixels the reference leaves out as specular (the
//!   brightest 2 %) get the label of their nearest clustered pixel instead of forming a
//!   cluster of their own.
//! - **Texture regime** (neighbouring pixels differ by real spectral changes, as EnMAP's
//!   30 m pixels over Potsdam). The previous default, unchanged: shape x / mean(x) without
//!   SNV, PCA to 99 % of the variance, at most 8 components, dark pixels damped (see
//!   `SHAPE_NOISE_EXPONENT`), log mean brightness, and Ward merging to the count
//!   (4..=10) with the best silhouette.
//!
//! Measured (issue 17, `tests/noise_robust.rs`, `tests/recipes.rs`): on 33 Specim-like cubes
//! (12, 50 and 204 bands, 2 to 5 materials, a noisy first band 8 x the others, shading,
//! highlights, pairs of materials 3 noise levels apart per band) ARI 0.998 to 1.000 and one
//! cluster per material in every cube (before: ARI 0.21 to 0.99 with 4 to 6 clusters, both
//! bars met in 6 of the 33; the reference 0.00 to 0.99). The 204-band synthetic capture:
//! ARI 1.000 with 6 clusters for 6 regions (before 0.996 with 7, the brightest pixels
//! forming their own cluster). The demo's rendered 512 x 512 x 204 capture (seeds 1, 2, 3):
//! ARI 0.995, 1.000, 1.000 with 5, 4, 5 clusters for 4, 4, 5 painted regions (before
//! 0.994, 0.995, 0.997 with 5, 5, 6; the one extra cluster left, seed 1, is the white
//! deposit split by how many of its bands are clipped at the white panel's reflectance:
//! 79 and 132 of 204 on average). Potsdam: ARI 0.393 (texture regime,
//! as before; 0.284 before the damping, 0.335 with 25 components). A cube of noise is
//! [`SegmentError::NoSignal`]. Time on the 512 x 512 x 204 synthetic capture, 2 threads
//! (`examples/hsi_bench.rs`, release, one run each): 1.73 -> 1.12 s (features 0.24 -> 0.53 s,
//! merging 0.95 -> 0.04 s: no silhouette search in the noise regime).

use rayon::prelude::*;

pub use crate::default_features::SHAPE_NOISE_EXPONENT;
use crate::default_features::{
    default_features, no_signal_message, NoiseRegime, PixelGrid, MIN_SIGNAL_RATIO,
};
use crate::error::{Result, SegmentError};
use crate::features::{gaussian_smooth, pca, snv, specular_valid, standardise};
use crate::hdbscan::kdtree::KdTree;
use crate::hdbscan::{hdbscan, HdbscanParams, MstAlgorithm, Selection};
use crate::mask::{erode_cross, Mask};
use crate::noise::{shift_difference_noise, signal_ratio};
use crate::noise_merge::{merge_equal_within_noise, MERGE_NOISE_UNITS};
use crate::postprocess::{postprocess, PostOptions, PostResult};

/// Which clustering recipe to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recipe {
    /// The reference's recipe, kept exact.
    Reference,
    /// Our default recipe (noise-aware features).
    Default,
}

/// Default recipe: at most this many principal components (plus brightness). Chosen for
/// speed (the k-d tree searches degrade with dimension); measured quality in recipe docs.
pub const DEFAULT_MAX_COMPONENTS: usize = 8;

/// Default recipe: pixels given to HDBSCAN at most (see `max_cluster_points`).
pub const DEFAULT_MAX_CLUSTER_POINTS: usize = 40_000;

/// Options; `for_recipe` gives each recipe's documented values.
#[derive(Debug, Clone)]
pub struct ClusterOptions {
    /// The recipe these options are for.
    pub recipe: Recipe,
    /// Cross-erosion iterations applied to the mask before clustering (reference 5).
    pub mask_erosion: usize,
    /// Cumulative explained-variance target. Reference code 0.95; D5.3 text says 0.99.
    /// Default recipe: its texture regime only (the noise regime keeps the MNF components
    /// whose signal-to-noise ratio is at least 1, `default_features::MNF_MIN_EIGENVALUE`).
    pub pca_variance: f64,
    /// At most this many components (25; default recipe 8).
    pub pca_max_components: usize,
    /// Gaussian smoothing sigma in pixels before features (0 = none; reference none).
    pub smoothing_sigma: f64,
    /// Use only bands marked good in the header's `bbl` (reference: all bands).
    pub use_bbl: bool,
    /// Default recipe only: HDBSCAN on at most this many pixels (a regular subsample in
    /// raster order, i.e. spread evenly over the object), the others taking the label of
    /// their nearest subsampled pixel in feature space. `None`: every pixel (reference).
    pub max_cluster_points: Option<usize>,
    /// HDBSCAN's spanning tree. Reference: `Auto` (the Python package's labels exactly, tie
    /// order included, up to `hdbscan::PRIM_MAX_POINTS` pixels); default recipe: `Boruvka`
    /// (its own recipe has no package result to match, so the faster tree).
    pub hdbscan_mst: MstAlgorithm,
    /// Cluster post-processing.
    pub post: PostOptions,
}

impl ClusterOptions {
    /// The documented option values of `recipe`.
    pub fn for_recipe(recipe: Recipe) -> Self {
        match recipe {
            Recipe::Reference => ClusterOptions {
                recipe,
                mask_erosion: 5,
                pca_variance: 0.95,
                pca_max_components: 25,
                smoothing_sigma: 0.0,
                use_bbl: false,
                max_cluster_points: None,
                hdbscan_mst: MstAlgorithm::Auto,
                post: PostOptions::default(),
            },
            Recipe::Default => ClusterOptions {
                recipe,
                mask_erosion: 5,
                pca_variance: 0.99,
                pca_max_components: DEFAULT_MAX_COMPONENTS,
                smoothing_sigma: 0.0,
                use_bbl: true,
                max_cluster_points: Some(DEFAULT_MAX_CLUSTER_POINTS),
                hdbscan_mst: MstAlgorithm::Boruvka,
                post: PostOptions::default(),
            },
        }
    }
    /// Checks `pca_variance` in (0, 1], `pca_max_components >= 1`, `smoothing_sigma >= 0`.
    pub fn validate(&self) -> Result<()> {
        if self.pca_variance.is_nan() || self.pca_variance <= 0.0 || self.pca_variance > 1.0 {
            return Err(SegmentError::InvalidOptions(
                "pca_variance must be in (0, 1]".into(),
            ));
        }
        if self.pca_max_components == 0 {
            return Err(SegmentError::InvalidOptions(
                "pca_max_components must be >= 1".into(),
            ));
        }
        if self.smoothing_sigma.is_nan() || self.smoothing_sigma < 0.0 {
            return Err(SegmentError::InvalidOptions(
                "smoothing_sigma must be >= 0".into(),
            ));
        }
        Ok(())
    }
}

/// A cube in memory: (line, sample, band) f32.
pub struct CubeData<'a> {
    /// Values, `lines * samples * bands`, band fastest.
    pub bip: &'a [f32],
    /// Number of lines.
    pub lines: usize,
    /// Pixels per line.
    pub samples: usize,
    /// Number of bands.
    pub bands: usize,
    /// Header `bbl` (1 good, 0 bad), if any.
    pub bbl: Option<&'a [f64]>,
    /// Header `data ignore value`, if any: such pixels are outside the mask.
    pub ignore_value: Option<f64>,
}

/// Seconds per step of [`cluster_cube`].
#[derive(Debug, Clone, Default)]
pub struct StepTimings {
    /// Mask erosion, pixel selection, specular exclusion.
    pub select: f64,
    /// Smoothing, normalisation, PCA, scaling.
    pub features: f64,
    /// HDBSCAN.
    pub hdbscan: f64,
    /// Default recipe: assignment of the unclustered pixels and cluster merging.
    pub merge: f64,
    /// Post-processing.
    pub post: f64,
}

/// What came out, with the intermediate facts worth reporting.
pub struct ClusterOutcome {
    /// Per-pixel labels after post-processing.
    pub post: PostResult,
    /// Mask after erosion (the clustered pixels).
    pub mask: Mask,
    /// Pixels in the eroded mask.
    pub n_masked: usize,
    /// Pixels the specular rule flags (`features::specular_valid`): left unclustered by the
    /// reference and the default's texture regime, labelled by their nearest clustered
    /// pixel in the noise regime.
    pub n_specular: usize,
    /// Shape components used.
    pub pca_components: usize,
    /// Features per row.
    pub feature_dim: usize,
    /// Clusters HDBSCAN found (before post-processing).
    pub hdbscan_clusters: usize,
    /// Points HDBSCAN ran on (the default recipe's subsample) and the tree it used.
    pub hdbscan_points: usize,
    /// The spanning tree HDBSCAN used.
    pub hdbscan_tree: MstAlgorithm,
    /// Feature rows (n_rows x feature_dim) and their mask-pixel indices: the non-specular
    /// pixels, or, in the default recipe's noise regime, every mask pixel (its specular
    /// pixels then take the label of their nearest clustered pixel in feature space).
    pub features: Vec<f64>,
    /// Mask-pixel index of every feature row.
    pub valid_index: Vec<usize>,
    /// Seconds per step.
    pub timings: StepTimings,
    /// Default recipe: which features it used (see `default_features`); `None` for the
    /// reference.
    pub regime: Option<NoiseRegime>,
    /// Facts about the input worth a user's attention (noisy bands, a weak signal); empty
    /// when there are none. The library does not print them.
    pub warnings: Vec<String>,
}

/// Runs a recipe. `mask`: cube-space mask before erosion (None: every pixel that is finite
/// and not the ignore value, without erosion).
pub fn cluster_cube(
    cube: &CubeData,
    mask: Option<&Mask>,
    opts: &ClusterOptions,
) -> Result<ClusterOutcome> {
    opts.validate()?;
    let mut timings = StepTimings::default();
    let clock = std::time::Instant::now();
    let lap = |t: &mut f64, since: &mut std::time::Instant| {
        *t = since.elapsed().as_secs_f64();
        *since = std::time::Instant::now();
    };
    let mut since = clock;
    let (rows, cols, bands) = (cube.lines, cube.samples, cube.bands);
    if cube.bip.len() != rows * cols * bands {
        return Err(SegmentError::InvalidInput(
            "cube buffer does not match its size".into(),
        ));
    }
    let band_ids: Vec<usize> = match (opts.use_bbl, cube.bbl) {
        (true, Some(bbl)) => (0..bands).filter(|&b| bbl[b] != 0.0).collect(),
        _ => (0..bands).collect(),
    };
    if band_ids.is_empty() {
        return Err(SegmentError::InvalidInput(
            "every band is marked bad in `bbl`".into(),
        ));
    }
    let pixel_ok = |i: usize| -> bool {
        let s = &cube.bip[i * bands..(i + 1) * bands];
        let first = s[band_ids[0]] as f64;
        if cube.ignore_value == Some(first) {
            return false;
        }
        band_ids.iter().all(|&b| s[b].is_finite())
    };
    let m = match mask {
        Some(m) => {
            if (m.rows, m.cols) != (rows, cols) {
                return Err(SegmentError::InvalidInput(format!(
                    "mask is {} x {}, the cube is {rows} x {cols}",
                    m.rows, m.cols
                )));
            }
            let mut e = erode_cross(m, opts.mask_erosion);
            for i in 0..rows * cols {
                if e.data[i] && !pixel_ok(i) {
                    e.data[i] = false;
                }
            }
            e
        }
        None => Mask {
            rows,
            cols,
            data: (0..rows * cols).map(pixel_ok).collect(),
        },
    };
    let n_masked = m.count();
    if n_masked < 100 {
        return Err(SegmentError::InvalidInput(format!(
            "only {n_masked} pixels left in the mask after erosion; at least 100 are needed"
        )));
    }
    let bsel = band_ids.len();
    let mut work: Vec<f32>;
    let cube_sm: Vec<f32>;
    let src: &[f32] = if opts.smoothing_sigma > 0.0 {
        let mut c = cube.bip.to_vec();
        gaussian_smooth(&mut c, rows, cols, bands, &m.data, opts.smoothing_sigma);
        cube_sm = c;
        &cube_sm
    } else {
        cube.bip
    };
    work = Vec::with_capacity(n_masked * bsel);
    for i in 0..rows * cols {
        if m.data[i] {
            let s = &src[i * bands..(i + 1) * bands];
            work.extend(band_ids.iter().map(|&b| s[b]));
        }
    }
    let valid = specular_valid(&work, bsel);
    let n_valid = valid.iter().filter(|&&v| v).count();
    let n_specular = n_masked - n_valid;
    // Raster index of every mask pixel, for the neighbour differences of the noise estimate.
    let masked_at: Vec<usize> = (0..rows * cols).filter(|&i| m.data[i]).collect();
    lap(&mut timings.select, &mut since);
    let mut warnings = Vec::new();
    let mut noise_info = None;
    let mut regime = None;
    // Feature rows: their mask-pixel indices, and which of them HDBSCAN sees (None: all).
    let (valid_index, in_hdbscan, features, dim, pcs, mut hd) = match opts.recipe {
        Recipe::Reference => {
            let valid_index: Vec<usize> = (0..n_masked).filter(|&i| valid[i]).collect();
            let mut spectra: Vec<f32> = Vec::with_capacity(n_valid * bsel);
            for &i in &valid_index {
                spectra.extend_from_slice(&work[i * bsel..(i + 1) * bsel]);
            }
            drop(work);
            // The reference's features are unchanged; the signal check only warns.
            let valid_at: Vec<usize> = valid_index.iter().map(|&i| masked_at[i]).collect();
            if let Ok(noise) = shift_difference_noise(&spectra, bsel, &valid_at, rows, cols, None) {
                let ratio = signal_ratio(&spectra, bsel, &noise.sigma);
                if ratio < MIN_SIGNAL_RATIO {
                    warnings.push(no_signal_message(ratio));
                }
            }
            let (f, dim, pcs, hd) = reference_features(&spectra, bsel, n_valid, opts)?;
            (valid_index, None, f, dim, pcs, hd)
        }
        Recipe::Default => {
            let grid = PixelGrid {
                raster: &masked_at,
                rows,
                cols,
            };
            let df = default_features(
                &work,
                bsel,
                &grid,
                &valid,
                opts.pca_max_components,
                opts.pca_variance,
            )?;
            drop(work);
            warnings.extend(df.warnings);
            regime = Some(df.regime);
            if df.regime == NoiseRegime::Noise {
                noise_info = Some(NoiseMergeInput {
                    scores: df.noise_scores,
                    dim: df.components,
                    pixel_noise: df.pixel_noise,
                    brightness: df.brightness,
                });
            }
            let hd = default_hdbscan(n_valid);
            (
                df.rows,
                df.in_hdbscan,
                df.features,
                df.dim,
                df.components,
                hd,
            )
        }
    };
    hd.algorithm = opts.hdbscan_mst;
    let hdbscan_points = match opts.recipe {
        Recipe::Reference => n_valid,
        Recipe::Default => n_valid.div_ceil(subsample_stride(n_valid, opts.max_cluster_points)),
    };
    lap(&mut timings.features, &mut since);
    let labels = match opts.recipe {
        Recipe::Reference => {
            let l = hdbscan(&features, dim, &hd)?;
            lap(&mut timings.hdbscan, &mut since);
            l
        }
        Recipe::Default => {
            let l = hdbscan_subsampled(
                &features,
                dim,
                &hd,
                opts.max_cluster_points,
                in_hdbscan.as_deref(),
            )?;
            lap(&mut timings.hdbscan, &mut since);
            let l = merge_default(&features, dim, l, noise_info.as_ref());
            lap(&mut timings.merge, &mut since);
            l
        }
    };
    let hdbscan_clusters = labels.iter().copied().max().map_or(0, |m| (m + 1) as usize);
    let mut full = vec![-2i32; n_masked];
    for (k, &i) in valid_index.iter().enumerate() {
        full[i] = labels[k];
    }
    let post = postprocess(&m, &full, &opts.post);
    lap(&mut timings.post, &mut since);
    Ok(ClusterOutcome {
        post,
        mask: m,
        n_masked,
        n_specular,
        pca_components: pcs,
        feature_dim: dim,
        hdbscan_clusters,
        hdbscan_points,
        hdbscan_tree: opts.hdbscan_mst.resolve(hdbscan_points),
        features,
        valid_index,
        timings,
        regime,
        warnings,
    })
}

/// §2.3-2.5: SNV, PCA (min(25, B, max(3, n/10)) components, variance target, >= 3 kept),
/// standardisation, 0.25 x standardised mean intensity; HDBSCAN production parameters.
fn reference_features(
    spectra: &[f32],
    bands: usize,
    n: usize,
    opts: &ClusterOptions,
) -> Result<(Vec<f64>, usize, usize, HdbscanParams)> {
    let intensity: Vec<f64> = spectra
        .chunks_exact(bands)
        .map(|s| s.iter().map(|&v| v as f64).sum::<f64>() / bands as f64)
        .collect();
    let mut snv_spectra = spectra.to_vec();
    snv(&mut snv_spectra, bands);
    let n_comp = opts.pca_max_components.min(bands).min((n / 10).max(3));
    let p = pca(&snv_spectra, bands, n_comp, opts.pca_variance, 3)?;
    let k = p.kept;
    let mut scores = p.scores;
    standardise(&mut scores, k);
    let mi = intensity.iter().sum::<f64>() / n as f64;
    let sd = (intensity.iter().map(|v| (v - mi).powi(2)).sum::<f64>() / n as f64).sqrt();
    let dim = k + 1;
    let mut f = Vec::with_capacity(n * dim);
    for r in 0..n {
        f.extend_from_slice(&scores[r * k..(r + 1) * k]);
        f.push(0.25 * (intensity[r] - mi) / (sd + 1e-10));
    }
    let hd = HdbscanParams {
        min_cluster_size: (n / 400).clamp(10, 30),
        min_samples: Some((n / 1000).clamp(3, 8)),
        selection: Selection::Eom,
        cluster_selection_epsilon: 0.3,
        allow_single_cluster: true,
        ..Default::default()
    };
    Ok((f, dim, k, hd))
}

/// Every how many points [`hdbscan_subsampled`] keeps one (1: all).
fn subsample_stride(n: usize, max_points: Option<usize>) -> usize {
    match max_points.filter(|&m| m >= 2 && n > m) {
        Some(m) => n.div_ceil(m),
        None => 1,
    }
}

/// HDBSCAN on every `stride`-th eligible point (at most `max_points`; `eligible` None: all
/// points), the others labelled as their nearest subsampled point (exact 1-NN; noise stays
/// noise). The cluster-size parameters follow the subsample size, as they would for a
/// smaller image of the same object.
fn hdbscan_subsampled(
    f: &[f64],
    d: usize,
    hd: &HdbscanParams,
    max_points: Option<usize>,
    eligible: Option<&[bool]>,
) -> Result<Vec<i32>> {
    let n = f.len() / d;
    let candidates: Vec<usize> = match eligible {
        Some(e) => (0..n).filter(|&r| e[r]).collect(),
        None => (0..n).collect(),
    };
    let stride = subsample_stride(candidates.len(), max_points);
    if stride == 1 && candidates.len() == n {
        return hdbscan(f, d, hd);
    }
    let picked: Vec<usize> = candidates.into_iter().step_by(stride).collect();
    let mut slot = vec![u32::MAX; n];
    for (j, &r) in picked.iter().enumerate() {
        slot[r] = j as u32;
    }
    let sub: Vec<f64> = picked
        .iter()
        .flat_map(|&r| f[r * d..(r + 1) * d].iter().copied())
        .collect();
    let ns = picked.len();
    let mut hs = hd.clone();
    hs.min_cluster_size = default_min_cluster_size(ns);
    let ls = hdbscan(&sub, d, &hs)?;
    let tree = KdTree::build(&sub, d);
    let labels = (0..n)
        .into_par_iter()
        .map_init(
            || (Vec::with_capacity(1), Vec::with_capacity(1)),
            |(bd, bi), r| {
                if slot[r] != u32::MAX {
                    return ls[slot[r] as usize];
                }
                tree.knn_point(&f[r * d..(r + 1) * d], 1, bd, bi);
                bi.first()
                    .map_or(-1, |&t| ls[tree.order[t as usize] as usize])
            },
        )
        .collect();
    Ok(labels)
}

/// The default recipe's HDBSCAN parameters for n points (leaf selection).
fn default_hdbscan(n: usize) -> HdbscanParams {
    HdbscanParams {
        min_cluster_size: default_min_cluster_size(n),
        min_samples: Some(8),
        selection: Selection::Leaf,
        cluster_selection_epsilon: 0.0,
        allow_single_cluster: true,
        ..Default::default()
    }
}

/// The default recipe's `min_cluster_size` for n clustered points.
fn default_min_cluster_size(n: usize) -> usize {
    (n / 600).clamp(30, 400)
}

/// Cluster counts the default recipe chooses between by silhouette. The floor of 4 was set
/// after seeing the Potsdam scores (silhouette alone prefers 2-3 clusters there, splitting off
/// only the darkest pixels); it is a tuned choice, not a derived one.
const MERGE_MIN_K: usize = 4;
const MERGE_MAX_K: usize = 10;

/// What the noise merge needs (noise regime of the default recipe).
struct NoiseMergeInput {
    /// MNF scores in noise units, n x dim.
    scores: Vec<f64>,
    dim: usize,
    /// Noise std of every pixel in score units.
    pixel_noise: Vec<f64>,
    /// Log brightness of every pixel.
    brightness: Vec<f64>,
}

/// Nearest-centroid fill of noise; with `noise` (noise regime), the noise merge
/// (`noise_merge`: clusters that are one material within the noise are joined) and Ward
/// merging only while more than MERGE_MAX_K clusters remain; without it (texture regime),
/// Ward merging down to the count in MERGE_MIN_K..=MERGE_MAX_K with the best silhouette on
/// a fixed subsample, as before the noise merge existed.
fn merge_default(
    f: &[f64],
    d: usize,
    mut labels: Vec<i32>,
    noise: Option<&NoiseMergeInput>,
) -> Vec<i32> {
    let n = labels.len();
    let k0 = labels.iter().copied().max().map_or(0, |m| m + 1) as usize;
    if k0 <= 1 {
        return labels.iter().map(|_| 0).collect();
    }
    let centroids = |labels: &[i32], k: usize| -> (Vec<f64>, Vec<f64>) {
        let mut c = vec![0.0; k * d];
        let mut cnt = vec![0.0f64; k];
        for (r, &l) in labels.iter().enumerate() {
            if l >= 0 {
                cnt[l as usize] += 1.0;
                for j in 0..d {
                    c[l as usize * d + j] += f[r * d + j];
                }
            }
        }
        for l in 0..k {
            for j in 0..d {
                c[l * d + j] /= cnt[l].max(1.0);
            }
        }
        (c, cnt)
    };
    let core: Vec<bool> = labels.iter().map(|&l| l >= 0).collect();
    let (c, _) = centroids(&labels, k0);
    for r in 0..n {
        if labels[r] < 0 {
            let mut best = (f64::INFINITY, 0);
            for l in 0..k0 {
                let d2: f64 = (0..d).map(|j| (f[r * d + j] - c[l * d + j]).powi(2)).sum();
                if d2 < best.0 {
                    best = (d2, l);
                }
            }
            labels[r] = best.1 as i32;
        }
    }
    let mut min_k = MERGE_MIN_K;
    let mut k0 = k0;
    if let Some(nm) = noise {
        let merge = |labels: &mut [i32]| {
            merge_equal_within_noise(&nm.scores, nm.dim, &nm.pixel_noise, &nm.brightness, labels)
                .after
        };
        k0 = merge(&mut labels);
        // The centroid fill above is led by brightness (shading stretches a material along
        // it); reassign those pixels by shape, then merge again.
        reassign_by_shape(&mut labels, &core, nm, k0);
        k0 = merge(&mut labels);
        // The clusters left are distinct materials within the noise: keep them all unless
        // there are more than the cluster budget.
        if k0 <= MERGE_MAX_K {
            min_k = k0;
        }
    }
    let step = (n / 3000).max(1);
    let sub: Vec<usize> = (0..n).step_by(step).collect();
    let mut ids: Vec<i32> = (0..k0 as i32).collect();
    let mut best: Option<(f64, Vec<i32>)> = None;
    loop {
        if ids.len() <= MERGE_MAX_K && ids.len() >= min_k {
            let s = if ids.len() == k0 && k0 == min_k {
                // Nothing to choose between: skip the silhouette.
                0.0
            } else {
                silhouette(f, d, &labels, &sub)
            };
            if best.as_ref().is_none_or(|(b, _)| s > *b) {
                best = Some((s, labels.clone()));
            }
        }
        if ids.len() <= min_k {
            break;
        }
        let (c, cnt) = centroids(&labels, k0);
        let mut pick = (f64::INFINITY, 0, 0);
        for a in 0..ids.len() {
            for b in a + 1..ids.len() {
                let (i, j) = (ids[a] as usize, ids[b] as usize);
                let d2: f64 = (0..d).map(|t| (c[i * d + t] - c[j * d + t]).powi(2)).sum();
                let w = cnt[i] * cnt[j] / (cnt[i] + cnt[j]) * d2;
                if w < pick.0 {
                    pick = (w, ids[a], ids[b]);
                }
            }
        }
        for l in labels.iter_mut() {
            if *l == pick.2 {
                *l = pick.1;
            }
        }
        ids.retain(|&x| x != pick.2);
    }
    let mut out = best.map(|(_, l)| l).unwrap_or(labels);
    // Consecutive ids in order of first appearance of each old id (ascending old id).
    let mut old: Vec<i32> = out.clone();
    old.sort_unstable();
    old.dedup();
    for l in out.iter_mut() {
        *l = old.binary_search(l).unwrap_or(0) as i32;
    }
    out
}

/// Gives every pixel that HDBSCAN left as noise the cluster with the nearest mean shape
/// (MNF scores, means over the clusters' core pixels); among clusters whose shapes are
/// equal within the noise (kept apart by brightness), the one with the nearest median
/// brightness.
fn reassign_by_shape(labels: &mut [i32], core: &[bool], nm: &NoiseMergeInput, k: usize) {
    let d = nm.dim;
    let mut mean = vec![0.0; k * d];
    let mut cnt = vec![0.0f64; k];
    let mut bright: Vec<Vec<f64>> = vec![Vec::new(); k];
    for (r, &l) in labels.iter().enumerate() {
        if !core[r] {
            continue;
        }
        let l = l as usize;
        cnt[l] += 1.0;
        for j in 0..d {
            mean[l * d + j] += nm.scores[r * d + j];
        }
        bright[l].push(nm.brightness[r]);
    }
    let mut med = vec![0.0; k];
    for l in 0..k {
        if cnt[l] == 0.0 {
            continue;
        }
        for j in 0..d {
            mean[l * d + j] /= cnt[l];
        }
        let b = &mut bright[l];
        b.sort_by(f64::total_cmp);
        med[l] = b[b.len() / 2];
    }
    // Shape-equal groups: clusters whose core means are within the merge distance.
    let dist = |a: usize, b: usize| -> f64 {
        (0..d)
            .map(|j| (mean[a * d + j] - mean[b * d + j]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for r in 0..labels.len() {
        if core[r] {
            continue;
        }
        let x = &nm.scores[r * d..(r + 1) * d];
        let mut best = (f64::INFINITY, usize::MAX);
        for l in 0..k {
            if cnt[l] == 0.0 {
                continue;
            }
            let d2: f64 = (0..d).map(|j| (x[j] - mean[l * d + j]).powi(2)).sum();
            if d2 < best.0 {
                best = (d2, l);
            }
        }
        if best.1 == usize::MAX {
            continue;
        }
        let c = best.1;
        let mut pick = (f64::INFINITY, c);
        for l in 0..k {
            if cnt[l] > 0.0 && (l == c || dist(l, c) < MERGE_NOISE_UNITS) {
                let db = (nm.brightness[r] - med[l]).abs();
                if db < pick.0 {
                    pick = (db, l);
                }
            }
        }
        labels[r] = pick.1 as i32;
    }
}

/// Mean silhouette over the subsample `sub` (distances within the subsample).
fn silhouette(f: &[f64], d: usize, labels: &[i32], sub: &[usize]) -> f64 {
    let k = labels.iter().copied().max().map_or(0, |m| m + 1) as usize;
    let mut total = 0.0;
    let mut count = 0usize;
    let mut sums = vec![0.0; k];
    let mut cnts = vec![0usize; k];
    for &i in sub {
        sums.iter_mut().for_each(|s| *s = 0.0);
        cnts.iter_mut().for_each(|c| *c = 0);
        for &j in sub {
            if i == j {
                continue;
            }
            let d2: f64 = (0..d).map(|t| (f[i * d + t] - f[j * d + t]).powi(2)).sum();
            sums[labels[j] as usize] += d2.sqrt();
            cnts[labels[j] as usize] += 1;
        }
        let own = labels[i] as usize;
        if cnts[own] == 0 {
            continue;
        }
        let a = sums[own] / cnts[own] as f64;
        let b = (0..k)
            .filter(|&l| l != own && cnts[l] > 0)
            .map(|l| sums[l] / cnts[l] as f64)
            .fold(f64::INFINITY, f64::min);
        if b.is_finite() {
            total += (b - a) / a.max(b);
            count += 1;
        }
    }
    if count == 0 {
        -1.0
    } else {
        total / count as f64
    }
}
