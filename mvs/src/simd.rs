//! Vector window sampling for PatchMatch, chosen at run time: AVX-512 (16 samples at a time),
//! else AVX2 + FMA (8), else the scalar loop in `patchmatch` (the reference and the fallback).
//! The homography, the bounds test, the bilinear weights and the corner gathers are all vector
//! operations. The kernel is bound by its instruction count more than by memory: in development,
//! replacing the AVX2 path's gathers by scalar loads, or the grey image by a packed
//! four-neighbour layout (one gather per sample), left its speed unchanged, while the 16-lane path
//! cut the densification of the 12 MP synthetic capture (66 views of 1651x1100) from 545 to 374
//! CPU-seconds on a Zen 5 (README, "At the size of real captures").
//! Measured with `examples/pm_bench` (one Sceaux view, 736x543, 5 sources, 1 iteration) on
//! an earlier 2-core Xeon: 11.5 s scalar -> 2.15 s wall with the AVX2 path, same estimates.
//! The scalar loop is latency bound on float-to-int conversions and scalar loads.

/// Lanes per vector iteration of the widest path: sample layouts are padded to a multiple.
pub(crate) const LANES: usize = 16;

/// Sample layout shared by all paths: offsets and weights padded to a multiple of [`LANES`];
/// padding lanes have offset (0, 0) and weight 0, so they read a valid pixel and add nothing.
pub(crate) struct WindowLanes<'a> {
    /// Samples that are not padding (the first `active` lanes).
    pub active: usize,
    pub offset_x: &'a [f32],
    pub offset_y: &'a [f32],
    pub weight: &'a [f32],
    pub centred: &'a [f32],
}

/// The widest window-sampling path this CPU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
// Only x86-64 detects the vector paths.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) enum Kernel {
    Scalar,
    Avx2,
    Avx512,
}

impl Kernel {
    /// Detected once per call (cheap: the standard library caches the CPUID bits).
    pub(crate) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") {
                return Kernel::Avx512;
            }
            if has!("avx2") && has!("fma") {
                return Kernel::Avx2;
            }
        }
        Kernel::Scalar
    }
}

/// Whether the AVX2 path may run on this CPU.
#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) fn avx2_available() -> bool {
    Kernel::detect() != Kernel::Scalar
}

/// What the vector path made of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Sampled {
    /// Weighted sums (w s, w s^2, w r' s) of the source grey levels under the window.
    Sums(f32, f32, f32),
    /// A sample maps behind the source camera or within [`MARGIN`] of the border (or off it).
    Outside,
    /// No vector path on this CPU or for this image: use the scalar loop.
    Unavailable,
}

/// Samples closer than this to the border of the source image (pixels) leave the window
/// unmatched, as in the scalar path's corner test.
pub(crate) const MARGIN: f32 = 1e-2;

/// Weighted sums (w s, w s^2, w r' s) of the source grey levels at the window samples mapped
/// by the homography `h` (reference pixel coordinates to source pixel coordinates), or
/// [`Sampled::Outside`] when a sample maps behind the camera or outside
/// `[MARGIN, size - 1 - MARGIN)`. Every sample is tested (padding lanes repeat the centre),
/// which is what the scalar path's test of the window's corners implies for a projective map.
/// Sample positions are also clamped into the image, so every read is in bounds whatever `h`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sample_window(
    kernel: Kernel,
    h: &[f32; 9],
    u: f32,
    v: f32,
    lanes: &WindowLanes,
    gray: &[f32],
    width: usize,
    height: usize,
) -> Sampled {
    #[cfg(target_arch = "x86_64")]
    {
        let n = lanes.offset_x.len();
        let sizes_ok = n.is_multiple_of(LANES)
            && lanes.offset_y.len() == n
            && lanes.weight.len() == n
            && lanes.centred.len() == n
            && width >= 2
            && height >= 2
            && gray.len() == width * height
            && gray.len() < i32::MAX as usize;
        if sizes_ok {
            // SAFETY: the CPU features were detected at run time (`kernel` comes from
            // `Kernel::detect`), and the slice lengths checked above are what the functions
            // rely on for in-bounds reads.
            match kernel {
                Kernel::Avx512 => {
                    return unsafe { sample_window_avx512(h, u, v, lanes, gray, width, height) }
                }
                Kernel::Avx2 => {
                    return unsafe { sample_window_avx2(h, u, v, lanes, gray, width, height) }
                }
                Kernel::Scalar => {}
            }
        }
    }
    let _ = (kernel, h, u, v, lanes, gray, width, height);
    Sampled::Unavailable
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
) -> Sampled {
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
    let lo = set(MARGIN);
    let x_hi = set(width as f32 - 1.0 - MARGIN);
    let y_hi = set(height as f32 - 1.0 - MARGIN);
    let zero = _mm256_setzero_ps();
    let mut inside = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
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
        // Ordered compares: a NaN position counts as outside.
        let ok = _mm256_and_ps(
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(hz, zero),
                _mm256_cmp_ps::<_CMP_GE_OQ>(sx, lo),
            ),
            _mm256_and_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GE_OQ>(sy, lo),
                    _mm256_cmp_ps::<_CMP_LT_OQ>(sx, x_hi),
                ),
                _mm256_cmp_ps::<_CMP_LT_OQ>(sy, y_hi),
            ),
        );
        inside = _mm256_and_ps(inside, ok);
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
    if _mm256_movemask_ps(inside) != 0xFF {
        return Sampled::Outside;
    }
    let sum = |a: __m256| {
        let mut out = [0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), a);
        out.iter().sum::<f32>()
    };
    Sampled::Sums(sum(acc1), sum(acc2), sum(acc3))
}

/// The AVX2 path's computation, 16 samples at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn sample_window_avx512(
    h: &[f32; 9],
    u: f32,
    v: f32,
    lanes: &WindowLanes,
    gray: &[f32],
    width: usize,
    height: usize,
) -> Sampled {
    use std::arch::x86_64::*;
    let set = |x: f32| _mm512_set1_ps(x);
    let (h0, h1, h2) = (set(h[0]), set(h[1]), set(h[2]));
    let (h3, h4, h5) = (set(h[3]), set(h[4]), set(h[5]));
    let (h6, h7, h8) = (set(h[6]), set(h[7]), set(h[8]));
    let (uu, vv) = (set(u), set(v));
    let half = set(0.5);
    let one = set(1.0);
    let zero = _mm512_setzero_ps();
    let zero_i = _mm512_setzero_si512();
    let x_max = _mm512_set1_epi32(width as i32 - 2);
    let y_max = _mm512_set1_epi32(height as i32 - 2);
    let w_i = _mm512_set1_epi32(width as i32);
    let lo = set(MARGIN);
    let x_hi = set(width as f32 - 1.0 - MARGIN);
    let y_hi = set(height as f32 - 1.0 - MARGIN);
    // Even (first of each pair) and odd (second) floats of two 8-pair registers, in lane order.
    let firsts = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let seconds = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    let mut inside: __mmask16 = 0xFFFF;
    let mut acc1 = _mm512_setzero_ps();
    let mut acc2 = _mm512_setzero_ps();
    let mut acc3 = _mm512_setzero_ps();
    let base = gray.as_ptr() as *const f64;
    // One 64-bit gather per 8 samples reads both horizontal neighbours. Gathers bound this
    // kernel, so padding lanes are masked off and a half with no sample is not gathered
    // (25 samples: 25 of 32 elements read, not 32).
    let pairs = |idx: __m512i, mask: u16| {
        let (lo_mask, hi_mask) = (mask as u8, (mask >> 8) as u8);
        let zero_pd = _mm512_setzero_pd();
        // SAFETY: every index + 1 < gray.len() (see the clamps below); masked-off lanes are
        // not read.
        let (a, b) = unsafe {
            (
                _mm512_castpd_ps(_mm512_mask_i32gather_pd::<4>(
                    zero_pd,
                    lo_mask,
                    _mm512_castsi512_si256(idx),
                    base,
                )),
                if hi_mask == 0 {
                    _mm512_setzero_ps()
                } else {
                    _mm512_castpd_ps(_mm512_mask_i32gather_pd::<4>(
                        zero_pd,
                        hi_mask,
                        _mm512_extracti64x4_epi64::<1>(idx),
                        base,
                    ))
                },
            )
        };
        (
            _mm512_permutex2var_ps(a, firsts, b),
            _mm512_permutex2var_ps(a, seconds, b),
        )
    };
    let mut k = 0;
    while k < lanes.offset_x.len() {
        // SAFETY: k + 16 <= len for all four slices (len is a multiple of 16, checked by caller).
        let (ox, oy, wt, ct) = unsafe {
            (
                _mm512_loadu_ps(lanes.offset_x.as_ptr().add(k)),
                _mm512_loadu_ps(lanes.offset_y.as_ptr().add(k)),
                _mm512_loadu_ps(lanes.weight.as_ptr().add(k)),
                _mm512_loadu_ps(lanes.centred.as_ptr().add(k)),
            )
        };
        let px = _mm512_add_ps(uu, ox);
        let py = _mm512_add_ps(vv, oy);
        let hx = _mm512_fmadd_ps(h0, px, _mm512_fmadd_ps(h1, py, h2));
        let hy = _mm512_fmadd_ps(h3, px, _mm512_fmadd_ps(h4, py, h5));
        let hz = _mm512_fmadd_ps(h6, px, _mm512_fmadd_ps(h7, py, h8));
        let iz = _mm512_div_ps(one, hz);
        let sx = _mm512_fmsub_ps(hx, iz, half);
        let sy = _mm512_fmsub_ps(hy, iz, half);
        inside &= _mm512_cmp_ps_mask::<_CMP_GT_OQ>(hz, zero)
            & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(sx, lo)
            & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(sy, lo)
            & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(sx, x_hi)
            & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(sy, y_hi);
        // Round towards negative infinity, no precision exception.
        let flx = _mm512_roundscale_ps::<0x09>(sx);
        let fly = _mm512_roundscale_ps::<0x09>(sy);
        let fx = _mm512_sub_ps(sx, flx);
        let fy = _mm512_sub_ps(sy, fly);
        let ix = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvttps_epi32(flx), zero_i), x_max);
        let iy = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvttps_epi32(fly), zero_i), y_max);
        let i00 = _mm512_add_epi32(_mm512_mullo_epi32(iy, w_i), ix);
        let i10 = _mm512_add_epi32(i00, w_i);
        let remaining = lanes.active.saturating_sub(k).min(16);
        let mask = ((1u32 << remaining) - 1) as u16;
        let (g00, g01) = pairs(i00, mask);
        let (g10, g11) = pairs(i10, mask);
        let top = _mm512_fmadd_ps(fx, _mm512_sub_ps(g01, g00), g00);
        let bottom = _mm512_fmadd_ps(fx, _mm512_sub_ps(g11, g10), g10);
        let g = _mm512_fmadd_ps(fy, _mm512_sub_ps(bottom, top), top);
        let wg = _mm512_mul_ps(wt, g);
        acc1 = _mm512_add_ps(acc1, wg);
        acc2 = _mm512_fmadd_ps(wg, g, acc2);
        acc3 = _mm512_fmadd_ps(ct, g, acc3);
        k += 16;
    }
    if inside != 0xFFFF {
        return Sampled::Outside;
    }
    Sampled::Sums(
        _mm512_reduce_add_ps(acc1),
        _mm512_reduce_add_ps(acc2),
        _mm512_reduce_add_ps(acc3),
    )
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
            active: n,
            offset_x: &ox,
            offset_y: &oy,
            weight: &weight,
            centred: &centred,
        };
        let mut kernels = vec![Kernel::Avx2];
        if Kernel::detect() == Kernel::Avx512 {
            kernels.push(Kernel::Avx512);
        } else {
            eprintln!("AVX-512 path not tested: no AVX-512 on this CPU");
        }
        for kernel in kernels {
            let Sampled::Sums(g1, g2, g3) =
                sample_window(kernel, &h, u, v, &lanes, &gray, width, height)
            else {
                panic!("{kernel:?}: the window maps inside the image");
            };
            check_sums(kernel, (g1, g2, g3), &h, (u, v), &lanes, &gray, width);
        }
        let outside = [1.02f32, 0.03, 40.0, -0.02, 0.98, -0.6, 1e-4, -2e-4, 1.0];
        assert_eq!(
            sample_window(
                Kernel::detect(),
                &outside,
                u,
                v,
                &lanes,
                &gray,
                width,
                height
            ),
            Sampled::Outside
        );
    }

    fn check_sums(
        kernel: Kernel,
        got: (f32, f32, f32),
        h: &[f32; 9],
        (u, v): (f32, f32),
        lanes: &WindowLanes,
        gray: &[f32],
        width: usize,
    ) {
        let (ox, oy, weight, centred) =
            (lanes.offset_x, lanes.offset_y, lanes.weight, lanes.centred);
        let n = ox.len();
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
            assert!(
                (a as f64 - b).abs() < 1e-3 * (1.0 + b.abs()),
                "{kernel:?}: {a} vs {b}"
            );
        }
    }
}
