//! Whole-scene checks: determinism, silhouettes against projected mesh vertices, image texture
//! statistics, region ground truth.

use nalgebra::Point3;
use sherd_raster::raycast::RayCaster;
use sherd_synth::render::BACKGROUND_LABEL;
use sherd_synth::{render_view, RenderOptions, SceneSpec, Shape, SyntheticScene};

#[test]
fn same_seed_same_images_other_seed_other_images() {
    let mut spec = SceneSpec::tiny();
    spec.render.noise_sigma = 2.0;
    let a = SyntheticScene::generate(&spec).unwrap();
    let b = SyntheticScene::generate(&spec).unwrap();
    assert_eq!(a.images, b.images);
    assert_eq!(a.mesh, b.mesh);
    spec.seed += 1;
    let c = SyntheticScene::generate(&spec).unwrap();
    assert_ne!(a.images, c.images);
}

#[test]
fn projected_vertices_fall_inside_the_rendered_silhouette() {
    for shape in [
        Shape::Sherd,
        Shape::BowlFragment,
        Shape::Sphere { radius: 0.08 },
    ] {
        let mut spec = SceneSpec::tiny();
        spec.shape = shape.clone();
        let scene = SyntheticScene::generate(&spec).unwrap();
        for (v, faces) in scene.views.iter().zip(&scene.face_buffers) {
            let (w, h) = (v.camera.width as i64, v.camera.height as i64);
            let mut checked = 0;
            let mut inside = 0;
            for p in scene.mesh.positions.iter().step_by(7) {
                let in_cam = v.cam_from_world.transform_point(&p.cast::<f64>());
                let px = v.camera.project(&in_cam.coords).unwrap();
                let (c, r) = (px.x.floor() as i64, px.y.floor() as i64);
                assert!(
                    c >= 0 && r >= 0 && c < w && r < h,
                    "{shape:?}: vertex outside the image"
                );
                checked += 1;
                // Inside the silhouette: the pixel or one of its 8 neighbours is covered (a vertex
                // on the outline may sit on a pixel whose centre ray just misses).
                let covered = (-1..=1).any(|dr| {
                    (-1..=1).any(|dc| {
                        let (cc, rr) = ((c + dc).clamp(0, w - 1), (r + dr).clamp(0, h - 1));
                        faces[(rr * w + cc) as usize] != u32::MAX
                    })
                });
                inside += covered as usize;
            }
            assert_eq!(inside, checked, "{shape:?} {}: {inside}/{checked}", v.name);
            // And background pixels exist: the object does not fill the frame.
            assert!(faces.iter().filter(|&&f| f == u32::MAX).count() > faces.len() / 4);
        }
    }
}

#[test]
fn face_buffer_agrees_with_brute_force_ray_casting() {
    // The face at a pixel is the closest face along the pixel ray: check against a brute-force
    // Moller-Trumbore loop over all faces for a sample of pixels.
    let scene = SyntheticScene::generate(&SceneSpec::tiny()).unwrap();
    let v = &scene.views[3];
    let world_from_cam = v.cam_from_world.inverse();
    let origin = Point3::from(world_from_cam.translation);
    let m = &scene.mesh;
    let (w, h) = (v.camera.width, v.camera.height);
    let mut agree = 0;
    let mut total = 0;
    for row in (0..h).step_by(9) {
        for col in (0..w).step_by(9) {
            let xy = v
                .camera
                .cam_from_img(nalgebra::Point2::new(col as f64 + 0.5, row as f64 + 0.5));
            let dir = world_from_cam.rotation * nalgebra::Vector3::new(xy.x, xy.y, 1.0);
            let mut best = (f64::INFINITY, u32::MAX);
            for (fi, f) in m.faces.iter().enumerate() {
                let [a, b, c] = f.map(|i| m.positions[i as usize].cast::<f64>());
                let (e1, e2) = (b - a, c - a);
                let p = dir.cross(&e2);
                let det = e1.dot(&p);
                if det.abs() < 1e-18 {
                    continue;
                }
                let t0 = origin - a;
                let u = t0.dot(&p) / det;
                let q = t0.cross(&e1);
                let vv = dir.dot(&q) / det;
                let t = e2.dot(&q) / det;
                if u >= 0.0 && vv >= 0.0 && u + vv <= 1.0 && t > 0.0 && t < best.0 {
                    best = (t, fi as u32);
                }
            }
            total += 1;
            agree += (scene.face_buffers[3][(row * w + col) as usize] == best.1) as usize;
        }
    }
    // Ties on shared edges may pick either neighbour.
    assert!(agree as f64 >= 0.98 * total as f64, "{agree}/{total}");
}

#[test]
fn rendered_images_are_textured_and_labels_match_regions() {
    let mut spec = SceneSpec::tiny();
    spec.render.supersampling = 1; // so background pixels are exactly the background colour
    let scene = SyntheticScene::generate(&spec).unwrap();
    for (img, labels) in scene.images.iter().zip(&scene.view_labels) {
        // Grey-level std over the object pixels: textured, not flat shading.
        let object: Vec<f64> = img
            .pixels()
            .zip(labels.pixels())
            .filter(|(_, l)| l.0[0] != BACKGROUND_LABEL)
            .map(|(p, _)| (p.0[0] as f64 + p.0[1] as f64 + p.0[2] as f64) / 3.0)
            .collect();
        assert!(object.len() > 500);
        let mean = object.iter().sum::<f64>() / object.len() as f64;
        let std =
            (object.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / object.len() as f64).sqrt();
        assert!(std > 15.0, "object std {std}");
        // Background pixels have the background colour exactly (no noise in this spec).
        for (p, l) in img.pixels().zip(labels.pixels()) {
            if l.0[0] == BACKGROUND_LABEL {
                assert_eq!(p.0, RenderOptions::default().background);
            }
        }
    }
    // Some painted region is visible in some view, with labels within range.
    let max = scene.region_labels.num_regions;
    let seen: usize = scene
        .view_labels
        .iter()
        .flat_map(|l| l.pixels())
        .filter(|l| (1..=max).contains(&l.0[0]))
        .count();
    assert!(seen > 100, "regions visible in {seen} pixels");
}

#[test]
fn supersampling_blur_and_noise_change_images_as_expected() {
    let spec = SceneSpec::tiny();
    let (mesh, regions) = spec.textured_mesh().unwrap();
    let views = sherd_synth::turntable_views(&spec.turntable).unwrap();
    let caster = RayCaster::new(&mesh).unwrap();
    let one = RenderOptions {
        supersampling: 1,
        ..RenderOptions::default()
    };
    let plain = render_view(&caster, &mesh, Some(&regions), &views[0], &one, 0).unwrap();
    let blurred = RenderOptions {
        blur_sigma: 1.5,
        ..one.clone()
    };
    let blurred = render_view(&caster, &mesh, Some(&regions), &views[0], &blurred, 0).unwrap();
    let noisy = RenderOptions {
        noise_sigma: 5.0,
        ..one.clone()
    };
    let noisy = render_view(&caster, &mesh, Some(&regions), &views[0], &noisy, 0).unwrap();
    let aa = RenderOptions {
        supersampling: 3,
        ..RenderOptions::default()
    };
    let aa = render_view(&caster, &mesh, Some(&regions), &views[0], &aa, 0).unwrap();
    // Ground truth does not depend on the image effects.
    assert_eq!(plain.faces, blurred.faces);
    assert_eq!(plain.labels, aa.labels);
    // Blur lowers the horizontal gradient energy; noise has the requested std.
    let grad = |img: &image::RgbImage| {
        img.as_raw()
            .chunks_exact(3)
            .collect::<Vec<_>>()
            .windows(2)
            .map(|p| (p[0][1] as f64 - p[1][1] as f64).powi(2))
            .sum::<f64>()
    };
    assert!(grad(&blurred.image) < 0.6 * grad(&plain.image));
    let diff: Vec<f64> = plain
        .image
        .as_raw()
        .iter()
        .zip(noisy.image.as_raw())
        .map(|(a, b)| *b as f64 - *a as f64)
        .collect();
    let std = (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt();
    assert!((std - 5.0).abs() < 0.5, "noise std {std}");
    // Supersampling keeps the image close to the centre-sampled one on average.
    let mad: f64 = plain
        .image
        .as_raw()
        .iter()
        .zip(aa.image.as_raw())
        .map(|(a, b)| (*a as f64 - *b as f64).abs())
        .sum::<f64>()
        / diff.len() as f64;
    assert!(mad > 0.0 && mad < 20.0, "mean abs difference {mad}");
}

#[test]
fn written_scene_reads_back() {
    let mut spec = SceneSpec::tiny();
    spec.turntable.azimuths = 2;
    spec.turntable.elevations = 1;
    let scene = SyntheticScene::generate(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    scene.write_to_dir(dir.path()).unwrap();
    for (v, img) in scene.views.iter().zip(&scene.images) {
        let back = image::open(dir.path().join("images").join(&v.name))
            .unwrap()
            .into_rgb8();
        assert_eq!(&back, img);
    }
    let mesh = sherd_raster::io::read_mesh(dir.path().join("mesh.glb")).unwrap();
    assert_eq!(mesh.positions, scene.mesh.positions);
    assert_eq!(mesh.texture, scene.mesh.texture);
    let cams: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("cameras.json")).unwrap()).unwrap();
    let t = &cams["views"][1]["cam_from_world"]["tvec"];
    assert_eq!(
        t[2].as_f64().unwrap(),
        scene.views[1].cam_from_world.translation.z
    );
}

#[test]
fn distorted_cameras_render_consistently_with_their_projection() {
    let mut spec = SceneSpec::tiny();
    spec.turntable.camera.model = sherd_raster::CameraModelId::SimpleRadial;
    spec.turntable.camera.distortion = vec![-0.2];
    let scene = SyntheticScene::generate(&spec).unwrap();
    for (v, faces) in scene.views.iter().zip(&scene.face_buffers) {
        let w = v.camera.width as i64;
        for p in scene.mesh.positions.iter().step_by(11) {
            let in_cam = v.cam_from_world.transform_point(&p.cast::<f64>());
            let px = v.camera.project(&in_cam.coords).unwrap();
            let (c, r) = (px.x.floor() as i64, px.y.floor() as i64);
            let covered = (-1..=1)
                .any(|dr| (-1..=1).any(|dc| faces[((r + dr) * w + c + dc) as usize] != u32::MAX));
            assert!(
                covered,
                "{}: vertex at {px:?} not in the silhouette",
                v.name
            );
        }
    }
}
