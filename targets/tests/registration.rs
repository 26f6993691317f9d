//! Silhouette registration recovers the HSI camera of synthetic artefacts.

mod support;

use sherd_targets::registration::{label_silhouette, register, RegistrationOptions};
use sherd_targets::MeshDescriptors;

#[test]
fn silhouette_registration_recovers_the_camera_rotation() {
    for (scene, known_focal, max_err) in [
        (support::irregular_slab(), false, 3.0),
        (support::curved_sherd_asymmetric(), false, 3.0),
        (support::bowl_fragment_asymmetric(), false, 3.0),
        (support::irregular_slab(), true, 2.0),
        (support::curved_sherd_asymmetric(), true, 1.0),
    ] {
        let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
        let target = label_silhouette(&scene.labels());
        let options = RegistrationOptions {
            known_focal_px: known_focal.then(|| scene.camera.camera.focal_lengths().0),
            ..RegistrationOptions::default()
        };
        let t0 = std::time::Instant::now();
        let reg = register(&desc, &target, &options).unwrap();
        let err = (reg.camera.cam_from_world.rotation
            * scene.camera.cam_from_world.rotation.inverse())
        .angle()
        .to_degrees();
        let focal_ratio =
            reg.camera.camera.focal_lengths().0 / scene.camera.camera.focal_lengths().0;
        eprintln!(
            "{} (known focal {known_focal}): IoU {:.4}, rotation error {err:.2} deg, focal ratio {focal_ratio:.3}, mirrored {}, coarse IoU {:.3}, {:.1} s",
            scene.name, reg.iou, reg.mirrored, reg.coarse_iou, t0.elapsed().as_secs_f64()
        );
        assert!(!reg.mirrored);
        assert!(reg.iou > 0.95, "{}: IoU {}", scene.name, reg.iou);
        assert!(err < max_err, "{}: rotation error {err} deg", scene.name);
        let centre_err = (reg.camera.centre_in_world() - scene.camera.centre_in_world()).norm();
        eprintln!("{}: camera centre off by {centre_err:.2} cm", scene.name);
    }
}
