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
const ROW_CHUNK: usize = 256;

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

/// The same blocking for AVX2 (machines without AVX-512 VNNI): `vpmaddwd` sums two u8 x u8
/// products held as i16 into i32, exactly (no saturation: both factors are below 256), for 8
/// columns at a time. Image 2 is packed 8 columns per group, dimension pairs interleaved.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use rayon::prelude::*;

    use super::{merge_parts, BestTwo, ROW_CHUNK};
    use crate::Descriptor;

    const LANES: usize = 8;
    const PAIRS: usize = 64;
    /// Column groups per L1 tile (32 x 8 columns x 256 bytes = 64 KiB of i16).
    const TILE_GROUPS: usize = 16;
    const ROW_BLOCK: usize = 12;

    /// Group g, pair p, lane l: i16 values of dimensions 2p and 2p + 1 at
    /// ((g * 64 + p) * 8 + l) * 2.
    struct Packed {
        groups: usize,
        values: Vec<i16>,
        /// 0 per column; i32::MIN for padding lanes so they never win.
        init: Vec<i32>,
    }

    fn pack(d2: &[Descriptor]) -> Packed {
        let groups = d2.len().div_ceil(LANES);
        let mut values = vec![0i16; groups * PAIRS * LANES * 2];
        let mut init = vec![i32::MIN; groups * LANES];
        for (j, d) in d2.iter().enumerate() {
            let (g, l) = (j / LANES, j % LANES);
            for p in 0..PAIRS {
                let o = ((g * PAIRS + p) * LANES + l) * 2;
                values[o] = d[2 * p] as i16;
                values[o + 1] = d[2 * p + 1] as i16;
            }
            init[j] = 0;
        }
        Packed {
            groups,
            values,
            init,
        }
    }

    /// Row descriptors as 64 i32 holding the i16 pair (low: dimension 2p, high: 2p + 1).
    fn pair_rows(d1: &[Descriptor]) -> Vec<[i32; PAIRS]> {
        d1.iter()
            .map(|d| std::array::from_fn(|p| d[2 * p] as i32 | ((d[2 * p + 1] as i32) << 16)))
            .collect()
    }

    /// # Safety
    /// Requires AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn best_two_avx2(
        d1: &[Descriptor],
        d2: &[Descriptor],
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let packed = pack(d2);
        let rows = pair_rows(d1);
        let parts: Vec<(Vec<BestTwo>, Vec<BestTwo>)> = rows
            .par_chunks(ROW_CHUNK)
            .enumerate()
            // SAFETY: same feature as this function, which was entered only when detected.
            .map(|(c, chunk)| unsafe { chunk_best_two(&packed, chunk, c * ROW_CHUNK, d2.len()) })
            .collect();
        merge_parts(parts, d2.len())
    }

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

    #[target_feature(enable = "avx2")]
    unsafe fn block_kernel<const R: usize>(
        packed: &Packed,
        rows: &[[i32; PAIRS]],
        row_states: &mut [LaneState],
        col_states: &mut [LaneState],
        g0: usize,
        g1: usize,
        first_row: usize,
    ) {
        let lane_ids = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let rows: &[[i32; PAIRS]; R] = match rows.try_into() {
            Ok(r) => r,
            Err(_) => return,
        };
        let mut rs: [LaneState; R] = match <&[LaneState; R]>::try_from(&*row_states) {
            Ok(r) => *r,
            Err(_) => return,
        };
        let vptr = packed.values.as_ptr();
        for g in g0..g1 {
            // SAFETY: `init` has groups * 8 entries and g < groups.
            let init = unsafe {
                _mm256_loadu_si256(packed.init.as_ptr().add(g * LANES) as *const __m256i)
            };
            let mut acc = [init; R];
            // SAFETY: group g has 64 pairs of 8 lanes x 2 i16.
            let gb = unsafe { vptr.add(g * PAIRS * LANES * 2) };
            for p in 0..PAIRS {
                let b = unsafe { _mm256_loadu_si256(gb.add(p * LANES * 2) as *const __m256i) };
                for k in 0..R {
                    let a = _mm256_set1_epi32(rows[k][p]);
                    acc[k] = _mm256_add_epi32(acc[k], _mm256_madd_epi16(b, a));
                }
            }
            let col_idx = _mm256_add_epi32(_mm256_set1_epi32((g * LANES) as i32), lane_ids);
            let mut cs = col_states[g];
            for k in 0..R {
                lane_push(&mut rs[k], acc[k], col_idx);
                lane_push(&mut cs, acc[k], _mm256_set1_epi32((first_row + k) as i32));
            }
            col_states[g] = cs;
        }
        row_states.copy_from_slice(&rs);
    }

    #[target_feature(enable = "avx2")]
    unsafe fn chunk_best_two(
        packed: &Packed,
        rows: &[[i32; PAIRS]],
        row0: usize,
        n2: usize,
    ) -> (Vec<BestTwo>, Vec<BestTwo>) {
        let groups = packed.groups;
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
                let nr = ROW_BLOCK.min(rows.len() - r);
                let block = &rows[r..r + nr];
                let states = &mut row_states[r..r + nr];
                // SAFETY: this function's feature is enabled (it requires it itself).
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
