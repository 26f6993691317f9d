//! Reports and files written for a synthetic artefact: JSON valid against the shipped schema,
//! reference field order, PLY/PNG files readable; bad inputs give clear errors.

#[path = "support/schema.rs"]
mod schema;
mod support;

use sherd_targets::export::{write_plys, write_pngs};
use sherd_targets::report::{raman_report, write_json, xrf_report, ReportContext, RobotFromModel};
use sherd_targets::{select_targets, LabelImage, MeshDescriptors, TargetOptions, TargetsError};

fn schema() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/schema/targets.schema.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn reports_validate_against_the_schema_and_files_are_written() {
    let scene = support::curved_sherd();
    let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
    let labels = scene.labels();
    let opts = TargetOptions::default();
    let sel = select_targets(desc, &scene.camera, Some(&labels), None, &opts).unwrap();
    let ctx = ReportContext {
        artifact: "sherd".into(),
        mesh: "sherd.ply".into(),
        silhouette_iou: None,
        camera_source: "json".into(),
        camera: scene.camera.to_json(scene.units_per_cm),
        units_per_cm: scene.units_per_cm,
        standoff_cm: 2.0,
        robot_from_model: Some(RobotFromModel {
            scale: 1000.0,
            rotation_wxyz: [0.0, 0.0, 0.0, 1.0],
            translation: [0.1, 0.2, 0.3],
        }),
    };
    let dir = tempfile::tempdir().unwrap();
    let xr = xrf_report(&sel, &opts, &ctx);
    let rr = raman_report(&sel, &opts, &ctx);
    write_json(&dir.path().join("a_xrf_report.json"), &xr).unwrap();
    write_json(&dir.path().join("a_raman_targets.json"), &rr).unwrap();
    let sch = schema();
    for (name, def) in [
        ("a_xrf_report.json", "xrf_report"),
        ("a_raman_targets.json", "raman_report"),
    ] {
        let text = std::fs::read_to_string(dir.path().join(name)).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let errors = schema::validate(&sch, &sch["definitions"][def], &v);
        assert!(errors.is_empty(), "{name}: {errors:?}");
        // The validator does reject a broken report.
        let mut broken = v.clone();
        broken.as_object_mut().unwrap().remove("artifact");
        assert!(!schema::validate(&sch, &sch["definitions"][def], &broken).is_empty());
        // Reference keys first, in the reference's order.
        let first: Vec<&str> = ["\"artifact\"", "\"mesh\"", "\"silhouette_iou\""].to_vec();
        let pos: Vec<usize> = first.iter().map(|k| text.find(k).unwrap()).collect();
        assert!(pos.windows(2).all(|w| w[0] < w[1]));
    }
    // Robot frame: x_robot = 1000 · Rz(180°) · x_model + t; the model is in metres (0.01 per cm).
    let t = &xr.targets[0];
    let robot = t.robot.as_ref().unwrap();
    let p = t.point.map(|v| v * 0.01 * 1000.0);
    let expect = [-p[0] + 0.1, -p[1] + 0.2, p[2] + 0.3];
    for k in 0..3 {
        assert!(
            (robot.point[k] - expect[k]).abs() < 1e-2,
            "{:?} vs {expect:?}",
            robot.point
        );
    }
    // Approach: standoff along the normal, looking back at the surface.
    for k in 0..3 {
        assert!((t.approach.position[k] - (t.point[k] + 2.0 * t.normal[k])).abs() < 1e-3);
        assert!((t.approach.direction[k] + t.normal[k]).abs() < 1e-5);
    }
    let plys = write_plys(&sel, dir.path(), "a").unwrap();
    assert_eq!(plys.len(), 3);
    let pngs = write_pngs(&sel, &scene.camera, dir.path(), "a").unwrap();
    for p in &pngs {
        let img = image::open(p).unwrap();
        assert_eq!(
            (img.width(), img.height()),
            (scene.camera.width(), scene.camera.height())
        );
    }
    // The PLY header announces every vertex and face.
    let bytes = std::fs::read(&plys[0]).unwrap();
    let head = String::from_utf8_lossy(&bytes[..300]);
    assert!(head.contains(&format!("element vertex {}", scene.mesh.positions.len())));
    assert!(head.contains(&format!("element face {}", scene.mesh.faces.len())));
}

#[test]
fn bad_inputs_give_clear_errors_or_reported_omissions() {
    let scene = support::flat_slab();
    let opts = TargetOptions::default();
    // Label image of the wrong size.
    let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
    let small = LabelImage::new(10, 10, vec![1; 100]).unwrap();
    match select_targets(desc.clone(), &scene.camera, Some(&small), None, &opts) {
        Err(TargetsError::InvalidLabels(m)) => {
            assert!(m.contains("10x10") && m.contains("256x256"), "{m}")
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("size mismatch accepted"),
    }
    // A camera that sees nothing (looking away).
    let mut away = scene.camera.clone();
    away.cam_from_world.translation.z = -100.0;
    assert!(matches!(
        select_targets(desc.clone(), &away, None, None, &opts),
        Err(TargetsError::NothingVisible(_))
    ));
    // Missing or nonsensical scale.
    assert!(matches!(
        MeshDescriptors::compute(&scene.mesh, 0.0),
        Err(TargetsError::InvalidOptions(_))
    ));
    // A cluster painted only off the mesh (no faces) and one of a single tiny spot on the rim
    // (no second safe place): both reported, not dropped.
    let mut labels = scene.labels();
    labels.labels.iter_mut().for_each(|l| *l = 0);
    let w = labels.width as usize;
    for r in 0..12 {
        for c in 0..12 {
            labels.labels[r * w + c] = 7; // corner of the image: background
        }
    }
    let cam = &scene.camera;
    let corner = nalgebra::Point3::new(5.9, 3.9, 0.0);
    let (u, v) = cam.project(&corner).unwrap();
    for r in (v as usize - 2)..(v as usize + 2) {
        for c in (u as usize - 2)..(u as usize + 2) {
            labels.labels[r * w + c] = 9;
        }
    }
    let sel = select_targets(desc, cam, Some(&labels), None, &opts).unwrap();
    let by_id = |id: u16| sel.raman.iter().find(|c| c.label_id == id).unwrap();
    assert!(by_id(7).skipped);
    assert_eq!(by_id(7).reason.as_deref(), Some("no 3d faces"));
    assert!(by_id(9).skipped);
    assert_eq!(by_id(9).reason.as_deref(), Some("insufficient components"));
    assert!(by_id(9).detail.is_some());
}
