//! Joins clusters that are one material: clusters whose mean spectral shapes are equal
//! within the noise, and whose brightness ranges meet.
//!
//! The test. Shapes are compared in noise-whitened (MNF) coordinates, where the noise of a
//! pixel has the same variance in every direction; pixel i's noise std is nu_i (1 for a
//! pixel of median contrast, more for a dark or flat one). For clusters A and B with n_A
//! and n_B pixels, mean score vectors mu_A and mu_B in k components and typical (median)
//! pixel noise variances v_A and v_B, the squared distance of the means has expected value
//! k (v_A / n_A + v_B / n_B) when both are one material (the sampling noise of two means),
//! which is subtracted, and the rest is measured in the smaller pixel noise:
//!
//! `D^2 = max(0, ||mu_A - mu_B||^2 - k (v_A / n_A + v_B / n_B)) / min(v_A, v_B)`.
//!
//! A and B are one material when D < [`MERGE_NOISE_UNITS`] = 2. Why 2: an equal mixture of
//! two normals with unit variance is unimodal exactly when their means are at most 2 apart,
//! so below 2 the pixels show no second mode, i.e. no evidence of a second material. A
//! single material cut in two by a plane through its mean gives halves whose means are
//! 2 sqrt(2 / pi) = 1.60 apart (merged); two materials 3 noise units apart give clusters at
//! least 3 apart (kept). The noise unit is a single pixel's noise: the test asks whether two
//! materials are distinguishable pixel by pixel, not whether their means differ
//! significantly (with thousands of pixels any tiny difference would be significant). The
//! smaller noise is the unit because a tight cluster beside a noisy one is a mode of its
//! own even where the noisy one spreads over it.
//!
//! Brightness. Shape is unchanged by shading, so a cluster split along brightness (shading
//! on a curved sherd) passes the shape test; two materials with proportional spectra (a
//! light and a dark clay of the same hue) pass it as well. They are told apart by whether
//! their brightness ranges meet: pieces of one shaded material are contiguous in brightness,
//! different albedos leave a gap. A pair merges only if, between the two medians of log
//! brightness, the pixels of both leave no empty stretch wider than [`BRIGHTNESS_GAP`] = 0.5
//! of the narrower cluster's 5-95 % range (a heuristic: pieces of a continuum leave gaps of
//! about one pixel spacing, a second albedo a gap of the order of the ranges).
//!
//! Order: the closest eligible pair merges first and the means are recomputed, until no
//! pair is within the threshold (agglomerative, deterministic: ties go to the lower ids).
//! Cost: O(k^2) distances per merge for k clusters, the brightness test only for the pairs
//! closer than the best so far, each linear in the pixels between the two medians.

/// Noise units (per-pixel noise std) below which two clusters' mean shapes are equal.
pub const MERGE_NOISE_UNITS: f64 = 2.0;

/// The widest empty stretch of brightness allowed between the medians of two clusters that
/// merge, as a fraction of the narrower cluster's 5-95 % brightness range.
pub const BRIGHTNESS_GAP: f64 = 0.5;

/// Per-cluster statistics the test needs.
struct Stats {
    count: f64,
    sum: Vec<f64>,
    /// The pixels' noise variances, sorted.
    noise_var: Vec<f64>,
    /// Log brightness of the cluster's pixels, sorted.
    brightness: Vec<f64>,
}

impl Stats {
    fn median_noise_var(&self) -> f64 {
        self.noise_var[self.noise_var.len() / 2]
    }

    /// The q-quantile (nearest rank) of the brightness.
    fn quantile(&self, q: f64) -> f64 {
        let b = &self.brightness;
        b[((b.len() - 1) as f64 * q).round() as usize]
    }
}

/// What [`merge_equal_within_noise`] did.
#[derive(Debug, Clone, Default)]
pub struct NoiseMerge {
    /// Clusters before.
    pub before: usize,
    /// Clusters after (labels are 0..after).
    pub after: usize,
    /// The distance (noise units) of every merged pair, in merge order.
    pub merged_at: Vec<f64>,
}

/// Merges clusters of `labels` (every entry a cluster id in 0..k; n entries) that are one
/// material by the test of the module docs. `scores` is n x `dim` in noise units,
/// `brightness` the log brightness of every pixel. Labels are renumbered 0..after in order
/// of their lowest old id.
pub fn merge_equal_within_noise(
    scores: &[f64],
    dim: usize,
    noise: &[f64],
    brightness: &[f64],
    labels: &mut [i32],
) -> NoiseMerge {
    let k = labels.iter().copied().max().map_or(0, |m| m + 1).max(0) as usize;
    let mut stats: Vec<Option<Stats>> = (0..k)
        .map(|_| {
            Some(Stats {
                count: 0.0,
                sum: vec![0.0; dim],
                noise_var: Vec::new(),
                brightness: Vec::new(),
            })
        })
        .collect();
    for (r, &l) in labels.iter().enumerate() {
        let Some(s) = usize::try_from(l).ok().and_then(|l| stats[l].as_mut()) else {
            continue;
        };
        s.count += 1.0;
        s.noise_var.push(noise[r] * noise[r]);
        for (acc, v) in s.sum.iter_mut().zip(&scores[r * dim..(r + 1) * dim]) {
            *acc += v;
        }
        s.brightness.push(brightness[r]);
    }
    for s in stats.iter_mut() {
        if s.as_ref().is_some_and(|s| s.count == 0.0) {
            *s = None;
        } else if let Some(s) = s {
            s.brightness.sort_by(f64::total_cmp);
            s.noise_var.sort_by(f64::total_cmp);
        }
    }
    let before = stats.iter().filter(|s| s.is_some()).count();
    // into[c]: the cluster that c was merged into (itself while alive).
    let mut into: Vec<usize> = (0..k).collect();
    let mut merged_at = Vec::new();
    loop {
        let mut best: Option<(f64, usize, usize)> = None;
        for a in 0..k {
            let Some(sa) = &stats[a] else { continue };
            for b in a + 1..k {
                let Some(sb) = &stats[b] else { continue };
                let d = mean_distance(sa, sb, dim);
                if d < MERGE_NOISE_UNITS
                    && best.is_none_or(|(bd, _, _)| d < bd)
                    && brightness_meets(sa, sb)
                {
                    best = Some((d, a, b));
                }
            }
        }
        let Some((d, a, b)) = best else { break };
        let sb = stats[b].take();
        if let (Some(sa), Some(sb)) = (stats[a].as_mut(), sb) {
            sa.count += sb.count;
            sa.noise_var.extend_from_slice(&sb.noise_var);
            sa.noise_var.sort_by(f64::total_cmp);
            for (x, y) in sa.sum.iter_mut().zip(&sb.sum) {
                *x += y;
            }
            sa.brightness.extend_from_slice(&sb.brightness);
            sa.brightness.sort_by(f64::total_cmp);
        }
        for t in into.iter_mut() {
            if *t == b {
                *t = a;
            }
        }
        merged_at.push(d);
    }
    // Consecutive ids for the survivors, in ascending old id.
    let mut new_id = vec![0i32; k];
    let mut next = 0;
    for c in 0..k {
        if stats[c].is_some() {
            new_id[c] = next;
            next += 1;
        }
    }
    for l in labels.iter_mut() {
        if let Ok(c) = usize::try_from(*l) {
            *l = new_id[into[c]];
        }
    }
    NoiseMerge {
        before,
        after: next as usize,
        merged_at,
    }
}

/// Bias-corrected distance of the means in noise units (module docs).
fn mean_distance(a: &Stats, b: &Stats, dim: usize) -> f64 {
    let d2: f64 = a
        .sum
        .iter()
        .zip(&b.sum)
        .map(|(x, y)| (x / a.count - y / b.count).powi(2))
        .sum();
    // A typical pixel's noise variance in each cluster (the median: robust to a few pixels
    // without contrast), and the smaller of the two as the unit: a tight cluster beside a
    // noisy one is a separate mode of the density even when the noisy one spreads over it.
    let (va, vb) = (a.median_noise_var(), b.median_noise_var());
    let bias = dim as f64 * (va / a.count + vb / b.count);
    ((d2 - bias).max(0.0) / va.min(vb).max(1e-300)).sqrt()
}

/// Whether the brightness ranges of two clusters meet (module docs): between the two
/// medians, the pixels of both leave no empty stretch wider than [`BRIGHTNESS_GAP`] times
/// the narrower cluster's 5-95 % range.
fn brightness_meets(a: &Stats, b: &Stats) -> bool {
    let (ma, mb) = (a.quantile(0.5), b.quantile(0.5));
    let (lo, hi) = (ma.min(mb), ma.max(mb));
    let width = |s: &Stats| s.quantile(0.95) - s.quantile(0.05);
    let allowed = BRIGHTNESS_GAP * width(a).min(width(b));
    // The pixels of both within [lo, hi], in ascending order (two sorted runs merged).
    fn run(s: &Stats, lo: f64, hi: f64) -> &[f64] {
        let from = s.brightness.partition_point(|&v| v < lo);
        let to = s.brightness.partition_point(|&v| v <= hi);
        &s.brightness[from..to]
    }
    let (ra, rb) = (run(a, lo, hi), run(b, lo, hi));
    let (mut i, mut j) = (0, 0);
    let mut prev = lo;
    while i < ra.len() || j < rb.len() {
        let x = if j >= rb.len() || (i < ra.len() && ra[i] <= rb[j]) {
            i += 1;
            ra[i - 1]
        } else {
            j += 1;
            rb[j - 1]
        };
        if x - prev > allowed {
            return false;
        }
        prev = x;
    }
    hi - prev <= allowed
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::synthetic::SplitMix;

    /// n unit-noise points in `dim` dimensions around `centre` (first coordinate), with
    /// brightness uniform over [b0, b1).
    fn blob(
        rng: &mut SplitMix,
        n: usize,
        dim: usize,
        centre: f64,
        b0: f64,
        b1: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut s = Vec::new();
        let mut b = Vec::new();
        for i in 0..n {
            for j in 0..dim {
                s.push(if j == 0 { centre } else { 0.0 } + rng.normal());
            }
            b.push(b0 + (b1 - b0) * (i as f64 + 0.5) / n as f64);
        }
        (s, b)
    }

    #[test]
    fn halves_of_one_material_merge_and_materials_three_noise_units_apart_do_not() {
        let mut rng = SplitMix(5);
        let dim = 4;
        // One material, cut by the plane x0 = 0 into two clusters: merged.
        let (s, b) = blob(&mut rng, 4000, dim, 0.0, 0.0, 1.0);
        let mut labels: Vec<i32> = (0..4000).map(|r| (s[r * dim] > 0.0) as i32).collect();
        let m = merge_equal_within_noise(&s, dim, &vec![1.0; b.len()], &b, &mut labels);
        assert_eq!((m.before, m.after), (2, 1), "{m:?}");
        assert!((m.merged_at[0] - 1.6).abs() < 0.1, "{m:?}");
        // Two materials 3 noise units apart (the pair the issue requires to stay apart),
        // split at the midpoint: kept apart.
        let (mut s, mut b) = blob(&mut rng, 3000, dim, 0.0, 0.0, 1.0);
        let (s2, b2) = blob(&mut rng, 3000, dim, 3.0, 0.0, 1.0);
        s.extend(s2);
        b.extend(b2);
        let mut labels: Vec<i32> = (0..6000).map(|r| (s[r * dim] > 1.5) as i32).collect();
        let m = merge_equal_within_noise(&s, dim, &vec![1.0; b.len()], &b, &mut labels);
        assert_eq!(m.after, 2, "{m:?}");
        // Three pieces of one material along brightness (shading) merge into one; the same
        // shape at a separate brightness (another albedo) stays apart.
        let (mut s, mut b) = blob(&mut rng, 3000, dim, 0.0, 0.0, 0.6);
        let (s2, b2) = blob(&mut rng, 1000, dim, 0.0, 1.5, 1.8);
        s.extend(s2);
        b.extend(b2);
        let mut labels: Vec<i32> = b
            .iter()
            .map(|&v| {
                if v < 0.2 {
                    2
                } else if v < 0.4 {
                    0
                } else if v < 1.0 {
                    1
                } else {
                    3
                }
            })
            .collect();
        let m = merge_equal_within_noise(&s, dim, &vec![1.0; b.len()], &b, &mut labels);
        assert_eq!(m.after, 2, "{m:?}");
        assert_eq!(labels[0], labels[2999]);
        assert_ne!(labels[0], labels[3500]);
        // Labels are renumbered consecutively.
        assert!(labels.iter().all(|&l| l == 0 || l == 1));
    }
}
