//! Target selection on synthetic artefacts with a known rim, painted regions and HSI camera.

mod support;

use sherd_targets::raman::RamanSource;
use sherd_targets::xrf::footprint_min_dot;
use sherd_targets::{select_targets, MeshDescriptors, TargetOptions};

#[test]
fn pxrf_targets_are_visible_flat_and_away_from_the_rim() {
    for scene in support::all_scenes() {
        let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
        let opts = TargetOptions::default();
        let labels = scene.labels();
        let sel = select_targets(desc, &scene.camera, Some(&labels), None, &opts).unwrap();
        assert_eq!(
            sel.xrf.len(),
            3,
            "{}: {} pXRF targets",
            scene.name,
            sel.xrf.len()
        );
        for t in &sel.xrf {
            let d = &sel.descriptors;
            // On a visible face.
            let on_visible = d
                .faces
                .iter()
                .zip(&sel.visible_face)
                .any(|(f, &v)| v && f.contains(&t.vertex));
            assert!(
                on_visible,
                "{}: target {} not on a visible face",
                scene.name, t.rank
            );
            // On the top surface (the camera side), not on a wall or the back.
            let top = scene.mesh.positions.len() / 2;
            assert!(
                (t.vertex as usize) < top,
                "{}: target {} not on the top surface",
                scene.name,
                t.rank
            );
            // At least 1 cm from the true rim (every scene has room for that).
            let rim = scene.rim_distance(&t.point_cm);
            assert!(
                rim >= 1.0 - 1e-6,
                "{}: target {} is {rim:.3} cm from the rim",
                scene.name,
                t.rank
            );
            // Every footprint normal within 18.19 degrees, checked by brute force.
            let min_dot = footprint_min_dot(d, t, opts.xrf.max_height_factor);
            assert!(
                min_dot >= 0.95,
                "{}: footprint min dot {min_dot}",
                scene.name
            );
            assert!(
                (t.half_size - 0.5).abs() < 1e-12,
                "{}: nominal 1 cm footprint expected, got half {}",
                scene.name,
                t.half_size
            );
        }
        // Non-overlapping: centres at least 3 footprints apart.
        for a in &sel.xrf {
            for b in &sel.xrf {
                if a.rank < b.rank {
                    assert!((a.point_cm - b.point_cm).norm() >= 3.0 * 2.0 * a.half_size - 1e-9);
                }
            }
        }
    }
}

#[test]
fn raman_targets_lie_inside_their_true_region() {
    for scene in support::all_scenes() {
        let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
        let labels = scene.labels();
        let sel = select_targets(
            desc,
            &scene.camera,
            Some(&labels),
            None,
            &TargetOptions::default(),
        )
        .unwrap();
        assert_eq!(sel.raman.len(), 3, "{}: clusters", scene.name);
        let mut placed: Vec<nalgebra::Point3<f64>> = Vec::new();
        for c in &sel.raman {
            assert!(
                !c.skipped,
                "{}: cluster {} skipped: {:?}",
                scene.name, c.label_id, c.reason
            );
            assert!((2..=3).contains(&c.targets.len()));
            for t in &c.targets {
                let region = (scene.region)(&t.point_cm);
                assert_eq!(
                    region,
                    c.label_id,
                    "{}: {} of cluster {} is in region {region}",
                    scene.name,
                    t.label(),
                    c.label_id
                );
                if t.source == RamanSource::Auto {
                    for p in &placed {
                        let d: f64 = (t.point_cm - p).norm();
                        assert!(d >= 0.8 - 1e-9, "{}: targets {d} cm apart", scene.name);
                    }
                }
                placed.push(t.point_cm);
            }
        }
    }
}
