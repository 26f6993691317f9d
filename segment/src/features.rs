//! Per-pixel features: specular exclusion, SNV, Gaussian smoothing, PCA (faer), scaling.

use crate::error::{Result, SegmentError};

/// `np.percentile(v, q)` with linear interpolation.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    let pos = q / 100.0 * (s.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
}

/// The reference's specular rule (§2.2): brighter than the 98th percentile of the mean
/// AND variance of the L2-normalised spectrum < 0.02. `spectra` is n x bands.
/// Returns the valid (non-specular) flags; all true if fewer than 100 would remain.
pub fn specular_valid(spectra: &[f32], bands: usize) -> Vec<bool> {
    let n = spectra.len() / bands;
    let means: Vec<f64> = spectra
        .chunks_exact(bands)
        .map(|s| s.iter().map(|&v| v as f64).sum::<f64>() / bands as f64)
        .collect();
    let thr = percentile(&means, 98.0);
    let mut valid = vec![true; n];
    for (i, s) in spectra.chunks_exact(bands).enumerate() {
        if means[i] <= thr {
            continue;
        }
        let norm = s
            .iter()
            .map(|&v| (v as f64) * (v as f64))
            .sum::<f64>()
            .sqrt();
        let norm = if norm == 0.0 { 1e-10 } else { norm };
        let m = s.iter().map(|&v| v as f64 / norm).sum::<f64>() / bands as f64;
        let var = s
            .iter()
            .map(|&v| (v as f64 / norm - m).powi(2))
            .sum::<f64>()
            / bands as f64;
        if var < 0.02 {
            valid[i] = false;
        }
    }
    if valid.iter().filter(|&&v| v).count() < 100 {
        return vec![true; n];
    }
    valid
}

/// Standard normal variate per spectrum, in f32 as the reference (population std; 0 -> 1e-10).
pub fn snv(spectra: &mut [f32], bands: usize) {
    for s in spectra.chunks_exact_mut(bands) {
        let m = s.iter().map(|&v| v as f64).sum::<f64>() / bands as f64;
        let var = s.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / bands as f64;
        let sd = if var == 0.0 { 1e-10 } else { var.sqrt() };
        for v in s.iter_mut() {
            *v = ((*v as f64 - m) / sd) as f32;
        }
    }
}

/// Separable Gaussian smoothing of every band of a (rows, cols, bands) cube restricted to
/// `valid` pixels (normalised convolution, so invalid pixels do not bleed in).
/// Kernel radius int(4 sigma + 0.5), as scipy's `gaussian_filter` with truncate 4.
pub fn gaussian_smooth(
    cube: &mut [f32],
    rows: usize,
    cols: usize,
    bands: usize,
    valid: &[bool],
    sigma: f64,
) {
    if sigma <= 0.0 {
        return;
    }
    let radius = (4.0 * sigma + 0.5) as isize;
    let k: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let w0: Vec<f64> = valid.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; rows * cols];
        for y in 0..rows {
            for x in 0..cols {
                let mut s = 0.0;
                for (j, &kv) in k.iter().enumerate() {
                    let o = j as isize - radius;
                    let (yy, xx) = if horizontal {
                        (y as isize, x as isize + o)
                    } else {
                        (y as isize + o, x as isize)
                    };
                    if yy < 0 || xx < 0 || yy >= rows as isize || xx >= cols as isize {
                        continue;
                    }
                    s += kv * src[yy as usize * cols + xx as usize];
                }
                out[y * cols + x] = s;
            }
        }
        out
    };
    let wsum = pass(&pass(&w0, true), false);
    let mut band = vec![0.0; rows * cols];
    for b in 0..bands {
        for i in 0..rows * cols {
            band[i] = if valid[i] {
                cube[i * bands + b] as f64
            } else {
                0.0
            };
        }
        let sm = pass(&pass(&band, true), false);
        for i in 0..rows * cols {
            if valid[i] && wsum[i] > 0.0 {
                cube[i * bands + b] = (sm[i] / wsum[i]) as f32;
            }
        }
    }
}

/// Principal components of n x d data: scores of the first `keep` components.
pub struct Pca {
    /// Explained variance ratio of every component (relative to the total variance).
    pub ratio: Vec<f64>,
    /// Scores, n x `kept`, row-major.
    pub scores: Vec<f64>,
    /// Number of components kept.
    pub kept: usize,
}

/// PCA by eigendecomposition of the covariance (as sklearn's 'covariance_eigh' solver);
/// keeps the smallest count reaching `variance` (at least `min_keep`, at most `max_comp`).
pub fn pca(data: &[f32], d: usize, max_comp: usize, variance: f64, min_keep: usize) -> Result<Pca> {
    let n = data.len() / d;
    if n < 2 {
        return Err(SegmentError::InvalidInput(
            "PCA needs at least 2 samples".into(),
        ));
    }
    let mut mean = vec![0.0f64; d];
    for row in data.chunks_exact(d) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += v as f64;
        }
    }
    for m in mean.iter_mut() {
        *m /= n as f64;
    }
    // Covariance as X^T X over blocks of centred rows (GEMM on faer, in parallel).
    const BLOCK: usize = 8192;
    let mut gram = faer::Mat::<f64>::zeros(d, d);
    for chunk in data.chunks(BLOCK * d) {
        let rows = chunk.len() / d;
        let xc = faer::Mat::<f64>::from_fn(rows, d, |r, k| chunk[r * d + k] as f64 - mean[k]);
        faer::linalg::matmul::matmul(
            gram.as_mut(),
            faer::Accum::Add,
            xc.transpose(),
            xc.as_ref(),
            1.0,
            faer::Par::rayon(0),
        );
    }
    let denom = (n - 1) as f64;
    let m = faer::Mat::<f64>::from_fn(d, d, |i, j| {
        // Symmetrise against rounding.
        0.5 * (gram[(i, j)] + gram[(j, i)]) / denom
    });
    let eig = m
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|e| SegmentError::InvalidInput(format!("PCA eigendecomposition failed: {e:?}")))?;
    let s = eig.S().column_vector();
    let u = eig.U();
    // Descending eigenvalues.
    let vals: Vec<f64> = (0..d).rev().map(|i| s[i].max(0.0)).collect();
    let total: f64 = vals.iter().sum();
    if total.is_nan() || total <= 0.0 {
        return Err(SegmentError::InvalidInput(
            "features have zero variance".into(),
        ));
    }
    let n_comp = max_comp.min(d);
    let ratio: Vec<f64> = vals.iter().take(n_comp).map(|v| v / total).collect();
    let mut cum = 0.0;
    let mut idx = n_comp;
    for (i, r) in ratio.iter().enumerate() {
        cum += r;
        if cum >= variance {
            idx = i;
            break;
        }
    }
    let kept = (idx + 1).max(min_keep).min(n_comp);
    // Eigenvectors of the kept components, descending: column c is eigenvector d - 1 - c.
    let basis = faer::Mat::<f64>::from_fn(d, kept, |k, c| u[(k, d - 1 - c)]);
    let mut scores = vec![0.0f64; n * kept];
    for (chunk, out) in data.chunks(BLOCK * d).zip(scores.chunks_mut(BLOCK * kept)) {
        let rows = chunk.len() / d;
        let xc = faer::Mat::<f64>::from_fn(rows, d, |r, k| chunk[r * d + k] as f64 - mean[k]);
        let mut sc = faer::Mat::<f64>::zeros(rows, kept);
        faer::linalg::matmul::matmul(
            sc.as_mut(),
            faer::Accum::Replace,
            xc.as_ref(),
            basis.as_ref(),
            1.0,
            faer::Par::rayon(0),
        );
        for r in 0..rows {
            for c in 0..kept {
                out[r * kept + c] = sc[(r, c)];
            }
        }
    }
    Ok(Pca {
        ratio,
        scores,
        kept,
    })
}

/// Zero mean, unit population std per column (zero-variance columns keep scale 1).
pub fn standardise(x: &mut [f64], d: usize) {
    let n = x.len() / d;
    for c in 0..d {
        let m = (0..n).map(|r| x[r * d + c]).sum::<f64>() / n as f64;
        let var = (0..n).map(|r| (x[r * d + c] - m).powi(2)).sum::<f64>() / n as f64;
        let sd = if var == 0.0 { 1.0 } else { var.sqrt() };
        for r in 0..n {
            x[r * d + c] = (x[r * d + c] - m) / sd;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_recovers_a_known_axis_and_percentile_interpolates() {
        // Points along (3, 4)/5 with small orthogonal noise: first PC carries ~all variance.
        let mut data = Vec::new();
        for i in 0..200 {
            let t = i as f32 / 10.0 - 10.0;
            let e = if i % 2 == 0 { 0.01 } else { -0.01 };
            data.extend_from_slice(&[0.6 * t - 0.8 * e, 0.8 * t + 0.6 * e]);
        }
        let p = pca(&data, 2, 25, 0.95, 1).unwrap();
        assert_eq!(p.kept, 1);
        assert!(p.ratio[0] > 0.9999);
        // Score = projection on the axis (up to sign).
        let t0 = -10.0f64;
        assert!((p.scores[0].abs() - (t0 - (-0.05)).abs()).abs() < 1e-3);
        assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 50.0), 2.5);
        assert!((percentile(&[0.0, 10.0], 98.0) - 9.8).abs() < 1e-12);
    }
}
