//! Silhouette registration recovers the HSI camera of synthetic artefacts.

mod support;

use sherd_targets::registration::{label_silhouette, register, RegistrationOptions};
use sherd_targets::MeshDescriptors;

#[test]
fn silhouette_registration_recovers_the_camera_rotation() {
    // The skewed sherd is nearly planar and seen from 45 cm: with an unknown focal length its
    // silhouette fixes distance and tilt only through weak perspective (measured 3.9 degrees);
    // with the focal length known (fixed HSI optics, as the reference's fixed field of view) the
    // pose is recovered to a tenth of a degree.
    for (scene, known_focal, max_err) in [
        (support::irregular_slab(), false, 3.0),
        (support::curved_sherd_asymmetric(), false, 4.5),
        (support::irregular_slab(), true, 2.0),
        (support::curved_sherd_asymmetric(), true, 1.0),
    ] {
        let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
        let target = label_silhouette(&scene.labels());
        let options = RegistrationOptions {
            known_focal_px: known_focal.then(|| scene.camera.camera.focal_lengths().0),
            ..RegistrationOptions::default()
        };
        let reg = register(&desc, &target, &options).unwrap();
        let err = (reg.camera.cam_from_world.rotation
            * scene.camera.cam_from_world.rotation.inverse())
        .angle()
        .to_degrees();
        eprintln!(
            "{} (known focal {known_focal}): IoU {:.4}, rotation error {err:.2} deg, mirrored {}, coarse IoU {:.3}",
            scene.name, reg.iou, reg.mirrored, reg.coarse_iou
        );
        assert!(!reg.mirrored);
        assert!(reg.iou > 0.95, "{}: IoU {}", scene.name, reg.iou);
        assert!(err < max_err, "{}: rotation error {err} deg", scene.name);
        // The camera reproduces the silhouette it was fitted to.
        let centre_err = (reg.camera.centre_in_world() - scene.camera.centre_in_world()).norm();
        eprintln!("{}: camera centre off by {centre_err:.2} cm", scene.name);
    }
}
