//! Fused "dot products + best two" over all descriptor pairs of two images, without the full
//! matrix. Rows are descriptors of image 1, columns of image 2; `best_two_all` returns, per
//! row, the two largest dot products over columns (and the first column reaching the best),
//! and the same per column over rows, exactly as sequential scans in index order would.
//!
//! The AVX-512 VNNI kernel uses `vpdpbusd` (sum of four u8 x i8 products into i32). Both
//! descriptors are u8, so image 1 is shifted to i8: a . b = (a - 128) . b + 128 sum(b), exact.
//! Image 2 is packed 16 columns at a time so that one instruction advances 16 dot products
//! by 4 dimensions, and no horizontal reductions are needed. Tiles of 256 columns (32 KiB)
//! stay in L1 while blocks of 4 rows stream over them.

use rayon::prelude::*;

use crate::Descriptor;

/// Two largest values of a scan and the first index reaching the largest.
/// Empty: best = second = i32::MIN, index = -1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BestTwo {
    pub best: i32,
    pub second: i32,
    pub index: i32,
}

impl BestTwo {
    pub const EMPTY: BestTwo = BestTwo {
        best: i32::MIN,
        second: i32::MIN,
        index: -1,
    };

    #[inline]
    fn push(&mut self, value: i32, index: i32) {
        if value > self.best {
            self.second = self.best;
            self.best = value;
            self.index = index;
        } else if value > self.second {
            self.second = value;
        }
    }

    /// Best two of the union of two disjoint scans; ties go to the lower index.
    #[inline]
    fn merge(self, other: BestTwo) -> BestTwo {
        let self_first = self.best > other.best
            || (self.best == other.best
                && (other.index < 0 || (self.index >= 0 && self.index < other.index)));
        let (a, b) = if self_first {
            (self, other)
        } else {
            (other, self)
        };
        BestTwo {
            best: a.best,
            second: a.second.max(b.best),
            index: a.index,
        }
    }
}

/// Rows x columns by plain scans: the definition the fast kernels must reproduce.
#[cfg(test)]
pub fn best_two_reference(d1: &[Descriptor], d2: &[Descriptor]) -> (Vec<BestTwo>, Vec<BestTwo>) {
    let mut rows = vec![BestTwo::EMPTY; d1.len()];
    let mut cols = vec![BestTwo::EMPTY; d2.len()];
    for (i, a) in d1.iter().enumerate() {
        for (j, b) in d2.iter().enumerate() {
            let d: i32 = a.iter().zip(b).map(|(&x, &y)| x as i32 * y as i32).sum();
            rows[i].push(d, j as i32);
            cols[j].push(d, i as i32);
        }
    }
    (rows, cols)
}

/// Rows processed per parallel task.
const ROW_CHUNK: usize = 1024;

/// Portable path: blocked integer dot products over i16 copies (auto-vectorised).
fn best_two_portable(d1: &[Descriptor], d2: &[Descriptor]) -> (Vec<BestTwo>, Vec<BestTwo>) {
    let b16: Vec<[i16; 128]> = d2.iter().map(|d| d.map(|v| v as i16)).collect();
    let parts: Vec<(Vec<BestTwo>, Vec<BestTwo>)> = d1
        .par_chunks(ROW_CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut rows = vec![BestTwo::EMPTY; chunk.len()];
            let mut cols = vec![BestTwo::EMPTY; d2.len()];
            for (r, a) in chunk.iter().enumerate() {
                let a16 = a.map(|v| v as i16);
                let i = (c * ROW_CHUNK + r) as i32;
                for (j, b) in b16.iter().enumerate() {
                    let mut acc = 0i32;
                    for k in 0..128 {
                        acc += a16[k] as i32 * b[k] as i32;
                    }
                    rows[r].push(acc, j as i32);
                    cols[j].push(acc, i);
                }
            }
            (rows, cols)
        })
        .collect();
    merge_parts(parts, d2.len())
}

fn merge_parts(
    parts: Vec<(Vec<BestTwo>, Vec<BestTwo>)>,
    n2: usize,
) -> (Vec<BestTwo>, Vec<BestTwo>) {
    let mut rows = Vec::new();
    let mut cols = vec![BestTwo::EMPTY; n2];
    for (r, c) in parts {
        rows.extend(r);
        for (acc, v) in cols.iter_mut().zip(c) {
            *acc = acc.merge(v);
        }
    }
    (rows, cols)
}

/// Best two per row and per column of the dot-product matrix of `d1` x `d2`.
pub fn best_two_all(d1: &[Descriptor], d2: &[Descriptor]) -> (Vec<BestTwo>, Vec<BestTwo>) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vnni")
        {
            // SAFETY: the required CPU features were detected at run time.
            return unsafe { vnni::best_two_vnni(d1, d2) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the required CPU feature was detected at run time.
            return unsafe { avx2::best_two_avx2(d1, d2) };
        }
    }
    best_two_portable(d1, d2)
}

#[cfg(target_arch = "x86_64")]
mod vnni {
    use std::arch::x86_64::*;

    use rayon::prelude::*;

    use super::{merge_parts, BestTwo, ROW_CHUNK};
    use crate::Descriptor;

    const LANES: usize = 16;
    const QUADS: usize = 32;
    /// Column groups per L1 tile (16 x 16 columns x 128 bytes = 32 KiB).
    const TILE_GROUPS: usize = 16;
    /// Rows per block: independent accumulator chains that hide `vpdpbusd` latency.
    const ROW_BLOCK: usize = 8;

    /// Image 2 packed: group g, quad q, lane l, byte t at ((g * 32 + q) * 16 + l) * 4 + t.
    struct Packed {
        groups: usize,
        bytes: Vec<u8>,
        /// 128 * sum(b) per column; i32::MIN for padding lanes so they never win.
        init: Vec<i32>,
    }

    fn pack(d2: &[Descriptor]) -> Packed {
        let groups = d2.len().div_ceil(LANES);
        let mut bytes = vec![0u8; groups * QUADS * LANES * 4];
        let mut init = vec![i32::MIN; groups * LANES];
        for (j, d) in d2.iter().enumerate() {
            let (g, l) = (j / LANES, j % LANES);
            for q in 0..QUADS {
                let o = ((g * QUADS + q) * LANES + l) * 4;
                bytes[o..o + 4].copy_from_slice(&d[4 * q..4 * q + 4]);
            }
            init[j] = 128 * d.iter().map(|&v| v as i32).sum::<i32>();
        }
        Packed {
            groups,
            bytes,
            init,
        }
    }

    /// Row descriptors shifted to i8 and read as 32 little-endian i32 quads.
    fn shift_rows(d1: &[Descriptor]) -> Vec<[i32; QUADS]> {
        d1.iter()
            .map(|d| {
                let mut q = [0i32; QUADS];
                for (k, v) in q.iter_mut().enumerate() {
                    let b = |t: usize| (d[4 * k + t] as i32 - 128) as i8 as u8;
                    *v = i32::from_le_bytes([b(0), b(1), b(2), b(3)]);
                }
                q
            })
            .collect()
    }

    /// # Safety
    /// Requires AVX-512F and AVX-512 VNNI.
    #[target_feature(enable = "avx512f,avx512vnni")]
    pub unsafe fn best_two_vnni(
        d1: &[Descriptor],
        d2: &[Descriptor],
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let packed = pack(d2);
        let shifted = shift_rows(d1);
        let parts: Vec<(Vec<BestTwo>, Vec<BestTwo>)> = shifted
            .par_chunks(ROW_CHUNK)
            .enumerate()
            // SAFETY: same features as this function, which was entered only when detected.
            .map(|(c, chunk)| unsafe { chunk_best_two(&packed, chunk, c * ROW_CHUNK, d2.len()) })
            .collect();
        merge_parts(parts, d2.len())
    }

    /// Lane-wise running best two (values and indices), 16 lanes.
    #[derive(Clone, Copy)]
    struct LaneState {
        best: __m512i,
        second: __m512i,
        index: __m512i,
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    fn lane_push(s: &mut LaneState, v: __m512i, idx: __m512i) {
        let gt = _mm512_cmpgt_epi32_mask(v, s.best);
        s.second = _mm512_max_epi32(s.second, _mm512_min_epi32(s.best, v));
        s.best = _mm512_max_epi32(s.best, v);
        s.index = _mm512_mask_blend_epi32(gt, s.index, idx);
    }

    /// Dot products of `R` rows with the column groups `g0..g1`, folded into the row and
    /// column states. `R` is a constant so the accumulators stay in registers.
    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn block_kernel<const R: usize>(
        packed: &Packed,
        rows: &[[i32; QUADS]],
        row_states: &mut [LaneState],
        col_states: &mut [LaneState],
        g0: usize,
        g1: usize,
        first_row: usize,
    ) {
        let lane_ids = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let bptr = packed.bytes.as_ptr() as *const i32;
        let rows: &[[i32; QUADS]; R] = match rows.try_into() {
            Ok(r) => r,
            Err(_) => return,
        };
        let mut rs: [LaneState; R] = match <&[LaneState; R]>::try_from(&*row_states) {
            Ok(r) => *r,
            Err(_) => return,
        };
        for g in g0..g1 {
            // SAFETY: `init` has groups * 16 entries and g < groups.
            let init = unsafe { _mm512_loadu_epi32(packed.init.as_ptr().add(g * LANES)) };
            let mut acc = [init; R];
            // SAFETY: group g has 32 quads of 16 lanes x 4 bytes.
            let gb = unsafe { bptr.add(g * QUADS * LANES) };
            for q in 0..QUADS {
                let b = unsafe { _mm512_loadu_epi32(gb.add(q * LANES)) };
                for k in 0..R {
                    acc[k] = _mm512_dpbusd_epi32(acc[k], b, _mm512_set1_epi32(rows[k][q]));
                }
            }
            let col_idx = _mm512_add_epi32(_mm512_set1_epi32((g * LANES) as i32), lane_ids);
            let mut cs = col_states[g];
            for k in 0..R {
                lane_push(&mut rs[k], acc[k], col_idx);
                lane_push(&mut cs, acc[k], _mm512_set1_epi32((first_row + k) as i32));
            }
            col_states[g] = cs;
        }
        row_states.copy_from_slice(&rs);
    }

    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn chunk_best_two(
        packed: &Packed,
        rows: &[[i32; QUADS]],
        row0: usize,
        n2: usize,
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let groups = packed.groups;
        let empty = LaneState {
            best: _mm512_set1_epi32(i32::MIN),
            second: _mm512_set1_epi32(i32::MIN),
            index: _mm512_set1_epi32(-1),
        };
        let mut row_states = vec![empty; rows.len()];
        let mut col_states = vec![empty; groups];
        let mut tile = 0;
        while tile < groups {
            let tile_end = (tile + TILE_GROUPS).min(groups);
            let mut r = 0;
            while r < rows.len() {
                let nr = ROW_BLOCK.min(rows.len() - r);
                let block = &rows[r..r + nr];
                let states = &mut row_states[r..r + nr];
                // SAFETY: this function's features are enabled (it requires them itself).
                unsafe {
                    if nr == ROW_BLOCK {
                        block_kernel::<ROW_BLOCK>(
                            packed,
                            block,
                            states,
                            &mut col_states,
                            tile,
                            tile_end,
                            row0 + r,
                        );
                    } else {
                        for k in 0..nr {
                            block_kernel::<1>(
                                packed,
                                &block[k..k + 1],
                                &mut states[k..k + 1],
                                &mut col_states,
                                tile,
                                tile_end,
                                row0 + r + k,
                            );
                        }
                    }
                }
                r += nr;
            }
            tile = tile_end;
        }
        let reduce = |s: &LaneState| -> [BestTwo; LANES] {
            let (mut b, mut sc, mut ix) = ([0i32; LANES], [0i32; LANES], [0i32; LANES]);
            // SAFETY: each array holds 16 i32.
            unsafe {
                _mm512_storeu_epi32(b.as_mut_ptr(), s.best);
                _mm512_storeu_epi32(sc.as_mut_ptr(), s.second);
                _mm512_storeu_epi32(ix.as_mut_ptr(), s.index);
            }
            std::array::from_fn(|l| BestTwo {
                best: b[l],
                second: sc[l],
                index: ix[l],
            })
        };
        let row_out = row_states
            .iter()
            .map(|s| reduce(s).into_iter().fold(BestTwo::EMPTY, BestTwo::merge))
            .collect();
        let mut col_out = Vec::with_capacity(n2);
        for s in &col_states {
            col_out.extend(reduce(s));
        }
        col_out.truncate(n2);
        (row_out, col_out)
    }
}

/// The same blocking for AVX2 (machines without AVX-512 VNNI), with two kernels.
///
/// Descriptors whose values are all below 128 (about 93 % of COLMAP's L1-root u8
/// descriptors) take `vpmaddubsw`: four u8 x i8 products summed in pairs into i16, exact
/// when both factors are below 128 (2 x 127 x 127 < 2^15). Two such results are added as
/// u16 (at most 4 x 127^2 < 2^16) and folded into two i32 sums, all and high halves, that
/// give the dot product without widening each step. The other descriptors take `vpmaddwd`
/// (two u8 x u8 products as i16 into i32). Both pack 8 columns per group.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use rayon::prelude::*;

    use super::{merge_parts, BestTwo, ROW_CHUNK};
    use crate::Descriptor;

    const LANES: usize = 8;
    /// Column groups per L1 tile.
    const TILE_GROUPS: usize = 16;

    /// Lane-wise running best two (values and indices), 8 lanes.
    #[derive(Clone, Copy)]
    struct LaneState {
        best: __m256i,
        second: __m256i,
        index: __m256i,
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn lane_push(s: &mut LaneState, v: __m256i, idx: __m256i) {
        let gt = _mm256_cmpgt_epi32(v, s.best);
        s.second = _mm256_max_epi32(s.second, _mm256_min_epi32(s.best, v));
        s.best = _mm256_max_epi32(s.best, v);
        s.index = _mm256_blendv_epi8(s.index, idx, gt);
    }

    /// Folds the dot products of `R` rows with column group `g` into the states; `limit`
    /// is i32::MIN on padding lanes (which then change nothing), i32::MAX elsewhere.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn fold_block<const R: usize>(
        acc: &[__m256i; R],
        limit: __m256i,
        rs: &mut [LaneState; R],
        cs: &mut LaneState,
        g: usize,
        first_row: usize,
    ) {
        let lane_ids = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let col_idx = _mm256_add_epi32(_mm256_set1_epi32((g * LANES) as i32), lane_ids);
        for k in 0..R {
            let v = _mm256_min_epi32(acc[k], limit);
            lane_push(&mut rs[k], v, col_idx);
            lane_push(cs, v, _mm256_set1_epi32((first_row + k) as i32));
        }
    }

    /// A block's rows and row states as arrays of `R` (None if the lengths differ).
    fn fixed_block<'a, const R: usize, T>(
        rows: &'a [T],
        row_states: &[LaneState],
    ) -> Option<(&'a [T; R], [LaneState; R])> {
        Some((
            rows.try_into().ok()?,
            *<&[LaneState; R]>::try_from(row_states).ok()?,
        ))
    }

    /// Column groups for `n` columns and the lane limits: i32::MAX per column, i32::MIN per
    /// padding lane.
    fn lane_limits(n: usize) -> (usize, Vec<i32>) {
        let groups = n.div_ceil(LANES);
        let mut limit = vec![i32::MIN; groups * LANES];
        limit[..n].fill(i32::MAX);
        (groups, limit)
    }

    /// Group `g`'s lane limits (i32::MAX per column, i32::MIN per padding lane).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn lane_limit(limit: &[i32], g: usize) -> __m256i {
        let lanes = &limit[g * LANES..(g + 1) * LANES];
        // SAFETY: `lanes` holds 8 i32.
        unsafe { _mm256_loadu_si256(lanes.as_ptr() as *const __m256i) }
    }

    /// A column packing with its block kernel; the tiling around it is shared.
    trait Kernel: Sync {
        type Row: Sync;
        fn groups(&self) -> usize;
        /// Dot products of `R` rows with the column groups `g0..g1`, folded into the row and
        /// column states. `R` is a constant so the accumulators stay in registers.
        ///
        /// # Safety
        /// Requires AVX2; `rows.len()` and `row_states.len()` are `R`.
        unsafe fn block<const R: usize>(
            &self,
            rows: &[Self::Row],
            row_states: &mut [LaneState],
            col_states: &mut [LaneState],
            g0: usize,
            g1: usize,
            first_row: usize,
        );
    }

    /// `vpmaddwd` kernel. Group g, pair p, lane l: i16 values of dimensions 2p and 2p + 1
    /// at ((g * 64 + p) * 8 + l) * 2.
    struct Wide {
        groups: usize,
        values: Vec<i16>,
        /// i32::MAX per column, i32::MIN per padding lane.
        limit: Vec<i32>,
    }

    const PAIRS: usize = 64;

    impl Wide {
        fn pack(d2: &[Descriptor]) -> Wide {
            let (groups, limit) = lane_limits(d2.len());
            let mut values = vec![0i16; groups * PAIRS * LANES * 2];
            for (j, d) in d2.iter().enumerate() {
                let (g, l) = (j / LANES, j % LANES);
                for p in 0..PAIRS {
                    let o = ((g * PAIRS + p) * LANES + l) * 2;
                    values[o] = d[2 * p] as i16;
                    values[o + 1] = d[2 * p + 1] as i16;
                }
            }
            Wide {
                groups,
                values,
                limit,
            }
        }

        /// Row descriptors as 64 i32 holding the i16 pair (low: dimension 2p, high: 2p + 1).
        fn rows(d1: &[Descriptor]) -> Vec<[i32; PAIRS]> {
            d1.iter()
                .map(|d| std::array::from_fn(|p| d[2 * p] as i32 | ((d[2 * p + 1] as i32) << 16)))
                .collect()
        }
    }

    impl Kernel for Wide {
        type Row = [i32; PAIRS];
        fn groups(&self) -> usize {
            self.groups
        }
        #[target_feature(enable = "avx2")]
        unsafe fn block<const R: usize>(
            &self,
            rows: &[[i32; PAIRS]],
            row_states: &mut [LaneState],
            col_states: &mut [LaneState],
            g0: usize,
            g1: usize,
            first_row: usize,
        ) {
            let Some((rows, mut rs)) = fixed_block::<R, _>(rows, row_states) else {
                return;
            };
            let vptr = self.values.as_ptr();
            for g in g0..g1 {
                let limit = lane_limit(&self.limit, g);
                let mut acc = [_mm256_setzero_si256(); R];
                // SAFETY: group g has 64 pairs of 8 lanes x 2 i16.
                let gb = unsafe { vptr.add(g * PAIRS * LANES * 2) };
                for p in 0..PAIRS {
                    let b = unsafe { _mm256_loadu_si256(gb.add(p * LANES * 2) as *const __m256i) };
                    for k in 0..R {
                        let a = _mm256_set1_epi32(rows[k][p]);
                        acc[k] = _mm256_add_epi32(acc[k], _mm256_madd_epi16(b, a));
                    }
                }
                fold_block(&acc, limit, &mut rs, &mut col_states[g], g, first_row);
            }
            row_states.copy_from_slice(&rs);
        }
    }

    /// `vpmaddubsw` kernel for descriptors below 128. Group g, quad q, lane l, byte t at
    /// ((g * 32 + q) * 8 + l) * 4 + t.
    struct Narrow {
        groups: usize,
        bytes: Vec<u8>,
        limit: Vec<i32>,
    }

    const QUADS: usize = 32;

    /// Rows per block (independent accumulators held in registers): `Narrow` needs two per row.
    const WIDE_BLOCK: usize = 12;
    const NARROW_BLOCK: usize = 6;

    impl Narrow {
        fn pack(d2: &[Descriptor]) -> Narrow {
            let (groups, limit) = lane_limits(d2.len());
            let mut bytes = vec![0u8; groups * QUADS * LANES * 4];
            for (j, d) in d2.iter().enumerate() {
                let (g, l) = (j / LANES, j % LANES);
                for q in 0..QUADS {
                    let o = ((g * QUADS + q) * LANES + l) * 4;
                    bytes[o..o + 4].copy_from_slice(&d[4 * q..4 * q + 4]);
                }
            }
            Narrow {
                groups,
                bytes,
                limit,
            }
        }

        /// Row descriptors as 32 little-endian i32 quads.
        fn rows(d1: &[Descriptor]) -> Vec<[i32; QUADS]> {
            d1.iter()
                .map(|d| {
                    std::array::from_fn(|q| {
                        i32::from_le_bytes([d[4 * q], d[4 * q + 1], d[4 * q + 2], d[4 * q + 3]])
                    })
                })
                .collect()
        }
    }

    impl Kernel for Narrow {
        type Row = [i32; QUADS];
        fn groups(&self) -> usize {
            self.groups
        }
        #[target_feature(enable = "avx2")]
        unsafe fn block<const R: usize>(
            &self,
            rows: &[[i32; QUADS]],
            row_states: &mut [LaneState],
            col_states: &mut [LaneState],
            g0: usize,
            g1: usize,
            first_row: usize,
        ) {
            let Some((rows, mut rs)) = fixed_block::<R, _>(rows, row_states) else {
                return;
            };
            let bptr = self.bytes.as_ptr();
            for g in g0..g1 {
                let limit = lane_limit(&self.limit, g);
                let mut all = [_mm256_setzero_si256(); R];
                let mut high = [_mm256_setzero_si256(); R];
                // SAFETY: group g has 32 quads of 8 lanes x 4 bytes.
                let gb = unsafe { bptr.add(g * QUADS * LANES * 4) };
                for q in (0..QUADS).step_by(2) {
                    let b0 = unsafe { _mm256_loadu_si256(gb.add(q * LANES * 4) as *const __m256i) };
                    let b1 = unsafe {
                        _mm256_loadu_si256(gb.add((q + 1) * LANES * 4) as *const __m256i)
                    };
                    for k in 0..R {
                        let p0 = _mm256_maddubs_epi16(_mm256_set1_epi32(rows[k][q]), b0);
                        let p1 = _mm256_maddubs_epi16(_mm256_set1_epi32(rows[k][q + 1]), b1);
                        // Two u16 halves per i32 lane, each at most 4 x 127^2.
                        let x = _mm256_add_epi16(p0, p1);
                        all[k] = _mm256_add_epi32(all[k], x);
                        high[k] = _mm256_add_epi32(high[k], _mm256_srli_epi32::<16>(x));
                    }
                }
                // all = 65536 high + low (mod 2^32): dot = all - 65535 high.
                let mut acc = [_mm256_setzero_si256(); R];
                for k in 0..R {
                    let low = _mm256_sub_epi32(all[k], _mm256_slli_epi32::<16>(high[k]));
                    acc[k] = _mm256_add_epi32(low, high[k]);
                }
                fold_block(&acc, limit, &mut rs, &mut col_states[g], g, first_row);
            }
            row_states.copy_from_slice(&rs);
        }
    }

    fn is_narrow(d: &Descriptor) -> bool {
        d.iter().all(|&v| v < 128)
    }

    /// # Safety
    /// Requires AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn best_two_avx2(
        d1: &[Descriptor],
        d2: &[Descriptor],
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        // Split each side into narrow and wide descriptors, keeping index order within each
        // part, so that every part's scans run in index order and the merges (lower index
        // first on ties) give the scans over all.
        let split = |d: &[Descriptor]| -> (Vec<u32>, Vec<u32>) {
            (0..d.len() as u32).partition(|&i| is_narrow(&d[i as usize]))
        };
        let (n1, w1) = split(d1);
        let (n2, w2) = split(d2);
        let pick = |d: &[Descriptor], idx: &[u32]| -> Vec<Descriptor> {
            idx.iter().map(|&i| d[i as usize]).collect()
        };
        let (dn1, dn2, dw2) = (pick(d1, &n1), pick(d2, &n2), pick(d2, &w2));
        // SAFETY (all three): this function's feature, entered only when detected.
        // Narrow rows x narrow columns.
        let (r_nn, c_nn) =
            unsafe { run::<_, NARROW_BLOCK>(&Narrow::pack(&dn2), &Narrow::rows(&dn1), dn2.len()) };
        // Narrow rows x wide columns.
        let (r_nw, c_nw) =
            unsafe { run::<_, WIDE_BLOCK>(&Wide::pack(&dw2), &Wide::rows(&dn1), dw2.len()) };
        // Wide rows x all columns.
        let (r_w, c_w) =
            unsafe { run::<_, WIDE_BLOCK>(&Wide::pack(d2), &Wide::rows(&pick(d1, &w1)), d2.len()) };

        let remap = |b: BestTwo, idx: &[u32]| BestTwo {
            index: if b.index < 0 {
                -1
            } else {
                idx[b.index as usize] as i32
            },
            ..b
        };
        let mut rows = vec![BestTwo::EMPTY; d1.len()];
        for (k, &i) in n1.iter().enumerate() {
            rows[i as usize] = remap(r_nn[k], &n2).merge(remap(r_nw[k], &w2));
        }
        for (k, &i) in w1.iter().enumerate() {
            rows[i as usize] = r_w[k];
        }
        let mut cols: Vec<BestTwo> = c_w.iter().map(|&b| remap(b, &w1)).collect();
        for (k, &j) in n2.iter().enumerate() {
            cols[j as usize] = remap(c_nn[k], &n1).merge(cols[j as usize]);
        }
        for (k, &j) in w2.iter().enumerate() {
            cols[j as usize] = remap(c_nw[k], &n1).merge(cols[j as usize]);
        }
        (rows, cols)
    }

    /// All rows against all packed columns, rows in parallel chunks.
    #[target_feature(enable = "avx2")]
    unsafe fn run<K: Kernel, const RB: usize>(
        packed: &K,
        rows: &[K::Row],
        n2: usize,
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let parts: Vec<(Vec<BestTwo>, Vec<BestTwo>)> = rows
            .par_chunks(ROW_CHUNK)
            .enumerate()
            // SAFETY: same feature as this function.
            .map(|(c, chunk)| unsafe { chunk_best_two::<K, RB>(packed, chunk, c * ROW_CHUNK, n2) })
            .collect();
        merge_parts(parts, n2)
    }

    #[target_feature(enable = "avx2")]
    unsafe fn chunk_best_two<K: Kernel, const RB: usize>(
        packed: &K,
        rows: &[K::Row],
        row0: usize,
        n2: usize,
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let groups = packed.groups();
        let empty = LaneState {
            best: _mm256_set1_epi32(i32::MIN),
            second: _mm256_set1_epi32(i32::MIN),
            index: _mm256_set1_epi32(-1),
        };
        let mut row_states = vec![empty; rows.len()];
        let mut col_states = vec![empty; groups];
        let mut tile = 0;
        while tile < groups {
            let tile_end = (tile + TILE_GROUPS).min(groups);
            let mut r = 0;
            while r < rows.len() {
                let nr = RB.min(rows.len() - r);
                let block = &rows[r..r + nr];
                let states = &mut row_states[r..r + nr];
                // SAFETY: this function's feature is enabled (it requires it itself).
                unsafe {
                    if nr == RB {
                        packed.block::<RB>(
                            block,
                            states,
                            &mut col_states,
                            tile,
                            tile_end,
                            row0 + r,
                        );
                    } else {
                        for k in 0..nr {
                            packed.block::<1>(
                                &block[k..k + 1],
                                &mut states[k..k + 1],
                                &mut col_states,
                                tile,
                                tile_end,
                                row0 + r + k,
                            );
                        }
                    }
                }
                r += nr;
            }
            tile = tile_end;
        }
        let reduce = |s: &LaneState| -> [BestTwo; LANES] {
            let (mut b, mut sc, mut ix) = ([0i32; LANES], [0i32; LANES], [0i32; LANES]);
            // SAFETY: each array holds 8 i32.
            unsafe {
                _mm256_storeu_si256(b.as_mut_ptr() as *mut __m256i, s.best);
                _mm256_storeu_si256(sc.as_mut_ptr() as *mut __m256i, s.second);
                _mm256_storeu_si256(ix.as_mut_ptr() as *mut __m256i, s.index);
            }
            std::array::from_fn(|l| BestTwo {
                best: b[l],
                second: sc[l],
                index: ix[l],
            })
        };
        let row_out = row_states
            .iter()
            .map(|s| reduce(s).into_iter().fold(BestTwo::EMPTY, BestTwo::merge))
            .collect();
        let mut col_out = Vec::with_capacity(n2);
        for s in &col_states {
            col_out.extend(reduce(s));
        }
        col_out.truncate(n2);
        (row_out, col_out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Descriptors whose largest value is below 128 for about `narrow` of them, with
    /// duplicates (ties) planted.
    fn mixed(n: usize, narrow: f64, seed: u64) -> Vec<Descriptor> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut d: Vec<Descriptor> = (0..n)
            .map(|_| {
                let top = if rng.random::<f64>() < narrow {
                    128
                } else {
                    256
                };
                std::array::from_fn(|_| rng.random_range(0..top) as u8)
            })
            .collect();
        for i in (5..n).step_by(7) {
            d[i] = d[i / 3];
        }
        d
    }

    fn check(d1: &[Descriptor], d2: &[Descriptor]) {
        let want = best_two_reference(d1, d2);
        assert_eq!(best_two_all(d1, d2), want, "dispatched kernel");
        assert_eq!(best_two_portable(d1, d2), want, "portable kernel");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 detected.
            assert_eq!(unsafe { avx2::best_two_avx2(d1, d2) }, want, "AVX2 kernels");
        }
    }

    #[test]
    fn kernels_equal_reference_on_narrow_and_wide_mixes() {
        // Sizes off the block and lane multiples; all-narrow, all-wide and mixed sides.
        for (n1, n2, f1, f2, seed) in [
            (37, 203, 0.9, 0.9, 1),
            (300, 61, 1.0, 0.5, 2),
            (13, 99, 0.0, 1.0, 3),
            (50, 1, 0.5, 0.0, 4),
            (1, 17, 1.0, 1.0, 5),
            (0, 9, 1.0, 1.0, 6),
        ] {
            check(&mixed(n1, f1, seed), &mixed(n2, f2, seed + 100));
        }
        // Extreme values: all 127 (the narrow limit), one 128 among 127s, all 255.
        let mut one_over = [127u8; 128];
        one_over[77] = 128;
        let hi = vec![
            [127u8; 128],
            [255u8; 128],
            one_over,
            [127u8; 128],
            [0u8; 128],
        ];
        check(&hi, &hi);
    }
}
