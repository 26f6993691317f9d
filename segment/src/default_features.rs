//! The default recipe's per-pixel features, aware of the noise of every band.
//!
//! Method. The noise of each band is estimated from the cube itself (`noise`: robust shift
//! differences of 4-neighbours inside the mask). Then one of two regimes:
//!
//! - **Noise regime** (neighbouring pixels differ by sensor noise: a close-range capture of
//!   an artefact). Each spectrum x becomes its shape s = (x - m) / c, with m and c its mean
//!   and standard deviation over the bands weighted by the bands' inverse noise variance:
//!   invariant to shading (a gain), to a dark offset and to a spectrally flat highlight (an
//!   added constant), and a noisy band neither leaks its noise into every band through m and
//!   c nor dominates them. The shapes are whitened by their own noise (estimated from the
//!   shapes of neighbouring pixels, scaled back by their contrast c) and projected on their
//!   principal components (the MNF transform), so components are ordered by signal-to-noise
//!   ratio and a band with ten times the noise of the others weighs as much as any. The
//!   components kept are those whose eigenvalue (1 + signal-to-noise ratio) is at least
//!   [`MNF_MIN_EIGENVALUE`] (at least [`MNF_MIN_KEEP`], at most the component cap: a
//!   share of the variance would drop two similar materials' component whenever others
//!   differ by hundreds of noise units). Pixel i has shape noise
//!   c_ref / c_i (in units of the noise of a pixel of median contrast c_ref); its
//!   components are divided by that factor where it exceeds 1, which gives every pixel at
//!   most the median pixel's noise (dark or flat pixels would otherwise spread over the
//!   shape space). The last feature is the standardised log contrast log c, a brightness
//!   that shading scales but a highlight does not.
//! - **Texture regime** (neighbouring pixels differ by real spectral changes: coarse pixels
//!   of a varied scene, e.g. EnMAP's 30 m over Potsdam). The shift differences are then not
//!   noise, and whitening by them would weigh bands by their local variability: the
//!   previous default features are kept (shape x / mean(x), PCA to `pca_variance` of the
//!   variance, damping of dark pixels by [`SHAPE_NOISE_EXPONENT`], log mean brightness).
//!
//! The regime is told by the robust correlation of the shape differences of adjacent bands
//! (`BandNoise::adjacent_correlation`): independent sensor noise gives about 0, a spectral
//! change between neighbours moves adjacent bands together. Measured: -0.06 to 0.02 on the
//! `synthetic_materials` cubes (12 to 204 bands), 0.02 on the 204-band synthetic capture,
//! 0.99 on Potsdam; the threshold is [`TEXTURE_CORRELATION`] = 0.5. The demo's rendered
//! capture (textured albedo, shot noise, reflectance) is in the noise regime.
//!
//! Limits: a highlight in raw DN carries the lamp's spectrum, not a constant, so the shapes
//! keep it (reflectance cubes, the pipeline's preferred input, do not have this problem:
//! there it is flat); pixels clipped at the sensor's or the white panel's maximum change
//! shape and may form a cluster of their own.
//!
//! A cube that is noise only (in the noise regime, no band of the spectra or of the shapes
//! varies more than its noise: [`MIN_SIGNAL_RATIO`]) is an error, not an empty map.
//!
//! Memory: one n x bands f32 copy of the spectra (the shapes), reused by both passes, plus
//! the noise estimate's pair differences (see `noise`). Time on a 512 x 512 x 204 cube, 2
//! threads: 0.5 s (three noise estimates of about 0.08 s, two shape passes, the MNF
//! covariance) of the recipe's 1.1 s.

use crate::error::{Result, SegmentError};
use crate::features::pca;
use crate::noise::{mnf, shift_difference_noise, signal_ratio, BandNoise};

/// Texture regime: the shape scores of a pixel with mean brightness m below the median
/// m_med are multiplied by (m / m_med)^SHAPE_NOISE_EXPONENT (brighter pixels keep weight 1).
///
/// Why: the shape (spectrum / mean) of a dark pixel is mostly noise, since dividing by a
/// small mean amplifies it; under shot noise its std grows as 1/sqrt(m), hence the square
/// root, which gives every pixel about the same shape noise. Undamped, the dark pixels
/// (black slip and shadow on a sherd, water on Potsdam) spread over a large part of the
/// shape space, HDBSCAN finds several leaf clusters in that noise, the merge spends the
/// cluster budget on them and squeezes the other materials together. The brightness
/// feature still separates dark materials. Measured: Potsdam ARI 0.284 -> 0.393, NMI
/// 0.340 -> 0.415; synthetic cube unchanged (0.996); Potsdam ARI better in 7 of 9
/// perturbed settings (min_samples, components, cluster size, smoothing, brightness
/// weight, and NMI better in all 9). The noise regime damps by the measured noise instead.
pub const SHAPE_NOISE_EXPONENT: f64 = 0.5;

/// Below this signal ratio ([`signal_ratio`]: 1 for pure noise) the cube is taken for noise.
pub const MIN_SIGNAL_RATIO: f64 = 1.5;

/// A band whose noise is over this many times the median band's is reported as noisy, and
/// starts with weight (factor x median / sigma)^2 in the first shape pass.
pub const NOISY_BAND_FACTOR: f64 = 3.0;

/// Adjacent-band correlation of the shape differences from which the texture regime holds.
pub const TEXTURE_CORRELATION: f64 = 0.5;

/// Noise regime: MNF components are kept while their eigenvalue (1 + signal-to-noise
/// ratio) is at least this: signal variance at least the noise variance.
pub const MNF_MIN_EIGENVALUE: f64 = 2.0;

/// Noise regime: MNF components kept at least (a 2-material cube has one signal component;
/// a second gives HDBSCAN a little room).
pub const MNF_MIN_KEEP: usize = 2;

/// Which features [`default_features`] computed (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseRegime {
    /// Neighbouring pixels differ by sensor noise: MNF shape components and log contrast.
    Noise,
    /// Neighbouring pixels differ by real spectral changes: shape PCA and log mean brightness.
    Texture,
}

/// The valid pixels' places: `raster[r]` is the row-major index of spectrum r in a
/// `rows` x `cols` image (strictly increasing).
pub struct PixelGrid<'a> {
    /// Row-major pixel index of every spectrum.
    pub raster: &'a [usize],
    /// Image size.
    pub rows: usize,
    /// Image width.
    pub cols: usize,
}

/// Features for HDBSCAN and what the noise merge needs.
pub struct DefaultFeatures {
    /// The input row (mask pixel) of every feature row: all of them in the noise regime,
    /// the valid (non-specular) ones in the texture regime.
    pub rows: Vec<usize>,
    /// Noise regime: which feature rows HDBSCAN runs on (the valid ones; the specular
    /// pixels are only labelled); `None` in the texture regime (all).
    pub in_hdbscan: Option<Vec<bool>>,
    /// rows x dim: the shape components, then the brightness feature.
    pub features: Vec<f64>,
    /// Features per row: `components` + 1.
    pub dim: usize,
    /// Shape components (MNF or PCA).
    pub components: usize,
    /// Which features these are.
    pub regime: NoiseRegime,
    /// Noise regime (empty otherwise): the MNF scores in noise units (n x components,
    /// undamped), every pixel's noise std in those units, and its log brightness.
    pub noise_scores: Vec<f64>,
    /// Noise regime: each pixel's noise std in those units.
    pub pixel_noise: Vec<f64>,
    /// Noise regime: each pixel's log brightness.
    pub brightness: Vec<f64>,
    /// Per-band noise std of the spectra (shift differences).
    pub band_noise: Vec<f64>,
    /// The regime's test statistic (module docs).
    pub adjacent_correlation: f64,
    /// Noisy bands, the regime when it is the texture one.
    pub warnings: Vec<String>,
}

/// The default recipe's features of the n mask pixels' spectra (n x bands), `valid[i]`
/// false for the specular ones (see [`DefaultFeatures::rows`]); `max_components` and
/// `variance` as `ClusterOptions::pca_max_components` and `pca_variance` (the latter for
/// the texture regime only). Errors: [`SegmentError::NoSignal`] for a cube of noise,
/// [`SegmentError::InvalidInput`] when no two pixels are neighbours or the inputs disagree.
///
/// Specular pixels: the reference leaves the brightest 2 % out (`features::specular_valid`),
/// which on a cube without highlights is the brightest part of the brightest material. The
/// noise regime's shapes are unchanged by a flat highlight, so those pixels get features and
/// a label (their nearest clustered pixel's), without entering HDBSCAN (where a saturated
/// highlight could form a cluster of its own).
pub fn default_features(
    spectra: &[f32],
    bands: usize,
    grid: &PixelGrid,
    valid: &[bool],
    max_components: usize,
    variance: f64,
) -> Result<DefaultFeatures> {
    let n = spectra.len() / bands;
    if valid.len() != n || grid.raster.len() != n {
        return Err(SegmentError::InvalidInput(
            "default features: spectra, flags and pixel positions disagree".into(),
        ));
    }
    let noise_of = |values: &[f32], scale: Option<&[f64]>| -> Result<BandNoise> {
        shift_difference_noise(values, bands, grid.raster, grid.rows, grid.cols, scale)
    };
    let raw = noise_of(spectra, None)?;
    let med_sigma = median(&raw.sigma);
    let n_comp = max_components.min(bands).min((n / 10).max(3));
    // First pass: only the outlying bands weighed down, to tell the regime.
    let lim = NOISY_BAND_FACTOR * med_sigma;
    let robust: Vec<f64> = raw
        .sigma
        .iter()
        .map(|&s| if s <= lim { 1.0 } else { (lim / s).powi(2) })
        .collect();
    let mut shape = spectra.to_vec();
    let contrast = shapes(spectra, bands, &robust, &mut shape);
    let first = noise_of(&shape, Some(&contrast))?;
    if first.adjacent_correlation >= TEXTURE_CORRELATION {
        drop(shape);
        let rows: Vec<usize> = (0..n).filter(|&i| valid[i]).collect();
        let mut subset = Vec::with_capacity(rows.len() * bands);
        for &i in &rows {
            subset.extend_from_slice(&spectra[i * bands..(i + 1) * bands]);
        }
        let n_comp = max_components.min(bands).min((rows.len() / 10).max(3));
        let mut df = texture_features(&subset, bands, n_comp, variance, raw, &first)?;
        df.rows = rows;
        return Ok(df);
    }
    let mut warnings = Vec::new();
    let noisy: Vec<String> = raw
        .sigma
        .iter()
        .enumerate()
        .filter(|(_, &s)| s > lim)
        .map(|(b, s)| format!("{b} ({:.1}x)", s / med_sigma))
        .collect();
    if !noisy.is_empty() {
        warnings.push(format!(
            "noisy bands (noise over {NOISY_BAND_FACTOR}x the median band's): {}; weighed \
             by their noise",
            noisy.join(", ")
        ));
    }
    // Signal check: the spectra (shading, materials) or the shapes (materials under
    // texture) must vary more than their noise somewhere.
    let c_ref = median(&contrast);
    let units: Vec<f64> = first.sigma.iter().map(|s| s / c_ref).collect();
    let ratio = signal_ratio(spectra, bands, &raw.sigma).max(signal_ratio(&shape, bands, &units));
    if ratio < MIN_SIGNAL_RATIO {
        return Err(SegmentError::NoSignal(no_signal_message(ratio)));
    }
    // Second pass: every band weighed by its inverse shape-noise variance.
    let weight: Vec<f64> = first.sigma.iter().map(|s| 1.0 / (s * s)).collect();
    let contrast = shapes(spectra, bands, &weight, &mut shape);
    let noise = noise_of(&shape, Some(&contrast))?;
    let c_ref = median(&contrast);
    let units: Vec<f64> = noise.sigma.iter().map(|s| s / c_ref).collect();
    let pixel_noise: Vec<f64> = contrast.iter().map(|c| c_ref / c).collect();
    let p = mnf(
        &mut shape,
        bands,
        &units,
        n_comp,
        MNF_MIN_EIGENVALUE,
        MNF_MIN_KEEP,
    )?;
    drop(shape);
    let k = p.kept;
    let sd0 = column_std(&p.scores, k, 0);
    let brightness: Vec<f64> = contrast.iter().map(|&c| c.ln()).collect();
    let (bm, bs) = mean_std(&brightness);
    let dim = k + 1;
    let mut features = Vec::with_capacity(n * dim);
    for r in 0..n {
        let w = (1.0 / pixel_noise[r]).min(1.0) / sd0;
        features.extend(p.scores[r * k..(r + 1) * k].iter().map(|v| v * w));
        features.push((brightness[r] - bm) / bs);
    }
    Ok(DefaultFeatures {
        rows: (0..n).collect(),
        in_hdbscan: Some(valid.to_vec()),
        features,
        dim,
        components: k,
        regime: NoiseRegime::Noise,
        noise_scores: p.scores,
        pixel_noise,
        brightness,
        band_noise: raw.sigma,
        adjacent_correlation: first.adjacent_correlation,
        warnings,
    })
}

/// The text of [`SegmentError::NoSignal`].
pub fn no_signal_message(ratio: f64) -> String {
    format!(
        "no band varies more than its noise (signal ratio {ratio:.2}; pure noise gives 1, \
         below {MIN_SIGNAL_RATIO} is taken for noise): clusters would be noise"
    )
}

/// Writes the weighted shapes (x - m) / c of `spectra` into `out` and returns every
/// pixel's contrast c (weights need not be normalised; c > 0 always).
fn shapes(spectra: &[f32], bands: usize, weight: &[f64], out: &mut [f32]) -> Vec<f64> {
    let wsum: f64 = weight.iter().sum();
    let w: Vec<f64> = weight.iter().map(|v| v / wsum).collect();
    let mut contrast = Vec::with_capacity(spectra.len() / bands);
    for (x, s) in spectra.chunks_exact(bands).zip(out.chunks_exact_mut(bands)) {
        let m: f64 = x.iter().zip(&w).map(|(&v, w)| v as f64 * w).sum();
        let var: f64 = x
            .iter()
            .zip(&w)
            .map(|(&v, w)| w * (v as f64 - m).powi(2))
            .sum();
        // A pixel equal in every band has no shape: all zeros, and a tiny positive
        // contrast so that its noise factor is large (it is damped to the centre).
        let c = if var > 0.0 {
            var.sqrt()
        } else {
            f64::MIN_POSITIVE.sqrt()
        };
        contrast.push(c);
        for (o, &v) in s.iter_mut().zip(x) {
            *o = ((v as f64 - m) / c) as f32;
        }
    }
    contrast
}

/// The texture regime: the features of the default recipe before noise awareness.
fn texture_features(
    spectra: &[f32],
    bands: usize,
    n_comp: usize,
    variance: f64,
    raw: BandNoise,
    first: &BandNoise,
) -> Result<DefaultFeatures> {
    let n = spectra.len() / bands;
    let mut shape = spectra.to_vec();
    let mut logm = Vec::with_capacity(n);
    for s in shape.chunks_exact_mut(bands) {
        let m = s.iter().map(|&v| v as f64).sum::<f64>() / bands as f64;
        let m = if m > 0.0 { m } else { 1e-6 };
        logm.push(m.ln());
        for v in s.iter_mut() {
            *v = (*v as f64 / m) as f32;
        }
    }
    let p = pca(&shape, bands, n_comp, variance, 3)?;
    drop(shape);
    let k = p.kept;
    let sd0 = column_std(&p.scores, k, 0);
    let (lm, ls) = mean_std(&logm);
    let med = median(&logm);
    let dim = k + 1;
    let mut features = Vec::with_capacity(n * dim);
    for r in 0..n {
        let w = ((logm[r] - med) * SHAPE_NOISE_EXPONENT).exp().min(1.0);
        features.extend(p.scores[r * k..(r + 1) * k].iter().map(|v| v / sd0 * w));
        features.push((logm[r] - lm) / ls);
    }
    Ok(DefaultFeatures {
        rows: Vec::new(),
        in_hdbscan: None,
        features,
        dim,
        components: k,
        regime: NoiseRegime::Texture,
        noise_scores: Vec::new(),
        pixel_noise: Vec::new(),
        brightness: Vec::new(),
        band_noise: raw.sigma,
        adjacent_correlation: first.adjacent_correlation,
        warnings: vec![format!(
            "neighbouring pixels differ by more than noise (adjacent-band correlation of their \
             differences {:.2} >= {TEXTURE_CORRELATION}): variance-based features, no noise \
             whitening or noise merge",
            first.adjacent_correlation
        )],
    })
}

/// Population std of column `c` of an n x k matrix (1 if zero).
fn column_std(x: &[f64], k: usize, c: usize) -> f64 {
    let col: Vec<f64> = x.chunks_exact(k).map(|r| r[c]).collect();
    mean_std(&col).1
}

/// Mean and population std (std 1 when zero or undefined).
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt();
    (m, if sd > 0.0 { sd } else { 1.0 })
}

/// The upper median (element n / 2 in ascending order); 0 for an empty slice.
fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    let mid = s.len() / 2;
    *s.select_nth_unstable_by(mid, f64::total_cmp).1
}
