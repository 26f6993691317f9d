//! Per-band noise estimated from the cube itself, and noise-whitened principal components
//! (the minimum noise fraction transform with a diagonal noise covariance).
//!
//! Noise: neighbouring pixels see nearly the same surface, so the difference of two
//! horizontally or vertically adjacent spectra (both inside the mask) is, in most pairs,
//! noise only, with variance 2 sigma_b^2 in band b. Pairs that straddle a material edge, a
//! highlight or a texture line are a minority and are outliers, so the scale is taken
//! robustly: sigma_b = 1.4826 * MAD_b / sqrt(2) (MAD: median absolute deviation from the
//! median; 1.4826 makes it the std of a normal). This is the shift-difference noise estimate
//! of the MNF transform (Green et al. 1988), made robust: on a 64 x 64 test image with a
//! step edge of 5 to 20 noise levels through it, every band's estimate is within 6 % of the
//! truth. It measures texture, not noise, where most neighbours differ for real (coarse
//! pixels of a varied scene, as EnMAP's 30 m over a city); [`BandNoise::adjacent_correlation`]
//! tells the two apart, and `default_features` does not whiten in that case.
//!
//! MNF: dividing every band by its noise std makes the noise white (unit variance in every
//! direction, assuming independent bands), and a PCA of the whitened data then orders the
//! components by signal-to-noise ratio: an eigenvalue is 1 + SNR of its component. A band
//! with ten times the noise of the others no longer dominates the first components, so the
//! clustering does not split a material along that band's noise.
//!
//! Memory: the pair differences are kept band-major for at most [`MAX_NOISE_PAIRS`] pairs
//! (about 27 MB at 204 bands); the whitened copy of the data is n x bands f32.

use rayon::prelude::*;

use crate::error::{Result, SegmentError};
use crate::features::pca;

/// At most this many neighbour pairs (a regular subsample in raster order) enter the
/// noise estimate: the MAD of 32768 normal samples has about 0.6 % relative standard error.
pub const MAX_NOISE_PAIRS: usize = 32_768;

/// Per-band noise std and how many neighbour pairs it came from.
#[derive(Debug, Clone)]
pub struct BandNoise {
    /// Noise std of every column, in the units of the values (before `row_scale`).
    pub sigma: Vec<f64>,
    /// Neighbour pairs used.
    pub pairs: usize,
    /// Median over adjacent bands (b, b + 1) of the robust correlation of their neighbour
    /// differences: about 0 when the differences are sensor noise (independent per band),
    /// near 1 when neighbouring pixels differ by real spectral changes (texture, mixing).
    pub adjacent_correlation: f64,
}

/// The noise std of each of the `dim` columns of `values` (n x dim, row-major), whose row
/// r is the pixel at raster index `raster[r]` (strictly increasing) of a `rows` x `cols`
/// image. `row_scale`: rows were divided by these factors (e.g. a per-pixel contrast), so
/// each pair's difference is multiplied back by the pair's mean factor and the result is
/// the noise before the division. Fails when no two rows are 4-neighbours.
pub fn shift_difference_noise(
    values: &[f32],
    dim: usize,
    raster: &[usize],
    rows: usize,
    cols: usize,
    row_scale: Option<&[f64]>,
) -> Result<BandNoise> {
    let n = raster.len();
    if values.len() != n * dim
        || raster.last().is_some_and(|&p| p >= rows * cols)
        || row_scale.is_some_and(|s| s.len() != n)
    {
        return Err(SegmentError::InvalidInput(
            "noise estimate: values and pixel positions disagree".into(),
        ));
    }
    let mut row_at = vec![u32::MAX; rows * cols];
    for (r, &p) in raster.iter().enumerate() {
        row_at[p] = r as u32;
    }
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(2 * n);
    for (r, &p) in raster.iter().enumerate() {
        let (y, x) = (p / cols, p % cols);
        if x + 1 < cols && row_at[p + 1] != u32::MAX {
            pairs.push((r as u32, row_at[p + 1]));
        }
        if y + 1 < rows && row_at[p + cols] != u32::MAX {
            pairs.push((r as u32, row_at[p + cols]));
        }
    }
    drop(row_at);
    if pairs.is_empty() {
        return Err(SegmentError::InvalidInput(
            "noise estimate: no two clustered pixels are neighbours".into(),
        ));
    }
    let stride = pairs.len().div_ceil(MAX_NOISE_PAIRS);
    let pairs: Vec<(u32, u32)> = pairs.into_iter().step_by(stride).collect();
    let np = pairs.len();
    // Band-major differences, so that each band's median runs on one contiguous slice.
    let mut diff = vec![0f32; np * dim];
    for (k, &(a, b)) in pairs.iter().enumerate() {
        let scale = row_scale.map_or(1.0, |s| 0.5 * (s[a as usize] + s[b as usize])) as f32;
        let (a, b) = (a as usize * dim, b as usize * dim);
        for j in 0..dim {
            diff[j * np + k] = (values[b + j] - values[a + j]) * scale;
        }
    }
    let correlations: Vec<f64> = (0..dim.saturating_sub(1))
        .into_par_iter()
        .map(|j| {
            robust_correlation(
                &diff[j * np..(j + 1) * np],
                &diff[(j + 1) * np..(j + 2) * np],
            )
        })
        .collect();
    let adjacent_correlation = if correlations.is_empty() {
        0.0
    } else {
        let mut c = correlations;
        let mid = c.len() / 2;
        *c.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let mut sigma: Vec<f64> = diff
        .par_chunks_mut(np)
        .map(|d| robust_scale(d) / std::f64::consts::SQRT_2)
        .collect();
    // A band whose differences are all zero (constant, or quantised far below one step)
    // gets the median noise of the others: whitening must not divide by zero, and such a
    // band has (nearly) no variance to amplify.
    let mut positive: Vec<f64> = sigma.iter().copied().filter(|&s| s > 0.0).collect();
    let fallback = if positive.is_empty() {
        1.0
    } else {
        let mid = positive.len() / 2;
        *positive.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    for s in sigma.iter_mut() {
        if !s.is_finite() || *s <= 0.0 {
            *s = fallback;
        }
    }
    Ok(BandNoise {
        sigma,
        pairs: np,
        adjacent_correlation,
    })
}

/// Robust correlation of two samples (Gnanadesikan and Kettenring): with u and v scaled to
/// unit robust std, (S(u + v)^2 - S(u - v)^2) / (S(u + v)^2 + S(u - v)^2), S the MAD scale.
fn robust_correlation(a: &[f32], b: &[f32]) -> f64 {
    let (sa, sb) = (robust_scale(&mut a.to_vec()), robust_scale(&mut b.to_vec()));
    if !sa.is_finite() || !sb.is_finite() || sa <= 0.0 || sb <= 0.0 {
        return 0.0;
    }
    let mut sum: Vec<f32> = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 / sa + y as f64 / sb) as f32)
        .collect();
    let mut dif: Vec<f32> = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 / sa - y as f64 / sb) as f32)
        .collect();
    let (p, m) = (
        robust_scale(&mut sum).powi(2),
        robust_scale(&mut dif).powi(2),
    );
    if p + m > 0.0 {
        (p - m) / (p + m)
    } else {
        0.0
    }
}

/// Robust std of `d` (reordered in place): 1.4826 x MAD, or, when more than half the
/// values tie so that the MAD is 0 (integer data with sub-DN noise), the mean absolute
/// deviation scaled to a normal's std (sqrt(pi / 2)).
fn robust_scale(d: &mut [f32]) -> f64 {
    let mid = d.len() / 2;
    let med = *d.select_nth_unstable_by(mid, f32::total_cmp).1 as f64;
    let mut dev: Vec<f32> = d.iter().map(|&v| (v as f64 - med).abs() as f32).collect();
    let mad = *dev.select_nth_unstable_by(mid, f32::total_cmp).1 as f64;
    if mad > 0.0 {
        return 1.4826 * mad;
    }
    let mean_abs = dev.iter().map(|&v| v as f64).sum::<f64>() / dev.len() as f64;
    mean_abs * (std::f64::consts::PI / 2.0).sqrt()
}

/// Noise-whitened principal components of n x dim data.
pub struct Mnf {
    /// Scores of the kept components, n x kept, in noise units (unit noise variance).
    pub scores: Vec<f64>,
    /// Components kept.
    pub kept: usize,
    /// Eigenvalues of the kept components (1 + their signal-to-noise ratio), descending.
    pub eigenvalues: Vec<f64>,
}

/// The MNF transform of `data` (n x dim, overwritten by its whitened copy) with per-column
/// noise std `sigma`: the components whose eigenvalue is at least `min_eigenvalue` (signal
/// variance at least `min_eigenvalue - 1` times the noise), at least `min_keep` and at most
/// `max_comp` of them. A threshold on the signal-to-noise ratio rather than on a share of
/// the variance: a share would drop a weak but clear difference (two similar materials,
/// tens of noise units apart) whenever other materials differ by hundreds.
pub fn mnf(
    data: &mut [f32],
    dim: usize,
    sigma: &[f64],
    max_comp: usize,
    min_eigenvalue: f64,
    min_keep: usize,
) -> Result<Mnf> {
    if sigma.len() != dim {
        return Err(SegmentError::InvalidInput(
            "MNF: one noise std per column is needed".into(),
        ));
    }
    let inv: Vec<f32> = sigma.iter().map(|&s| (1.0 / s) as f32).collect();
    data.par_chunks_mut(dim).for_each(|row| {
        for (v, &w) in row.iter_mut().zip(&inv) {
            *v *= w;
        }
    });
    let n = data.len() / dim;
    // Total variance of the whitened data, to turn pca's ratios back into eigenvalues.
    let mut mean = vec![0f64; dim];
    for row in data.chunks_exact(dim) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += v as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let total: f64 = data
        .par_chunks(dim)
        .map(|row| {
            row.iter()
                .zip(&mean)
                .map(|(&v, m)| (v as f64 - m).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / (n.max(2) - 1) as f64;
    let max_comp = max_comp.min(dim);
    let p = pca(data, dim, max_comp, 1.0, max_comp)?;
    let eig: Vec<f64> = p.ratio.iter().map(|r| r * total).collect();
    let kept = eig.iter().take_while(|&&e| e >= min_eigenvalue).count();
    let kept = kept.max(min_keep).min(max_comp);
    let mut scores = Vec::with_capacity(n * kept);
    for row in p.scores.chunks_exact(p.kept) {
        scores.extend_from_slice(&row[..kept]);
    }
    Ok(Mnf {
        scores,
        kept,
        eigenvalues: eig[..kept].to_vec(),
    })
}

/// Signal-to-noise check of raw spectra (n x dim) with noise std `sigma`: the largest
/// ratio of a band's variance over the pixels to its noise variance, and the same for the
/// mean over bands (whose noise averages down, so shading alone lifts it). About 1 when
/// the cube is noise only; a real capture gives tens or more.
pub fn signal_ratio(spectra: &[f32], dim: usize, sigma: &[f64]) -> f64 {
    let n = spectra.len() / dim;
    if n < 2 {
        return 0.0;
    }
    let mut s1 = vec![0f64; dim + 1];
    let mut s2 = vec![0f64; dim + 1];
    for row in spectra.chunks_exact(dim) {
        let mut m = 0.0;
        for (j, &v) in row.iter().enumerate() {
            let v = v as f64;
            s1[j] += v;
            s2[j] += v * v;
            m += v;
        }
        m /= dim as f64;
        s1[dim] += m;
        s2[dim] += m * m;
    }
    let var = |j: usize| (s2[j] - s1[j] * s1[j] / n as f64).max(0.0) / (n - 1) as f64;
    let noise_of_mean = sigma.iter().map(|s| s * s).sum::<f64>() / (dim * dim) as f64;
    let band_max = (0..dim)
        .map(|j| var(j) / (sigma[j] * sigma[j]))
        .fold(0.0, f64::max);
    band_max.max(var(dim) / noise_of_mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::synthetic::SplitMix;

    #[test]
    fn shift_differences_find_band_noise_despite_edges_and_mnf_ranks_by_snr() {
        // 64 x 64 image, 4 bands, two halves with different means (an edge), noise std
        // 1, 2, 4, 8 per band; band 3 also carries the edge strongly.
        let (rows, cols, dim) = (64, 64, 4);
        let sig = [1.0, 2.0, 4.0, 8.0];
        let mut rng = SplitMix(3);
        let mut v = Vec::new();
        for y in 0..rows {
            for x in 0..cols {
                let step = if x < cols / 2 { 0.0 } else { 1.0 };
                for (j, s) in sig.iter().enumerate() {
                    let edge = if j == 0 { 20.0 * step } else { 40.0 * step };
                    v.push((edge + s * rng.normal()) as f32);
                }
                let _ = y;
            }
        }
        let raster: Vec<usize> = (0..rows * cols).collect();
        let est = shift_difference_noise(&v, dim, &raster, rows, cols, None).unwrap();
        for (e, s) in est.sigma.iter().zip(sig) {
            assert!((e / s - 1.0).abs() < 0.06, "{:?}", est.sigma);
        }
        // Whitened, the edge is 20 noise units in band 0 and 5 in band 3: the first MNF
        // component is the edge, with a large eigenvalue; the rest are noise (about 1).
        let m = mnf(&mut v, dim, &est.sigma, 4, 2.0, 1).unwrap();
        assert_eq!(m.kept, 1, "{:?}", m.eigenvalues);
        assert!(m.eigenvalues[0] > 100.0);
        // Pure noise: every band's variance is its noise.
        let noise: Vec<f32> = (0..rows * cols * dim)
            .map(|i| (sig[i % dim] * rng.normal()) as f32)
            .collect();
        let est = shift_difference_noise(&noise, dim, &raster, rows, cols, None).unwrap();
        let r = signal_ratio(&noise, dim, &est.sigma);
        assert!(r > 0.8 && r < 1.3, "{r}");
    }

    #[test]
    fn isolated_pixels_and_constant_bands_are_handled() {
        // A checkerboard of pixels has no 4-neighbour pairs.
        let raster: Vec<usize> = (0..16).filter(|p| (p / 4 + p % 4) % 2 == 0).collect();
        let v = vec![1f32; raster.len() * 2];
        assert!(shift_difference_noise(&v, 2, &raster, 4, 4, None).is_err());
        // A constant band takes the other bands' noise instead of 0.
        let raster: Vec<usize> = (0..16).collect();
        let v: Vec<f32> = (0..32)
            .map(|i| if i % 2 == 0 { 5.0 } else { (i % 7) as f32 })
            .collect();
        let est = shift_difference_noise(&v, 2, &raster, 4, 4, None).unwrap();
        assert!(est.sigma[0] > 0.0 && est.sigma[0] == est.sigma[1]);
    }
}
