//! Source-view selection and depth ranges per reference view, from the sparse points two views
//! share (OpenMVS's scoring: triangulation angle and footprint similarity), or from the camera
//! geometry alone when the scene has no points.

use nalgebra::Vector3;

use crate::{Scene, View};

/// Options of view selection.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSelectionOptions {
    /// Number of source views per reference view (OpenMVS `--number-views`, default 5).
    pub num_sources: usize,
    /// Triangulation angle (degrees) below which a shared point counts for less (OpenMVS: 10).
    pub optimal_angle_deg: f64,
    /// Source views whose median angle with the reference is below this are dropped (degrees).
    pub min_angle_deg: f64,
    /// ... or above this (degrees).
    pub max_angle_deg: f64,
    /// Minimum number of shared sparse points for a source view.
    pub min_shared_points: usize,
}

impl Default for ViewSelectionOptions {
    fn default() -> Self {
        Self {
            num_sources: 5,
            optimal_angle_deg: 10.0,
            min_angle_deg: 2.0,
            max_angle_deg: 60.0,
            min_shared_points: 10,
        }
    }
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let c = a.dot(b) / (a.norm() * b.norm()).max(1e-300);
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Source views for `reference`, best first.
pub fn select_sources(
    scene: &Scene,
    reference: usize,
    options: &ViewSelectionOptions,
) -> Vec<usize> {
    let n = scene.views.len();
    let ref_view = &scene.views[reference];
    let ref_centre = ref_view.centre_in_world();
    let mut scores = vec![0.0f64; n];
    let mut angles: Vec<Vec<f64>> = vec![Vec::new(); n];
    if !scene.points.is_empty() {
        for p in &scene.points {
            if !p.views.contains(&(reference as u32)) {
                continue;
            }
            let x = p.position_in_world;
            let ref_ray = ref_centre - x;
            let ref_footprint = ref_ray.norm() / ref_view.camera.fx;
            for &j in &p.views {
                let j = j as usize;
                if j == reference {
                    continue;
                }
                let view = &scene.views[j];
                let ray = view.centre_in_world() - x;
                let angle = angle_deg(&ref_ray, &ray);
                angles[j].push(angle);
                let w_angle = (angle / options.optimal_angle_deg).min(1.0).powf(1.5);
                // Footprint ratio: prefer sources that see the point at a similar scale.
                let ratio = ref_footprint / (ray.norm() / view.camera.fx).max(1e-300);
                let w_scale = if ratio >= 2.0 {
                    2.0 / ratio
                } else if ratio >= 1.0 {
                    1.0
                } else {
                    ratio * ratio
                };
                scores[j] += w_angle * w_scale;
            }
        }
        let mut candidates: Vec<usize> = (0..n)
            .filter(|&j| {
                if j == reference || angles[j].len() < options.min_shared_points {
                    return false;
                }
                let a = &mut angles[j].clone();
                a.sort_by(|x, y| x.total_cmp(y));
                let median = a[a.len() / 2];
                median >= options.min_angle_deg && median <= options.max_angle_deg
            })
            .collect();
        candidates.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        candidates.truncate(options.num_sources);
        return candidates;
    }
    select_sources_by_geometry(&scene.views, reference, options)
}

/// Without sparse points: sources whose optical axes make an angle within the allowed range,
/// closest to twice the optimal angle first (a moderate baseline), ties broken by distance.
fn select_sources_by_geometry(
    views: &[View],
    reference: usize,
    options: &ViewSelectionOptions,
) -> Vec<usize> {
    let ref_axis = views[reference].axis_in_world();
    let target = 2.0 * options.optimal_angle_deg;
    let mut candidates: Vec<(f64, usize)> = views
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != reference)
        .filter_map(|(j, v)| {
            let a = angle_deg(&ref_axis, &v.axis_in_world());
            (a >= options.min_angle_deg && a <= options.max_angle_deg)
                .then_some(((a - target).abs(), j))
        })
        .collect();
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    candidates
        .into_iter()
        .take(options.num_sources)
        .map(|(_, j)| j)
        .collect()
}

/// Depth range of `reference` from the depths of its sparse points (1 % and 99 % quantiles,
/// widened by 25 % / 40 % as COLMAP does), or `None` when it sees fewer than 3 points.
pub fn depth_range_from_points(scene: &Scene, reference: usize) -> Option<(f64, f64)> {
    let view = &scene.views[reference];
    let mut depths: Vec<f64> = scene
        .points
        .iter()
        .filter(|p| p.views.contains(&(reference as u32)))
        .map(|p| view.point_in_cam(&p.position_in_world).z)
        .filter(|z| *z > 0.0 && z.is_finite())
        .collect();
    if depths.len() < 3 {
        return None;
    }
    depths.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| depths[((depths.len() - 1) as f64 * f).round() as usize];
    Some((q(0.01) * 0.75, q(0.99) * 1.4))
}
