//! The JSON reports of a model (`sherd model info --json`, the Python `Reconstruction.summary`)
//! and of a model comparison (`sherd model compare --json`, `Reconstruction.compare`): one
//! layout each, key for key.

use std::path::Path;

use sherd_sfm::model::{Comparison, ErrorSummary, Reconstruction};

/// Counts and errors of a model (reprojection errors recomputed from its poses and points).
pub fn info_json(rec: &Reconstruction) -> serde_json::Value {
    let reproj = rec.reprojection_stats();
    serde_json::json!({
        "cameras": rec.cameras.len(),
        "images": rec.images.len(),
        "registered_images": rec.num_registered_images(),
        "points3d": rec.points3d.len(),
        "observations": rec.num_observations(),
        "mean_track_length": rec.mean_track_length(),
        "mean_observations_per_image": rec.mean_observations_per_registered_image(),
        "mean_reprojection_error_stored_px": rec.mean_stored_reprojection_error(),
        "reprojection_error_recomputed_px": {
            "mean": reproj.mean, "rms": reproj.rms, "max": reproj.max,
            "num_observations": reproj.num_observations,
        },
        "camera_extent": rec.camera_extent(),
        "rigs": rec.rigs.len(),
        "frames": rec.frames.len(),
    })
}

fn summary_json(s: &ErrorSummary) -> serde_json::Value {
    serde_json::json!({ "mean": s.mean, "median": s.median, "max": s.max })
}

/// The report of a comparison of the model read from `a` (the reference) with the one from
/// `b`; the paths are `null` for models that were not read from a file.
pub fn comparison_json(a: Option<&Path>, b: Option<&Path>, c: &Comparison) -> serde_json::Value {
    let al = &c.alignment;
    let r = al.rotation.to_rotation_matrix();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| r[(i, j)]).collect())
        .collect();
    let path = |p: Option<&Path>| p.map(|p| p.display().to_string());
    serde_json::json!({
        "reference": path(a),
        "other": path(b),
        "num_images_reference": c.num_images_reference,
        "num_images_other": c.num_images_other,
        "registered_reference": c.registered_reference,
        "registered_other": c.registered_other,
        "common": c.common,
        "missing": c.missing,
        "extra": c.extra,
        "reference_extent": c.reference_extent,
        "reference_radius": c.reference_radius,
        "alignment": {
            "scale": al.scale, "R": rows,
            "t": [al.translation.x, al.translation.y, al.translation.z],
            "residual_rms": c.residual_rms,
        },
        "centre_error": summary_json(&c.centre_error),
        "centre_error_rel_extent": summary_json(&c.centre_error_rel_extent),
        "centre_error_rel_radius": summary_json(&c.centre_error_rel_radius),
        "rotation_error_deg": summary_json(&c.rotation_error_deg),
        "reprojection_error_px": {
            "reference_stored": c.mean_stored_reprojection_error_reference,
            "other_stored": c.mean_stored_reprojection_error_other,
            "reference_recomputed": c.reprojection_reference.mean,
            "other_recomputed": c.reprojection_other.mean,
        },
        "per_image": c.per_image.iter().map(|e| serde_json::json!({
            "name": e.name,
            "centre_error": e.centre_error,
            "centre_error_rel_extent": e.centre_error_rel_extent,
            "rotation_error_deg": e.rotation_error_deg,
            "inlier": e.inlier,
        })).collect::<Vec<_>>(),
    })
}
