//! Orientation assignment and descriptors (VLFeat's `vl_sift_calc_keypoint_orientations` and
//! `vl_sift_calc_keypoint_descriptor`) on per-level gradient planes.

use std::f64::consts::PI;

use crate::detect::RawKeypoint;
use crate::scale_space::ScaleSpaceParams;

const NBINS: usize = 36;
const NBP: i32 = 4;
const NBO: i32 = 8;
/// Descriptor window magnification (VLFeat `magnif`).
const MAGNIF: f64 = 3.0;
/// Gaussian window of the descriptor, in bins (VLFeat `windowSize` = NBP / 2).
const WINDOW_SIZE: f32 = 2.0;

/// The Gaussian levels s_min+1..=s_max-2 (index s - s_min - 1) that gradients are taken
/// from. VLFeat stores gradient planes (interleaved modulus and angle); orientations and
/// descriptors here recompute each sample's gradient with the same arithmetic instead
/// (see [`grad_at`]), which avoids 8 bytes per pixel of fresh memory and its cache misses.
pub struct Gradients {
    pub w: usize,
    pub h: usize,
    /// The planes, for the tests that compare with VLFeat's stored-plane code.
    #[cfg(test)]
    pub planes: Vec<Vec<f32>>,
    pub levels: Vec<Vec<f32>>,
}

/// VLFeat's `vl_fast_atan2_f`: a cubic rational approximation (error below 0.005 rad) that
/// VLFeat uses for gradient angles; reproducing it keeps orientations and descriptors close
/// to COLMAP's, and it vectorises where `atan2` does not.
#[inline(always)]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    const C3: f32 = 0.1821;
    const C1: f32 = 0.9675;
    let abs_y = y.abs() + f32::EPSILON;
    let (r, base) = if x >= 0.0 {
        ((x - abs_y) / (x + abs_y), std::f32::consts::FRAC_PI_4)
    } else {
        ((x + abs_y) / (abs_y - x), 3.0 * std::f32::consts::FRAC_PI_4)
    };
    let angle = base + (C3 * r * r - C1) * r;
    if y < 0.0 {
        -angle
    } else {
        angle
    }
}

/// VLFeat's `fast_expn`: exp(-x) for x >= 0 from a 257-entry table with linear interpolation,
/// 0 beyond 25.
pub struct ExpnTable([f32; EXPN_SZ + 1]);

const EXPN_SZ: usize = 256;
const EXPN_MAX: f32 = 25.0;

impl ExpnTable {
    pub fn new() -> Self {
        Self(std::array::from_fn(|k| {
            (-(k as f64) * (EXPN_MAX as f64 / EXPN_SZ as f64)).exp() as f32
        }))
    }

    #[cfg(test)]
    #[inline(always)]
    pub fn expn(&self, x: f32) -> f32 {
        if !(x < EXPN_MAX) {
            return 0.0;
        }
        let x = x.max(0.0) * (EXPN_SZ as f32 / EXPN_MAX);
        let i = x as usize;
        let r = x - i as f32;
        let a = self.0[i];
        let b = self.0[i + 1];
        a + r * (b - a)
    }

    /// [`Self::expn`] for x in [0, EXPN_MAX), without its range branch.
    #[inline(always)]
    pub fn expn_in_range(&self, x: f32) -> f32 {
        let x = x.max(0.0) * (EXPN_SZ as f32 / EXPN_MAX);
        let i = (x as usize).min(EXPN_SZ - 1);
        let r = x - i as f32;
        let a = self.0[i];
        let b = self.0[i + 1];
        a + r * (b - a)
    }
}

impl Default for ExpnTable {
    fn default() -> Self {
        Self::new()
    }
}

#[inline(always)]
fn write_grad(out: &mut [f32], gx: f32, gy: f32) {
    let two_pi = (2.0 * PI) as f32;
    out[0] = (gx * gx + gy * gy).sqrt();
    let a = fast_atan2(gy, gx) + two_pi;
    out[1] = if a > two_pi { a - two_pi } else { a };
}

// VLFeat's stored planes, kept as the reference that `grad_at` is tested against.
#[cfg(test)]
/// Gradient plane (interleaved modulus, angle) of one level: central differences inside,
/// one-sided differences on the border, as VLFeat's `update_gradient`.
fn gradient_plane(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0f32; 2 * w * h];
    if w < 2 || h < 2 {
        return out;
    }
    out.chunks_mut(2 * w)
        .enumerate()
        .for_each(|(y, row_out)| gradient_row_generic(src, w, h, y, row_out));
    out
}

/// One row of [`gradient_plane`].
#[cfg(test)]
fn gradient_row_generic(src: &[f32], w: usize, h: usize, y: usize, row_out: &mut [f32]) {
    let cur = &src[y * w..y * w + w];
    let (up, down, sy) = if y == 0 {
        (cur, &src[w..2 * w], 1.0)
    } else if y == h - 1 {
        (&src[(y - 1) * w..y * w], cur, 1.0)
    } else {
        (
            &src[(y - 1) * w..y * w],
            &src[(y + 1) * w..(y + 2) * w],
            0.5,
        )
    };
    write_grad(&mut row_out[0..2], cur[1] - cur[0], sy * (down[0] - up[0]));
    for ((o, x), (d, u)) in row_out[2..2 * w - 2]
        .chunks_exact_mut(2)
        .zip(1..w - 1)
        .zip(down[1..w - 1].iter().zip(&up[1..w - 1]))
    {
        write_grad(o, 0.5 * (cur[x + 1] - cur[x - 1]), sy * (d - u));
    }
    write_grad(
        &mut row_out[2 * w - 2..],
        cur[w - 1] - cur[w - 2],
        sy * (down[w - 1] - up[w - 1]),
    );
}

/// Gradients of the levels s_min+1..=s_max-2 given as `levels` (same order); only the
/// levels with `needed[i]` are computed, the others are left empty.
pub fn gradients(levels: Vec<Vec<f32>>, w: usize, h: usize) -> Gradients {
    Gradients {
        w,
        h,
        #[cfg(test)]
        planes: levels.iter().map(|l| gradient_plane(l, w, h)).collect(),
        levels,
    }
}

/// (modulus, angle) at pixel (x, y) of a w x h level (w, h >= 2), exactly as
/// `gradient_plane` stores it: central differences inside, one-sided on the border.
#[inline(always)]
fn grad_at(level: &[f32], w: usize, h: usize, x: usize, y: usize) -> (f32, f32) {
    let cur = &level[y * w..y * w + w];
    let (up, down, sy) = if y == 0 {
        (cur, &level[w..2 * w], 1.0)
    } else if y == h - 1 {
        (&level[(y - 1) * w..y * w], cur, 1.0)
    } else {
        (
            &level[(y - 1) * w..y * w],
            &level[(y + 1) * w..(y + 2) * w],
            0.5,
        )
    };
    let gx = if x == 0 {
        cur[1] - cur[0]
    } else if x == w - 1 {
        cur[w - 1] - cur[w - 2]
    } else {
        0.5 * (cur[x + 1] - cur[x - 1])
    };
    let gy = sy * (down[x] - up[x]);
    let mut g = [0f32; 2];
    write_grad(&mut g, gx, gy);
    (g[0], g[1])
}

/// Up to 4 dominant orientations (local maxima of the smoothed 36-bin histogram above 0.8 of
/// the maximum, in bin order), as VLFeat returns them.
pub fn orientations(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    out: &mut [f64; 4],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected.
        return unsafe { orientations_avx2(grad, params, expn, k, out) };
    }
    orientations_generic(grad, params, expn, k, out)
}

// Compiled for AVX2 mainly for SSE4.1's `roundsd`: the per-sample `floor` is then one
// instruction instead of a libm call. Same IEEE operations, no FMA: identical results.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn orientations_avx2(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    out: &mut [f64; 4],
) -> usize {
    orientations_generic(grad, params, expn, k, out)
}

#[inline(always)]
fn orientations_generic(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    out: &mut [f64; 4],
) -> usize {
    let xper = 2f64.powf(k.o as f64);
    let (w, h) = (grad.w as i32, grad.h as i32);
    let x = k.x / xper;
    let y = k.y / xper;
    let sigma = k.sigma / xper;
    let xi = (x + 0.5) as i32;
    let yi = (y + 0.5) as i32;
    let si = k.is;
    let sigmaw = 1.5 * sigma;
    let big_w = (3.0 * sigmaw).floor() as i32;
    if xi < 0
        || xi > w - 1
        || yi < 0
        || yi > h - 1
        || si < params.s_min + 1
        || si > params.s_max - 2
    {
        return 0;
    }
    if grad.w < 2 || grad.h < 2 {
        return 0; // VLFeat's planes are all zero then: no orientation
    }
    let level = &grad.levels[(si - params.s_min - 1) as usize];
    // Binned in f32, two histograms used alternately (neighbouring samples share bins, so one
    // histogram would chain every add through memory). Index j holds bin j - 1 (mod 36):
    // the bilinear split of a sample reaches bins -1..=36.
    let mut hh = [[0f32; NBINS + 2]; 2];
    let r2_max = (big_w * big_w) as f32 + 0.6;
    let inv_2s2 = (1.0 / (2.0 * sigmaw * sigmaw)) as f32;
    let (xf, yf) = (x as f32, y as f32);
    let bin_scale = NBINS as f32 / (2.0 * PI) as f32;
    // One sample through `grad_at` (image borders: one-sided differences).
    let border_sample = |hh: &mut [[f32; NBINS + 2]; 2], xx: i32, yy: i32| {
        let (dx, dy) = (xx as f32 - xf, yy as f32 - yf);
        let r2 = dx * dx + dy * dy;
        if r2 >= r2_max {
            return;
        }
        let (m, ang) = grad_at(level, grad.w, grad.h, xx as usize, yy as usize);
        let wm = expn.expn_in_range((r2 * inv_2s2).min(24.0)) * m;
        let fbin = ang * bin_scale;
        let bin = fast_floor(fbin - 0.5).clamp(-1, NBINS as i32 - 1);
        let rbin = fbin - bin as f32 - 0.5;
        let j = (bin + 1) as usize;
        hh[0][j] += (1.0 - rbin) * wm;
        hh[0][j + 1] += rbin * wm;
    };
    let mut chunk = OriChunk::default();
    for ys in (-big_w).max(-yi)..=big_w.min(h - 1 - yi) {
        let yy = yi + ys;
        let x_first = xi + (-big_w).max(-xi);
        let x_last = xi + big_w.min(w - 1 - xi);
        if yy == 0 || yy == h - 1 {
            for xx in x_first..=x_last {
                border_sample(&mut hh, xx, yy);
            }
            continue;
        }
        let mut xa = x_first;
        if xa == 0 {
            border_sample(&mut hh, 0, yy);
            xa = 1;
        }
        let xb = x_last.min(w - 2);
        let row = yy as usize * grad.w;
        let (up, cur, down) = (
            &level[row - grad.w..row],
            &level[row..row + grad.w],
            &level[row + grad.w..row + 2 * grad.w],
        );
        let dy = yy as f32 - yf;
        let mut x0 = xa;
        while x0 <= xb {
            let n = ((xb - x0 + 1) as usize).min(CHUNK);
            let (a, b) = (x0 as usize - 1, x0 as usize + n + 1);
            orientation_weights(
                [&up[a..b], &cur[a..b], &down[a..b]],
                x0,
                [xf, dy, r2_max, inv_2s2, bin_scale],
                expn,
                &mut chunk,
            );
            for i in 0..n {
                let hist = &mut hh[i & 1];
                let j = chunk.bin[i] as usize;
                hist[j] += chunk.w[0][i];
                hist[j + 1] += chunk.w[1][i];
            }
            x0 += n as i32;
        }
        if x_last == w - 1 {
            border_sample(&mut hh, w - 1, yy);
        }
    }
    let mut hist = [0f64; NBINS];
    for (b, v) in hist.iter_mut().enumerate() {
        *v = (hh[0][b + 1] + hh[1][b + 1]) as f64;
    }
    hist[NBINS - 1] += (hh[0][0] + hh[1][0]) as f64;
    hist[0] += (hh[0][NBINS + 1] + hh[1][NBINS + 1]) as f64;
    for _ in 0..6 {
        let mut prev = hist[NBINS - 1];
        let first = hist[0];
        for i in 0..NBINS - 1 {
            let newh = (prev + hist[i] + hist[i + 1]) / 3.0;
            prev = hist[i];
            hist[i] = newh;
        }
        hist[NBINS - 1] = (prev + hist[NBINS - 1] + first) / 3.0;
    }
    let maxh = hist.iter().cloned().fold(0.0, f64::max);
    let mut n = 0;
    for i in 0..NBINS {
        let h0 = hist[i];
        let hm = hist[(i + NBINS - 1) % NBINS];
        let hp = hist[(i + 1) % NBINS];
        if h0 > 0.8 * maxh && h0 > hm && h0 > hp {
            let di = -0.5 * (hp - hm) / (hp + hm - 2.0 * h0);
            out[n] = 2.0 * PI * (i as f64 + di + 0.5) / NBINS as f64;
            n += 1;
            if n == 4 {
                break;
            }
        }
    }
    n
}

/// Per-sample orientation histogram contributions of one row segment: the first of the
/// two bins (index as in `orientations_generic`) and the two bilinear weights.
struct OriChunk {
    bin: [u32; CHUNK],
    w: [[f32; CHUNK]; 2],
}

impl Default for OriChunk {
    fn default() -> Self {
        Self {
            bin: [0; CHUNK],
            w: [[0.0; CHUNK]; 2],
        }
    }
}

/// Weights of the interior samples `x0 ..` of one row (rows `[up, cur, down]`, n + 2 pixels
/// from x0 - 1); branch-free so that it vectorises: a sample outside the circular window
/// gets zero weights.
#[inline(always)]
fn orientation_weights(
    [up, cur, down]: [&[f32]; 3],
    x0: i32,
    [xf, dy, r2_max, inv_2s2, bin_scale]: [f32; 5],
    expn: &ExpnTable,
    chunk: &mut OriChunk,
) {
    let n = cur.len() - 2;
    let (up, down) = (&up[1..n + 1], &down[1..n + 1]);
    let bins = &mut chunk.bin[..n];
    let [w0, w1] = &mut chunk.w;
    let (w0, w1) = (&mut w0[..n], &mut w1[..n]);
    for i in 0..n {
        let (gx, gy) = (0.5 * (cur[i + 2] - cur[i]), 0.5 * (down[i] - up[i]));
        let mut g = [0f32; 2];
        write_grad(&mut g, gx, gy);
        let dx = (x0 + i as i32) as f32 - xf;
        let r2 = dx * dx + dy * dy;
        let wgt = expn.expn_in_range((r2 * inv_2s2).min(24.0));
        let wm = if r2 < r2_max { wgt * g[0] } else { 0.0 };
        let fbin = g[1] * bin_scale;
        let bin = fast_floor(fbin - 0.5).clamp(-1, NBINS as i32 - 1);
        let rbin = fbin - bin as f32 - 0.5;
        bins[i] = (bin + 1) as u32;
        w0[i] = (1.0 - rbin) * wm;
        w1[i] = rbin * wm;
    }
}

fn normalize_l2(d: &mut [f32; 128]) {
    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt() + f32::EPSILON;
    for v in d.iter_mut() {
        *v /= norm;
    }
}

/// The raw (un-normalised) 4x4x8 descriptor accumulation for keypoint `k` at `angle0`,
/// with the window scale multiplied by `scale_factor` (1 normally; DSP varies it).
/// Layout: bin (y, x, theta) at y * 32 + x * 8 + (8 - theta) % 8, as COLMAP stores it.
pub fn accumulate_descriptor(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    angle0: f64,
    scale_factor: f64,
    scratch: &mut DescriptorScratch,
    descr: &mut [f32; 128],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected.
        return unsafe {
            accumulate_descriptor_avx2(grad, params, expn, k, angle0, scale_factor, scratch, descr)
        };
    }
    accumulate_descriptor_generic(
        grad,
        params,
        expn,
        k,
        angle0,
        scale_factor,
        scratch,
        descr,
        scatter_generic,
        resolve_generic,
    )
}

// The same code compiled for AVX2 (8 lanes for the per-sample weights); chosen at run time.
// No FMA is enabled, so results are identical to the generic build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn accumulate_descriptor_avx2(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    angle0: f64,
    scale_factor: f64,
    scratch: &mut DescriptorScratch,
    descr: &mut [f32; 128],
) {
    accumulate_descriptor_generic(
        grad,
        params,
        expn,
        k,
        angle0,
        scale_factor,
        scratch,
        descr,
        // Safe to call: this function runs only where AVX2 was detected.
        |chunk, n, acc| scatter_avx2(chunk, n, acc),
        |acc, shifted, padded| resolve_avx2(acc, shifted, padded),
    )
}

#[inline(always)]
fn accumulate_descriptor_generic(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    expn: &ExpnTable,
    k: &RawKeypoint,
    angle0: f64,
    scale_factor: f64,
    scratch: &mut DescriptorScratch,
    descr: &mut [f32; 128],
    scatter: impl Fn(&Chunk, usize, &mut Acc),
    resolve: impl Fn(&mut Acc, &mut Shifted, &mut [f32; PADDED_LEN]),
) {
    descr.fill(0.0);
    let DescriptorScratch {
        padded,
        acc,
        shifted,
    } = scratch;
    let xper = 2f64.powf(k.o as f64);
    let (w, h) = (grad.w as i32, grad.h as i32);
    let x = k.x / xper;
    let y = k.y / xper;
    let sigma = k.sigma / xper * scale_factor;
    let xi = (x + 0.5) as i32;
    let yi = (y + 0.5) as i32;
    let si = k.is;
    let st0 = angle0.sin() as f32;
    let ct0 = angle0.cos() as f32;
    let sbp = MAGNIF * sigma + f64::EPSILON;
    let big_w = (2f64.sqrt() * sbp * (NBP + 1) as f64 / 2.0 + 0.5).floor() as i32;
    if xi < 0 || xi >= w || yi < 0 || yi >= h - 1 || si < params.s_min + 1 || si > params.s_max - 2
    {
        return;
    }
    let level = &grad.levels[(si - params.s_min - 1) as usize];
    let sbp = sbp as f32;
    let half = (NBP / 2) as f32;
    let (xf, yf) = (x as f32, y as f32);
    let angle0 = angle0 as f32;
    // Samples with |nx| or |ny| >= NBP/2 + 1/2 reach no bin; per row, only the dx interval
    // where both hold is visited (the test is still applied exactly inside).
    let reach = (half + 0.5) * sbp;
    let x_lo = (-big_w).max(1 - xi);
    let x_hi = big_w.min(w - xi - 2);
    let mut chunk = Chunk::default();
    for dyi in (-big_w).max(1 - yi)..=big_w.min(h - yi - 2) {
        let row = ((yi + dyi) as usize) * grad.w;
        let dy = (yi + dyi) as f32 - yf;
        // Interval of dx with |ct0 dx + st0 dy| < reach and |-st0 dx + ct0 dy| < reach,
        // dx = xi + dxi - x.
        let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
        for (a, b) in [(ct0, st0 * dy), (-st0, ct0 * dy)] {
            if a.abs() > 1e-6 {
                let (p, q) = ((-reach - b) / a, (reach - b) / a);
                lo = lo.max(p.min(q));
                hi = hi.min(p.max(q));
            } else if b.abs() >= reach {
                lo = f32::INFINITY;
            }
        }
        if !(lo <= hi) {
            continue;
        }
        let first = x_lo.max((lo + xf).floor() as i32 - xi - 1);
        let last = x_hi.min((hi + xf).ceil() as i32 - xi + 1);
        // Rows above, at and below the samples (rows 1..h-2: central differences).
        let (up, cur, down) = (
            &level[row - grad.w..row],
            &level[row..row + grad.w],
            &level[row + grad.w..row + 2 * grad.w],
        );
        // Round the segment up to whole 8-sample vectors (no scalar remainder loop): the extra
        // samples lie outside the window, so they get zero weights; they must stay off the
        // image's border columns, where gradients are one-sided.
        if first > last {
            continue;
        }
        let (mut first, mut last) = (first, last);
        let mut pad = (8 - (last - first + 1) % 8) % 8;
        let right = pad.min(w - 2 - xi - last);
        last += right;
        pad -= right;
        first -= pad.min(xi + first - 1);
        let mut dxi = first;
        while dxi <= last {
            let n = ((last - dxi + 1) as usize).min(CHUNK);
            let x0 = xi + dxi;
            let (a, b) = (x0 as usize - 1, x0 as usize + n + 1);
            sample_weights(
                [&up[a..b], &cur[a..b], &down[a..b]],
                x0,
                xf,
                dy,
                [ct0, st0, sbp, angle0],
                expn,
                &mut chunk,
            );
            scatter(&chunk, n, acc);
            dxi += n as i32;
        }
    }
    resolve(acc, shifted, padded);
    // Read out the 4x4 window; theta slot 8 wraps to 0. COLMAP 3.8's stored descriptors have
    // the angle bins in the opposite order to VLFeat's accumulation (measured against its
    // database: distance 0.65 as accumulated, 0.05 reversed).
    for by in 0..NBP {
        for bx in 0..NBP {
            let src = (((by + PAD - NBP / 2) * SIDE + (bx + PAD - NBP / 2)) * TSLOTS) as usize;
            let dst = ((by * NBP + bx) * NBO) as usize;
            for t in 0..NBO as usize {
                let v = padded[src + t]
                    + if t == 0 {
                        padded[src + NBO as usize]
                    } else {
                        0.0
                    };
                descr[dst + (NBO as usize - t) % NBO as usize] = v;
            }
        }
    }
}

/// Samples of one row segment processed together: their padded-histogram base index and
/// the 8 trilinear weights, in the order (x, y, theta) offsets (0,0,0), (0,0,1), (0,1,0),
/// (0,1,1), (1,0,0), (1,0,1), (1,1,0), (1,1,1).
const CHUNK: usize = 64;

pub struct Chunk {
    base: [u32; CHUNK],
    w: [[f32; CHUNK]; 8],
}

impl Default for Chunk {
    fn default() -> Self {
        Self {
            base: [0; CHUNK],
            w: [[0.0; CHUNK]; 8],
        }
    }
}

/// Bin indices and weights of the samples `x0 ..` of one row, whose gradients come from
/// the level rows `[up, cur, down]` (n + 2 pixels from x0 - 1). Branch-free so that it vectorises; a sample outside the
/// window gets zero weights (and clamped, harmless bins) instead of being skipped, which
/// adds +0 to bins that only hold non-negative sums: the result is bit-identical to VLFeat's
/// skip. The arithmetic is VLFeat's, in its order.
#[inline(always)]
fn sample_weights(
    [up, cur, down]: [&[f32]; 3],
    x0: i32,
    xf: f32,
    dy: f32,
    [ct0, st0, sbp, angle0]: [f32; 4],
    expn: &ExpnTable,
    chunk: &mut Chunk,
) {
    let n = cur.len() - 2;
    let (up, down) = (&up[1..n + 1], &down[1..n + 1]);
    let two_pi = (2.0 * PI) as f32;
    let half = (NBP / 2) as f32;
    let base = &mut chunk.base[..n];
    let [w0, w1, w2, w3, w4, w5, w6, w7] = &mut chunk.w;
    let (w0, w1, w2, w3) = (&mut w0[..n], &mut w1[..n], &mut w2[..n], &mut w3[..n]);
    let (w4, w5, w6, w7) = (&mut w4[..n], &mut w5[..n], &mut w6[..n], &mut w7[..n]);
    for i in 0..n {
        // The sample's gradient exactly as `gradient_plane` computes it inside the image.
        let (gx, gy) = (0.5 * (cur[i + 2] - cur[i]), 0.5 * (down[i] - up[i]));
        let mut g = [0f32; 2];
        write_grad(&mut g, gx, gy);
        let dx = (x0 + i as i32) as f32 - xf;
        let nx = (ct0 * dx + st0 * dy) / sbp;
        let ny = (-st0 * dx + ct0 * dy) / sbp;
        let inside = nx.abs() < half + 0.5 && ny.abs() < half + 0.5;
        let m = g[0];
        let mut theta = g[1] - angle0;
        if theta < 0.0 {
            theta += two_pi;
        }
        let mut nt = theta * (NBO as f32 / two_pi);
        if nt >= NBO as f32 {
            nt -= NBO as f32;
        }
        // Inside the window the argument is below 2 * 2.5^2 / 8 < 25, so the clamp only
        // keeps the table read of outside samples in range.
        let r2 = ((nx * nx + ny * ny) * (1.0 / (2.0 * WINDOW_SIZE * WINDOW_SIZE))).min(24.0);
        let win = expn.expn_in_range(r2);
        let binx = fast_floor(nx - 0.5).clamp(-PAD, NBP / 2 - 1);
        let biny = fast_floor(ny - 0.5).clamp(-PAD, NBP / 2 - 1);
        let bint = fast_floor(nt).clamp(0, NBO - 1);
        let rbinx = nx - (binx as f32 + 0.5);
        let rbiny = ny - (biny as f32 + 0.5);
        let rbint = nt - bint as f32;
        let wm = if inside { win * m } else { 0.0 };
        base[i] = (((biny + PAD) * SIDE + (binx + PAD)) * TSLOTS + bint) as u32;
        let (wx0, wx1) = (wm * (1.0 - rbinx).abs(), wm * rbinx.abs());
        let (wt0, wt1) = ((1.0 - rbint).abs(), rbint.abs());
        let (wy00, wy01) = (wx0 * (1.0 - rbiny).abs(), wx0 * rbiny.abs());
        let (wy10, wy11) = (wx1 * (1.0 - rbiny).abs(), wx1 * rbiny.abs());
        w0[i] = wy00 * wt0;
        w1[i] = wy00 * wt1;
        w2[i] = wy01 * wt0;
        w3[i] = wy01 * wt1;
        w4[i] = wy10 * wt0;
        w5[i] = wy10 * wt1;
        w6[i] = wy11 * wt0;
        w7[i] = wy11 * wt1;
    }
}

/// Offsets from a sample's base bin of its 8 trilinear bins, in the order of `Chunk::w`.
const BIN_OFFSETS: [usize; 8] = {
    const OX: usize = TSLOTS as usize;
    const OY: usize = (SIDE * TSLOTS) as usize;
    [0, 1, OY, OY + 1, OX, OX + 1, OX + OY, OX + OY + 1]
};

/// Base bins: largest base bin index + 1 (bin coordinates clamped to -PAD..NBP/2-1, theta
/// 0..NBO-1), rounded up to whole 8-float vectors.
pub const NBASES: usize =
    ((((NBP / 2 - 1 + PAD) * SIDE + (NBP / 2 - 1 + PAD)) * TSLOTS + NBO) as usize).div_ceil(8) * 8;
/// Zeros in front of each row of [`Shifted`]: the largest bin offset, rounded up to 8.
const SHIFT_PAD: usize = 64;
const SHIFTED_LEN: usize = SHIFT_PAD + PADDED_LEN.div_ceil(8) * 8;

/// Per-base sums, two copies used alternately.
type Acc = [[[f32; 8]; NBASES]; 2];
/// Component k of the per-base sums at SHIFT_PAD + base: the padded histogram is then
/// `padded[i] = sum_k shifted[k][SHIFT_PAD + i - BIN_OFFSETS[k]]`, 8 bins at a time.
type Shifted = [[f32; SHIFTED_LEN]; 8];

/// Scratch of [`accumulate_descriptor`]. Samples are first summed per *base* bin as 8-float
/// vectors (one 32-byte add per sample instead of 8 scattered adds that chain through
/// memory when neighbouring samples share bins), into two copies used alternately, and
/// spread to the padded histogram once per descriptor.
pub struct DescriptorScratch {
    padded: [f32; PADDED_LEN],
    acc: Acc,
    shifted: Shifted,
}

impl Default for DescriptorScratch {
    fn default() -> Self {
        Self {
            padded: [0.0; PADDED_LEN],
            acc: [[[0.0; 8]; NBASES]; 2],
            shifted: [[0.0; SHIFTED_LEN]; 8],
        }
    }
}

/// Adds the first `n` samples of `chunk` to the per-base sums.
#[inline(always)]
fn scatter_generic(chunk: &Chunk, n: usize, acc: &mut Acc) {
    for i in 0..n {
        let b = chunk.base[i] as usize;
        let a = &mut acc[i & 1][b];
        for k in 0..8 {
            a[k] += chunk.w[k][i];
        }
    }
}

/// [`scatter_generic`] with the weights of 8 samples transposed in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scatter_avx2(chunk: &Chunk, n: usize, acc: &mut Acc) {
    use std::arch::x86_64::*;
    let mut i = 0;
    while i + 8 <= n {
        // SAFETY: i + 8 <= n <= CHUNK, so every 8-float load is inside `chunk.w[k]`; every
        // base is < NBASES (clamped bins), so every store is inside `acc`.
        unsafe {
            let r: [__m256; 8] =
                std::array::from_fn(|k| _mm256_loadu_ps(chunk.w[k].as_ptr().add(i)));
            // Column j of the transpose is sample i + j.
            let cols = transpose8(r);
            for (j, c) in cols.into_iter().enumerate() {
                let b = chunk.base[i + j] as usize;
                let p = acc[j & 1][b].as_mut_ptr();
                _mm256_storeu_ps(p, _mm256_add_ps(_mm256_loadu_ps(p), c));
            }
        }
        i += 8;
    }
    for i in i..n {
        let b = chunk.base[i] as usize;
        let a = &mut acc[i & 1][b];
        for k in 0..8 {
            a[k] += chunk.w[k][i];
        }
    }
}

/// Spreads the per-base sums to the padded histogram and clears them for the next use.
/// `shifted` keeps zeros outside SHIFT_PAD..SHIFT_PAD + NBASES between calls.
#[inline(always)]
fn resolve_generic(acc: &mut Acc, shifted: &mut Shifted, padded: &mut [f32; PADDED_LEN]) {
    let [a0, a1] = acc;
    for b in 0..NBASES {
        for k in 0..8 {
            shifted[k][SHIFT_PAD + b] = a0[b][k] + a1[b][k];
        }
        a0[b] = [0.0; 8];
        a1[b] = [0.0; 8];
    }
    spread(shifted, padded);
}

#[inline(always)]
fn spread(shifted: &Shifted, padded: &mut [f32; PADDED_LEN]) {
    for (i, p) in padded.iter_mut().enumerate() {
        let mut v = 0.0;
        for k in 0..8 {
            v += shifted[k][SHIFT_PAD + i - BIN_OFFSETS[k]];
        }
        *p = v;
    }
}

/// [`resolve_generic`] with 8 bases transposed in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn resolve_avx2(acc: &mut Acc, shifted: &mut Shifted, padded: &mut [f32; PADDED_LEN]) {
    use std::arch::x86_64::*;
    let [a0, a1] = acc;
    for b in (0..NBASES).step_by(8) {
        // SAFETY: b + 8 <= NBASES (a multiple of 8): loads and stores stay inside `acc`
        // and inside each row of `shifted` (SHIFT_PAD + NBASES <= SHIFTED_LEN).
        unsafe {
            let rows: [__m256; 8] = std::array::from_fn(|j| {
                _mm256_add_ps(
                    _mm256_loadu_ps(a0[b + j].as_ptr()),
                    _mm256_loadu_ps(a1[b + j].as_ptr()),
                )
            });
            let cols = transpose8(rows);
            for (k, c) in cols.into_iter().enumerate() {
                _mm256_storeu_ps(shifted[k].as_mut_ptr().add(SHIFT_PAD + b), c);
            }
            let zero = _mm256_setzero_ps();
            for j in 0..8 {
                _mm256_storeu_ps(a0[b + j].as_mut_ptr(), zero);
                _mm256_storeu_ps(a1[b + j].as_mut_ptr(), zero);
            }
        }
    }
    spread(shifted, padded);
}

/// 8x8 transpose: element k of result j is element j of input k.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transpose8(r: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
    let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
}

/// Padded spatial bins per side (-3..=2 around the centre) and theta slots (0..=8).
const SIDE: i32 = NBP + 2;
const PAD: i32 = NBP / 2 + 1;
const TSLOTS: i32 = NBO + 1;
/// Scratch size of [`accumulate_descriptor`].
pub const PADDED_LEN: usize = (SIDE * SIDE * TSLOTS) as usize;

/// floor(x) as i32 without a libm call (SSE2 has no rounding instruction).
#[inline(always)]
fn fast_floor(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x {
        i - 1
    } else {
        i
    }
}

/// VLFeat's normalisation: L2, clamp at 0.2, L2 again.
pub fn vlfeat_normalize(descr: &mut [f32; 128]) {
    normalize_l2(descr);
    for v in descr.iter_mut() {
        if *v > 0.2 {
            *v = 0.2;
        }
    }
    normalize_l2(descr);
}

/// COLMAP's L1-root normalisation followed by `FeatureDescriptorsToUnsignedByte`:
/// v / |v|_1, sqrt, round(min(255, 512 v)).
pub fn l1_root_to_u8(descr: &[f32; 128]) -> [u8; 128] {
    let l1: f32 = descr.iter().map(|v| v.abs()).sum();
    let mut out = [0u8; 128];
    if !(l1 > 0.0) {
        return out;
    }
    for (o, &v) in out.iter_mut().zip(descr) {
        let r = (v / l1).max(0.0).sqrt();
        *o = (512.0 * r).round().min(255.0) as u8;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VLFeat's sample-by-sample loop (the previous implementation), as the reference.
    fn accumulate_reference(
        grad: &Gradients,
        params: &ScaleSpaceParams,
        expn: &ExpnTable,
        k: &RawKeypoint,
        angle0: f64,
        scale_factor: f64,
        padded: &mut [f32; PADDED_LEN],
        descr: &mut [f32; 128],
    ) {
        descr.fill(0.0);
        padded.fill(0.0);
        let xper = 2f64.powf(k.o as f64);
        let (w, h) = (grad.w as i32, grad.h as i32);
        let x = k.x / xper;
        let y = k.y / xper;
        let sigma = k.sigma / xper * scale_factor;
        let xi = (x + 0.5) as i32;
        let yi = (y + 0.5) as i32;
        let si = k.is;
        let st0 = angle0.sin() as f32;
        let ct0 = angle0.cos() as f32;
        let sbp = MAGNIF * sigma + f64::EPSILON;
        let big_w = (2f64.sqrt() * sbp * (NBP + 1) as f64 / 2.0 + 0.5).floor() as i32;
        if xi < 0
            || xi >= w
            || yi < 0
            || yi >= h - 1
            || si < params.s_min + 1
            || si > params.s_max - 2
        {
            return;
        }
        let plane = &grad.planes[(si - params.s_min - 1) as usize];
        let sbp = sbp as f32;
        let half = (NBP / 2) as f32;
        let (xf, yf) = (x as f32, y as f32);
        let two_pi = (2.0 * PI) as f32;
        let angle0 = angle0 as f32;
        // Samples with |nx| or |ny| >= NBP/2 + 1/2 reach no bin; per row, only the dx interval
        // where both hold is visited (the test is still applied exactly inside).
        let reach = (half + 0.5) * sbp;
        let x_lo = (-big_w).max(1 - xi);
        let x_hi = big_w.min(w - xi - 2);
        for dyi in (-big_w).max(1 - yi)..=big_w.min(h - yi - 2) {
            let row = ((yi + dyi) as usize) * grad.w;
            let dy = (yi + dyi) as f32 - yf;
            // Interval of dx with |ct0 dx + st0 dy| < reach and |-st0 dx + ct0 dy| < reach,
            // dx = xi + dxi - x.
            let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
            for (a, b) in [(ct0, st0 * dy), (-st0, ct0 * dy)] {
                if a.abs() > 1e-6 {
                    let (p, q) = ((-reach - b) / a, (reach - b) / a);
                    lo = lo.max(p.min(q));
                    hi = hi.min(p.max(q));
                } else if b.abs() >= reach {
                    lo = f32::INFINITY;
                }
            }
            if !(lo <= hi) {
                continue;
            }
            let first = x_lo.max((lo + xf).floor() as i32 - xi - 1);
            let last = x_hi.min((hi + xf).ceil() as i32 - xi + 1);
            let mrow = &plane[2 * row..2 * (row + grad.w)];
            for dxi in first..=last {
                let dx = (xi + dxi) as f32 - xf;
                let nx = (ct0 * dx + st0 * dy) / sbp;
                let ny = (-st0 * dx + ct0 * dy) / sbp;
                if nx.abs() >= half + 0.5 || ny.abs() >= half + 0.5 {
                    continue;
                }
                let px = 2 * (xi + dxi) as usize;
                let m = mrow[px];
                let mut theta = mrow[px + 1] - angle0;
                if theta < 0.0 {
                    theta += two_pi;
                }
                let mut nt = theta * (NBO as f32 / two_pi);
                if nt >= NBO as f32 {
                    nt -= NBO as f32;
                }
                let win =
                    expn.expn((nx * nx + ny * ny) * (1.0 / (2.0 * WINDOW_SIZE * WINDOW_SIZE)));
                let binx = fast_floor(nx - 0.5);
                let biny = fast_floor(ny - 0.5);
                let bint = fast_floor(nt);
                let rbinx = nx - (binx as f32 + 0.5);
                let rbiny = ny - (biny as f32 + 0.5);
                let rbint = nt - bint as f32;
                let wm = win * m;
                // Padded histogram: all 8 neighbours exist, out-of-window bins are discarded
                // when the descriptor is read out.
                let base = (((biny + PAD) * SIDE + (binx + PAD)) * TSLOTS + bint) as usize;
                let (wx0, wx1) = (wm * (1.0 - rbinx).abs(), wm * rbinx.abs());
                let (wt0, wt1) = ((1.0 - rbint).abs(), rbint.abs());
                for (wx, ox) in [(wx0, 0), (wx1, TSLOTS as usize)] {
                    for (wy, oy) in [
                        (wx * (1.0 - rbiny).abs(), 0),
                        (wx * rbiny.abs(), (SIDE * TSLOTS) as usize),
                    ] {
                        let i = base + ox + oy;
                        padded[i] += wy * wt0;
                        padded[i + 1] += wy * wt1;
                    }
                }
            }
        }
        // Read out the 4x4 window; theta slot 8 wraps to 0. COLMAP 3.8's stored descriptors have
        // the angle bins in the opposite order to VLFeat's accumulation (measured against its
        // database: distance 0.65 as accumulated, 0.05 reversed).
        for by in 0..NBP {
            for bx in 0..NBP {
                let src = (((by + PAD - NBP / 2) * SIDE + (bx + PAD - NBP / 2)) * TSLOTS) as usize;
                let dst = ((by * NBP + bx) * NBO) as usize;
                for t in 0..NBO as usize {
                    let v = padded[src + t]
                        + if t == 0 {
                            padded[src + NBO as usize]
                        } else {
                            0.0
                        };
                    descr[dst + (NBO as usize - t) % NBO as usize] = v;
                }
            }
        }
    }

    /// The chunked, branch-free accumulation equals the sample-by-sample loop (up to rounding).
    #[test]
    fn chunked_descriptor_matches_sample_loop() {
        let params = ScaleSpaceParams::new(3, -1);
        let (w, h) = (97usize, 83usize);
        let level: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                (0.31 * x).sin() * (0.17 * y).cos() + 0.01 * ((i * 7919) % 101) as f32
            })
            .collect();
        let levels = vec![level.clone(), level.clone(), level];
        let grad = gradients(levels, w, h);
        let expn = ExpnTable::new();
        let mut padded = [0f32; PADDED_LEN];
        let mut scratch = DescriptorScratch::default();
        let (mut got, mut want) = ([0f32; 128], [0f32; 128]);
        let mut checked = 0;
        for i in 0..60i32 {
            let k = RawKeypoint {
                o: -1 + i % 3,
                ix: 0,
                iy: 0,
                is: i % 3,
                s: 0.0,
                x: 3.0 + (i as f64 * 13.37) % 90.0,
                y: 2.0 + (i as f64 * 7.91) % 80.0,
                sigma: 1.2 + (i as f64 * 0.37) % 4.0,
                candidate_dog: 1.0,
                peak: 1.0,
            };
            for angle in [0.0, 0.4 + i as f64 * 0.1, 6.2] {
                accumulate_descriptor(
                    &grad,
                    &params,
                    &expn,
                    &k,
                    angle,
                    1.0,
                    &mut scratch,
                    &mut got,
                );
                accumulate_reference(
                    &grad,
                    &params,
                    &expn,
                    &k,
                    angle,
                    1.0,
                    &mut padded,
                    &mut want,
                );
                // Same samples and weights; only the summation order differs.
                let scale = want.iter().fold(0f32, |m, &v| m.max(v));
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() <= 1e-5 * scale, "keypoint {i}: {g} vs {w}");
                }
                // The portable kernels (used without AVX2) agree with the dispatched ones.
                let mut portable = [0f32; 128];
                accumulate_descriptor_generic(
                    &grad,
                    &params,
                    &expn,
                    &k,
                    angle,
                    1.0,
                    &mut scratch,
                    &mut portable,
                    scatter_generic,
                    resolve_generic,
                );
                assert_eq!(portable.map(f32::to_bits), got.map(f32::to_bits));
                checked += want.iter().any(|&v| v > 0.0) as usize;
            }
        }
        assert!(checked > 100, "only {checked} non-empty descriptors");
    }
    /// The previous f64, sample-by-sample orientation histogram, as the reference.
    fn orientations_reference(
        grad: &Gradients,
        params: &ScaleSpaceParams,
        expn: &ExpnTable,
        k: &RawKeypoint,
        out: &mut [f64; 4],
    ) -> usize {
        let xper = 2f64.powf(k.o as f64);
        let (w, h) = (grad.w as i32, grad.h as i32);
        let x = k.x / xper;
        let y = k.y / xper;
        let sigma = k.sigma / xper;
        let xi = (x + 0.5) as i32;
        let yi = (y + 0.5) as i32;
        let si = k.is;
        let sigmaw = 1.5 * sigma;
        let big_w = (3.0 * sigmaw).floor() as i32;
        if xi < 0
            || xi > w - 1
            || yi < 0
            || yi > h - 1
            || si < params.s_min + 1
            || si > params.s_max - 2
        {
            return 0;
        }
        if grad.w < 2 || grad.h < 2 {
            return 0; // VLFeat's planes are all zero then: no orientation
        }
        let level = &grad.levels[(si - params.s_min - 1) as usize];
        let mut hist = [0f64; NBINS];
        let r2_max = (big_w * big_w) as f64 + 0.6;
        for ys in (-big_w).max(-yi)..=big_w.min(h - 1 - yi) {
            for xs in (-big_w).max(-xi)..=big_w.min(w - 1 - xi) {
                let dx = (xi + xs) as f64 - x;
                let dy = (yi + ys) as f64 - y;
                let r2 = dx * dx + dy * dy;
                if r2 >= r2_max {
                    continue;
                }
                let wgt = expn.expn((r2 / (2.0 * sigmaw * sigmaw)) as f32) as f64;
                let (m, ang) = grad_at(
                    level,
                    grad.w,
                    grad.h,
                    (xi + xs) as usize,
                    (yi + ys) as usize,
                );
                let (m, ang) = (m as f64, ang as f64);
                let fbin = NBINS as f64 * ang / (2.0 * PI);
                // Bilinear binning (VL_SIFT_BILINEAR_ORIENTATIONS).
                let bin = (fbin - 0.5).floor() as i32;
                let rbin = fbin - bin as f64 - 0.5;
                hist[((bin + NBINS as i32) % NBINS as i32) as usize] += (1.0 - rbin) * m * wgt;
                hist[((bin + 1) % NBINS as i32) as usize] += rbin * m * wgt;
            }
        }
        for _ in 0..6 {
            let mut prev = hist[NBINS - 1];
            let first = hist[0];
            for i in 0..NBINS - 1 {
                let newh = (prev + hist[i] + hist[i + 1]) / 3.0;
                prev = hist[i];
                hist[i] = newh;
            }
            hist[NBINS - 1] = (prev + hist[NBINS - 1] + first) / 3.0;
        }
        let maxh = hist.iter().cloned().fold(0.0, f64::max);
        let mut n = 0;
        for i in 0..NBINS {
            let h0 = hist[i];
            let hm = hist[(i + NBINS - 1) % NBINS];
            let hp = hist[(i + 1) % NBINS];
            if h0 > 0.8 * maxh && h0 > hm && h0 > hp {
                let di = -0.5 * (hp - hm) / (hp + hm - 2.0 * h0);
                out[n] = 2.0 * PI * (i as f64 + di + 0.5) / NBINS as f64;
                n += 1;
                if n == 4 {
                    break;
                }
            }
        }
        n
    }

    /// The chunked f32 orientation histogram finds the orientations of the f64 sample loop.
    #[test]
    fn chunked_orientations_match_sample_loop() {
        let params = ScaleSpaceParams::new(3, -1);
        let (w, h) = (97usize, 83usize);
        let level: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                (0.31 * x).sin() * (0.17 * y).cos() + 0.01 * ((i * 7919) % 101) as f32
            })
            .collect();
        let grad = gradients(vec![level.clone(), level.clone(), level], w, h);
        let expn = ExpnTable::new();
        let (mut checked, mut same) = (0, 0);
        for i in 0..200i32 {
            let k = RawKeypoint {
                o: -1 + i % 3,
                ix: 0,
                iy: 0,
                is: i % 3,
                s: 0.0,
                // Some keypoints near the borders, where one-sided differences apply.
                x: (i as f64 * 13.37) % 96.0,
                y: (i as f64 * 7.91) % 82.0,
                sigma: 1.2 + (i as f64 * 0.37) % 4.0,
                candidate_dog: 1.0,
                peak: 1.0,
            };
            let (mut got, mut want) = ([0f64; 4], [0f64; 4]);
            let n = orientations(&grad, &params, &expn, &k, &mut got);
            let m = orientations_reference(&grad, &params, &expn, &k, &mut want);
            checked += (m > 0) as usize;
            // A peak within rounding of 0.8 of the maximum may appear in one only.
            if n == m {
                same += 1;
                for (g, w) in got[..n].iter().zip(&want[..m]) {
                    assert!((g - w).abs() < 1e-4, "keypoint {i}: {g} vs {w}");
                }
            }
        }
        assert!(checked > 150, "only {checked} keypoints with orientations");
        assert!(
            same >= 198,
            "orientation counts differ for {} keypoints",
            200 - same
        );
    }
    /// Per-sample gradients equal VLFeat's stored planes bit for bit, borders included.
    #[test]
    fn grad_at_matches_gradient_plane() {
        let (w, h) = (13usize, 7usize);
        let level: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 17) as f32 / 17.0).collect();
        let plane = gradient_plane(&level, w, h);
        for y in 0..h {
            for x in 0..w {
                let (m, a) = grad_at(&level, w, h, x, y);
                let i = 2 * (y * w + x);
                assert_eq!(
                    (m.to_bits(), a.to_bits()),
                    (plane[i].to_bits(), plane[i + 1].to_bits())
                );
            }
        }
    }
}
