//! Incremental mapper on synthetic scenes with known truth (sherd_synth's bundle scenes, exact
//! correspondences): several models for a disconnected view graph, an image with its own
//! camera, bad input (no overlap, no valid initial pair, duplicate images) and determinism.

mod support;

use nalgebra::Vector2;
use sherd_geometry::{Camera, Rigid3};
use sherd_sfm::mapper::{run_mapper, run_mapper_models, MapperInput, MapperPair};
use sherd_sfm::mapper::{MapperOptions, MapperResult, PrincipalPointRefinement};
use sherd_sfm::model::{compare, CompareOptions, Image, ImageId, Reconstruction};
use sherd_synth::correspondences::{bundle_scene, BundleScene, BundleSceneOptions};
use support::{errors, input_from_scene, truth};

fn scene(num_images: usize, points_per_image: usize, seed: u64) -> BundleScene {
    bundle_scene(&BundleSceneOptions {
        num_images,
        points_per_image,
        noise_px: 0.3,
        seed,
        ..Default::default()
    })
}

/// Two inputs side by side, no matches between them.
fn disjoint_union(a: MapperInput, b: MapperInput) -> MapperInput {
    let (na, ca) = (a.images.len(), a.cameras.len());
    let mut out = a;
    out.cameras.extend(b.cameras);
    for mut image in b.images {
        image.id = ImageId(out.images.len() as u32 + 1);
        image.camera += ca;
        out.images.push(image);
    }
    out.pairs.extend(b.pairs.into_iter().map(|mut p| {
        p.image1 += na;
        p.image2 += na;
        p
    }));
    out
}

fn registered_names(result: &MapperResult) -> Vec<String> {
    let mut names: Vec<String> = result
        .reconstruction
        .registered_images()
        .map(|i| i.name.clone())
        .collect();
    names.sort();
    names
}

#[test]
fn disconnected_view_graph_gives_one_model_per_component() {
    let (sa, sb) = (scene(9, 250, 1), scene(6, 250, 2));
    let input = disjoint_union(input_from_scene(&sa, "a"), input_from_scene(&sb, "b"));
    let options = MapperOptions {
        min_model_size: 3,
        ..Default::default()
    };
    let models = run_mapper_models(&input, &options).unwrap();
    assert_eq!(models.len(), 2);
    let (first, second) = (registered_names(&models[0]), registered_names(&models[1]));
    // Largest first; each model holds exactly one component.
    assert_eq!(first.len(), 9);
    assert!(first.iter().all(|n| n.starts_with('a')));
    assert_eq!(second.len(), 6);
    assert!(second.iter().all(|n| n.starts_with('b')));
    for (model, (scene, prefix)) in models.iter().zip([(&sa, "a"), (&sb, "b")]) {
        let (rot, centre) = errors(&truth(scene, prefix), &model.reconstruction);
        eprintln!("model {prefix}: rotation {rot:.4} deg, centres {centre:.2e} of extent");
        assert!(rot < 0.1, "{rot}");
        assert!(centre < 2e-3, "{centre}");
    }
    // COLMAP's rule: a later model smaller than min_model_size is dropped.
    let strict = MapperOptions {
        min_model_size: 7,
        ..Default::default()
    };
    let models = run_mapper_models(&input, &strict).unwrap();
    assert_eq!(models.len(), 1);
    assert_eq!(registered_names(&models[0]).len(), 9);
    // And with multiple models off, only the first grows.
    let single = MapperOptions {
        multiple_models: false,
        ..options
    };
    assert_eq!(run_mapper_models(&input, &single).unwrap().len(), 1);
}

#[test]
fn images_without_overlap_give_a_valid_empty_model() {
    let mut input = input_from_scene(&scene(6, 250, 3), "a");
    input.pairs.clear();
    assert!(run_mapper_models(&input, &MapperOptions::default())
        .unwrap()
        .is_empty());
    let result = run_mapper(&input, &MapperOptions::default()).unwrap();
    let rec = &result.reconstruction;
    assert_eq!(rec.num_registered_images(), 0);
    assert_eq!(rec.images.len(), 6);
    assert_eq!(rec.cameras.len(), 1);
    assert!(rec.points3d.is_empty());
}

#[test]
fn no_valid_initial_pair_gives_a_valid_empty_model() {
    let sc = scene(6, 250, 4);
    // Every pair below the initial pair's inlier count.
    let mut input = input_from_scene(&sc, "a");
    for pair in &mut input.pairs {
        pair.matches.truncate(60);
    }
    let result = run_mapper(&input, &MapperOptions::default()).unwrap();
    assert_eq!(result.reconstruction.num_registered_images(), 0);
    assert!(result.registration_order.is_empty());
    // Every pair a pure rotation (zero baseline): matches exist but no pair has parallax.
    let mut rotation_only = input_from_scene(&sc, "a");
    let first = rotation_only.images[0].clone();
    let mut twin = first.clone();
    twin.id = ImageId(2);
    twin.name = "twin".into();
    rotation_only.images = vec![first.clone(), twin];
    rotation_only.pairs = vec![MapperPair {
        image1: 0,
        image2: 1,
        matches: (0..first.keypoints.len() as u32).map(|k| (k, k)).collect(),
    }];
    let result = run_mapper(&rotation_only, &MapperOptions::default()).unwrap();
    assert_eq!(result.reconstruction.num_registered_images(), 0);
}

#[test]
fn duplicate_image_registers_at_the_pose_of_its_original() {
    let sc = scene(9, 250, 5);
    let mut input = input_from_scene(&sc, "a");
    // Image 9 is a copy of image 4: the same keypoints, matched one to one with it and with
    // all of image 4's partners.
    let original = 4usize;
    let mut copy = input.images[original].clone();
    copy.id = ImageId(input.images.len() as u32 + 1);
    copy.name = "a004_copy".into();
    let copy_index = input.images.len();
    input.images.push(copy);
    let mut extra = vec![MapperPair {
        image1: original,
        image2: copy_index,
        matches: (0..input.images[original].keypoints.len() as u32)
            .map(|k| (k, k))
            .collect(),
    }];
    for pair in &input.pairs {
        if pair.image1 == original {
            extra.push(MapperPair {
                image1: pair.image2,
                image2: copy_index,
                matches: pair.matches.iter().map(|&(a, b)| (b, a)).collect(),
            });
        } else if pair.image2 == original {
            extra.push(MapperPair {
                image1: pair.image1,
                image2: copy_index,
                matches: pair.matches.clone(),
            });
        }
    }
    input.pairs.extend(extra);
    let result = run_mapper(&input, &MapperOptions::default()).unwrap();
    let rec = &result.reconstruction;
    assert_eq!(rec.num_registered_images(), 10);
    let pose = |name: &str| -> Rigid3 {
        rec.images
            .values()
            .find(|i| i.name == name)
            .unwrap()
            .cam_from_world
    };
    let (a, b) = (pose("a004"), pose("a004_copy"));
    let extent = rec.camera_extent();
    let centre = |p: &Rigid3| -(p.rotation.inverse() * p.translation);
    assert!((centre(&a) - centre(&b)).norm() < 1e-3 * extent);
    assert!(a.rotation.angle_to(&b.rotation).to_degrees() < 0.05);
    let (rot, centre_err) = errors(&truth(&sc, "a"), rec);
    assert!(rot < 0.1 && centre_err < 2e-3, "{rot} {centre_err}");
}

#[test]
fn image_with_its_own_camera_registers_and_gets_its_intrinsics() {
    let sc = scene(9, 250, 6);
    let mut input = input_from_scene(&sc, "a");
    // Image 7 is seen through a camera with 0.7 times the focal length: its pixels shrink
    // about the principal point (exact for SIMPLE_RADIAL, whose distortion acts before f).
    let special = 7usize;
    let common = sc.cameras[0].clone();
    let (cx, cy) = (common.params[1], common.params[2]);
    for p in &mut input.images[special].keypoints {
        *p = Vector2::new(cx + 0.7 * (p.x - cx), cy + 0.7 * (p.y - cy));
    }
    let mut true_own = common.clone();
    true_own.params[0] *= 0.7;
    // Its initial estimate: COLMAP's default for an unknown camera (1.2 max(w, h)).
    let initial = Camera {
        params: vec![1.2 * common.width.max(common.height) as f64, cx, cy, 0.0],
        ..common.clone()
    };
    input.cameras.push(initial);
    input.images[special].camera = 1;
    input.prior_focal_length = vec![true, false];
    let result = run_mapper(&input, &MapperOptions::default()).unwrap();
    let rec = &result.reconstruction;
    assert_eq!(rec.num_registered_images(), 9);
    assert_eq!(rec.cameras.len(), 2);
    let image = rec.images.values().find(|i| i.name == "a007").unwrap();
    let own = &rec.cameras[&image.camera_id].camera;
    let shared = &rec.cameras[&rec
        .images
        .values()
        .find(|i| i.name == "a000")
        .unwrap()
        .camera_id];
    assert_ne!(image.camera_id, shared.id);
    let focal_error = (own.params[0] - true_own.params[0]).abs() / true_own.params[0];
    eprintln!(
        "own camera: f = {:.2} (truth {:.2}), shared f = {:.2} (truth {:.2})",
        own.params[0], true_own.params[0], shared.camera.params[0], common.params[0]
    );
    assert!(focal_error < 5e-3, "{focal_error}");
    let (rot, centre) = errors(&truth(&sc, "a"), rec);
    assert!(rot < 0.1 && centre < 2e-3, "{rot} {centre}");
}

#[test]
fn mapping_is_deterministic_for_a_seed_and_thread_count() {
    let input = input_from_scene(&scene(12, 200, 7), "a");
    let options = MapperOptions {
        seed: 42,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let runs: Vec<MapperResult> = (0..2)
        .map(|_| pool.install(|| run_mapper(&input, &options).unwrap()))
        .collect();
    let (a, b) = (&runs[0], &runs[1]);
    assert_eq!(a.registration_order, b.registration_order);
    assert_eq!(
        a.reconstruction.points3d.len(),
        b.reconstruction.points3d.len()
    );
    for (ia, ib) in a
        .reconstruction
        .images
        .values()
        .zip(b.reconstruction.images.values())
    {
        // Bit-identical poses.
        assert_eq!(ia.cam_from_world, ib.cam_from_world);
        let xy = |i: &Image| i.points2d.iter().map(|p| p.point3d_id).collect::<Vec<_>>();
        assert_eq!(xy(ia), xy(ib));
    }
    for (pa, pb) in a
        .reconstruction
        .points3d
        .values()
        .zip(b.reconstruction.points3d.values())
    {
        assert_eq!(pa.xyz, pb.xyz);
    }
}

#[test]
fn principal_point_refined_last_recovers_an_off_centre_one() {
    let sc = scene(12, 250, 8);
    let mut input = input_from_scene(&sc, "a");
    // The true principal point is (15, -10) px off the camera the mapper starts from: shifting
    // every keypoint is exactly that (SIMPLE_RADIAL distorts about the principal point).
    let offset = Vector2::new(15.0, -10.0);
    for image in &mut input.images {
        for p in &mut image.keypoints {
            *p += offset;
        }
    }
    let mut truth_rec = truth(&sc, "a");
    for record in truth_rec.cameras.values_mut() {
        record.camera.params[1] += offset.x;
        record.camera.params[2] += offset.y;
    }
    let run = |pp: PrincipalPointRefinement| {
        let options = MapperOptions {
            ba_refine_principal_point: pp,
            ..Default::default()
        };
        run_mapper(&input, &options).unwrap().reconstruction
    };
    let held = run(PrincipalPointRefinement::Fixed);
    let last = run(PrincipalPointRefinement::Final);
    assert_eq!(held.num_registered_images(), 12);
    assert_eq!(last.num_registered_images(), 12);
    let (rot_held, centre_held) = errors(&truth_rec, &held);
    let (rot_last, centre_last) = errors(&truth_rec, &last);
    let start = &sc.cameras[0].params;
    let found = &last.cameras.values().next().unwrap().camera.params;
    let pp_error = Vector2::new(found[1] - start[1], found[2] - start[2]) - offset;
    eprintln!(
        "principal point held: rotation {rot_held:.3} deg, centres {centre_held:.2e}; refined last: {rot_last:.3} deg, {centre_last:.2e}, principal point {:.2} px off the truth",
        pp_error.norm()
    );
    // Held, each camera absorbs the offset as a rotation of about atan(18 px / f); refined
    // last, the point comes back to within a few px (2.6 px at 0.3 px noise).
    assert!(pp_error.norm() < 4.0, "{pp_error}");
    assert!(rot_last < 0.5 * rot_held, "{rot_last} vs {rot_held}");
    assert!(
        centre_last <= centre_held * 1.05,
        "{centre_last} vs {centre_held}"
    );
}

/// The first `k` images of `input` and the pairs among them (photos that have arrived).
fn arrived(input: &MapperInput, k: usize) -> MapperInput {
    MapperInput {
        cameras: input.cameras.clone(),
        images: input.images[..k].to_vec(),
        pairs: input
            .pairs
            .iter()
            .filter(|p| p.image1 < k && p.image2 < k)
            .cloned()
            .collect(),
        prior_focal_length: input.prior_focal_length.clone(),
    }
}

#[test]
fn a_model_grown_image_by_image_matches_the_batch_model() {
    use sherd_sfm::mapper::{continue_model, ModelGrowth};
    use sherd_sfm::model::{read_model, write_model, ModelFormat};
    let scene = scene(14, 250, 11);
    let input = input_from_scene(&scene, "w");
    let options = MapperOptions::default();
    let control = sherd_io::Control::default();
    let mut model = Reconstruction::new();
    let mut growth = ModelGrowth::default();
    let mut registered_at = Vec::new();
    for k in 1..=input.images.len() {
        let step = continue_model(
            &arrived(&input, k),
            &model,
            &growth,
            &options,
            &control,
            false,
        )
        .unwrap();
        // Every image the previous call registered stays registered.
        for id in &growth.order {
            assert!(
                step.reconstruction.images[id].registered,
                "{id:?} lost at {k}"
            );
        }
        registered_at.push(step.reconstruction.num_registered_images());
        (model, growth) = (step.reconstruction, step.growth);
        // A restart reads the model back from disk and goes on without the growth record.
        if k == 8 {
            let dir = tempfile::tempdir().unwrap();
            write_model(&model, dir.path(), ModelFormat::Binary).unwrap();
            model = read_model(dir.path()).unwrap();
            growth = ModelGrowth::default();
        }
    }
    // Images register as soon as they arrive once a model exists (the first initial pair
    // may wait for a wide enough angle).
    assert_eq!(*registered_at.last().unwrap(), 14, "{registered_at:?}");
    let first = registered_at.iter().position(|&n| n >= 2).unwrap();
    for (k, &n) in registered_at.iter().enumerate().skip(first) {
        assert_eq!(n, k + 1, "after {} images: {registered_at:?}", k + 1);
    }
    let finished = continue_model(&input, &model, &growth, &options, &control, true).unwrap();
    let batch = run_mapper(&input, &options).unwrap();
    let t = truth(&scene, "w");
    let (rot_grown, centre_grown) = errors(&t, &finished.reconstruction);
    let (rot_batch, centre_batch) = errors(&t, &batch.reconstruction);
    eprintln!(
        "grown: {rot_grown:.4} deg, {centre_grown:.2e}; batch: {rot_batch:.4} deg, {centre_batch:.2e}"
    );
    assert!(rot_grown < 0.1 && centre_grown < 2e-3);
    let cmp = compare(
        &batch.reconstruction,
        &finished.reconstruction,
        &CompareOptions::default(),
    )
    .unwrap();
    assert!(
        cmp.rotation_error_deg.mean < 0.05,
        "{:?}",
        cmp.rotation_error_deg
    );
    assert_eq!(finished.growth.order.len(), 14);
}

#[test]
fn growing_waits_for_an_initial_pair_and_takes_images_that_arrive_later() {
    use sherd_sfm::mapper::{continue_model, ModelGrowth};
    let scene = scene(6, 250, 12);
    let input = input_from_scene(&scene, "v");
    let control = sherd_io::Control::default();
    // One image: nothing to start from, a valid empty model.
    let one = continue_model(
        &arrived(&input, 1),
        &Reconstruction::new(),
        &ModelGrowth::default(),
        &MapperOptions::default(),
        &control,
        false,
    )
    .unwrap();
    assert_eq!(one.reconstruction.num_registered_images(), 0);
    assert_eq!(one.reconstruction.images.len(), 1);
    assert_eq!(one.growth, ModelGrowth::default());
    // A cancelled control stops the growth with the typed error.
    control.cancel();
    let err = continue_model(
        &input,
        &Reconstruction::new(),
        &ModelGrowth::default(),
        &MapperOptions::default(),
        &control,
        true,
    )
    .unwrap_err();
    assert!(matches!(err, sherd_sfm::ba::BaError::Cancelled(_)), "{err}");
}
