//! The OpenMVS mesh of the Sceaux castle seen by the COLMAP cameras it was built from: the
//! ray-cast masks must cover the castle where its sparse points are observed, and the
//! ray-cast depth must agree with the depth of those points.

use std::path::PathBuf;

use sherd::raster::raycast::{PerspectiveView, RayCaster};
use sherd::sfm::model::read_model;

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

#[test]
fn raster_sceaux_masks_cover_observed_points() {
    let Some(shared) = shared() else { return };
    let oracle = shared.join("oracles/sceaux_castle");
    let mesh =
        sherd::raster::io::read_mesh(oracle.join("openmvs-2.3.0/scene_dense_mesh.ply")).unwrap();
    let model = read_model(&oracle.join("colmap-3.8-undistorted/sparse")).unwrap();
    let caster = RayCaster::new(&mesh).unwrap();
    // Quarter resolution keeps the test fast; points are scaled to the rendered size.
    let scale = 0.25;
    let out_dir = std::env::temp_dir().join("sherd_raster_sceaux");
    std::fs::create_dir_all(&out_dir).unwrap();
    let mut images = 0;
    for image in model.registered_images() {
        let full = model.camera_of(image).unwrap();
        let camera = full.rescaled(scale, scale).unwrap();
        let (sx, sy) = (
            camera.width as f64 / full.width as f64,
            camera.height as f64 / full.height as f64,
        );
        let view = PerspectiveView::new(&camera, image.cam_from_world).unwrap();
        let faces = caster.face_buffer(&view);
        let mask = faces.mask();
        let coverage = mask.count() as f64 / mask.data.len() as f64;
        let dilated = mask.dilated(2);
        mask.write_png(&out_dir.join(format!("{}.mask.png", image.name)))
            .unwrap();

        if images < 2 {
            // For a human look: the photo at the rendered size with the mask outline in red.
            let photo = image::open(
                oracle
                    .join("colmap-3.8-undistorted/images")
                    .join(&image.name),
            )
            .unwrap()
            .resize_exact(
                camera.width,
                camera.height,
                image::imageops::FilterType::Triangle,
            )
            .to_rgb8();
            let mut overlay = photo;
            let outline = mask.outline();
            for (px, &o) in overlay.pixels_mut().zip(&outline.data) {
                if o != 0 {
                    *px = image::Rgb([255, 0, 0]);
                }
            }
            overlay
                .save(out_dir.join(format!("{}.overlay.png", image.name)))
                .unwrap();
        }
        let (mut observed, mut inside, mut depth_ok, mut depth_checked) = (0, 0, 0, 0);
        for p2 in &image.points2d {
            let Some(id) = p2.point3d_id else { continue };
            let point = &model.points3d[&id];
            observed += 1;
            let (col, row) = ((p2.xy.x * sx) as u32, (p2.xy.y * sy) as u32);
            if dilated.get(col, row) {
                inside += 1;
            }
            let i = row as usize * camera.width as usize + col as usize;
            if col < camera.width && row < camera.height && faces.face[i] >= 0 {
                let z_point = image.cam_from_world.transform_point(&point.xyz).z;
                depth_checked += 1;
                // The surface reconstructed from the points passes within a few percent of
                // them (the same pixel may see a nearby occluder: allowed as a minority).
                if ((faces.depth[i] as f64) / z_point - 1.0).abs() < 0.03 {
                    depth_ok += 1;
                }
            }
        }
        let inside_frac = inside as f64 / observed as f64;
        let depth_frac = depth_ok as f64 / depth_checked as f64;
        eprintln!(
            "{}: coverage {:.3}, observed points in mask {:.3} ({inside}/{observed}), depth within 3% {:.3}",
            image.name, coverage, inside_frac, depth_frac
        );
        assert!(coverage > 0.3, "{}: coverage {coverage}", image.name);
        assert!(inside_frac > 0.99, "{}: {inside_frac}", image.name);
        assert!(depth_frac > 0.95, "{}: {depth_frac}", image.name);
        images += 1;
    }
    assert_eq!(images, 11);
}
