//! Guided re-registration of the HSI camera against synthetic truth: the demo's sherd, the
//! photos nearest the HSI viewpoint with their true poses, the true mesh, and an HSI pose that
//! starts off along the weakly constrained direction (orbiting the object: rotation and a
//! sideways shift that keep the object where it was in the image), as SfM's error is. Then
//! the patch alignment of points on the true surface (as a perfect SfM's) from that result.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use sherd::demo::{demo_artefact_spec, DemoOptions};
use sherd::pipeline::run::hsi_patch::{align_patches, GreyF, ModelPoint, PatchOptions, PatchPhoto};
use sherd::pipeline::run::hsi_register::{
    guided_registration, select_photos, GuidedOptions, Photo,
};
use sherd::raster::raycast::RayCaster;
use sherd::raster::Rigid3;
use sherd::sift::{extract_grey, Features, GreyImage, SiftExtractionOptions};
use sherd::synthetic::{turntable_views, RenderOptions, Renderer};

fn grey(img: &image::RgbImage) -> GreyImage {
    sherd::sift::grey::to_grey(&image::DynamicImage::ImageRgb8(img.clone()))
}

/// `pose` orbited about `pivot` (world) by `angle_deg` around `axis` (world).
fn orbit(pose: &Rigid3, pivot: &Point3<f64>, axis: &Vector3<f64>, angle_deg: f64) -> Rigid3 {
    let r = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(*axis),
        angle_deg.to_radians(),
    );
    // world' = pivot + r (world - pivot): the camera moves with the world points it sees.
    let world_from_cam = pose.inverse();
    let moved = Rigid3 {
        rotation: r * world_from_cam.rotation,
        translation: pivot.coords + r * (world_from_cam.translation - pivot.coords),
    };
    moved.inverse()
}

#[test]
fn guided_registration_recovers_the_hsi_pose_from_an_orbit_error() {
    let mut opts = DemoOptions::new("/tmp/unused");
    opts.width = Some(640);
    opts.hsi_size = Some(384);
    let spec = demo_artefact_spec(&opts);
    let (mesh, regions) = spec.scene.textured_mesh().unwrap();
    let caster = RayCaster::new(&mesh).unwrap();
    let renderer = Renderer::new(&caster, &mesh, Some(&regions)).unwrap();
    let views = turntable_views(&spec.scene.turntable).unwrap();
    let hsi = spec.hsi.view("hsi").unwrap();
    let render = RenderOptions {
        seed: 3,
        ..spec.scene.render.clone()
    };

    let guided = GuidedOptions::default();
    let poses: Vec<Rigid3> = views.iter().map(|v| v.cam_from_world).collect();
    let chosen = select_photos(&hsi.cam_from_world, &poses, &guided);
    assert!(chosen.len() >= 4, "photos near the HSI view: {chosen:?}");
    let sift = SiftExtractionOptions::default();
    let greys: Vec<GreyImage> = chosen
        .iter()
        .map(|&i| grey(&renderer.render(&views[i], &render, i as u64).unwrap().image))
        .collect();
    let features: Vec<Features> = greys
        .iter()
        .map(|g| extract_grey(g, &sift).unwrap())
        .collect();
    let photos: Vec<Photo> = chosen
        .iter()
        .zip(&features)
        .map(|(&i, f)| Photo {
            camera: &views[i].camera,
            cam_from_world: views[i].cam_from_world,
            features: f,
        })
        .collect();
    let hsi_img = renderer.render(&hsi, &render, 99).unwrap().image;
    let hsi_features = extract_grey(&grey(&hsi_img), &sift).unwrap();

    // 0.5 deg about the camera's x axis and 0.3 deg about its y axis, pivoting on the object
    // centre: the object barely moves in the image.
    let world_from_hsi = hsi.cam_from_world.inverse();
    let (x, y) = (
        world_from_hsi.rotation * Vector3::x(),
        world_from_hsi.rotation * Vector3::y(),
    );
    let start = orbit(
        &orbit(&hsi.cam_from_world, &Point3::origin(), &x, 0.5),
        &Point3::origin(),
        &y,
        0.3,
    );
    let error = |p: &Rigid3| {
        sherd::raster::pose::rotation_angle(&p.rotation, &hsi.cam_from_world.rotation).to_degrees()
    };
    assert!(error(&start) > 0.5, "start error {}", error(&start));

    let r = guided_registration(
        &hsi.camera,
        &start,
        &hsi_features,
        &photos,
        &caster,
        &guided,
    )
    .unwrap()
    .expect("enough correspondences");
    let size = mesh
        .bounds()
        .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
        .unwrap();
    let centre_error = (r.cam_from_world.centre() - hsi.centre_in_world()).norm() / size;
    println!(
        "keypoints {} on mesh {} triangulated {} inliers {}; rms {:.3} -> {:.3} px; rotation \
         error {:.4} -> {:.4} deg, centre error {:.4} % of size",
        r.keypoints,
        r.on_mesh,
        r.triangulated,
        r.inliers,
        r.rms_px_before,
        r.rms_px_after,
        error(&start),
        error(&r.cam_from_world),
        100.0 * centre_error
    );
    assert!(r.inliers >= 200, "{} inliers", r.inliers);
    assert!(
        error(&r.cam_from_world) < 0.1,
        "rotation error {} deg",
        error(&r.cam_from_world)
    );
    assert!(centre_error < 0.005, "centre error {centre_error}");

    // Patch alignment from there, on the photos' keypoints back-projected onto the true mesh.
    let mut points = Vec::new();
    for (k, (&i, f)) in chosen.iter().zip(&features).enumerate() {
        let view = &views[i];
        let centre = view.cam_from_world.centre();
        let world_from_cam = view.cam_from_world.inverse();
        for kp in f.keypoints.iter().step_by(2) {
            let px = nalgebra::Point2::new(kp.x as f64, kp.y as f64);
            let ray = world_from_cam
                .rotation
                .transform_vector(&view.camera.cam_from_img(px).coords.push(1.0));
            if let Some(hit) = caster.closest_hit(&centre, &ray, 0.0, f64::INFINITY) {
                points.push(ModelPoint {
                    xyz: (centre + ray * hit.t).coords,
                    photos: vec![k],
                });
            }
        }
    }
    let patch_photos: Vec<PatchPhoto> = chosen
        .iter()
        .zip(&greys)
        .map(|(&i, g)| PatchPhoto {
            camera: &views[i].camera,
            cam_from_world: views[i].cam_from_world,
            grey: GreyF::from_grey(g),
            scale: nalgebra::Vector2::new(1.0, 1.0),
        })
        .collect();
    let a = align_patches(
        &hsi.camera,
        &r.cam_from_world,
        &GreyF::from_grey(&grey(&hsi_img)),
        &points,
        &patch_photos,
        &mesh,
        &caster,
        &PatchOptions::default(),
    )
    .expect("enough patches");
    let patch_centre_error = (a.cam_from_world.centre() - hsi.centre_in_world()).norm() / size;
    println!(
        "patches: candidates {} matched {} inliers {} rms {:.3} px; rotation error {:.4} deg, \
         centre error {:.4} % of size",
        a.candidates,
        a.matched,
        a.inliers,
        a.rms_px,
        error(&a.cam_from_world),
        100.0 * patch_centre_error
    );
    assert!(a.inliers >= 500, "{} patch inliers", a.inliers);
    assert!(a.rms_px < 0.4, "patch rms {} px", a.rms_px);
    assert!(
        error(&a.cam_from_world) < 0.5 * error(&r.cam_from_world).max(0.02),
        "rotation error {} deg after patches, {} before",
        error(&a.cam_from_world),
        error(&r.cam_from_world)
    );
}
