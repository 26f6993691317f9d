//! Keypoint accuracy against the truth: every track of a reconstruction re-triangulated with the
//! TRUE cameras and reprojected. Its error is what SIFT localisation alone costs (a lower bound of
//! what bundle adjustment can reach), and its mean signed residual exposes a pixel-convention
//! shift between the renderer and the feature detector.

use std::collections::HashMap;

use nalgebra::{Point2, Vector2};
use sherd_sfm::geometry::triangulate_multi_view;
use sherd_sfm::model::Reconstruction;
use sherd_synth::{Silhouette, SynthView};

/// Reprojection statistics of tracks triangulated with the true cameras.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrueTrackStats {
    pub tracks: usize,
    pub observations: usize,
    pub mean_px: f64,
    pub median_px: f64,
    pub rms_px: f64,
    /// RMS error of observations within 3 px of the silhouette, and how many there are.
    pub silhouette_rms_px: f64,
    pub silhouette_observations: usize,
    /// RMS error of the other observations.
    pub interior_rms_px: f64,
    /// Mean of (observed - projected), pixels: near zero unless the conventions disagree.
    pub mean_signed_px: Vector2<f64>,
}

/// `ours` moved into the truth's frame: every image of a scene view gets its true pose, every
/// track is re-triangulated with the true cameras (tracks that cannot be are dropped).
pub fn with_true_cameras(views: &[SynthView], ours: &Reconstruction) -> Reconstruction {
    let view_of: HashMap<String, usize> = views
        .iter()
        .enumerate()
        .map(|(i, v)| (super::stages::image_file_name(&v.name), i))
        .collect();
    let mut out = ours.clone();
    for image in out.images.values_mut() {
        if let Some(&v) = view_of.get(&image.name) {
            image.cam_from_world = views[v].cam_from_world;
        }
    }
    let mut drop = Vec::new();
    for (id, point) in out.points3d.iter_mut() {
        let (cams_from_world, points): (Vec<_>, Vec<_>) = point
            .track
            .iter()
            .filter_map(|e| {
                let image = ours.images.get(&e.image_id)?;
                let xy = image.points2d.get(e.point2d_idx as usize)?.xy;
                let view = &views[*view_of.get(&image.name)?];
                Some((
                    view.cam_from_world.to_matrix3x4(),
                    view.camera.cam_from_img(xy).coords,
                ))
            })
            .unzip();
        match triangulate_multi_view(&cams_from_world, &points) {
            Some(x) => point.xyz = x.into(),
            None => drop.push(*id),
        }
    }
    for id in drop {
        out.points3d.remove(&id);
        for image in out.images.values_mut() {
            for p in &mut image.points2d {
                if p.point3d_id == Some(id) {
                    p.point3d_id = None;
                }
            }
        }
    }
    out
}

/// Tracks of `ours` (matched to the views by image name) against the true cameras;
/// `silhouettes[i]` is view i's (for the silhouette / interior split).
pub fn true_track_stats(
    views: &[SynthView],
    silhouettes: &[Silhouette],
    ours: &Reconstruction,
) -> TrueTrackStats {
    let view_of: HashMap<String, usize> = views
        .iter()
        .enumerate()
        .map(|(i, v)| (super::stages::image_file_name(&v.name), i))
        .collect();
    let mut errors = Vec::new();
    let mut signed = Vector2::zeros();
    let (mut sil, mut inner) = ((0.0, 0usize), (0.0, 0usize));
    let mut tracks = 0usize;
    for point in ours.points3d.values() {
        let observed: Vec<(usize, Point2<f64>)> = point
            .track
            .iter()
            .filter_map(|e| {
                let image = ours.images.get(&e.image_id)?;
                let xy = image.points2d.get(e.point2d_idx as usize)?.xy;
                Some((*view_of.get(&image.name)?, xy))
            })
            .collect();
        if observed.len() < 2 {
            continue;
        }
        let (cams_from_world, points): (Vec<_>, Vec<_>) = observed
            .iter()
            .map(|&(v, xy)| {
                let view = &views[v];
                (
                    view.cam_from_world.to_matrix3x4(),
                    view.camera.cam_from_img(xy).coords,
                )
            })
            .unzip();
        let Some(x) = triangulate_multi_view(&cams_from_world, &points) else {
            continue;
        };
        tracks += 1;
        for &(v, xy) in &observed {
            let view = &views[v];
            let in_cam = view.cam_from_world.transform_point(&x.into());
            if let Some(px) = view.camera.project(&in_cam.coords) {
                let d = xy - px;
                errors.push(d.norm());
                let near = silhouettes
                    .get(v)
                    .is_none_or(|s| s.near_background(xy.x.floor() as i64, xy.y.floor() as i64, 3));
                let acc = if near { &mut sil } else { &mut inner };
                acc.0 += d.norm_squared();
                acc.1 += 1;
                signed += d;
            }
        }
    }
    if errors.is_empty() {
        return TrueTrackStats::default();
    }
    let n = errors.len();
    let mean_px = errors.iter().sum::<f64>() / n as f64;
    let rms_px = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    errors.sort_by(f64::total_cmp);
    TrueTrackStats {
        tracks,
        observations: n,
        mean_px,
        median_px: errors[n / 2],
        rms_px,
        silhouette_rms_px: (sil.0 / sil.1.max(1) as f64).sqrt(),
        silhouette_observations: sil.1,
        interior_rms_px: (inner.0 / inner.1.max(1) as f64).sqrt(),
        mean_signed_px: signed / n as f64,
    }
}
