//! VLFeat's Gaussian scale space, one octave at a time: first octave `o_min` (-1 doubles the
//! image by VLFeat's linear interpolation), levels s_min = -1 ..= s_max = S + 1,
//! sigma(s) = sigma0 2^(s/S) in octave pixels with sigma0 = 1.6 * 2^(1/S), nominal camera blur
//! 0.5 in image pixels. Each octave is started from level s_min + S of the previous one,
//! subsampled by 2.

use crate::blur::gaussian_blur;

/// Constants of the scale space (VLFeat's `vl_sift_new`).
#[derive(Debug, Clone, Copy)]
pub struct ScaleSpaceParams {
    /// Scales per octave, S.
    pub levels: i32,
    pub o_min: i32,
    pub s_min: i32,
    pub s_max: i32,
    pub sigma0: f64,
    pub sigmak: f64,
    pub sigman: f64,
    pub dsigma0: f64,
}

impl ScaleSpaceParams {
    pub fn new(levels: usize, o_min: i32) -> Self {
        let s = levels as i32;
        let sigmak = 2f64.powf(1.0 / s as f64);
        let sigma0 = 1.6 * sigmak;
        Self {
            levels: s,
            o_min,
            s_min: -1,
            s_max: s + 1,
            sigma0,
            sigmak,
            sigman: 0.5,
            dsigma0: sigma0 * (1.0 - 1.0 / (sigmak * sigmak)).sqrt(),
        }
    }

    pub fn num_levels(&self) -> usize {
        (self.s_max - self.s_min + 1) as usize
    }
}

/// One octave: Gaussian levels s_min..=s_max (index s - s_min), each w x h, row-major.
pub struct Octave {
    pub o: i32,
    pub w: usize,
    pub h: usize,
    pub gauss: Vec<Vec<f32>>,
}

/// VLFeat's `copy_and_upsample_rows` applied twice: pixel 2i is the source pixel i, pixel
/// 2i+1 the mean of i and i+1, the last two repeat the last source pixel.
fn upsample2(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let (w2, h2) = (2 * w, 2 * h);
    let mut rows = vec![0f32; w2 * h];
    for y in 0..h {
        let s = &src[y * w..y * w + w];
        let d = &mut rows[y * w2..y * w2 + w2];
        for x in 0..w {
            let a = s[x];
            let b = if x + 1 < w { s[x + 1] } else { a };
            d[2 * x] = a;
            d[2 * x + 1] = if x + 1 < w { 0.5 * (a + b) } else { a };
        }
    }
    let mut out = vec![0f32; w2 * h2];
    for y in 0..h {
        let a = &rows[y * w2..y * w2 + w2];
        let b = if y + 1 < h {
            &rows[(y + 1) * w2..(y + 1) * w2 + w2]
        } else {
            a
        };
        let (top, rest) = out[2 * y * w2..].split_at_mut(w2);
        top.copy_from_slice(a);
        let mid = &mut rest[..w2];
        for x in 0..w2 {
            mid[x] = 0.5 * (a[x] + b[x]);
        }
    }
    out
}

/// Every `step`-th pixel in both directions, into a w_new x h_new image.
fn subsample(src: &[f32], w: usize, step: usize, w_new: usize, h_new: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(w_new * h_new);
    for y in 0..h_new {
        let row = &src[y * step * w..];
        out.extend((0..w_new).map(|x| row[x * step]));
    }
    out
}

/// Octave size as VLFeat's VL_SHIFT_LEFT(width, -o).
pub fn octave_size(width: usize, height: usize, o: i32) -> (usize, usize) {
    if o < 0 {
        (width << (-o), height << (-o))
    } else {
        (width >> o, height >> o)
    }
}

// Powers use `powf` (libm) rather than `powi`, whose result depends on how LLVM expands it
// and so could differ between builds, moving keypoints near a threshold.

/// Fills levels s_min+1..=s_max of an octave whose level s_min is set.
fn fill_levels(
    params: &ScaleSpaceParams,
    gauss: &mut [Vec<f32>],
    w: usize,
    h: usize,
    tmp: &mut [f32],
) {
    for s in params.s_min + 1..=params.s_max {
        let sd = params.dsigma0 * params.sigmak.powf(s as f64);
        let i = (s - params.s_min) as usize;
        let (lo, hi) = gauss.split_at_mut(i);
        gaussian_blur(&lo[i - 1], w, h, sd, &mut hi[0], tmp);
    }
}

/// The first octave from an image with values in [0, 1] (VLFeat's
/// `vl_sift_process_first_octave`).
pub fn first_octave(
    params: &ScaleSpaceParams,
    image: &[f32],
    width: usize,
    height: usize,
) -> Octave {
    let o = params.o_min;
    let (w, h) = octave_size(width, height, o);
    let mut base = if o < 0 {
        let mut cur = image.to_vec();
        let (mut cw, mut ch) = (width, height);
        for _ in 0..(-o) {
            cur = upsample2(&cur, cw, ch);
            cw *= 2;
            ch *= 2;
        }
        cur
    } else if o > 0 {
        subsample(image, width, 1 << o, w, h)
    } else {
        image.to_vec()
    };
    let n = w * h;
    let mut tmp = vec![0f32; n];
    let sa = params.sigma0 * params.sigmak.powf(params.s_min as f64);
    let sb = params.sigman * 2f64.powf(-o as f64);
    if sa > sb {
        let sd = (sa * sa - sb * sb).sqrt();
        let mut out = vec![0f32; n];
        gaussian_blur(&base, w, h, sd, &mut out, &mut tmp);
        base = out;
    }
    let mut gauss = vec![base];
    gauss.extend((1..params.num_levels()).map(|_| vec![0f32; n]));
    fill_levels(params, &mut gauss, w, h, &mut tmp);
    Octave { o, w, h, gauss }
}

/// The next octave (VLFeat's `vl_sift_process_next_octave`); `None` when it would be smaller
/// than `min_side` pixels.
pub fn next_octave(
    params: &ScaleSpaceParams,
    prev: &Octave,
    width: usize,
    height: usize,
    min_side: usize,
) -> Option<Octave> {
    let o = prev.o + 1;
    let (w, h) = octave_size(width, height, o);
    if w < min_side || h < min_side || 2 * w > prev.w + 1 || 2 * h > prev.h + 1 {
        return None;
    }
    let s_best = (params.s_min + params.levels).min(params.s_max);
    let src = &prev.gauss[(s_best - params.s_min) as usize];
    let base = subsample(src, prev.w, 2, w, h);
    // sa == sb for the standard parameters, so no extra smoothing is applied (as VLFeat).
    let n = w * h;
    let mut tmp = vec![0f32; n];
    let mut gauss = vec![base];
    gauss.extend((1..params.num_levels()).map(|_| vec![0f32; n]));
    fill_levels(params, &mut gauss, w, h, &mut tmp);
    Some(Octave { o, w, h, gauss })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsample_interpolates_like_vlfeat() {
        let src = [0.0, 1.0, 2.0, 4.0];
        let up = upsample2(&src, 2, 2);
        // rows: [0, .5, 1, 1], [2, 3, 4, 4]; then columns interleave with means.
        let want = [
            0.0, 0.5, 1.0, 1.0, //
            1.0, 1.75, 2.5, 2.5, //
            2.0, 3.0, 4.0, 4.0, //
            2.0, 3.0, 4.0, 4.0,
        ];
        assert_eq!(up, want);
    }

    #[test]
    fn vlfeat_constants() {
        let p = ScaleSpaceParams::new(3, -1);
        assert!((p.sigma0 - 1.6 * 2f64.powf(1.0 / 3.0)).abs() < 1e-12);
        assert_eq!((p.s_min, p.s_max), (-1, 4));
        assert_eq!(octave_size(1416, 1064, -1), (2832, 2128));
        assert_eq!(octave_size(1417, 1063, 1), (708, 531));
    }
}
