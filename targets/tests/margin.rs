//! Raman targets under HSI registration error: the cluster labels are what the true camera
//! sees, the selection runs with a camera perturbed by about six times the HSI rotation error
//! sherd measures (0.013-0.017 deg on the synthetic captures; 0.1 deg here) plus a centre shift,
//! and every target must still lie in the true region of its cluster. Measured on these six
//! scenes (4 perturbations each, 192 targets): at 0.1 deg all inside with or without the
//! margin (the interior filter keeps targets deep already); at 0.5 deg 190 without a margin,
//! 191 with the default 2 px, 192 with 4 px.

mod support;

use nalgebra::{UnitQuaternion, Vector3};
use sherd_geometry::Rigid3;
use sherd_targets::{select_targets, HsiCamera, MeshDescriptors, TargetOptions};

/// The camera turned by `deg` about `axis` (camera frame) and shifted by `shift_cm` across
/// the view.
fn perturbed(camera: &HsiCamera, axis: Vector3<f64>, deg: f64, shift_cm: f64) -> HsiCamera {
    let turn =
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians());
    let pose = &camera.cam_from_world;
    let mut out = camera.clone();
    out.cam_from_world = Rigid3 {
        rotation: turn * pose.rotation,
        translation: turn * pose.translation + Vector3::new(shift_cm, -shift_cm, 0.0),
    };
    out
}

/// (targets, targets inside the true region of their cluster) over every scene and perturbation.
fn count(options: &TargetOptions, deg: f64) -> (usize, usize, Vec<String>) {
    let scenes = [
        support::flat_slab(),
        support::curved_sherd(),
        support::bowl_fragment(),
        support::irregular_slab(),
        support::curved_sherd_asymmetric(),
        support::bowl_fragment_asymmetric(),
    ];
    let axes = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(-1.0, 1.0, 0.3),
        Vector3::new(1.0, 1.0, -0.5),
    ];
    let (mut total, mut inside, mut misses) = (0, 0, Vec::new());
    for scene in &scenes {
        let labels = scene.labels();
        for (k, axis) in axes.iter().enumerate() {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let camera = perturbed(&scene.camera, *axis, deg, sign * 0.2 * deg);
            let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
            let sel = select_targets(desc, &camera, Some(&labels), None, options).unwrap();
            for c in sel.raman.iter().filter(|c| !c.skipped) {
                for t in &c.targets {
                    total += 1;
                    let region = (scene.region)(&t.point_cm);
                    if region == c.label_id {
                        inside += 1;
                    } else {
                        misses.push(format!(
                            "{} perturbation {k}: {} of cluster {} lies in region {region}",
                            scene.name,
                            t.label(),
                            c.label_id
                        ));
                    }
                }
            }
        }
    }
    (total, inside, misses)
}

#[test]
fn raman_targets_stay_in_their_region_under_hsi_registration_error() {
    let (total, inside, misses) = count(&TargetOptions::default(), 0.1);
    let mut no_margin = TargetOptions::default();
    no_margin.raman.margin_px = 0.0;
    let (total0, inside0, _) = count(&no_margin, 0.1);
    println!(
        "with the {} px margin: {inside} of {total} inside; without: {inside0} of {total0}",
        TargetOptions::default().raman.margin_px
    );
    assert!(total >= 6 * 4 * 6, "too few targets: {total}");
    assert!(
        misses.is_empty(),
        "{inside} of {total}:\n{}",
        misses.join("\n")
    );
}
