//! Separable Gaussian smoothing as VLFeat's `_vl_sift_smooth`: kernel radius
//! max(ceil(4 sigma), 1), normalised taps, edges padded by continuity (clamped).
//!
//! The horizontal pass works on one clamped, padded row at a time; the vertical pass is a sum
//! of whole scaled rows. Both inner loops run over contiguous f32 and auto-vectorise; rows are
//! split over rayon. (A transposed horizontal pass was not needed: the row-AXPY vertical pass
//! streams rows through cache just as well.)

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

    // Horizontal pass into tmp.
    tmp.par_chunks_mut(w).zip(src.par_chunks(w)).for_each_init(
        || vec![0f32; w + 2 * r],
        |padded, (out, row)| {
            padded.clear();
            padded.resize(w + 2 * r, 0.0);
            let (first, last) = (row[0], row[w - 1]);
            padded[..r].fill(first);
            padded[r..r + w].copy_from_slice(row);
            padded[r + w..].fill(last);
            out.fill(0.0);
            for (j, &k) in kernel.iter().enumerate() {
                let shifted = &padded[j..j + w];
                for (o, &p) in out.iter_mut().zip(shifted) {
                    *o += k * p;
                }
            }
        },
    );

    // Vertical pass into dst: each output row is a weighted sum of clamped input rows.
    let tmp: &[f32] = tmp;
    dst.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
        out.fill(0.0);
        for (j, &k) in kernel.iter().enumerate() {
            let yy = (y as isize + j as isize - r as isize).clamp(0, h as isize - 1) as usize;
            let row = &tmp[yy * w..yy * w + w];
            for (o, &p) in out.iter_mut().zip(row) {
                *o += k * p;
            }
        }
    });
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
