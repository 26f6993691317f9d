//! Comparison of two feature sets (ours against a reference such as COLMAP's database):
//! the figures the oracle tests and the comparison example report.

use crate::{Descriptor, Keypoint};

/// How well `ours` reproduces `reference`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointAgreement {
    /// Number of reference keypoints.
    pub num_reference: usize,
    /// Number of our keypoints.
    pub num_ours: usize,
    /// Fraction of reference keypoints with one of ours within the radius and scale tolerance.
    pub repeated_fraction: f64,
    /// Median L2 distance of the unit-normalised descriptors over those pairs.
    pub median_descriptor_distance: f64,
}

fn unit(d: &Descriptor) -> [f32; 128] {
    let n = d
        .iter()
        .map(|&v| (v as f32) * (v as f32))
        .sum::<f32>()
        .sqrt()
        .max(1e-12);
    let mut out = [0f32; 128];
    for (o, &v) in out.iter_mut().zip(d) {
        *o = v as f32 / n;
    }
    out
}

/// L2 distance of two u8 descriptors after normalising each to unit length.
pub fn unit_descriptor_distance(a: &Descriptor, b: &Descriptor) -> f64 {
    let (ua, ub) = (unit(a), unit(b));
    ua.iter()
        .zip(&ub)
        .map(|(x, y)| ((x - y) * (x - y)) as f64)
        .sum::<f64>()
        .sqrt()
}

/// For each reference keypoint, the candidates of ours within `radius` pixels whose scale is
/// within `scale_tol` (relative); among them the best descriptor (a keypoint with two
/// orientations appears twice at one position, so position alone cannot pick the twin).
pub fn compare_keypoints(
    reference: (&[Keypoint], &[Descriptor]),
    ours: (&[Keypoint], &[Descriptor]),
    radius: f32,
    scale_tol: f32,
) -> KeypointAgreement {
    let (rk, rd) = reference;
    let (ok, od) = ours;
    // Uniform grid of cell size `radius` over our keypoints.
    let cell = radius.max(1e-3);
    let key = |x: f32, y: f32| ((x / cell).floor() as i64, (y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (i, k) in ok.iter().enumerate() {
        grid.entry(key(k.x, k.y)).or_default().push(i);
    }
    let mut dists = Vec::new();
    for (r, rdesc) in rk.iter().zip(rd) {
        let (cx, cy) = key(r.x, r.y);
        let rs = r.scale();
        let mut best: Option<f64> = None;
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                let Some(list) = grid.get(&(gx, gy)) else {
                    continue;
                };
                for &i in list {
                    let k = &ok[i];
                    let d2 = (k.x - r.x).powi(2) + (k.y - r.y).powi(2);
                    if d2 > radius * radius || (k.scale() - rs).abs() > scale_tol * rs {
                        continue;
                    }
                    let dd = unit_descriptor_distance(rdesc, &od[i]);
                    best = Some(best.map_or(dd, |b: f64| b.min(dd)));
                }
            }
        }
        if let Some(b) = best {
            dists.push(b);
        }
    }
    dists.sort_by(|a, b| a.total_cmp(b));
    KeypointAgreement {
        num_reference: rk.len(),
        num_ours: ok.len(),
        repeated_fraction: if rk.is_empty() {
            0.0
        } else {
            dists.len() as f64 / rk.len() as f64
        },
        median_descriptor_distance: if dists.is_empty() {
            f64::NAN
        } else {
            dists[dists.len() / 2]
        },
    }
}
