//! Exhaustive descriptor matching with COLMAP 3.8's CPU rules (`FindBestMatchesOneWay`,
//! cross-check): integer dot products of the u8 descriptors, distance
//! acos(min(dot / 512^2, 1)), best-two search with ties making the ratio test fail,
//! ratio 0.8, max distance 0.7.
//!
//! The full distance matrix is never built: dot products are computed tile by tile and folded
//! into running best-two states for rows (image 1 -> 2) and columns (2 -> 1) at once. On x86
//! with AVX-512 VNNI the tiles use `vpdpbusd` (u8 x i8 -> i32, exact: see [`crate::dot`]);
//! elsewhere a portable integer loop is used. Both give identical results.

use rayon::prelude::*;

use crate::dot::{best_two_all, BestTwo};
use crate::options::SiftMatchingOptions;
use crate::{Descriptor, FeatureMatch, SiftError};

/// COLMAP's `kDistNorm`.
const DIST_NORM: f32 = 1.0 / (512.0 * 512.0);

/// Applies COLMAP's distance and ratio tests to a best-two result; `Some(index)` if kept.
#[inline]
fn accept(b: &BestTwo, opts: &SiftMatchingOptions) -> Option<u32> {
    if b.best <= 0 || b.index < 0 {
        return None;
    }
    let best = (DIST_NORM * b.best as f32).min(1.0).acos();
    if best > opts.max_distance {
        return None;
    }
    let second = (DIST_NORM * b.second.max(0) as f32).min(1.0).acos();
    // `>=` so that best == second (a tie) is rejected, as COLMAP.
    if best >= opts.max_ratio * second {
        return None;
    }
    Some(b.index as u32)
}

/// Matches two descriptor sets: mutual best matches (with `cross_check`) passing the ratio
/// and distance tests, ordered by `idx1`. Pairs with more than `max_num_matches` matches
/// keep the first `max_num_matches`.
pub fn match_descriptors(
    descriptors1: &[Descriptor],
    descriptors2: &[Descriptor],
    opts: &SiftMatchingOptions,
) -> Result<Vec<FeatureMatch>, SiftError> {
    opts.validate()?;
    if descriptors1.is_empty() || descriptors2.is_empty() {
        return Ok(Vec::new());
    }
    let (rows, cols) = best_two_all(descriptors1, descriptors2);
    let mut matches: Vec<FeatureMatch> = rows
        .par_iter()
        .enumerate()
        .filter_map(|(i1, b)| {
            let i2 = accept(b, opts)?;
            if opts.cross_check {
                let back = accept(&cols[i2 as usize], opts)?;
                if back as usize != i1 {
                    return None;
                }
            }
            Some(FeatureMatch {
                idx1: i1 as u32,
                idx2: i2,
            })
        })
        .collect();
    matches.truncate(opts.max_num_matches);
    Ok(matches)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dot::best_two_reference;
    use rand::{Rng, SeedableRng};

    /// Random SIFT-like descriptors: positive, peaky histograms through COLMAP's L1-root u8.
    fn random_raw(n: usize, seed: u64) -> Vec<[f32; 128]> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| std::array::from_fn(|_| rng.random::<f32>().powi(4)))
            .collect()
    }

    fn to_u8(raw: &[[f32; 128]]) -> Vec<Descriptor> {
        raw.iter()
            .map(|r| {
                let mut v = *r;
                crate::describe::vlfeat_normalize(&mut v);
                crate::describe::l1_root_to_u8(&v)
            })
            .collect()
    }

    fn random_descriptors(n: usize, seed: u64) -> Vec<Descriptor> {
        to_u8(&random_raw(n, seed))
    }

    /// Matching as COLMAP's code reads: full distance matrix, one-way scans, cross-check.
    fn colmap_brute_force(
        d1: &[Descriptor],
        d2: &[Descriptor],
        opts: &SiftMatchingOptions,
    ) -> Vec<FeatureMatch> {
        let dot = |a: &Descriptor, b: &Descriptor| {
            a.iter()
                .zip(b)
                .map(|(&x, &y)| x as i32 * y as i32)
                .sum::<i32>()
        };
        let one_way = |n1: usize, n2: usize, f: &dyn Fn(usize, usize) -> i32| -> Vec<i64> {
            (0..n1)
                .map(|i| {
                    let (mut bi, mut bd, mut sd) = (-1i64, 0i32, 0i32);
                    for j in 0..n2 {
                        let d = f(i, j);
                        if d > bd {
                            bi = j as i64;
                            sd = bd;
                            bd = d;
                        } else if d > sd {
                            sd = d;
                        }
                    }
                    if bi < 0 {
                        return -1;
                    }
                    let b = (DIST_NORM * bd as f32).min(1.0).acos();
                    let s = (DIST_NORM * sd as f32).min(1.0).acos();
                    if b > opts.max_distance || b >= opts.max_ratio * s {
                        return -1;
                    }
                    bi
                })
                .collect()
        };
        let m12 = one_way(d1.len(), d2.len(), &|i, j| dot(&d1[i], &d2[j]));
        let m21 = one_way(d2.len(), d1.len(), &|i, j| dot(&d1[j], &d2[i]));
        m12.iter()
            .enumerate()
            .filter(|(i, &j)| j >= 0 && m21[j as usize] == *i as i64)
            .map(|(i, &j)| FeatureMatch {
                idx1: i as u32,
                idx2: j as u32,
            })
            .collect()
    }

    #[test]
    fn fused_search_equals_colmap_brute_force() {
        let raw1 = random_raw(301, 1);
        let mut raw2 = random_raw(517, 2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        // Plant noisy copies so that some pairs pass the ratio test (noise grows with i, so
        // some fail it), and an exact duplicate so that a tie (which must fail) occurs.
        for i in 0..150 {
            let noise = 0.002 * i as f32;
            raw2[i * 3] = std::array::from_fn(|k| raw1[i * 2][k] + noise * rng.random::<f32>());
        }
        raw2[500] = raw2[3];
        let (d1, d2) = (to_u8(&raw1), to_u8(&raw2));
        let opts = SiftMatchingOptions::default();
        let got = match_descriptors(&d1, &d2, &opts).unwrap();
        let want = colmap_brute_force(&d1, &d2, &opts);
        assert!(
            want.len() > 50 && want.len() < 150,
            "test data should produce some matches, got {}",
            want.len()
        );
        assert_eq!(got, want);
    }

    #[test]
    fn best_two_kernels_agree_with_reference() {
        let d1 = random_descriptors(77, 3);
        let d2 = random_descriptors(1000, 4);
        let (r, c) = best_two_all(&d1, &d2);
        let (rr, cr) = best_two_reference(&d1, &d2);
        assert_eq!(r, rr);
        assert_eq!(c, cr);
    }
}
