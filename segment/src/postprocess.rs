//! The reference's cluster post-processing (§2.6) and palette (§2.7).

use crate::mask::{erode_cross, Mask};

/// Constants of the reference post-processing.
#[derive(Debug, Clone)]
pub struct PostOptions {
    /// Clusters smaller than this are not kept (their pixels keep their label): 20.
    pub min_cluster_area: usize,
    /// Edge band width in cross-erosion iterations: 10.
    pub edge_band: usize,
    /// A cluster with more than this fraction of pixels in the edge band is demoted: 0.5.
    pub max_edge_fraction: f64,
    /// Leftover pixels promoted to one extra cluster when at least this many: 200.
    pub min_leftover: usize,
}

impl Default for PostOptions {
    fn default() -> Self {
        PostOptions {
            min_cluster_area: 20,
            edge_band: 10,
            max_edge_fraction: 0.5,
            min_leftover: 200,
        }
    }
}

/// Per-pixel result: `None` outside the clustering mask, `Some(-1)` unclustered (noise
/// grey), `Some(k)` cluster k (0-based, consecutive).
pub struct PostResult {
    /// One label per image pixel, row-major.
    pub labels: Vec<Option<i32>>,
    /// Number of clusters.
    pub n_clusters: usize,
}

/// `pixel_labels[i]` for the mask pixels in row-major order: -2 specular, -1 noise, else
/// the HDBSCAN label.
pub fn postprocess(mask: &Mask, pixel_labels: &[i32], opts: &PostOptions) -> PostResult {
    let (rows, cols) = (mask.rows, mask.cols);
    let mut img = vec![i32::MIN; rows * cols]; // i32::MIN = outside the mask
    let mut k = 0;
    for i in 0..rows * cols {
        if mask.data[i] {
            img[i] = pixel_labels[k];
            k += 1;
        }
    }
    let inner = erode_cross(mask, opts.edge_band);
    let max_label = pixel_labels.iter().copied().max().unwrap_or(-1);
    let mut total = vec![0usize; (max_label + 1).max(0) as usize];
    let mut edge = vec![0usize; total.len()];
    for i in 0..rows * cols {
        if mask.data[i] && img[i] >= 0 {
            total[img[i] as usize] += 1;
            if !inner.data[i] {
                edge[img[i] as usize] += 1;
            }
        }
    }
    let mut keep: Vec<i32> = Vec::new();
    let mut demote = vec![false; total.len()];
    for c in 0..total.len() {
        if total[c] == 0 {
            continue;
        }
        if total[c] < opts.min_cluster_area {
            continue;
        }
        if edge[c] as f64 / total[c] as f64 > opts.max_edge_fraction {
            demote[c] = true;
            continue;
        }
        keep.push(c as i32);
    }
    for v in img.iter_mut() {
        if *v >= 0 && demote[*v as usize] {
            *v = -1;
        }
    }
    let is_kept = |v: i32, keep: &[i32]| v >= 0 && keep.binary_search(&v).is_ok();
    let unclustered: Vec<usize> = (0..rows * cols)
        .filter(|&i| mask.data[i] && !is_kept(img[i], &keep))
        .collect();
    let mut leftover_id = None;
    if unclustered.len() >= opts.min_leftover {
        let id = keep
            .iter()
            .copied()
            .max()
            .map_or(0, |m| m + 1)
            .max(max_label + 1);
        for &i in &unclustered {
            img[i] = id;
        }
        leftover_id = Some(id);
    }
    let mut remap = std::collections::HashMap::new();
    for (new, &old) in keep.iter().enumerate() {
        remap.insert(old, new as i32);
    }
    if let Some(id) = leftover_id {
        remap.insert(id, keep.len() as i32);
    }
    let labels = img
        .iter()
        .map(|&v| {
            if v == i32::MIN {
                None
            } else if let Some(&r) = remap.get(&v) {
                Some(r)
            } else if v == -1 {
                Some(-1)
            } else {
                // specular or small-cluster pixels without a leftover cluster: black
                Some(-2)
            }
        })
        .collect();
    PostResult {
        labels,
        n_clusters: remap.len(),
    }
}

const TAB10: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];
const TAB20: [[u8; 3]; 20] = [
    [31, 119, 180],
    [174, 199, 232],
    [255, 127, 14],
    [255, 187, 120],
    [44, 160, 44],
    [152, 223, 138],
    [214, 39, 40],
    [255, 152, 150],
    [148, 103, 189],
    [197, 176, 213],
    [140, 86, 75],
    [196, 156, 148],
    [227, 119, 194],
    [247, 182, 210],
    [127, 127, 127],
    [199, 199, 199],
    [188, 189, 34],
    [219, 219, 141],
    [23, 190, 207],
    [158, 218, 229],
];

/// Colours for k clusters: tab10 up to 10, tab20 up to 20, beyond that a perceptual
/// ramp (an approximation of viridis; the reference's exact viridis table is not embedded).
pub fn palette(k: usize) -> Vec<[u8; 3]> {
    if k <= 10 {
        TAB10[..k].to_vec()
    } else if k <= 20 {
        TAB20[..k].to_vec()
    } else {
        // Piecewise-linear through viridis anchor colours.
        const A: [[f64; 3]; 5] = [
            [68.0, 1.0, 84.0],
            [59.0, 82.0, 139.0],
            [33.0, 145.0, 140.0],
            [94.0, 201.0, 98.0],
            [253.0, 231.0, 37.0],
        ];
        (0..k)
            .map(|i| {
                let t = i as f64 / (k - 1) as f64 * 4.0;
                let j = (t.floor() as usize).min(3);
                let f = t - j as f64;
                let mut c = [0u8; 3];
                for ch in 0..3 {
                    c[ch] = (A[j][ch] + (A[j + 1][ch] - A[j][ch]) * f) as u8;
                }
                c
            })
            .collect()
    }
}

/// Noise grey of the reference.
pub const NOISE_GREY: [u8; 3] = [40, 40, 40];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_drop_small_demote_edge_and_promote_leftover() {
        // 40 x 40 full mask: edge band = 10 px ring.
        let mask = Mask::full(40, 40);
        let mut lab = vec![-1i32; 1600];
        for y in 0..40 {
            for x in 0..40 {
                let i = y * 40 + x;
                if (15..25).contains(&y) && (15..25).contains(&x) {
                    lab[i] = 0; // 100 px, interior: kept
                } else if y < 5 {
                    lab[i] = 1; // 200 px, all in the edge band: demoted
                } else if y == 30 && (12..22).contains(&x) {
                    lab[i] = 2; // 10 px: too small, keeps its label
                }
            }
        }
        let r = postprocess(&mask, &lab, &PostOptions::default());
        // kept: cluster 0 -> 0; leftover (everything else, >= 200 px) -> 1.
        assert_eq!(r.n_clusters, 2);
        assert_eq!(r.labels[20 * 40 + 20], Some(0));
        assert_eq!(r.labels[0], Some(1));
        assert_eq!(r.labels[30 * 40 + 15], Some(1));
        assert_eq!(palette(3)[1], [255, 127, 14]);
        assert_eq!(palette(12)[1], [174, 199, 232]);
    }
}
