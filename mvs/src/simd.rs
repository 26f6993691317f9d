//! AVX2 + FMA window sampling for PatchMatch, chosen at run time (the scalar loop in
//! `patchmatch` is the reference and the fallback). Eight window samples at a time: the
//! homography, the bilinear weights and the four corner gathers are all vector operations.
//! Measured with `examples/pm_bench` (one Sceaux view, 736x543, 5 sources, 1 iteration) on
//! the project's 2-core Xeon: 11.5 s scalar -> 2.15 s wall with this path, same estimates.
//! The scalar loop is latency bound on float-to-int conversions and scalar loads.

/// Sample layout shared by both paths: offsets and weights padded to a multiple of 8 lanes;
/// padding lanes have offset (0, 0) and weight 0, so they read a valid pixel and add nothing.
pub(crate) struct WindowLanes<'a> {
    pub offset_x: &'a [f32],
    pub offset_y: &'a [f32],
    pub weight: &'a [f32],
    pub centred: &'a [f32],
}

/// Whether the vector path may run on this CPU.
pub(crate) fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Weighted sums (w s, w s^2, w r' s) of the source grey levels at the window samples mapped
/// by the homography `h` (reference pixel coordinates to source pixel coordinates).
/// Sample positions are clamped into the image, so every read is in bounds whatever `h` is;
/// callers check beforehand that the window maps inside the image.
///
/// Returns `None` when the vector path is unavailable or the image is unsuitable (then the
/// caller uses the scalar loop).
#[allow(clippy::too_many_arguments)]
pub(crate) fn sample_window(
    use_avx2: bool,
    h: &[f32; 9],
    u: f32,
    v: f32,
    lanes: &WindowLanes,
    gray: &[f32],
    width: usize,
    height: usize,
) -> Option<(f32, f32, f32)> {
    #[cfg(target_arch = "x86_64")]
    {
        let n = lanes.offset_x.len();
        let sizes_ok = n.is_multiple_of(8)
            && lanes.offset_y.len() == n
            && lanes.weight.len() == n
            && lanes.centred.len() == n
            && width >= 2
            && height >= 2
            && gray.len() == width * height
            && gray.len() < i32::MAX as usize;
        if use_avx2 && sizes_ok {
            // SAFETY: AVX2 and FMA were detected at run time (`use_avx2` comes from
            // `avx2_available`), and the slice lengths checked above are what the function
            // relies on for in-bounds reads.
            return Some(unsafe { sample_window_avx2(h, u, v, lanes, gray, width, height) });
        }
    }
    let _ = (use_avx2, h, u, v, lanes, gray, width, height);
    None
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sample_window_avx2(
    h: &[f32; 9],
    u: f32,
    v: f32,
    lanes: &WindowLanes,
    gray: &[f32],
    width: usize,
    height: usize,
) -> (f32, f32, f32) {
    use std::arch::x86_64::*;
    let set = |x: f32| _mm256_set1_ps(x);
    let (h0, h1, h2) = (set(h[0]), set(h[1]), set(h[2]));
    let (h3, h4, h5) = (set(h[3]), set(h[4]), set(h[5]));
    let (h6, h7, h8) = (set(h[6]), set(h[7]), set(h[8]));
    let (uu, vv) = (set(u), set(v));
    let half = set(0.5);
    let one = set(1.0);
    let zero_i = _mm256_setzero_si256();
    let x_max = _mm256_set1_epi32(width as i32 - 2);
    let y_max = _mm256_set1_epi32(height as i32 - 2);
    let w_i = _mm256_set1_epi32(width as i32);
    let mut acc1 = _mm256_setzero_ps();
    let mut acc2 = _mm256_setzero_ps();
    let mut acc3 = _mm256_setzero_ps();
    let base = gray.as_ptr();
    let mut k = 0;
    while k < lanes.offset_x.len() {
        // SAFETY: k + 8 <= len for all four slices (len is a multiple of 8, checked by caller).
        let ox = _mm256_loadu_ps(lanes.offset_x.as_ptr().add(k));
        let oy = _mm256_loadu_ps(lanes.offset_y.as_ptr().add(k));
        let wt = _mm256_loadu_ps(lanes.weight.as_ptr().add(k));
        let ct = _mm256_loadu_ps(lanes.centred.as_ptr().add(k));
        let px = _mm256_add_ps(uu, ox);
        let py = _mm256_add_ps(vv, oy);
        let hx = _mm256_fmadd_ps(h0, px, _mm256_fmadd_ps(h1, py, h2));
        let hy = _mm256_fmadd_ps(h3, px, _mm256_fmadd_ps(h4, py, h5));
        let hz = _mm256_fmadd_ps(h6, px, _mm256_fmadd_ps(h7, py, h8));
        let iz = _mm256_div_ps(one, hz);
        let sx = _mm256_fmsub_ps(hx, iz, half);
        let sy = _mm256_fmsub_ps(hy, iz, half);
        let flx = _mm256_floor_ps(sx);
        let fly = _mm256_floor_ps(sy);
        let fx = _mm256_sub_ps(sx, flx);
        let fy = _mm256_sub_ps(sy, fly);
        // Clamping keeps every gather inside the image (NaN converts to i32::MIN -> 0).
        let ix = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(flx), zero_i), x_max);
        let iy = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(fly), zero_i), y_max);
        let i00 = _mm256_add_epi32(_mm256_mullo_epi32(iy, w_i), ix);
        let i10 = _mm256_add_epi32(i00, w_i);
        // SAFETY: 0 <= ix <= width - 2 and 0 <= iy <= height - 2, so each pair read (index,
        // index + 1) ends at most at width * height - 1 < gray.len().
        let (g00, g01) = gather_pairs(base, i00);
        let (g10, g11) = gather_pairs(base, i10);
        let top = _mm256_fmadd_ps(fx, _mm256_sub_ps(g01, g00), g00);
        let bottom = _mm256_fmadd_ps(fx, _mm256_sub_ps(g11, g10), g10);
        let g = _mm256_fmadd_ps(fy, _mm256_sub_ps(bottom, top), top);
        let wg = _mm256_mul_ps(wt, g);
        acc1 = _mm256_add_ps(acc1, wg);
        acc2 = _mm256_fmadd_ps(wg, g, acc2);
        acc3 = _mm256_fmadd_ps(ct, g, acc3);
        k += 8;
    }
    let sum = |a: __m256| {
        let mut out = [0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), a);
        out.iter().sum::<f32>()
    };
    (sum(acc1), sum(acc2), sum(acc3))
}

/// `(gray[i], gray[i + 1])` for the 8 indices: one 64-bit gather per 4 lanes reads both
/// neighbours (half the element loads of two 32-bit gathers, which are slow on some CPUs),
/// then a shuffle and a permute restore the lane order.
///
/// # Safety
/// Requires AVX2; `base.add(i + 1)` must be readable for every index.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn gather_pairs(
    base: *const f32,
    idx: std::arch::x86_64::__m256i,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let base = base as *const f64;
    // SAFETY: the caller guarantees every pair is in bounds; scale 4 makes the f32 index a
    // byte offset of 4 i.
    let (lo, hi) = unsafe {
        (
            _mm256_i32gather_pd::<4>(base, _mm256_castsi256_si128(idx)),
            _mm256_i32gather_pd::<4>(base, _mm256_extracti128_si256::<1>(idx)),
        )
    };
    let (lo, hi) = (_mm256_castpd_ps(lo), _mm256_castpd_ps(hi));
    // Per 128-bit half: firsts (or seconds) of lanes (0, 1, 4, 5) low, (2, 3, 6, 7) high.
    let first = _mm256_shuffle_ps::<0b10_00_10_00>(lo, hi);
    let second = _mm256_shuffle_ps::<0b11_01_11_01>(lo, hi);
    let order =
        |v: __m256| _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(v)));
    (order(first), order(second))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn paired_gathers_read_both_neighbours_in_lane_order() {
        if !avx2_available() {
            eprintln!("skipped: no AVX2 + FMA on this CPU");
            return;
        }
        let gray: Vec<f32> = (0..1000).map(|i| (i * 7919 % 1009) as f32).collect();
        let idx = [0i32, 998, 17, 500, 3, 3, 999 - 1, 250];
        use std::arch::x86_64::*;
        // SAFETY: AVX2 detected; every index + 1 < 1000.
        let (first, second) = unsafe {
            let v = _mm256_loadu_si256(idx.as_ptr() as *const __m256i);
            gather_pairs(gray.as_ptr(), v)
        };
        let (mut a, mut b) = ([0f32; 8], [0f32; 8]);
        // SAFETY: each array holds 8 f32.
        unsafe {
            _mm256_storeu_ps(a.as_mut_ptr(), first);
            _mm256_storeu_ps(b.as_mut_ptr(), second);
        }
        for (l, &i) in idx.iter().enumerate() {
            assert_eq!(a[l], gray[i as usize], "lane {l}");
            assert_eq!(b[l], gray[i as usize + 1], "lane {l}");
        }
    }

    #[test]
    fn vector_window_sums_equal_the_scalar_formula() {
        if !avx2_available() {
            eprintln!("skipped: no AVX2 + FMA on this CPU");
            return;
        }
        let (width, height) = (64usize, 48usize);
        let gray: Vec<f32> = (0..width * height)
            .map(|i| ((i * 2654435761usize) % 251) as f32 / 251.0)
            .collect();
        // A 5x5 window, 24 + 1 samples padded to 32 lanes.
        let mut ox = Vec::new();
        let mut oy = Vec::new();
        for y in -2..=2 {
            for x in -2..=2 {
                ox.push(x as f32 * 1.5);
                oy.push(y as f32 * 1.5);
            }
        }
        let n = ox.len();
        let weight: Vec<f32> = (0..32)
            .map(|k| if k < n { 0.5 + k as f32 * 0.01 } else { 0.0 })
            .collect();
        let centred: Vec<f32> = (0..32)
            .map(|k| if k < n { (k as f32 - 12.0) * 0.03 } else { 0.0 })
            .collect();
        ox.resize(32, 0.0);
        oy.resize(32, 0.0);
        let h = [1.02f32, 0.03, 1.7, -0.02, 0.98, -0.6, 1e-4, -2e-4, 1.0];
        let (u, v) = (30.3f32, 21.8f32);
        let lanes = WindowLanes {
            offset_x: &ox,
            offset_y: &oy,
            weight: &weight,
            centred: &centred,
        };
        let got = sample_window(true, &h, u, v, &lanes, &gray, width, height).unwrap();
        let (mut s1, mut s2, mut sc) = (0f64, 0f64, 0f64);
        for k in 0..n {
            let (px, py) = ((u + ox[k]) as f64, (v + oy[k]) as f64);
            let hz = h[6] as f64 * px + h[7] as f64 * py + h[8] as f64;
            let sx = (h[0] as f64 * px + h[1] as f64 * py + h[2] as f64) / hz - 0.5;
            let sy = (h[3] as f64 * px + h[4] as f64 * py + h[5] as f64) / hz - 0.5;
            let (ix, iy) = (sx.floor() as usize, sy.floor() as usize);
            let (fx, fy) = (sx - ix as f64, sy - iy as f64);
            let at = |x: usize, y: usize| gray[y * width + x] as f64;
            let top = at(ix, iy) + fx * (at(ix + 1, iy) - at(ix, iy));
            let bottom = at(ix, iy + 1) + fx * (at(ix + 1, iy + 1) - at(ix, iy + 1));
            let g = top + fy * (bottom - top);
            s1 += weight[k] as f64 * g;
            s2 += weight[k] as f64 * g * g;
            sc += centred[k] as f64 * g;
        }
        for (a, b) in [(got.0, s1), (got.1, s2), (got.2, sc)] {
            assert!((a as f64 - b).abs() < 1e-3 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
}
