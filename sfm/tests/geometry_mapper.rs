//! Incremental mapper on real data: COLMAP 3.8's own database (keypoints and verified matches)
//! of Sceaux castle and temple, compared with COLMAP 3.8's reconstruction of the same input
//! (COLMAP's mapper options, [`MapperOptions::colmap`]), and the default (principal point refined
//! last) with COLMAP's model refined with the point free.

use sherd_sfm::database::Database;
use sherd_sfm::mapper::{input_from_database, run_mapper, MapperOptions};
use sherd_sfm::model::{compare, read_model, CompareOptions};

fn run(
    dataset: &str,
    options: &MapperOptions,
) -> Option<(
    sherd_sfm::model::Reconstruction,
    sherd_sfm::model::Reconstruction,
)> {
    let rel = format!("oracles/{dataset}/colmap-3.8/database.db");
    let dir = sherd_testkit::shared(&rel)?.join("oracles").join(dataset);
    let db_path = dir.join("colmap-3.8/database.db");
    let db = Database::open_read_only(&db_path).unwrap();
    let input = input_from_database(&db).unwrap();
    let result = run_mapper(&input, options).unwrap();
    let reference = read_model(&dir.join("colmap-3.8")).unwrap();
    Some((result.reconstruction, reference))
}

#[test]
fn sceaux_registers_all_images_like_colmap() {
    let Some((ours, reference)) = run("sceaux_castle", &MapperOptions::colmap()) else {
        return;
    };
    let bundle = sherd_sfm::ba::ReconstructionBundle::new(&ours).unwrap();
    let reprojection = bundle.problem.mean_reprojection_error();
    let cmp = compare(&reference, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "sceaux: {}/{} registered, {} points, {} observations, mean reprojection {:.3} px, centre error max {:.2e} of extent, rotation max {:.3} deg",
        ours.num_registered_images(),
        ours.images.len(),
        ours.points3d.len(),
        bundle.problem.observations.len(),
        reprojection,
        cmp.centre_error_rel_extent.max,
        cmp.rotation_error_deg.max
    );
    let camera = &ours.cameras.values().next().unwrap().camera;
    eprintln!(
        "sceaux camera: f = {:.1}, k = {:.4} (COLMAP 3.8: f = 1486.5, k = -0.156)",
        camera.params[0], camera.params[3]
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!(reprojection <= 0.45, "mean reprojection {reprojection}");
    // The bar: camera centres within 1e-3 of the extent of COLMAP 3.8's.
    assert!(
        cmp.centre_error_rel_extent.max < 1e-3,
        "{:e}",
        cmp.centre_error_rel_extent.max
    );
}

/// The default refines Sceaux's principal point to about (744, 542) of the centre's (708, 532),
/// turning every rotation by about atan(37 px / f) = 1.4 deg from COLMAP's model, whose point
/// is held. Two checks against COLMAP instead: COLMAP's own model with the point freed (its
/// tracks, our BA) puts it within a few pixels of ours, (741, 546) (the point is the least
/// constrained parameter: each pixel of it turns the rotations by 0.04 deg); and with its point
/// set to ours (and held), COLMAP's model matches ours within the bar above.
#[test]
fn sceaux_default_agrees_with_colmap_s_model_at_its_principal_point() {
    use sherd_sfm::ba::{adjust_reconstruction, BundleOptions};
    let Some((ours, reference)) = run("sceaux_castle", &MapperOptions::default()) else {
        return;
    };
    let pp = |rec: &sherd_sfm::model::Reconstruction| {
        let p = &rec.cameras.values().next().unwrap().camera.params;
        [p[1], p[2]]
    };
    let mut freed = reference.clone();
    let ba = BundleOptions {
        refine_principal_point: true,
        ..Default::default()
    };
    adjust_reconstruction(&mut freed, &ba).unwrap();
    let mut at_ours = reference;
    for record in at_ours.cameras.values_mut() {
        record.camera.params[1..3].copy_from_slice(&pp(&ours));
    }
    adjust_reconstruction(&mut at_ours, &BundleOptions::default()).unwrap();
    let (ours_pp, freed_pp) = (pp(&ours), pp(&freed));
    let cmp = compare(&at_ours, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "sceaux, default: principal point {ours_pp:.1?} (COLMAP's model freed: {freed_pp:.1?}); against COLMAP's model at ours: centre error max {:.2e} of extent, rotation max {:.3} deg",
        cmp.centre_error_rel_extent.max, cmp.rotation_error_deg.max
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!((ours_pp[0] - freed_pp[0]).hypot(ours_pp[1] - freed_pp[1]) < 8.0);
    assert!(cmp.centre_error_rel_extent.max < 1e-3);
    // Not a bar above (COLMAP's options: 0.11 deg against COLMAP's model); here 0.12 deg.
    assert!(cmp.rotation_error_deg.max < 0.15);
}

/// The whole sparse chain on temple: our SIFT, exhaustive matching, our two-view verification
/// (uncalibrated, as COLMAP without EXIF focal), then the mapper with
/// `abs_pose_min_num_inliers = 15` (the setting under which COLMAP registers 16/16).
/// Heavy (SIFT and matching in the test profile): run with `--ignored`.
#[test]
#[ignore]
fn temple_full_chain_registers_all_images() {
    use sherd_sfm::estimators::{
        estimate_two_view_geometry, TwoViewConfig, TwoViewGeometryOptions,
    };
    use sherd_sfm::mapper::{MapperImage, MapperInput, MapperPair};
    let oracle_rel = "oracles/temple_sparse_ring/colmap-3.8-abs_pose_min_num_inliers15";
    let (Some(shared), Some(_)) = (
        sherd_testkit::shared("data/temple_sparse_ring"),
        sherd_testkit::shared(oracle_rel),
    ) else {
        return;
    };
    let data = &shared.join("data/temple_sparse_ring");
    let oracle = &shared.join(oracle_rel);
    let mut names: Vec<_> = std::fs::read_dir(data)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    names.sort();
    let start = std::time::Instant::now();
    let mut features = Vec::new();
    let mut size = (0, 0);
    for path in &names {
        let (f, w, h) = sherd_sift::extract_file_sized(path, None, &Default::default()).unwrap();
        size = (w, h);
        features.push(f);
    }
    let t_extract = start.elapsed();
    // COLMAP without EXIF: SIMPLE_RADIAL, f = 1.2 max(w, h), principal point at the centre.
    let camera = sherd_geometry::Camera {
        model: sherd_geometry::CameraModelId::SimpleRadial,
        width: size.0,
        height: size.1,
        params: vec![
            1.2 * size.0.max(size.1) as f64,
            size.0 as f64 / 2.0,
            size.1 as f64 / 2.0,
            0.0,
        ],
    };
    let images: Vec<MapperImage> = names
        .iter()
        .zip(&features)
        .enumerate()
        .map(|(i, (p, f))| MapperImage {
            id: sherd_sfm::model::ImageId(i as u32 + 1),
            name: p.file_name().unwrap().to_string_lossy().into_owned(),
            camera: 0,
            keypoints: f
                .keypoints
                .iter()
                .map(|k| nalgebra::Vector2::new(k.x as f64, k.y as f64))
                .collect(),
        })
        .collect();
    let mut pairs = Vec::new();
    for a in 0..images.len() {
        for b in a + 1..images.len() {
            let matches = sherd_sift::match_descriptors(
                &features[a].descriptors,
                &features[b].descriptors,
                &Default::default(),
            )
            .unwrap();
            let g = estimate_two_view_geometry(
                &camera,
                &images[a].keypoints,
                &camera,
                &images[b].keypoints,
                &matches,
                false,
                &TwoViewGeometryOptions::default(),
            )
            .unwrap();
            if matches!(
                g.config,
                TwoViewConfig::Degenerate | TwoViewConfig::Watermark
            ) {
                continue;
            }
            pairs.push(MapperPair {
                image1: a,
                image2: b,
                matches: g.inlier_matches.iter().map(|m| (m.idx1, m.idx2)).collect(),
            });
        }
    }
    let t_match = start.elapsed() - t_extract;
    let input = MapperInput {
        cameras: vec![camera],
        images,
        pairs,
        ..Default::default()
    };
    let options = MapperOptions {
        abs_pose_min_num_inliers: 15,
        ..MapperOptions::colmap()
    };
    let result = run_mapper(&input, &options).unwrap();
    let ours = result.reconstruction;
    let reference = read_model(oracle).unwrap();
    let bundle = sherd_sfm::ba::ReconstructionBundle::new(&ours).unwrap();
    let cmp = compare(&reference, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "temple: {}/{} registered, {} points, reprojection {:.3} px, vs COLMAP: centre max {:.2e} of extent, rotation max {:.3} deg; extract {:?}, match+verify {:?}, map {:?}",
        ours.num_registered_images(),
        ours.images.len(),
        ours.points3d.len(),
        bundle.problem.mean_reprojection_error(),
        cmp.centre_error_rel_extent.max,
        cmp.rotation_error_deg.max,
        t_extract,
        t_match,
        start.elapsed() - t_extract - t_match
    );
    assert_eq!(ours.num_registered_images(), 16);
    // Against the ground-truth cameras (COLMAP 3.8 with this setting: rotation error
    // 0.76-0.80 deg mean, centre error 1.9e-3 of the extent).
    let gt = sherd_sfm::model::read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    let vs_gt = compare(&gt, &ours, &CompareOptions::default()).unwrap();
    let colmap_vs_gt = compare(&gt, &reference, &CompareOptions::default()).unwrap();
    eprintln!(
        "temple vs ground truth: ours rotation mean {:.3} deg, centre mean {:.2e} of extent; COLMAP {:.3} deg, {:.2e}",
        vs_gt.rotation_error_deg.mean,
        vs_gt.centre_error_rel_extent.mean,
        colmap_vs_gt.rotation_error_deg.mean,
        colmap_vs_gt.centre_error_rel_extent.mean
    );
    // Within COLMAP's own run-to-run spread on temple (3e-3 of the extent, 0.4 deg) of its result.
    assert!(vs_gt.rotation_error_deg.mean < colmap_vs_gt.rotation_error_deg.mean + 0.4);
    assert!(vs_gt.centre_error_rel_extent.mean < colmap_vs_gt.centre_error_rel_extent.mean + 3e-3);
}
