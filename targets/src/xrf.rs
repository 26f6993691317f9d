//! pXRF target selection (reference spec §6): locally planar squares in the tangent plane of
//! candidate vertices on visible faces, shrinking from the nominal 1 cm footprint, scored by
//! roughness, normal spread and concavity plus the graded rim penalty; the 3 best that do not
//! overlap.

use std::collections::HashMap;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::descriptors::MeshDescriptors;
use crate::rim::RimMap;

/// How the rim penalty enters the ranking.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RimPolicy {
    /// The reference: score = normalised flatness + 2·rim deficit.
    Graded,
    /// Candidates at least `min_rim_dist` from the rim first (each group by the graded score); a
    /// near-rim target is chosen only when the safe places run out.
    SafeFirst,
}

/// How the visible vertices are thinned to candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CandidateSampling {
    /// One vertex per voxel of a grid sized for `max_candidates`: uniform over the surface.
    Voxel,
    /// The reference: every (n / max_candidates)-th vertex id, which follows the mesh's vertex
    /// order rather than the surface.
    Stride,
}

/// pXRF options; defaults are the reference's except where noted.
#[derive(Debug, Clone, PartialEq)]
pub struct XrfOptions {
    /// Squares selected at most. Default 3.
    pub n_points: usize,
    /// Footprint sides tried in turn (cm).
    pub scales: Vec<f64>,
    /// Minimum agreement of every footprint normal with the centre normal (cos 18.19°).
    pub min_normal_dot: f64,
    /// Distance to the rim (cm) below which the graded rim deficit applies. Default 1.
    pub min_rim_dist_cm: f64,
    /// Weight of the footprint's normal spread (1 - mean normal agreement) in the roughness.
    /// Default 100.
    pub weight_normal: f64,
    /// Weight of the centre vertex's concavity in the roughness. Default 50.
    pub weight_concavity: f64,
    /// Weight of the rim deficit in the score. Default 2.
    pub weight_rim: f64,
    /// Candidate subsample target (voxel grid over the visible vertices).
    pub max_candidates: usize,
    /// Footprint vertices must lie within this multiple of the half-size from the tangent plane
    /// (spec §11.13; the reference has no limit, `None`). Keeps the back of a thin sherd out.
    pub max_height_factor: Option<f64>,
    /// How the rim penalty enters the ranking. Default [`RimPolicy::SafeFirst`].
    pub rim_policy: RimPolicy,
    /// How visible vertices are thinned to candidates. Default [`CandidateSampling::Voxel`].
    pub sampling: CandidateSampling,
}

impl Default for XrfOptions {
    fn default() -> Self {
        Self {
            n_points: 3,
            scales: vec![1.0, 0.8, 0.6, 0.4, 0.2, 0.1, 0.05, 0.025],
            min_normal_dot: 0.95,
            min_rim_dist_cm: 1.0,
            weight_normal: 100.0,
            weight_concavity: 50.0,
            weight_rim: 2.0,
            max_candidates: 1500,
            max_height_factor: Some(0.5),
            rim_policy: RimPolicy::SafeFirst,
            sampling: CandidateSampling::Voxel,
        }
    }
}

impl XrfOptions {
    /// Exactly the reference's rules, bugs included (for comparisons with it).
    pub fn reference() -> Self {
        Self {
            max_height_factor: None,
            rim_policy: RimPolicy::Graded,
            sampling: CandidateSampling::Stride,
            ..Self::default()
        }
    }
}

/// One selected pXRF square.
#[derive(Debug, Clone, PartialEq)]
pub struct XrfTarget {
    /// 1-based rank.
    pub rank: usize,
    /// Centre vertex id.
    pub vertex: u32,
    /// Centre point (mesh frame, cm).
    pub point_cm: Point3<f64>,
    /// Unit normal at the centre.
    pub normal: Vector3<f64>,
    /// Half the side of the square (cm).
    pub half_size: f64,
    /// Raw roughness score of the reference (lower is flatter).
    pub h: f64,
    /// Distance to the rim (cm); `None` when there is no rim.
    pub rim_dist_cm: Option<f64>,
    /// Normalised score used for ranking (lower is better).
    pub score: f64,
    /// Smallest footprint-normal agreement with the centre normal.
    pub min_normal_dot: f64,
    /// Mesh vertices inside the square.
    pub footprint_vertices: usize,
    /// In-plane axes of the square.
    pub tangent_x: Vector3<f64>,
    /// Second in-plane axis of the square (see `tangent_x`).
    pub tangent_y: Vector3<f64>,
}

impl XrfTarget {
    /// `Rank 1 (Best)` for the first, else `Rank N`.
    pub fn label(&self) -> String {
        if self.rank == 1 {
            "Rank 1 (Best)".into()
        } else {
            format!("Rank {}", self.rank)
        }
    }
}

/// The tangent frame of the reference: up = y unless the normal is nearly along y.
pub fn tangent_frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let up = if n.y.abs() < 0.99 {
        Vector3::y()
    } else {
        Vector3::x()
    };
    let tx = up.cross(n);
    let tx = tx / (tx.norm() + 1e-20);
    (tx, n.cross(&tx))
}

/// Candidate vertices: those of visible faces (all vertices if none is visible, as the
/// reference), thinned as `opts.sampling` says; the voxel grid keeps the lowest id per voxel.
pub fn candidates(desc: &MeshDescriptors, visible_face: &[bool], opts: &XrfOptions) -> Vec<u32> {
    let max_candidates = opts.max_candidates;
    let mut is_cand = vec![false; desc.num_vertices()];
    let mut area = 0.0;
    for (f, _) in desc.faces.iter().zip(visible_face).filter(|(_, v)| **v) {
        let [a, b, c] = f.map(|v| desc.positions_cm[v as usize]);
        area += 0.5 * (b - a).cross(&(c - a)).norm();
        for &v in f {
            is_cand[v as usize] = true;
        }
    }
    let all: Vec<u32> = (0..is_cand.len() as u32)
        .filter(|&v| is_cand[v as usize])
        .collect();
    if all.is_empty() {
        return (0..desc.num_vertices() as u32).collect();
    }
    if all.len() <= max_candidates || area <= 0.0 {
        return all;
    }
    if opts.sampling == CandidateSampling::Stride {
        let step = all.len() / max_candidates;
        return all.into_iter().step_by(step).collect();
    }
    let cell = (area / max_candidates as f64).sqrt();
    let mut seen: HashMap<[i64; 3], ()> = HashMap::with_capacity(max_candidates * 2);
    let mut out = Vec::with_capacity(max_candidates * 2);
    for v in all {
        let p = desc.positions_cm[v as usize];
        let key = [
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        ];
        if seen.insert(key, ()).is_none() {
            out.push(v);
        }
    }
    out
}

/// k-d tree over all vertices (cm), for footprint queries.
pub fn vertex_tree(desc: &MeshDescriptors) -> Option<ImmutableKdTree<f64, 3>> {
    let pts: Vec<[f64; 3]> = desc.positions_cm.iter().map(|p| [p.x, p.y, p.z]).collect();
    ImmutableKdTree::new_from_slice(&pts).ok()
}

#[derive(Debug, Clone)]
struct Scored {
    vertex: u32,
    h: f64,
    rim_d: Option<f64>,
    min_dot: f64,
    count: usize,
}

/// Evaluates the square at vertex `c` with half-size `half`; `None` if it is not planar enough.
fn evaluate(
    desc: &MeshDescriptors,
    tree: &ImmutableKdTree<f64, 3>,
    c: u32,
    half: f64,
    opts: &XrfOptions,
) -> Option<(f64, f64, usize)> {
    let pc = desc.positions_cm[c as usize];
    let n = desc.normals[c as usize];
    if n.norm_squared() < 0.5 {
        return None;
    }
    let (tx, ty) = tangent_frame(&n);
    let r = 1.5 * half;
    let near = tree
        .query(&[pc.x, pc.y, pc.z])
        .within::<SquaredEuclidean<f64>>(r * r)
        .exclusive_boundaries()
        .unsorted()
        .execute();
    let max_h = opts.max_height_factor.map(|f| f * half);
    let (mut sum_h, mut sum_d, mut min_d, mut count) = (0.0, 0.0, f64::INFINITY, 0usize);
    for it in near {
        let j = it.item as usize;
        let d = desc.positions_cm[j] - pc;
        if d.dot(&tx).abs() > half || d.dot(&ty).abs() > half {
            continue;
        }
        if let Some(mh) = max_h {
            if d.dot(&n).abs() > mh {
                continue;
            }
        }
        let dot = desc.normals[j].dot(&n);
        min_d = min_d.min(dot);
        sum_d += dot;
        sum_h += desc.curvature_local[j];
        count += 1;
    }
    if count == 0 || min_d < opts.min_normal_dot {
        return None;
    }
    let k = count as f64;
    let h = sum_h / k
        + opts.weight_normal * (1.0 - sum_d / k)
        + opts.weight_concavity * desc.concavity[c as usize];
    Some((h, min_d, count))
}

/// Runs the scale schedule and returns up to `n_points` non-overlapping squares, all at one
/// scale, best first. `excluded` points (cm) are kept at the centre gap too.
pub fn select_xrf(
    desc: &MeshDescriptors,
    tree: &ImmutableKdTree<f64, 3>,
    cands: &[u32],
    rim: &RimMap,
    excluded: &[Point3<f64>],
    opts: &XrfOptions,
) -> Vec<XrfTarget> {
    let rim_d: Vec<Option<f64>> = cands
        .par_iter()
        .map(|&c| rim.distance(&desc.positions_cm[c as usize]))
        .collect();
    let mut best: Vec<XrfTarget> = Vec::new();
    for &scale in &opts.scales {
        let half = 0.5 * scale;
        let gap = 3.0 * scale;
        let scored: Vec<Scored> = cands
            .par_iter()
            .zip(&rim_d)
            .filter_map(|(&c, &rd)| {
                evaluate(desc, tree, c, half, opts).map(|(h, min_dot, count)| Scored {
                    vertex: c,
                    h,
                    rim_d: rd,
                    min_dot,
                    count,
                })
            })
            .collect();
        if scored.is_empty() {
            continue;
        }
        let h_lo = scored.iter().map(|s| s.h).fold(f64::INFINITY, f64::min);
        let h_hi = scored.iter().map(|s| s.h).fold(f64::NEG_INFINITY, f64::max);
        let h_rng = (h_hi - h_lo).max(1e-9);
        let score_of = |s: &Scored| {
            let rim_def = s
                .rim_d
                .map_or(0.0, |d| (1.0 - d / opts.min_rim_dist_cm).max(0.0));
            (s.h - h_lo) / h_rng + opts.weight_rim * rim_def
        };
        let unsafe_of = |s: &Scored| {
            opts.rim_policy == RimPolicy::SafeFirst
                && s.rim_d.is_some_and(|d| d < opts.min_rim_dist_cm)
        };
        let mut order: Vec<(bool, f64, usize)> = scored
            .iter()
            .enumerate()
            .map(|(i, s)| (unsafe_of(s), score_of(s), i))
            .collect();
        // Stable on candidate order for ties, as the reference.
        order.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut chosen: Vec<XrfTarget> = Vec::new();
        for (_, score, i) in order {
            if chosen.len() >= opts.n_points {
                break;
            }
            let s = &scored[i];
            let p = desc.positions_cm[s.vertex as usize];
            let clash = chosen.iter().any(|t| (t.point_cm - p).norm() < gap)
                || excluded.iter().any(|e| (e - p).norm() < gap);
            if clash {
                continue;
            }
            let n = desc.normals[s.vertex as usize];
            let (tx, ty) = tangent_frame(&n);
            chosen.push(XrfTarget {
                rank: chosen.len() + 1,
                vertex: s.vertex,
                point_cm: p,
                normal: n,
                half_size: half,
                h: s.h,
                rim_dist_cm: s.rim_d,
                score,
                min_normal_dot: s.min_dot,
                footprint_vertices: s.count,
                tangent_x: tx,
                tangent_y: ty,
            });
        }
        if chosen.len() > best.len() {
            best = chosen;
        }
        if best.len() >= opts.n_points {
            break;
        }
    }
    best
}

/// Brute-force footprint check (for tests and reports): the smallest normal agreement over every
/// vertex inside the square of `target`, with the same membership rule as the selection.
pub fn footprint_min_dot(
    desc: &MeshDescriptors,
    target: &XrfTarget,
    max_height_factor: Option<f64>,
) -> f64 {
    let (half, pc, n) = (target.half_size, target.point_cm, target.normal);
    let mut min_d = f64::INFINITY;
    for (j, p) in desc.positions_cm.iter().enumerate() {
        let d = p - pc;
        if d.norm_squared() >= (1.5 * half).powi(2) {
            continue;
        }
        if d.dot(&target.tangent_x).abs() > half || d.dot(&target.tangent_y).abs() > half {
            continue;
        }
        if max_height_factor.is_some_and(|f| d.dot(&n).abs() > f * half) {
            continue;
        }
        min_d = min_d.min(desc.normals[j].dot(&n));
    }
    min_d
}
