//! Agreement between two labelings: adjusted Rand index and normalised mutual information
//! (arithmetic mean normalisation, as scikit-learn's defaults). Any i32 value is a label,
//! -1 included.

use std::collections::HashMap;

type Counts = (
    HashMap<(i32, i32), f64>,
    HashMap<i32, f64>,
    HashMap<i32, f64>,
);

fn contingency(a: &[i32], b: &[i32]) -> Counts {
    let mut ab = HashMap::new();
    let mut ca = HashMap::new();
    let mut cb = HashMap::new();
    for (&x, &y) in a.iter().zip(b) {
        *ab.entry((x, y)).or_insert(0.0) += 1.0;
        *ca.entry(x).or_insert(0.0) += 1.0;
        *cb.entry(y).or_insert(0.0) += 1.0;
    }
    (ab, ca, cb)
}

/// Adjusted Rand index; 1.0 for identical partitions (also when both are a single cluster).
pub fn adjusted_rand_index(a: &[i32], b: &[i32]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    let (ab, ca, cb) = contingency(a, b);
    let c2 = |x: f64| x * (x - 1.0) / 2.0;
    let sum_ab: f64 = ab.values().map(|&v| c2(v)).sum();
    let sum_a: f64 = ca.values().map(|&v| c2(v)).sum();
    let sum_b: f64 = cb.values().map(|&v| c2(v)).sum();
    let expected = sum_a * sum_b / c2(n);
    let max = 0.5 * (sum_a + sum_b);
    if max == expected {
        return 1.0;
    }
    (sum_ab - expected) / (max - expected)
}

/// Normalised mutual information, MI / ((H(a) + H(b)) / 2).
pub fn normalized_mutual_info(a: &[i32], b: &[i32]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    let (ab, ca, cb) = contingency(a, b);
    let h = |m: &HashMap<i32, f64>| -> f64 { m.values().map(|&v| -(v / n) * (v / n).ln()).sum() };
    let (ha, hb) = (h(&ca), h(&cb));
    if ha == 0.0 && hb == 0.0 {
        return 1.0;
    }
    let mut mi = 0.0;
    for (&(x, y), &v) in &ab {
        mi += v / n * ((v * n) / (ca[&x] * cb[&y])).ln();
    }
    let denom = 0.5 * (ha + hb);
    if denom <= 0.0 {
        return 0.0;
    }
    (mi / denom).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over all pairs.
    fn ari_pairs(a: &[i32], b: &[i32]) -> f64 {
        let n = a.len();
        let (mut s11, mut s10, mut s01, mut s00) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            for j in i + 1..n {
                match (a[i] == a[j], b[i] == b[j]) {
                    (true, true) => s11 += 1.0,
                    (true, false) => s10 += 1.0,
                    (false, true) => s01 += 1.0,
                    (false, false) => s00 += 1.0,
                }
            }
        }
        let num = 2.0 * (s11 * s00 - s10 * s01);
        let den = (s11 + s10) * (s10 + s00) + (s11 + s01) * (s01 + s00);
        num / den
    }

    #[test]
    fn ari_matches_pair_counting_and_nmi_is_sane() {
        let a = [0, 0, 0, 1, 1, 1, 2, 2, -1, -1, 2, 0];
        let b = [5, 5, 1, 1, 1, 1, 7, 7, 7, -1, 7, 5];
        assert!((adjusted_rand_index(&a, &b) - ari_pairs(&a, &b)).abs() < 1e-12);
        let perm: Vec<i32> = a.iter().map(|x| 10 - x).collect();
        assert!((adjusted_rand_index(&a, &perm) - 1.0).abs() < 1e-12);
        assert!((normalized_mutual_info(&a, &perm) - 1.0).abs() < 1e-12);
        let nmi = normalized_mutual_info(&a, &b);
        assert!(nmi > 0.3 && nmi < 1.0);
    }
}
