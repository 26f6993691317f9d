//! DoG extrema (VLFeat's `vl_sift_detect`): strict extrema over the 26 neighbours with
//! |v| >= 0.8 peak_threshold, quadratic refinement with up to 5 one-pixel moves, then the
//! peak (|DoG| > peak_threshold), edge (tr^2/det < (r+1)^2/r) and offset tests.

use rayon::prelude::*;

use crate::scale_space::{Octave, ScaleSpaceParams};

/// A refined keypoint of one octave, VLFeat's `VlSiftKeypoint`: x, y, sigma in image pixels
/// with the centre of the top-left pixel at (0, 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawKeypoint {
    pub o: i32,
    pub ix: i32,
    pub iy: i32,
    /// Integer DoG level of detection.
    pub is: i32,
    /// Refined level.
    pub s: f64,
    pub x: f64,
    pub y: f64,
    pub sigma: f64,
    /// |DoG| at the integer extremum the scan found (its pre-test compares this).
    pub candidate_dog: f32,
    /// |DoG| at the refined position (the peak test compares this).
    pub peak: f64,
}

impl RawKeypoint {
    /// Whether detection at `peak_threshold` finds this keypoint: the scan's pre-test and the
    /// peak test, as [`detect`] applies them (its other tests do not depend on the threshold).
    pub fn passes(&self, peak_threshold: f64) -> bool {
        self.candidate_dog >= 0.8 * peak_threshold as f32 && self.peak > peak_threshold
    }
}

/// DoG level `li` (s - s_min; level s is gauss(s+1) - gauss(s)) at pixel index `c`. DoG
/// planes are never stored: the scan and the refinement read few values of each, and five
/// whole planes would add memory traffic and, for large images, hundreds of megabytes.
#[inline(always)]
fn dog_at(gauss: &[Vec<f32>], li: usize, c: usize) -> f32 {
    gauss[li + 1][c] - gauss[li][c]
}

/// The 26 neighbours as (level 0 below / 1 same / 2 above, (dy, dx)), same level first.
const NEIGHBOURS: [(u8, (isize, isize)); 26] = [
    (1, (0, -1)),
    (1, (0, 1)),
    (1, (-1, 0)),
    (1, (1, 0)),
    (1, (-1, -1)),
    (1, (-1, 1)),
    (1, (1, -1)),
    (1, (1, 1)),
    (0, (0, 0)),
    (2, (0, 0)),
    (0, (0, -1)),
    (0, (0, 1)),
    (0, (-1, 0)),
    (0, (1, 0)),
    (0, (-1, -1)),
    (0, (-1, 1)),
    (0, (1, -1)),
    (0, (1, 1)),
    (2, (0, -1)),
    (2, (0, 1)),
    (2, (-1, 0)),
    (2, (1, 0)),
    (2, (-1, -1)),
    (2, (-1, 1)),
    (2, (1, -1)),
    (2, (1, 1)),
];

/// Pixels per block of the scan's pre-test (at most 32: one bit each).
const BLOCK: usize = 32;

/// The four Gaussian levels li-1..=li+2 around DoG level li (whole images, w wide).
type Quad<'a> = [&'a [f32]; 4];

/// Whether the pixel at index c passes the pre-test: |DoG| >= tp and a strict extremum (in
/// the same sense) of its 4 in-level neighbours and the same pixel one level below and above.
#[inline(always)]
fn pretest(g: Quad, w: usize, c: usize, tp: f32) -> bool {
    let d = |l: usize, i: usize| g[l + 1][i] - g[l][i];
    let v = d(1, c);
    let n = [
        d(1, c - 1),
        d(1, c + 1),
        d(1, c - w),
        d(1, c + w),
        d(0, c),
        d(2, c),
    ];
    let above = n.iter().fold(true, |acc, &x| acc & (v > x));
    let below = n.iter().fold(true, |acc, &x| acc & (v < x));
    ((v >= tp) & above) | ((v <= -tp) & below)
}

/// Bit i set where pixel c0 + i (i < n <= 32) passes [`pretest`].
#[inline(always)]
fn block_candidates_generic(g: Quad, w: usize, c0: usize, n: usize, tp: f32) -> u32 {
    let mut mask = 0u32;
    for i in 0..n {
        mask |= (pretest(g, w, c0 + i, tp) as u32) << i;
    }
    mask
}

/// [`block_candidates_generic`] 8 pixels at a time with AVX2 compares and movemask.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn block_candidates_avx2(g: Quad, w: usize, c0: usize, n: usize, tp: f32) -> u32 {
    use std::arch::x86_64::*;
    // The callers' pixels are inside the image, off its border rows and columns: every
    // index c - w .. c + w + 8 read below stays inside the levels (checked once here).
    let len = g.iter().map(|l| l.len()).min().unwrap_or(0);
    if c0 < w || c0 + n + w + 1 > len {
        return block_candidates_generic(g, w, c0, n, tp);
    }
    let mut mask = 0u32;
    let mut i = 0;
    while i + 8 <= n {
        let c = c0 + i;
        // SAFETY: c - w >= 0 and c + w + 8 <= len (checked above, i + 8 <= n).
        let m = unsafe {
            let ld = |l: usize, j: usize| _mm256_loadu_ps(g[l].as_ptr().add(j));
            let d = |l: usize, j: usize| _mm256_sub_ps(ld(l + 1, j), ld(l, j));
            let v = d(1, c);
            let nb = [
                d(1, c - 1),
                d(1, c + 1),
                d(1, c - w),
                d(1, c + w),
                d(0, c),
                d(2, c),
            ];
            let tpv = _mm256_set1_ps(tp);
            let mut hi = _mm256_cmp_ps::<_CMP_GE_OQ>(v, tpv);
            let mut lo = _mm256_cmp_ps::<_CMP_LE_OQ>(v, _mm256_set1_ps(-tp));
            for x in nb {
                hi = _mm256_and_ps(hi, _mm256_cmp_ps::<_CMP_GT_OQ>(v, x));
                lo = _mm256_and_ps(lo, _mm256_cmp_ps::<_CMP_LT_OQ>(v, x));
            }
            _mm256_movemask_ps(_mm256_or_ps(hi, lo)) as u32
        };
        mask |= m << i;
        i += 8;
    }
    for i in i..n {
        mask |= (pretest(g, w, c0 + i, tp) as u32) << i;
    }
    mask
}

fn block_candidates(g: Quad, w: usize, c0: usize, n: usize, tp: f32) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected.
        return unsafe { block_candidates_avx2(g, w, c0, n, tp) };
    }
    block_candidates_generic(g, w, c0, n, tp)
}

/// Candidate extrema (x, y, s, |DoG|) in scan order (s, then y, then x), on the DoG of `gauss`.
fn scan(
    gauss: &[Vec<f32>],
    w: usize,
    h: usize,
    params: &ScaleSpaceParams,
    peak: f32,
) -> Vec<(i32, i32, i32, f32)> {
    let tp = 0.8 * peak;
    let levels: Vec<i32> = (params.s_min + 1..=params.s_max - 2).collect();
    let rows: Vec<(i32, usize)> = levels
        .iter()
        .flat_map(|&s| (1..h.saturating_sub(1)).map(move |y| (s, y)))
        .collect();
    rows.par_iter()
        .map(|&(s, y)| {
            let li = (s - params.s_min) as usize;
            let quad: Quad = [&gauss[li - 1], &gauss[li], &gauss[li + 1], &gauss[li + 2]];
            let mut found = Vec::new();
            // Most pixels fail the threshold or one of 6 neighbours: a branch-free pre-test
            // over blocks keeps only the pixels that pass (the full test below repeats
            // them, so the candidates and their order are unchanged).
            let blocks = (1..w - 1).step_by(BLOCK).flat_map(|x0| {
                let n = BLOCK.min(w - 1 - x0);
                let mut mask = block_candidates(quad, w, y * w + x0, n, tp);
                std::iter::from_fn(move || {
                    (mask != 0).then(|| {
                        let i = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        x0 + i
                    })
                })
            });
            for x in blocks {
                let c = y * w + x;
                let v = dog_at(gauss, li, c);
                let mut ok_max = v >= tp;
                let mut ok_min = v <= -tp;
                for &(plane, off) in NEIGHBOURS.iter() {
                    let n = dog_at(
                        gauss,
                        li + plane as usize - 1,
                        (c as isize + off.0 * w as isize + off.1) as usize,
                    );
                    ok_max &= v > n;
                    ok_min &= v < n;
                    if !ok_max && !ok_min {
                        break;
                    }
                }
                if ok_max || ok_min {
                    found.push((x as i32, y as i32, s, v.abs()));
                }
            }
            found
        })
        .flatten_iter()
        .collect()
}

/// Solves the 3x3 system A b = rhs by Gauss elimination with partial pivoting exactly as
/// VLFeat does (a pivot below 1e-10 zeroes the solution).
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> [f64; 3] {
    for j in 0..3 {
        let mut maxa = 0.0;
        let mut maxabsa = 0.0;
        let mut maxi = j;
        for (i, row) in a.iter().enumerate().skip(j) {
            let v = row[j];
            if v.abs() > maxabsa {
                maxa = v;
                maxabsa = v.abs();
                maxi = i;
            }
        }
        if maxabsa < 1e-10 {
            b = [0.0; 3];
            break;
        }
        let i = maxi;
        for jj in j..3 {
            let t = a[i][jj];
            a[i][jj] = a[j][jj];
            a[j][jj] = t;
            a[j][jj] /= maxa;
        }
        b.swap(i, j);
        b[j] /= maxa;
        for ii in j + 1..3 {
            let x = a[ii][j];
            for jj in j..3 {
                a[ii][jj] -= x * a[j][jj];
            }
            b[ii] -= x * b[j];
        }
    }
    for i in (1..3).rev() {
        let x = b[i];
        for ii in (0..i).rev() {
            b[ii] -= x * a[ii][i];
        }
    }
    b
}

/// Detects and refines keypoints of one octave.
pub fn detect(
    oct: &Octave,
    params: &ScaleSpaceParams,
    peak_threshold: f64,
    edge_threshold: f64,
) -> Vec<RawKeypoint> {
    let (w, h) = (oct.w, oct.h);
    if w < 3 || h < 3 {
        return Vec::new();
    }
    let candidates = scan(&oct.gauss, w, h, params, peak_threshold as f32);
    let gauss = &oct.gauss;
    let xper = 2f64.powf(oct.o as f64);
    let edge_limit = (edge_threshold + 1.0) * (edge_threshold + 1.0) / edge_threshold;
    candidates
        .par_iter()
        .filter_map(|&(x0, y0, s, candidate_dog)| {
            let li = (s - params.s_min) as usize;
            let at = |x: i32, y: i32, ds: i32| -> f64 {
                dog_at(
                    gauss,
                    (li as i32 + ds) as usize,
                    y as usize * w + x as usize,
                ) as f64
            };
            let (mut x, mut y) = (x0, y0);
            let (mut dx, mut dy) = (0, 0);
            let mut b = [0.0; 3];
            let mut grad = [0.0; 3];
            let (mut dxx, mut dyy, mut dxy) = (0.0, 0.0, 0.0);
            for _ in 0..5 {
                x += dx;
                y += dy;
                let c = at(x, y, 0);
                let gx = 0.5 * (at(x + 1, y, 0) - at(x - 1, y, 0));
                let gy = 0.5 * (at(x, y + 1, 0) - at(x, y - 1, 0));
                let gs = 0.5 * (at(x, y, 1) - at(x, y, -1));
                dxx = at(x + 1, y, 0) + at(x - 1, y, 0) - 2.0 * c;
                dyy = at(x, y + 1, 0) + at(x, y - 1, 0) - 2.0 * c;
                let dss = at(x, y, 1) + at(x, y, -1) - 2.0 * c;
                dxy = 0.25
                    * (at(x + 1, y + 1, 0) + at(x - 1, y - 1, 0)
                        - at(x - 1, y + 1, 0)
                        - at(x + 1, y - 1, 0));
                let dxs = 0.25
                    * (at(x + 1, y, 1) + at(x - 1, y, -1) - at(x - 1, y, 1) - at(x + 1, y, -1));
                let dys = 0.25
                    * (at(x, y + 1, 1) + at(x, y - 1, -1) - at(x, y - 1, 1) - at(x, y + 1, -1));
                grad = [gx, gy, gs];
                b = solve3(
                    [[dxx, dxy, dxs], [dxy, dyy, dys], [dxs, dys, dss]],
                    [-gx, -gy, -gs],
                );
                dx = (if b[0] > 0.6 && (x as usize) < w - 2 {
                    1
                } else {
                    0
                }) + (if b[0] < -0.6 && x > 1 { -1 } else { 0 });
                dy = (if b[1] > 0.6 && (y as usize) < h - 2 {
                    1
                } else {
                    0
                }) + (if b[1] < -0.6 && y > 1 { -1 } else { 0 });
                if dx == 0 && dy == 0 {
                    break;
                }
            }
            let val = at(x, y, 0) + 0.5 * (grad[0] * b[0] + grad[1] * b[1] + grad[2] * b[2]);
            let score = (dxx + dyy) * (dxx + dyy) / (dxx * dyy - dxy * dxy);
            let xn = x as f64 + b[0];
            let yn = y as f64 + b[1];
            let sn = s as f64 + b[2];
            let good = val.abs() > peak_threshold
                && score < edge_limit
                && score >= 0.0
                && b[0].abs() < 1.5
                && b[1].abs() < 1.5
                && b[2].abs() < 1.5
                && xn >= 0.0
                && xn <= (w - 1) as f64
                && yn >= 0.0
                && yn <= (h - 1) as f64
                && sn >= params.s_min as f64
                && sn <= params.s_max as f64;
            good.then(|| RawKeypoint {
                o: oct.o,
                ix: x,
                iy: y,
                is: s,
                s: sn,
                x: xn * xper,
                y: yn * xper,
                sigma: params.sigma0 * 2f64.powf(sn / params.levels as f64) * xper,
                candidate_dog,
                peak: val.abs(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_matches_direct_solution() {
        let a = [[4.0, 1.0, 0.5], [1.0, -3.0, 0.2], [0.5, 0.2, 2.0]];
        let x = [0.3, -0.7, 1.1];
        let rhs = [
            a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
            a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
            a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2],
        ];
        let got = solve3(a, rhs);
        for i in 0..3 {
            assert!((got[i] - x[i]).abs() < 1e-12);
        }
    }
    /// The pre-tested scan finds exactly the strict 26-neighbour extrema beyond the
    /// threshold, in scan order, of a brute-force search.
    #[test]
    fn scan_matches_brute_force_extrema() {
        let params = ScaleSpaceParams::new(3, 0);
        let (w, h) = (75usize, 9usize);
        let mut state = 12345u32;
        let gauss: Vec<Vec<f32>> = (0..params.num_levels())
            .map(|_| {
                (0..w * h)
                    .map(|_| {
                        state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                        (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
                    })
                    .collect()
            })
            .collect();
        let dog: Vec<Vec<f32>> = gauss
            .windows(2)
            .map(|p| p[1].iter().zip(&p[0]).map(|(b, a)| b - a).collect())
            .collect();
        let peak = 0.3;
        let mut want = Vec::new();
        for s in params.s_min + 1..=params.s_max - 2 {
            let li = (s - params.s_min) as usize;
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let v = dog[li][y * w + x];
                    let others = (0..3)
                        .flat_map(|l| (0..3).flat_map(move |dy| (0..3).map(move |dx| (l, dy, dx))));
                    let (mut max, mut min) = (v >= 0.8 * peak, v <= -0.8 * peak);
                    for (l, dy, dx) in others.filter(|&t| t != (1, 1, 1)) {
                        let n = dog[li + l - 1][(y + dy - 1) * w + x + dx - 1];
                        max &= v > n;
                        min &= v < n;
                    }
                    if max || min {
                        want.push((x as i32, y as i32, s, v.abs()));
                    }
                }
            }
        }
        assert!(want.len() > 5, "only {} extrema", want.len());
        assert_eq!(scan(&gauss, w, h, &params, peak), want);
    }
}
