//! Separable Gaussian smoothing as VLFeat's `_vl_sift_smooth`: kernel radius
//! max(ceil(4 sigma), 1), normalised taps, edges padded by continuity (clamped).
//!
//! The horizontal pass works on one clamped, padded row at a time; the vertical pass is a sum
//! of whole scaled rows. Both inner loops run over contiguous f32 and auto-vectorise; rows are
//! split over rayon. (A transposed horizontal pass was not needed: the row-AXPY vertical pass
//! streams rows through cache just as well. An AVX-512 build of the same loops measured no
//! faster on Sceaux: the passes are bound by memory traffic, not arithmetic.)

use rayon::prelude::*;

/// Normalised Gaussian taps for `sigma`, length `2 r + 1`, r = max(ceil(4 sigma), 1).
pub fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let radius = ((4.0 * sigma).ceil() as usize).max(1);
    let mut taps: Vec<f32> = (0..2 * radius + 1)
        .map(|j| {
            let d = (j as f32 - radius as f32) / sigma as f32;
            (-0.5 * (d * d) as f64).exp() as f32
        })
        .collect();
    let sum: f32 = taps.iter().sum();
    for t in &mut taps {
        *t /= sum;
    }
    taps
}

/// out = sum_j k_j src_j over the 2r+1 taps, folded around the centre (the kernel is
/// symmetric): `tap(j)` gives the input slice of tap j (0..=2r).
#[inline(always)]
fn fold_taps<'a>(kernel: &[f32], out: &mut [f32], tap: impl Fn(usize) -> &'a [f32]) {
    let r = kernel.len() / 2;
    let kc = kernel[r];
    for (o, &p) in out.iter_mut().zip(tap(r)) {
        *o = kc * p;
    }
    for j in 1..=r {
        let k = kernel[r + j];
        let (left, right) = (tap(r - j), tap(r + j));
        for ((o, &a), &b) in out.iter_mut().zip(left).zip(right) {
            *o += k * (a + b);
        }
    }
}

#[inline(always)]
fn conv_row_generic(kernel: &[f32], padded: &[f32], out: &mut [f32]) {
    let w = out.len();
    fold_taps(kernel, out, |j| &padded[j..j + w]);
}

#[inline(always)]
fn conv_col_generic(kernel: &[f32], tmp: &[f32], w: usize, h: usize, y: usize, out: &mut [f32]) {
    let r = kernel.len() / 2;
    fold_taps(kernel, out, |j| {
        let yy = (y as isize + j as isize - r as isize).clamp(0, h as isize - 1) as usize;
        &tmp[yy * w..yy * w + w]
    });
}

// The same loops compiled for AVX2 (8 lanes instead of SSE2's 4); chosen at run time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn conv_row_avx2(kernel: &[f32], padded: &[f32], out: &mut [f32]) {
    conv_row_generic(kernel, padded, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn conv_col_avx2(kernel: &[f32], tmp: &[f32], w: usize, h: usize, y: usize, out: &mut [f32]) {
    conv_col_generic(kernel, tmp, w, h, y, out)
}

fn conv_row(kernel: &[f32], padded: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected.
        return unsafe { conv_row_avx2(kernel, padded, out) };
    }
    conv_row_generic(kernel, padded, out)
}

fn conv_col(kernel: &[f32], tmp: &[f32], w: usize, h: usize, y: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected.
        return unsafe { conv_col_avx2(kernel, tmp, w, h, y, out) };
    }
    conv_col_generic(kernel, tmp, w, h, y, out)
}

/// Smooths `src` (w x h, row-major) into `dst` with a Gaussian of `sigma` pixels.
/// `tmp` is scratch of at least w*h floats.
pub fn gaussian_blur(
    src: &[f32],
    w: usize,
    h: usize,
    sigma: f64,
    dst: &mut [f32],
    tmp: &mut [f32],
) {
    let kernel = gaussian_kernel(sigma);
    let r = kernel.len() / 2;
    let n = w * h;
    let (src, dst, tmp) = (&src[..n], &mut dst[..n], &mut tmp[..n]);

    // Horizontal pass into tmp, on clamped, padded copies of the rows.
    tmp.par_chunks_mut(w).zip(src.par_chunks(w)).for_each_init(
        || vec![0f32; w + 2 * r],
        |padded, (out, row)| {
            padded.resize(w + 2 * r, 0.0);
            padded[..r].fill(row[0]);
            padded[r..r + w].copy_from_slice(row);
            padded[r + w..].fill(row[w - 1]);
            conv_row(&kernel, padded, out);
        },
    );

    // Vertical pass into dst: each output row is a weighted sum of clamped input rows.
    let tmp: &[f32] = tmp;
    dst.par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, out)| conv_col(&kernel, tmp, w, h, y, out));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force 2-D convolution with clamped borders.
    fn brute(src: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
        let k = gaussian_kernel(sigma);
        let r = (k.len() / 2) as isize;
        let mut out = vec![0f32; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut acc = 0f64;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let yy = (y + dy).clamp(0, h as isize - 1) as usize;
                        let xx = (x + dx).clamp(0, w as isize - 1) as usize;
                        acc += (k[(dy + r) as usize] * k[(dx + r) as usize]) as f64
                            * src[yy * w + xx] as f64;
                    }
                }
                out[(y as usize) * w + x as usize] = acc as f32;
            }
        }
        out
    }

    #[test]
    fn separable_blur_matches_brute_force_2d_convolution() {
        let (w, h) = (23, 7); // smaller than the kernel in y: clamping is exercised
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32 / 11.0).collect();
        let mut dst = vec![0f32; w * h];
        let mut tmp = vec![0f32; w * h];
        gaussian_blur(&src, w, h, 1.7, &mut dst, &mut tmp);
        let want = brute(&src, w, h, 1.7);
        for (a, b) in dst.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn kernel_is_normalised_with_vlfeat_radius() {
        let k = gaussian_kernel(1.249);
        assert_eq!(k.len(), 2 * 5 + 1);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
}
