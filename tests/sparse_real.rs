//! The whole sparse chain (our SIFT, matching, verification, mapper) on real data, against
//! COLMAP 3.8 and the ground-truth cameras: the defaults (principal point refined last when it
//! pays) against the truth, and `--colmap-compatible` against COLMAP.

use std::path::{Path, PathBuf};

use sherd::pipeline::sparse::{default_camera, run_sparse, SparseImage, SparseOptions};
use sherd_sfm::mapper::{MapperOptions, PrincipalPointRefinement};
use sherd_sfm::model::{compare, read_middlebury, read_model, CompareOptions, Reconstruction};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn sparse(dir: &Path, ext: &str) -> Reconstruction {
    sparse_with(dir, ext, None, &SparseOptions::default())
}

/// `sherd sparse --colmap-compatible`: COLMAP's mapper and SIFT threshold.
fn colmap_compatible() -> SparseOptions {
    SparseOptions {
        mapper: MapperOptions::colmap(),
        extraction: sherd_sift::SiftExtractionOptions::colmap(),
        ..SparseOptions::default()
    }
}

/// The principal point of the model's first camera.
fn principal_point(rec: &Reconstruction) -> [f64; 2] {
    let params = &rec.cameras.values().next().unwrap().camera.params;
    [params[1], params[2]]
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
fn sceaux_colmap_compatible_matches_colmap() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/sceaux_castle/images");
    let ours = sparse_with(&data, "JPG", None, &colmap_compatible());
    let colmap = read_model(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let cmp = compare(&colmap, &ours, &CompareOptions::default()).unwrap();
    let reproj = ours.reprojection_stats().mean;
    eprintln!(
        "sceaux, colmap-compatible: {}/11, {:.3} px, centres max {:.2e} of extent, rotation max {:.3} deg",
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

/// Sceaux has no ground truth, and its principal point is measurably off the centre (the cost
/// drop is hundreds of times the noise): the default refines it to about (741, 549) of the
/// centre's (708, 532), and its rotations turn by about atan(37 px / f) = 1.4 deg away from
/// COLMAP's model, whose point is held. So the bar above holds for `--colmap-compatible`, and
/// the default is checked against COLMAP's model in two parts: freed (COLMAP's tracks, our BA),
/// COLMAP's model puts the point within a few pixels of ours, (741, 546); with its point set
/// to ours (and held), COLMAP's model matches ours within the bar above.
#[test]
fn sceaux_default_agrees_with_colmap_s_model_at_its_principal_point() {
    use sherd_sfm::ba::{adjust_reconstruction, BundleOptions};
    let Some(shared) = shared() else { return };
    let ours = sparse(&shared.join("data/sceaux_castle/images"), "JPG");
    let colmap = read_model(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let mut freed = colmap.clone();
    let ba = BundleOptions {
        refine_principal_point: true,
        ..Default::default()
    };
    adjust_reconstruction(&mut freed, &ba).unwrap();
    let (pp, freed_pp) = (principal_point(&ours), principal_point(&freed));
    let mut at_ours = colmap;
    for record in at_ours.cameras.values_mut() {
        record.camera.params[1..3].copy_from_slice(&pp);
    }
    adjust_reconstruction(&mut at_ours, &BundleOptions::default()).unwrap();
    let cmp = compare(&at_ours, &ours, &CompareOptions::default()).unwrap();
    let reproj = ours.reprojection_stats().mean;
    eprintln!(
        "sceaux, default: {}/11, {reproj:.3} px, principal point {pp:.1?} (COLMAP's model freed: {freed_pp:.1?}); against COLMAP's model at ours: centres max {:.2e} of extent, rotation max {:.3} deg",
        ours.num_registered_images(),
        cmp.centre_error_rel_extent.max,
        cmp.rotation_error_deg.max
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!(reproj <= 0.45, "{reproj}");
    assert!((pp[0] - freed_pp[0]).hypot(pp[1] - freed_pp[1]) < 8.0);
    assert!(cmp.centre_error_rel_extent.max < 1e-3);
    assert!(cmp.rotation_error_deg.max < 0.1);
}

/// Mean rotation (deg) and centre error (of the extent) of a model against temple's truth.
fn temple_errors(gt: &Reconstruction, ours: &Reconstruction) -> (f64, f64) {
    let cmp = compare(gt, ours, &CompareOptions::default()).unwrap();
    (
        cmp.rotation_error_deg.mean,
        cmp.centre_error_rel_extent.mean,
    )
}

#[test]
fn temple_registers_all_sixteen_with_default_options() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let ours = sparse(&data, "png");
    let gt = read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    let (rotation, centre) = temple_errors(&gt, &ours);
    let pp = principal_point(&ours);
    eprintln!(
        "temple: {}/16, rotation mean {rotation:.3} deg, centres mean {centre:.2e} of extent, principal point {pp:.1?}",
        ours.num_registered_images(),
    );
    // COLMAP 3.8 and pycolmap 4.2.1 register 13 with default options (the relaxed round).
    assert_eq!(ours.num_registered_images(), 16);
    // The default refines the principal point last (the true one is 19 px off the centre):
    // at least as good as `--principal-point final`, the accurate setting before it was the
    // default, and far better than the point held.
    let mut opts = SparseOptions::default();
    opts.mapper.ba_refine_principal_point = PrincipalPointRefinement::Final;
    let (rotation_final, centre_final) =
        temple_errors(&gt, &sparse_with(&data, "png", None, &opts));
    opts.mapper.ba_refine_principal_point = PrincipalPointRefinement::Fixed;
    let (rotation_held, centre_held) = temple_errors(&gt, &sparse_with(&data, "png", None, &opts));
    eprintln!(
        "temple, principal point refined last: {rotation_final:.3} deg, {centre_final:.2e}; held: {rotation_held:.3} deg, {centre_held:.2e}"
    );
    assert!(rotation <= rotation_final && centre <= centre_final);
    assert!(rotation < 0.6 * rotation_held && centre < centre_held);
    assert!(rotation < 0.4, "{rotation}");
}

/// `--colmap-compatible` loses the three images COLMAP loses (no relaxed round) and is as
/// accurate as COLMAP on the rest.
#[test]
fn temple_colmap_compatible_registers_colmap_s_thirteen() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let ours = sparse_with(&data, "png", None, &colmap_compatible());
    let gt = read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    let (rotation, centre) = temple_errors(&gt, &ours);
    let (colmap_rotation, colmap_centre, names) = colmap_temple(&shared, "colmap-3.8");
    let mut ours_names: Vec<String> = ours.registered_images().map(|i| i.name.clone()).collect();
    let mut names = names;
    ours_names.sort();
    names.sort();
    eprintln!(
        "temple, colmap-compatible: {}/16, rotation mean {rotation:.3} deg, centres mean {centre:.2e}; COLMAP 3.8 ({} images): {colmap_rotation:.3} deg, {colmap_centre:.2e}",
        ours.num_registered_images(),
        names.len()
    );
    assert_eq!(ours_names, names);
    assert_eq!(principal_point(&ours), [320.0, 240.0]);
    assert!(centre <= colmap_centre);
    assert!(rotation < colmap_rotation + 0.05);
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

/// Uncalibrated (COLMAP's initial camera), the default finds fountain's principal point, 15-20
/// px off the centre, within a few px of the published K's, and the rotations come within 0.07
/// deg of the truth (0.485 deg with the point held, as COLMAP's 0.48).
#[test]
fn fountain_default_finds_the_principal_point() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/fountain_p11");
    let ours = sparse(&data.join("images"), "jpg");
    let gt = sherd_sfm::model::read_strecha(&data.join("gt_dense_cameras")).unwrap();
    let cmp = compare(&gt, &ours, &CompareOptions::default()).unwrap();
    let pp = principal_point(&ours);
    let published = [1520.69, 1006.81];
    eprintln!(
        "fountain, defaults: {}/11, rotation mean {:.4} deg, centres mean {:.2e} of extent, principal point {pp:.1?} (published K: {published:?})",
        ours.num_registered_images(),
        cmp.rotation_error_deg.mean,
        cmp.centre_error_rel_extent.mean
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!((pp[0] - published[0]).hypot(pp[1] - published[1]) < 5.0);
    // `--principal-point final` gave 0.0645 deg and 1.81e-4 before it was the default.
    assert!(cmp.rotation_error_deg.mean < 0.07);
    assert!(cmp.centre_error_rel_extent.mean < 2e-4);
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
fn temple_defaults_beat_colmap_on_its_images() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let ours = sparse(&data, "png");
    let gt = read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    assert_eq!(ours.num_registered_images(), 16);
    let camera = &ours.cameras.values().next().unwrap().camera;
    eprintln!("temple, defaults: camera {:?}", camera.params);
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
