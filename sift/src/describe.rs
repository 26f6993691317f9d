//! Orientation assignment and descriptors (VLFeat's `vl_sift_calc_keypoint_orientations` and
//! `vl_sift_calc_keypoint_descriptor`) on per-level gradient planes.

use std::f64::consts::PI;

use crate::detect::RawKeypoint;
use crate::scale_space::{Octave, ScaleSpaceParams};

const NBINS: usize = 36;
const NBP: i32 = 4;
const NBO: i32 = 8;
/// Descriptor window magnification (VLFeat `magnif`).
const MAGNIF: f64 = 3.0;
/// Gaussian window of the descriptor, in bins (VLFeat `windowSize` = NBP / 2).
const WINDOW_SIZE: f32 = 2.0;

/// Gradient (modulus, angle in [0, 2 pi)) of the levels s_min+1..=s_max-2, interleaved as
/// VLFeat stores it: plane index s - s_min - 1, element 2 (y w + x) + {0, 1}.
pub struct Gradients {
    pub w: usize,
    pub h: usize,
    pub planes: Vec<Vec<f32>>,
}

fn mod_2pi(mut x: f32) -> f32 {
    let two_pi = (2.0 * PI) as f32;
    while x > two_pi {
        x -= two_pi;
    }
    while x < 0.0 {
        x += two_pi;
    }
    x
}

/// Gradients with central differences inside and one-sided differences on the border.
pub fn gradients(oct: &Octave, params: &ScaleSpaceParams) -> Gradients {
    let (w, h) = (oct.w, oct.h);
    let planes = (params.s_min + 1..=params.s_max - 2)
        .map(|s| {
            let src = &oct.gauss[(s - params.s_min) as usize];
            let mut out = vec![0f32; 2 * w * h];
            let at = |x: usize, y: usize| src[y * w + x];
            for y in 0..h {
                for x in 0..w {
                    let gx = if w == 1 {
                        0.0
                    } else if x == 0 {
                        at(1, y) - at(0, y)
                    } else if x == w - 1 {
                        at(x, y) - at(x - 1, y)
                    } else {
                        0.5 * (at(x + 1, y) - at(x - 1, y))
                    };
                    let gy = if h == 1 {
                        0.0
                    } else if y == 0 {
                        at(x, 1) - at(x, 0)
                    } else if y == h - 1 {
                        at(x, y) - at(x, y - 1)
                    } else {
                        0.5 * (at(x, y + 1) - at(x, y - 1))
                    };
                    let i = 2 * (y * w + x);
                    out[i] = (gx * gx + gy * gy).sqrt();
                    out[i + 1] = mod_2pi(gy.atan2(gx) + (2.0 * PI) as f32);
                }
            }
            out
        })
        .collect();
    Gradients { w, h, planes }
}

/// Up to 4 dominant orientations (local maxima of the smoothed 36-bin histogram above 0.8 of
/// the maximum, in bin order), as VLFeat returns them.
pub fn orientations(
    grad: &Gradients,
    params: &ScaleSpaceParams,
    k: &RawKeypoint,
    out: &mut [f64; 4],
) -> usize {
    let xper = 2f64.powi(k.o);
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
    let plane = &grad.planes[(si - params.s_min - 1) as usize];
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
            let wgt = (-r2 / (2.0 * sigmaw * sigmaw)).exp();
            let idx = 2 * ((yi + ys) as usize * grad.w + (xi + xs) as usize);
            let m = plane[idx] as f64;
            let ang = plane[idx + 1] as f64;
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
    k: &RawKeypoint,
    angle0: f64,
    scale_factor: f64,
    descr: &mut [f32; 128],
) {
    descr.fill(0.0);
    let xper = 2f64.powi(k.o);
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
    let plane = &grad.planes[(si - params.s_min - 1) as usize];
    let sbp = sbp as f32;
    let half = (NBP / 2) as f32;
    let (xf, yf) = (x as f32, y as f32);
    let two_pi = (2.0 * PI) as f32;
    let angle0 = angle0 as f32;
    for dyi in (-big_w).max(1 - yi)..=big_w.min(h - yi - 2) {
        let row = ((yi + dyi) as usize) * grad.w;
        let dy = (yi + dyi) as f32 - yf;
        for dxi in (-big_w).max(1 - xi)..=big_w.min(w - xi - 2) {
            let dx = (xi + dxi) as f32 - xf;
            let nx = (ct0 * dx + st0 * dy) / sbp;
            let ny = (-st0 * dx + ct0 * dy) / sbp;
            // Samples at |n| >= NBP/2 + 1/2 reach no bin: skipping them is exact.
            if nx.abs() >= half + 0.5 || ny.abs() >= half + 0.5 {
                continue;
            }
            let idx = 2 * (row + (xi + dxi) as usize);
            let m = plane[idx];
            let theta = mod_2pi(plane[idx + 1] - angle0);
            let nt = NBO as f32 * theta / two_pi;
            let win = (-(nx * nx + ny * ny) / (2.0 * WINDOW_SIZE * WINDOW_SIZE)).exp();
            let binx = (nx - 0.5).floor() as i32;
            let biny = (ny - 0.5).floor() as i32;
            let bint = nt.floor() as i32;
            let rbinx = nx - (binx as f32 + 0.5);
            let rbiny = ny - (biny as f32 + 0.5);
            let rbint = nt - bint as f32;
            for dbinx in 0..2 {
                let bx = binx + dbinx;
                if bx < -NBP / 2 || bx >= NBP / 2 {
                    continue;
                }
                let wx = (1 - dbinx) as f32 - rbinx;
                for dbiny in 0..2 {
                    let by = biny + dbiny;
                    if by < -NBP / 2 || by >= NBP / 2 {
                        continue;
                    }
                    let wy = (1 - dbiny) as f32 - rbiny;
                    for dbint in 0..2 {
                        let wt = (1 - dbint) as f32 - rbint;
                        let weight = win * m * wx.abs() * wy.abs() * wt.abs();
                        // COLMAP 3.8's stored descriptors have the angle bins in the
                        // opposite order to VLFeat's accumulation (measured against its
                        // database: distance 0.65 as accumulated, 0.05 reversed).
                        let t = (NBO - (bint + dbint).rem_euclid(NBO)) % NBO;
                        let bin = (by + NBP / 2) * NBO * NBP + (bx + NBP / 2) * NBO + t;
                        descr[bin as usize] += weight;
                    }
                }
            }
        }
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
