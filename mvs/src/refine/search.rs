//! The photo-consistency search of one vertex: offsets along its normal, each scored by the
//! zero-mean NCC between the reference view's and the other views' samples of the vertex's
//! tangent-plane patch (a (2r+1)^2 grid one reference pixel apart), best offset refined by a
//! parabola through its neighbours' scores.

use nalgebra::{Matrix3, Vector3};

use super::pyramid::GreyLevel;
use crate::Pinhole;

/// One view at one pyramid level.
pub(crate) struct LevelView<'a> {
    pub camera: Pinhole,
    pub rotation_cam_from_world: Matrix3<f64>,
    pub translation_cam_from_world: Vector3<f64>,
    pub image: &'a GreyLevel,
}

/// The search's parameters at one level.
pub(crate) struct Search<'a> {
    pub views: &'a [LevelView<'a>],
    /// Patch radius r in samples.
    pub patch_radius: i32,
    /// Offsets on each side of the vertex.
    pub steps: i32,
    /// Search range in reference pixels of this level ...
    pub search_pixels: f64,
    /// ... but at most this many local edge lengths.
    pub max_move_edges: f64,
    /// Best scores below this give no move.
    pub min_score: f64,
}

/// The outcome for one vertex.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Found {
    /// Signed distance along the normal to the most photo-consistent position.
    pub offset: f64,
    /// 0 (no evidence) .. 1 (a perfect match there).
    pub confidence: f64,
    /// The score at the vertex itself (NaN where it could not be scored).
    pub score_here: f64,
}

/// Buffers of one thread.
#[derive(Default)]
pub(crate) struct Scratch {
    reference: Vec<f32>,
    other: Vec<f32>,
    scores: Vec<f64>,
}

/// Per-sample variance of the reference patch below this (grey levels squared): too little
/// texture for the score to mean anything.
const MIN_VARIANCE: f32 = 4.0;

impl Search<'_> {
    /// Searches vertex `p` with unit normal `n`, mean edge length `edge`, along the views
    /// `seen_by` (best first; at least two).
    pub fn vertex(
        &self,
        p: &Vector3<f64>,
        n: &Vector3<f64>,
        edge: f64,
        seen_by: &[u32],
        scratch: &mut Scratch,
    ) -> Found {
        let none = Found {
            score_here: f64::NAN,
            ..Found::default()
        };
        if seen_by.len() < 2 {
            return none;
        }
        let reference = &self.views[seen_by[0] as usize];
        let p_in_ref = reference.rotation_cam_from_world * p + reference.translation_cam_from_world;
        if p_in_ref.z <= 0.0 {
            return none;
        }
        // One reference pixel of this level, in world units, at the vertex.
        let pixel = p_in_ref.z / reference.camera.fx;
        // The patch's rows follow the reference image's rows.
        let x_in_world: Vector3<f64> = reference.rotation_cam_from_world.row(0).transpose();
        let Some(t1) = (x_in_world - n * n.dot(&x_in_world)).try_normalize(1e-9) else {
            return none;
        };
        let t2 = n.cross(&t1);
        let range = (self.search_pixels * pixel).min(self.max_move_edges * edge);
        if range.is_nan() || range <= 0.0 {
            return none;
        }
        let delta = range / self.steps as f64;
        scratch.scores.clear();
        for k in -self.steps..=self.steps {
            let q = p + n * (k as f64 * delta);
            let s = self.score(&q, &(t1 * pixel), &(t2 * pixel), seen_by, scratch);
            scratch.scores.push(s);
        }
        let scores = &scratch.scores;
        let score_here = scores[self.steps as usize];
        let Some((best, &s_best)) = scores
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            return none;
        };
        if s_best < self.min_score {
            return Found {
                score_here,
                ..Found::default()
            };
        }
        let mut shift = 0.0;
        if best > 0 && best + 1 < scores.len() {
            let (a, c) = (scores[best - 1], scores[best + 1]);
            let curvature = a - 2.0 * s_best + c;
            if a.is_finite() && c.is_finite() && curvature < 0.0 {
                shift = (0.5 * (a - c) / curvature).clamp(-0.5, 0.5);
            }
        }
        Found {
            offset: ((best as i32 - self.steps) as f64 + shift) * delta,
            confidence: (s_best - self.min_score) / (1.0 - self.min_score),
            score_here,
        }
    }

    /// Mean NCC of the other views against the reference for the patch centred at `q` with
    /// axes `a1`, `a2` (one sample apart); NaN when the reference patch is out of its image
    /// or too flat, or no other view samples it.
    fn score(
        &self,
        q: &Vector3<f64>,
        a1: &Vector3<f64>,
        a2: &Vector3<f64>,
        seen_by: &[u32],
        scratch: &mut Scratch,
    ) -> f64 {
        let reference = &self.views[seen_by[0] as usize];
        if !self.fill(reference, q, a1, a2, &mut scratch.reference) {
            return f64::NAN;
        }
        let count = scratch.reference.len() as f32;
        let mean = scratch.reference.iter().sum::<f32>() / count;
        let mut var_ref = 0.0f32;
        for x in &mut scratch.reference {
            *x -= mean;
            var_ref += *x * *x;
        }
        if var_ref < MIN_VARIANCE * count {
            return f64::NAN;
        }
        let (mut sum, mut used) = (0.0f64, 0usize);
        for &j in &seen_by[1..] {
            if !self.fill(&self.views[j as usize], q, a1, a2, &mut scratch.other) {
                continue;
            }
            let (mut s, mut s2, mut cross) = (0.0f32, 0.0f32, 0.0f32);
            for (b, a) in scratch.other.iter().zip(&scratch.reference) {
                s += b;
                s2 += b * b;
                cross += b * a;
            }
            let var_other = s2 - s * s / count;
            if var_other < MIN_VARIANCE * count {
                // A flat patch in this view: no evidence either way.
                continue;
            }
            sum += (cross / (var_ref * var_other).sqrt()) as f64;
            used += 1;
        }
        if used == 0 {
            f64::NAN
        } else {
            sum / used as f64
        }
    }

    /// Samples the patch in `view` into `out`; false if a sample falls outside the image or
    /// behind the camera.
    fn fill(
        &self,
        view: &LevelView,
        q: &Vector3<f64>,
        a1: &Vector3<f64>,
        a2: &Vector3<f64>,
        out: &mut Vec<f32>,
    ) -> bool {
        out.clear();
        let r = &view.rotation_cam_from_world;
        let c0 = r * q + view.translation_cam_from_world;
        let (c1, c2) = (r * a1, r * a2);
        let cam = &view.camera;
        let radius = self.patch_radius;
        for b in -radius..=radius {
            let row = c0 + c2 * b as f64;
            for a in -radius..=radius {
                let x = row + c1 * a as f64;
                if x.z <= 0.0 {
                    return false;
                }
                let u = cam.fx * x.x / x.z + cam.cx;
                let v = cam.fy * x.y / x.z + cam.cy;
                match view.image.sample(u, v) {
                    Some(g) => out.push(g),
                    None => return false,
                }
            }
        }
        true
    }
}
