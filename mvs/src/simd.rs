//! Vector window sampling for PatchMatch, chosen at run time: AVX-512 (16 samples at a time,
//! on packed 2x2 pixel blocks), else AVX2 + FMA (8), else the scalar loop in `patchmatch` (the
//! reference and the fallback). The homography, the bounds test, the bilinear weights and the
//! corner gathers are all vector operations. On AVX-512 (Zen 5) the gathers bound the kernel:
//! a profile of the 12 MP synthetic capture's densification put 56 % of its time in this
//! kernel and most of that on the gathers, so the AVX-512 path reads each sample's four corners
//! with one 64-bit gather of 16-bit fixed-point grey levels ([`pack_quads`]) and masks off the
//! padding lanes: `examples/pm_bench` (one Sceaux view, 736x543, 5 sources, 2 iterations, one
//! thread) 4.15 -> 3.61 s, best of six alternating runs on the shared 2-core machine, with the
//! same Sceaux F-scores. (On AVX2 and a Zen 3 the float pairs were as fast as a packed layout.)
//! The 16-lane path had cut the 12 MP capture's densification from 545 to 374 CPU-seconds on a
//! Zen 5 (README, "At the size of real captures"); on an earlier 2-core Xeon `pm_bench` ran
//! 11.5 s scalar and 2.15 s with the AVX2 path, same estimates. The scalar loop is latency
//! bound on float-to-int conversions and scalar loads.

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
            if has!("avx512f") && has!("avx512bw") {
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

/// A source image as the window sampler reads it: grey levels, and for the AVX-512 path each
/// pixel's 2x2 block packed into one 64-bit word ([`pack_quads`]; empty when not built).
pub(crate) struct SourceGrey<'a> {
    pub gray: &'a [f32],
    pub quads: Vec<u64>,
    pub width: usize,
    pub height: usize,
}

/// Fixed-point scale of the packed grey levels: 0..255 in 8.8 bits, 1/512 of a grey level
/// at worst (the window sums are divided back exactly, by a power of two).
pub(crate) const QUAD_SCALE: f32 = 256.0;

/// Each pixel's bilinear block (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) as four 16-bit
/// fixed-point grey levels in one word (edges repeat the last row and column), so that one
/// 64-bit gather reads all four corners of a sample: the window sampler is bound by its
/// gathers, and this halves them.
pub(crate) fn pack_quads(gray: &[f32], width: usize, height: usize) -> Vec<u64> {
    let q = |g: f32| (g * QUAD_SCALE).round().clamp(0.0, 65535.0) as u64;
    let mut out = vec![0u64; gray.len()];
    if width == 0 || height == 0 || gray.len() != width * height {
        return out;
    }
    for y in 0..height {
        let row0 = &gray[y * width..(y + 1) * width];
        let y1 = (y + 1).min(height - 1);
        let row1 = &gray[y1 * width..(y1 + 1) * width];
        for (x, o) in out[y * width..(y + 1) * width].iter_mut().enumerate() {
            let x1 = (x + 1).min(width - 1);
            *o = q(row0[x]) | q(row0[x1]) << 16 | q(row1[x]) << 32 | q(row1[x1]) << 48;
        }
    }
    out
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
    image: &SourceGrey,
) -> Sampled {
    let (gray, quads, width, height) = (image.gray, &image.quads, image.width, image.height);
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
            && gray.len() < i32::MAX as usize
            && (quads.is_empty() || quads.len() == gray.len());
        if sizes_ok {
            // SAFETY: the CPU features were detected at run time (`kernel` comes from
            // `Kernel::detect`), and the slice lengths checked above are what the functions
            // rely on for in-bounds reads.
            match kernel {
                Kernel::Avx512 if !quads.is_empty() => {
                    return unsafe { sample_window_avx512(h, u, v, lanes, quads, width, height) }
                }
                // Every AVX-512 CPU has AVX2 and FMA: without packed blocks, the float path.
                Kernel::Avx512 | Kernel::Avx2 => {
                    return unsafe { sample_window_avx2(h, u, v, lanes, gray, width, height) }
                }
                Kernel::Scalar => {}
            }
        }
    }
    let _ = (kernel, h, u, v, lanes, gray, quads, width, height);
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

/// The AVX2 path's computation, 16 samples at a time, on packed 2x2 blocks: two 64-bit
/// gathers per 16 samples (the AVX2 path needs four).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn sample_window_avx512(
    h: &[f32; 9],
    u: f32,
    v: f32,
    lanes: &WindowLanes,
    quads: &[u64],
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
    // 16-bit word positions of corner c of sample s (0..16) in the two gathered registers
    // (words 0..31 the first, 32..63 the second): corners (0, 1) into the low and high halves
    // of one register, (2, 3) of another.
    let word = |s: i16, c: i16| {
        if s < 8 {
            4 * s + c
        } else {
            32 + 4 * (s - 8) + c
        }
    };
    let corners = |c0: i16, c1: i16| {
        let mut w = [0i16; 32];
        for (k, o) in w.iter_mut().enumerate() {
            let k = k as i16;
            *o = if k < 16 {
                word(k, c0)
            } else {
                word(k - 16, c1)
            };
        }
        // SAFETY: 32 i16 are 64 bytes.
        unsafe { _mm512_loadu_si512(w.as_ptr() as *const _) }
    };
    let top_words = corners(0, 1);
    let bottom_words = corners(2, 3);
    let mut inside: __mmask16 = 0xFFFF;
    let mut acc1 = _mm512_setzero_ps();
    let mut acc2 = _mm512_setzero_ps();
    let mut acc3 = _mm512_setzero_ps();
    let base = quads.as_ptr() as *const i64;
    let to_float = |words: __m256i| _mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(words));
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
        // Padding lanes are masked off, and a half with no sample is not gathered.
        let remaining = lanes.active.saturating_sub(k).min(16);
        let mask = ((1u32 << remaining) - 1) as u16;
        let (lo_mask, hi_mask) = (mask as u8, (mask >> 8) as u8);
        // SAFETY: 0 <= ix <= width - 2 and 0 <= iy <= height - 2, so every index is below
        // quads.len() = width * height; masked-off lanes are not read.
        let (qa, qb) = unsafe {
            (
                _mm512_mask_i32gather_epi64::<8>(
                    zero_i,
                    lo_mask,
                    _mm512_castsi512_si256(i00),
                    base,
                ),
                if hi_mask == 0 {
                    zero_i
                } else {
                    _mm512_mask_i32gather_epi64::<8>(
                        zero_i,
                        hi_mask,
                        _mm512_extracti64x4_epi64::<1>(i00),
                        base,
                    )
                },
            )
        };
        let top_pair = _mm512_permutex2var_epi16(qa, top_words, qb);
        let bottom_pair = _mm512_permutex2var_epi16(qa, bottom_words, qb);
        let g00 = to_float(_mm512_castsi512_si256(top_pair));
        let g01 = to_float(_mm512_extracti64x4_epi64::<1>(top_pair));
        let g10 = to_float(_mm512_castsi512_si256(bottom_pair));
        let g11 = to_float(_mm512_extracti64x4_epi64::<1>(bottom_pair));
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
    // Back to grey levels: dividing by powers of two is exact.
    let inv = 1.0 / QUAD_SCALE;
    Sampled::Sums(
        _mm512_reduce_add_ps(acc1) * inv,
        _mm512_reduce_add_ps(acc2) * (inv * inv),
        _mm512_reduce_add_ps(acc3) * inv,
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

    /// 32 lanes of `f(k)` for the first `n`, zero padding after.
    fn padded(n: usize, f: impl Fn(usize) -> f32) -> Vec<f32> {
        (0..32).map(|k| if k < n { f(k) } else { 0.0 }).collect()
    }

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

    /// The packed AVX-512 path against the AVX2 path on many windows of a smooth image, with
    /// 25 samples (one padding-masked vector) and 16: the same sums up to the 8.8 rounding.
    #[test]
    fn packed_path_agrees_with_the_float_path() {
        if Kernel::detect() != Kernel::Avx512 {
            eprintln!("skipped: no AVX-512 on this CPU");
            return;
        }
        let (width, height) = (200usize, 150usize);
        let gray: Vec<f32> = (0..width * height)
            .map(|i| {
                let (x, y) = ((i % width) as f32, (i / width) as f32);
                127.5
                    + 90.0 * (x * 0.21).sin() * (y * 0.17).cos()
                    + 30.0 * (x * 0.05 + y * 0.09).sin()
            })
            .collect();
        let float = SourceGrey {
            gray: &gray,
            quads: Vec::new(),
            width,
            height,
        };
        let packed = SourceGrey {
            quads: pack_quads(&gray, width, height),
            ..float
        };
        for n in [25usize, 16] {
            let side = (n as f32).sqrt() as i32;
            let mut ox = Vec::new();
            let mut oy = Vec::new();
            for y in 0..side {
                for x in 0..side {
                    ox.push((2 * x - side + 1) as f32);
                    oy.push((2 * y - side + 1) as f32);
                }
            }
            let weight = padded(n, |_| 1.0 / n as f32);
            let centred = padded(n, |k| (k as f32 - 7.0) * 0.01);
            ox.resize(32, 0.0);
            oy.resize(32, 0.0);
            let lanes = WindowLanes {
                active: n,
                offset_x: &ox,
                offset_y: &oy,
                weight: &weight,
                centred: &centred,
            };
            let mut compared = 0;
            for t in 0..400 {
                let a = t as f32 * 0.37;
                let h = [
                    1.0 + 0.1 * a.sin(),
                    0.05 * a.cos(),
                    3.0 * (a * 1.3).sin(),
                    -0.04 * a.sin(),
                    0.95 + 0.1 * (a * 0.7).cos(),
                    2.0 * a.cos(),
                    1e-4 * a.sin(),
                    -1e-4 * a.cos(),
                    1.0,
                ];
                let (u, v) = (
                    20.0 + (t * 37 % 160) as f32 + 0.3,
                    15.0 + (t * 53 % 120) as f32 + 0.6,
                );
                let a = sample_window(Kernel::Avx2, &h, u, v, &lanes, &float);
                let b = sample_window(Kernel::Avx512, &h, u, v, &lanes, &packed);
                match (a, b) {
                    (Sampled::Sums(a1, a2, a3), Sampled::Sums(b1, b2, b3)) => {
                        compared += 1;
                        assert!((a1 - b1).abs() < 0.01, "n {n} t {t}: {a1} vs {b1}");
                        assert!(
                            (a2 - b2).abs() < 1e-4 * a2.abs(),
                            "n {n} t {t}: {a2} vs {b2}"
                        );
                        assert!((a3 - b3).abs() < 0.01, "n {n} t {t}: {a3} vs {b3}");
                    }
                    (a, b) => assert_eq!(a, b, "n {n} t {t}"),
                }
            }
            assert!(compared > 300, "{compared} windows inside");
        }
    }

    #[test]
    fn packed_blocks_hold_the_four_corners() {
        let (width, height) = (5usize, 3usize);
        let gray: Vec<f32> = (0..15).map(|i| i as f32 * 17.25).collect();
        let quads = pack_quads(&gray, width, height);
        let q = |g: f32| (g * QUAD_SCALE).round() as u64;
        for y in 0..height {
            for x in 0..width {
                let (x1, y1) = ((x + 1).min(width - 1), (y + 1).min(height - 1));
                let word = quads[y * width + x];
                let at = |x: usize, y: usize| q(gray[y * width + x]);
                assert_eq!(word & 0xFFFF, at(x, y));
                assert_eq!(word >> 16 & 0xFFFF, at(x1, y));
                assert_eq!(word >> 32 & 0xFFFF, at(x, y1));
                assert_eq!(word >> 48, at(x1, y1));
            }
        }
    }

    #[test]
    fn vector_window_sums_equal_the_scalar_formula() {
        if !avx2_available() {
            eprintln!("skipped: no AVX2 + FMA on this CPU");
            return;
        }
        let (width, height) = (64usize, 48usize);
        // Grey levels on the packed path's 1/256 grid, so that it samples the same image.
        let gray: Vec<f32> = (0..width * height)
            .map(|i| ((i * 2654435761usize) % 65281) as f32 / QUAD_SCALE)
            .collect();
        let image = |kernel: Kernel| SourceGrey {
            gray: &gray,
            quads: if kernel == Kernel::Avx512 {
                pack_quads(&gray, width, height)
            } else {
                Vec::new()
            },
            width,
            height,
        };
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
        let weight = padded(n, |k| 0.5 + k as f32 * 0.01);
        let centred = padded(n, |k| (k as f32 - 12.0) * 0.03);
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
            let Sampled::Sums(g1, g2, g3) = sample_window(kernel, &h, u, v, &lanes, &image(kernel))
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
                &image(Kernel::detect())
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
