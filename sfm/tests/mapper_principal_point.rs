//! The principal point's guarded last refinement (`PrincipalPointRefinement::Auto`, the
//! mapper's default) on synthetic ring captures with known truth, against the point held
//! (`Fixed`, COLMAP's behaviour): a known offset is recovered; a centred truth, a narrow field
//! of view and an implausible shift do not make the model worse (reverted, it is `Fixed`'s
//! model exactly); a camera with a single image keeps its principal point.

mod support;

use sherd_sfm::mapper::{
    run_mapper, MapperInput, MapperOptions, MapperResult, PrincipalPointOutcome,
    PrincipalPointRefinement, PrincipalPointReport,
};
use sherd_sfm::model::Reconstruction;
use sherd_synth::correspondences::{ring_scene, RingSceneOptions};
use support::{errors, input_from_scene, truth};

/// A ring capture (two rings of 8 views at +-15 degrees around a bumpy sphere) whose true
/// principal point is `offset` px off the centre, seen through a camera `fov_deg` across
/// (the ring's radius grows as the field narrows, so that the object fills the frame). The
/// mapper starts as COLMAP does: principal point at the centre, no distortion, and the true
/// focal length as a prior (as from EXIF).
fn capture(offset: [f64; 2], fov_deg: f64, seed: u64) -> (MapperInput, Reconstruction) {
    let mut options = RingSceneOptions {
        num_points: 900,
        seed,
        ..Default::default()
    };
    let t = &mut options.turntable;
    t.azimuths = 8;
    t.camera.principal_point_offset = offset;
    let half = (fov_deg / 2.0).to_radians();
    t.camera.focal_px = t.camera.width as f64 / 2.0 / half.tan();
    t.radius *= 25f64.to_radians().tan() / half.tan();
    let scene = ring_scene(&options).unwrap();
    let mut input = input_from_scene(&scene, "r");
    let camera = &mut input.cameras[0];
    camera.params[1] = camera.width as f64 / 2.0;
    camera.params[2] = camera.height as f64 / 2.0;
    camera.params[3] = 0.0;
    input.prior_focal_length = vec![true];
    (input, truth(&scene, "r"))
}

fn map(input: &MapperInput, options: &MapperOptions) -> MapperResult {
    let result = run_mapper(input, options).unwrap();
    assert_eq!(
        result.reconstruction.num_registered_images(),
        input.images.len()
    );
    result
}

fn held(input: &MapperInput) -> MapperResult {
    let options = MapperOptions {
        ba_refine_principal_point: PrincipalPointRefinement::Fixed,
        ..Default::default()
    };
    map(input, &options)
}

/// The shared camera's principal point.
fn principal_point(rec: &Reconstruction) -> [f64; 2] {
    let params = &rec.cameras.values().next().unwrap().camera.params;
    [params[1], params[2]]
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// A reverted refinement leaves exactly the model of the principal point held.
fn assert_same_model(a: &Reconstruction, b: &Reconstruction) {
    assert_eq!(a.cameras, b.cameras);
    for (ia, ib) in a.images.values().zip(b.images.values()) {
        assert_eq!(ia.cam_from_world, ib.cam_from_world, "{}", ia.name);
    }
    assert_eq!(a.points3d.len(), b.points3d.len());
}

fn report(result: &MapperResult) -> &PrincipalPointReport {
    result.principal_point.as_ref().unwrap()
}

#[test]
fn a_known_offset_is_recovered_and_an_implausible_shift_reverts() {
    // 25 px off the centre: 2 % of the 1000 x 800 image's diagonal.
    let offset = [20.0, -15.0];
    let (input, truth) = capture(offset, 50.0, 1);
    let fixed = held(&input);
    let auto = map(&input, &MapperOptions::default());
    let r = report(&auto);
    let found = principal_point(&auto.reconstruction);
    let true_pp = [500.0 + offset[0], 400.0 + offset[1]];
    let (rot_fixed, centre_fixed) = errors(&truth, &fixed.reconstruction);
    let (rot_auto, centre_auto) = errors(&truth, &auto.reconstruction);
    eprintln!(
        "offset {offset:?}: held {rot_fixed:.3} deg, {centre_fixed:.2e}; auto {rot_auto:.3} deg, \
         {centre_auto:.2e}, principal point {:.2} px off the truth; {r}",
        distance(found, true_pp)
    );
    assert_eq!(r.outcome, PrincipalPointOutcome::Kept, "{r}");
    assert!(r.cost_held - r.cost_refined > 10.0 * r.min_drop, "{r}");
    assert!(distance(found, true_pp) < 2.0, "{found:?}");
    // Held, the offset turns into a rotation of about atan(25 px / f) = 1.3 deg.
    assert!(rot_auto < 0.25 * rot_fixed, "{rot_auto} vs {rot_fixed}");
    assert!(
        centre_auto <= centre_fixed,
        "{centre_auto} vs {centre_fixed}"
    );
    // The same capture with a shift limit below the offset: reverted to the held model.
    let tight = MapperOptions {
        pp_max_shift_rel_diagonal: 0.01,
        ..Default::default()
    };
    let limited = map(&input, &tight);
    assert_eq!(report(&limited).outcome, PrincipalPointOutcome::Implausible);
    assert_same_model(&limited.reconstruction, &fixed.reconstruction);
    // ... and with a least shift above its angle (atan(25 px / f), about 1.3 deg): reverted.
    let shift_deg = r.cameras[0].shift_deg();
    assert!((1.0..1.6).contains(&shift_deg), "{r}");
    let demanding = MapperOptions {
        pp_min_shift_deg: shift_deg + 0.5,
        ..Default::default()
    };
    let small = map(&input, &demanding);
    assert_eq!(report(&small).outcome, PrincipalPointOutcome::Negligible);
    assert_same_model(&small.reconstruction, &fixed.reconstruction);
}

#[test]
fn a_centred_or_unobservable_principal_point_does_not_hurt() {
    // Centred truth: nothing to gain. A 6 degree field of view at the same 2 % offset: a
    // nearly affine camera, whose principal point the views hardly tell from the rotations.
    for (name, offset, fov) in [
        ("centred", [0.0, 0.0], 50.0),
        ("narrow", [20.0, -15.0], 6.0),
    ] {
        let (input, truth) = capture(offset, fov, 2);
        let fixed = held(&input);
        let auto = map(&input, &MapperOptions::default());
        let r = report(&auto);
        let (rot_fixed, centre_fixed) = errors(&truth, &fixed.reconstruction);
        let (rot_auto, centre_auto) = errors(&truth, &auto.reconstruction);
        eprintln!(
            "{name}: held {rot_fixed:.4} deg, {centre_fixed:.2e}; auto {rot_auto:.4} deg, \
             {centre_auto:.2e}; {r}"
        );
        // Not worse than held (beyond noise-level differences).
        assert!(
            rot_auto <= rot_fixed * 1.1 + 0.005,
            "{name}: {rot_auto} vs {rot_fixed}"
        );
        assert!(
            centre_auto <= centre_fixed * 1.1 + 1e-4,
            "{name}: {centre_auto} vs {centre_fixed}"
        );
        if r.outcome == PrincipalPointOutcome::Kept {
            // Kept only where it is measured: near the truth.
            let true_pp = [500.0 + offset[0], 400.0 + offset[1]];
            let found = principal_point(&auto.reconstruction);
            assert!(distance(found, true_pp) < 3.0, "{name}: {found:?} {r}");
        } else {
            assert_same_model(&auto.reconstruction, &fixed.reconstruction);
        }
    }
}

#[test]
fn a_camera_with_one_image_keeps_its_principal_point() {
    let (mut input, _) = capture([20.0, -15.0], 50.0, 3);
    // Image 5 through a camera of its own (as the HSI image): same start, its own intrinsics.
    let own = input.cameras[0].clone();
    input.cameras.push(own.clone());
    input.images[5].camera = 1;
    input.prior_focal_length = vec![true, true];
    let auto = map(&input, &MapperOptions::default());
    let r = report(&auto);
    eprintln!("own camera: {r}");
    assert_eq!(r.outcome, PrincipalPointOutcome::Kept, "{r}");
    assert_eq!(r.cameras.len(), 1);
    assert_eq!(r.cameras[0].camera, 0);
    let image = auto
        .reconstruction
        .images
        .values()
        .find(|i| i.name == "r005")
        .unwrap();
    let params = &auto.reconstruction.cameras[&image.camera_id].camera.params;
    assert_eq!(&params[1..3], &own.params[1..3]);
}
