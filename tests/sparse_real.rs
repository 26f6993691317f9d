//! The whole sparse chain (our SIFT, matching, verification, mapper) on real data, against
//! COLMAP 3.8 and the ground-truth cameras.

use std::path::{Path, PathBuf};

use sherd::pipeline::sparse::{default_camera, run_sparse, SparseImage, SparseOptions};
use sherd_sfm::mapper::PrincipalPointRefinement;
use sherd_sfm::model::{compare, read_middlebury, read_model, CompareOptions, Reconstruction};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn sparse(dir: &Path, ext: &str) -> Reconstruction {
    sparse_with(dir, ext, None, &SparseOptions::default())
}

fn sparse_with(
    dir: &Path,
    ext: &str,
    camera: Option<sherd_raster::Camera>,
    opts: &SparseOptions,
) -> Reconstruction {
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    paths.sort();
    let images: Vec<SparseImage> = paths.iter().map(SparseImage::from_path).collect();
    let camera = camera.unwrap_or_else(|| {
        let (w, h) = images[0].dimensions().unwrap();
        default_camera(w, h)
    });
    run_sparse(&images, &camera, opts).unwrap().reconstruction
}

#[test]
fn sceaux_matches_colmap() {
    let Some(shared) = shared() else { return };
    let ours = sparse(&shared.join("data/sceaux_castle/images"), "JPG");
    let colmap = read_model(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let cmp = compare(&colmap, &ours, &CompareOptions::default()).unwrap();
    let reproj = ours.reprojection_stats().mean;
    eprintln!(
        "sceaux: {}/11, {:.3} px, centres max {:.2e} of extent, rotation max {:.3} deg",
        ours.num_registered_images(),
        reproj,
        cmp.centre_error_rel_extent.max,
        cmp.rotation_error_deg.max
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!(reproj <= 0.45, "{reproj}");
    assert!(cmp.centre_error_rel_extent.max < 1e-3);
    assert!(cmp.rotation_error_deg.max < 0.1);
}

#[test]
fn temple_registers_all_sixteen_with_default_options() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let ours = sparse(&data, "png");
    let gt = read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    let cmp = compare(&gt, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "temple: {}/16, rotation mean {:.3} deg, centres mean {:.2e} of extent",
        ours.num_registered_images(),
        cmp.rotation_error_deg.mean,
        cmp.centre_error_rel_extent.mean
    );
    // COLMAP 3.8 and pycolmap 4.2.1 register 13 with default options.
    assert_eq!(ours.num_registered_images(), 16);
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(shared.join("oracles/temple_sparse_ring/colmap-3.8/metrics.json"))
            .unwrap(),
    )
    .unwrap();
    let colmap = &metrics["accuracy_vs_gt"];
    let colmap_rotation = colmap["rotation_error_deg"]["mean"].as_f64().unwrap();
    let colmap_centre = colmap["centre_error_rel_extent"]["mean"].as_f64().unwrap();
    eprintln!("temple, COLMAP 3.8 (13 images): rotation mean {colmap_rotation:.3} deg, centres mean {colmap_centre:.2e}");
    // Centres: better than COLMAP's. Rotation: within 0.05 deg of it (ours 0.827 vs 0.793;
    // both are dominated by the principal point held at the centre, 19 px from the true one).
    assert!(cmp.centre_error_rel_extent.mean <= colmap_centre);
    assert!(cmp.rotation_error_deg.mean < colmap_rotation + 0.05);
}

#[test]
fn fountain_with_known_intrinsics_matches_the_ground_truth() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/fountain_p11");
    // The published K (images/K.txt), held fixed: COLMAP so reaches 0.030 deg and 1.7e-4.
    let camera = sherd_raster::Camera::new(
        sherd_raster::CameraModelId::Pinhole,
        3072,
        2048,
        vec![2759.48, 2764.16, 1520.69, 1006.81],
    )
    .unwrap();
    let mut opts = SparseOptions {
        calibrated: true,
        ..SparseOptions::default()
    };
    opts.mapper.ba_refine_focal_length = false;
    opts.mapper.ba_refine_extra_params = false;
    let ours = sparse_with(&data.join("images"), "jpg", Some(camera), &opts);
    let gt = sherd_sfm::model::read_strecha(&data.join("gt_dense_cameras")).unwrap();
    let cmp = compare(&gt, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "fountain, known K: {}/11, rotation mean {:.4} deg, centres mean {:.2e} of extent",
        ours.num_registered_images(),
        cmp.rotation_error_deg.mean,
        cmp.centre_error_rel_extent.mean
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!(cmp.rotation_error_deg.mean < 0.045);
    assert!(cmp.centre_error_rel_extent.mean < 3e-4);
}

/// Mean rotation (deg) and centre error (of the extent) of COLMAP's model in `oracle`, from its
/// metrics.json, and the names of the images it registered.
fn colmap_temple(shared: &Path, oracle: &str) -> (f64, f64, Vec<String>) {
    let dir = shared.join("oracles/temple_sparse_ring").join(oracle);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let accuracy = &metrics["accuracy_vs_gt"];
    let model = read_model(&dir).unwrap();
    (
        accuracy["rotation_error_deg"]["mean"].as_f64().unwrap(),
        accuracy["centre_error_rel_extent"]["mean"]
            .as_f64()
            .unwrap(),
        model.registered_images().map(|i| i.name.clone()).collect(),
    )
}

#[test]
fn temple_with_the_principal_point_refined_last_beats_colmap() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let mut opts = SparseOptions::default();
    opts.mapper.ba_refine_principal_point = PrincipalPointRefinement::Final;
    let ours = sparse_with(&data, "png", None, &opts);
    let gt = read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    assert_eq!(ours.num_registered_images(), 16);
    let camera = &ours.cameras.values().next().unwrap().camera;
    eprintln!(
        "temple, principal point refined last: camera {:?}",
        camera.params
    );
    // Against both COLMAP 3.8 runs, each on the images it registered (default options: 13;
    // abs_pose_min_num_inliers 15: all 16), aligned on those images only.
    for oracle in ["colmap-3.8", "colmap-3.8-abs_pose_min_num_inliers15"] {
        let (rotation, centre, names) = colmap_temple(&shared, oracle);
        let mut same = ours.clone();
        for image in same.images.values_mut() {
            image.registered &= names.contains(&image.name);
        }
        let cmp = compare(&gt, &same, &CompareOptions::default()).unwrap();
        eprintln!(
            "temple vs {oracle} on its {} images: ours rotation mean {:.3} deg, centres mean {:.3e}; COLMAP {rotation:.3} deg, {centre:.3e}",
            names.len(),
            cmp.rotation_error_deg.mean,
            cmp.centre_error_rel_extent.mean
        );
        assert_eq!(cmp.common, names.len());
        assert!(cmp.rotation_error_deg.mean <= rotation);
        assert!(cmp.centre_error_rel_extent.mean <= centre);
    }
}
