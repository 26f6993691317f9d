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
    let one_i = _mm256_set1_epi32(1);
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
        let i01 = _mm256_add_epi32(i00, one_i);
        let i10 = _mm256_add_epi32(i00, w_i);
        let i11 = _mm256_add_epi32(i10, one_i);
        // SAFETY: 0 <= ix <= width - 2 and 0 <= iy <= height - 2, so every index is at most
        // width * height - 1 < gray.len().
        let g00 = _mm256_i32gather_ps::<4>(base, i00);
        let g01 = _mm256_i32gather_ps::<4>(base, i01);
        let g10 = _mm256_i32gather_ps::<4>(base, i10);
        let g11 = _mm256_i32gather_ps::<4>(base, i11);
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
