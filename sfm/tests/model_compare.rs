//! Model comparison against the oracle metrics (oracles/*/metrics.json, oracles/README.md).

use std::path::PathBuf;

use sherd_sfm::model::{compare, read_any, read_middlebury, read_strecha, CompareOptions};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

/// Reads `accuracy_vs_gt.<group>.<key>` from a metrics.json without a JSON dependency: the
/// files are pretty-printed with one key per line.
fn metric(json: &str, group: &str, key: &str) -> f64 {
    let acc = json.find("\"accuracy_vs_gt\"").expect("accuracy_vs_gt");
    let start = acc + json[acc..].find(&format!("\"{group}\"")).expect(group);
    let body = &json[start..];
    let k = body.find(&format!("\"{key}\":")).expect(key) + key.len() + 3;
    let rest = body[k..].trim_start();
    let end = rest.find([',', '\n', '}']).unwrap();
    rest[..end].trim().parse().unwrap()
}

fn close(ours: f64, theirs: f64, rel: f64, what: &str) {
    assert!(
        (ours - theirs).abs() <= rel * theirs.abs(),
        "{what}: ours {ours} vs oracle {theirs}"
    );
}

fn check_against_metrics(gt: &sherd_sfm::model::Reconstruction, oracle_dir: &str) {
    let Some(shared) = shared() else { return };
    let dir = shared.join("oracles").join(oracle_dir);
    let json = std::fs::read_to_string(dir.join("metrics.json")).unwrap();
    let model = read_any(&dir).unwrap();
    let c = compare(gt, &model, &CompareOptions::default()).unwrap();
    assert_eq!(
        c.common as f64,
        metric(&json, "accuracy_vs_gt", "registered")
    );
    close(
        c.reference_extent,
        metric(&json, "accuracy_vs_gt", "gt_extent"),
        1e-9,
        "extent",
    );
    close(
        c.alignment.scale,
        metric(&json, "alignment", "scale"),
        1e-6,
        "scale",
    );
    close(
        c.residual_rms,
        metric(&json, "alignment", "residual_rms"),
        1e-4,
        "rms",
    );
    for key in ["mean", "median", "max"] {
        close(
            c.centre_error.get(key),
            metric(&json, "centre_error", key),
            1e-4,
            key,
        );
        close(
            c.centre_error_rel_extent.get(key),
            metric(&json, "centre_error_rel_extent", key),
            1e-4,
            key,
        );
        close(
            c.rotation_error_deg.get(key),
            metric(&json, "rotation_error_deg", key),
            1e-4,
            key,
        );
    }
    close(
        c.mean_stored_reprojection_error_other,
        metric(&json, "structure", "reproj_error_stored_px"),
        1e-9,
        "stored reprojection error",
    );
    close(
        c.reprojection_other.mean,
        metric(&json, "reproj_error_recomputed_px", "mean"),
        1e-3,
        "recomputed reprojection error",
    );
}

trait Get {
    fn get(&self, key: &str) -> f64;
}

impl Get for sherd_sfm::model::ErrorSummary {
    fn get(&self, key: &str) -> f64 {
        match key {
            "mean" => self.mean,
            "median" => self.median,
            _ => self.max,
        }
    }
}

#[test]
fn temple_colmap38_vs_ground_truth_reproduces_metrics() {
    let Some(shared) = shared() else { return };
    let gt = read_middlebury(&shared.join("data/temple_sparse_ring/templeSR_par.txt")).unwrap();
    assert_eq!(gt.num_registered_images(), 16);
    let cam = &gt.cameras.values().next().unwrap().camera;
    assert_eq!((cam.width, cam.height), (640, 480));
    for dir in [
        "temple_sparse_ring/colmap-3.8",
        "temple_sparse_ring/pycolmap-4.2.1",
        "temple_sparse_ring/colmap-3.8-abs_pose_min_num_inliers15",
    ] {
        check_against_metrics(&gt, dir);
    }
}

#[test]
fn fountain_vs_ground_truth_reproduces_metrics() {
    let Some(shared) = shared() else { return };
    let gt = read_strecha(&shared.join("data/fountain_p11/gt_dense_cameras")).unwrap();
    assert_eq!(gt.num_registered_images(), 11);
    assert!(gt.image_by_name("0000.jpg").is_some());
    for dir in ["fountain_p11/colmap-3.8", "fountain_p11/pycolmap-4.2.1"] {
        check_against_metrics(&gt, dir);
    }
}

#[test]
fn sceaux_colmap38_vs_pycolmap42_is_the_same_answer() {
    let Some(shared) = shared() else { return };
    let a = read_any(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let b = read_any(&shared.join("oracles/sceaux_castle/pycolmap-4.2.1")).unwrap();
    let c = compare(&a, &b, &CompareOptions::default()).unwrap();
    assert_eq!(
        (c.registered_reference, c.registered_other, c.common),
        (11, 11, 11)
    );
    // oracles/README.md: "Against COLMAP 3.8: 7.6e-4 of extent, 0.049 deg". Those are the
    // largest errors, with the extent taken as the largest centre-to-centroid distance.
    eprintln!(
        "sceaux: centre max {:.3e} of radius, mean {:.3e} of extent; rotation max {:.4} mean {:.4} deg",
        c.centre_error_rel_radius.max,
        c.centre_error_rel_extent.mean,
        c.rotation_error_deg.max,
        c.rotation_error_deg.mean
    );
    assert!((c.centre_error_rel_radius.max - 7.6e-4).abs() < 0.1e-4);
    assert!((c.rotation_error_deg.max - 0.049).abs() < 0.0005);
    // Within the README's "same answer" bar: 1e-3 of extent and 0.05 deg.
    assert!(c.centre_error_rel_extent.max < 1e-3 && c.rotation_error_deg.max < 0.05);
    // A model compared with itself, renumbered, gives zero error.
    let same = compare(&a, &a, &CompareOptions::default()).unwrap();
    assert!(same.centre_error.max < 1e-9 && same.rotation_error_deg.max < 1e-6);
}

#[test]
fn robust_alignment_ignores_a_corrupted_camera() {
    let Some(shared) = shared() else { return };
    let gt = read_strecha(&shared.join("data/fountain_p11/gt_dense_cameras")).unwrap();
    let mut model = read_any(&shared.join("oracles/fountain_p11/colmap-3.8")).unwrap();
    // Move one camera far away: least squares is pulled off, RANSAC is not.
    let id = *model.images.keys().next().unwrap();
    model
        .images
        .get_mut(&id)
        .unwrap()
        .cam_from_world
        .translation
        .x += 50.0;
    let plain = compare(&gt, &model, &CompareOptions::default()).unwrap();
    let robust_opts = CompareOptions {
        robust: true,
        ..CompareOptions::default()
    };
    let robust = compare(&gt, &model, &robust_opts).unwrap();
    let inliers = robust.per_image.iter().filter(|e| e.inlier).count();
    assert_eq!(inliers, 10);
    let median_plain = plain.centre_error_rel_extent.median;
    let median_robust = robust.centre_error_rel_extent.median;
    assert!(median_robust < 1e-3, "robust median {median_robust}");
    assert!(
        median_plain > 10.0 * median_robust,
        "plain median {median_plain}"
    );
}
