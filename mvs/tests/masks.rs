//! Coarse-mesh masks: against an analytic box seen by synthetic cameras, the bounding-box crop,
//! the file layout `densify --masks` reads, and the Sceaux castle model.

use nalgebra::{Point2, Point3, Vector3};
use sherd_mvs::masks::{
    coarse_masks, coarse_masks_of_model, mask_path, write_masks, CoarseSurface, MaskInput,
    MaskOptions, MaskView,
};
use sherd_raster::{Camera, CameraModelId, Rigid3};

/// A camera at `centre` looking at the origin.
fn look_at(centre: Vector3<f64>) -> Rigid3 {
    let z = centre.normalize();
    // Image down along world y (x for a view along y).
    let down = if z.y.abs() > 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    Rigid3::look_at(&centre.into(), &Point3::origin(), &-down).expect("not along down")
}

/// Points on the surface of the box [-1, 1]^3 (a grid on each face) seen by every view,
/// plus `outliers` far away.
fn box_input(outliers: &[Point3<f64>]) -> MaskInput {
    let camera = Camera::new(CameraModelId::Pinhole, 80, 60, vec![70.0, 70.0, 40.0, 30.0]).unwrap();
    let views: Vec<MaskView> = (0..4)
        .map(|i| {
            let a = i as f64 * 1.3 + 0.2;
            MaskView {
                name: format!("v{i}.png"),
                camera: camera.clone(),
                cam_from_world: look_at(Vector3::new(6.0 * a.cos(), 2.0, 6.0 * a.sin())),
            }
        })
        .collect();
    let all: Vec<u32> = (0..views.len() as u32).collect();
    let mut points = Vec::new();
    let g: Vec<f64> = (0..=10).map(|i| -1.0 + 0.2 * i as f64).collect();
    for axis in 0..3 {
        for side in [-1.0, 1.0] {
            for &a in &g {
                for &b in &g {
                    let mut p = [0.0; 3];
                    p[axis] = side;
                    p[(axis + 1) % 3] = a;
                    p[(axis + 2) % 3] = b;
                    points.push((Point3::from(p), all.clone()));
                }
            }
        }
    }
    for o in outliers {
        points.push((*o, all.clone()));
    }
    MaskInput { views, points }
}

/// Whether the ray through a pixel centre hits the box [-1, 1]^3 (slab test).
fn ray_hits_box(view: &MaskView, col: u32, row: u32) -> bool {
    let ray_in_cam = view
        .camera
        .ray_in_cam(Point2::new(col as f64 + 0.5, row as f64 + 0.5));
    let world_from_cam = view.cam_from_world.inverse();
    let o = world_from_cam.translation;
    let d = world_from_cam.rotation * ray_in_cam.into_inner();
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((-1.0 - o[k]) / d[k], (1.0 - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    t0 <= t1
}

#[test]
fn hull_masks_match_the_analytic_box() {
    let input = box_input(&[]);
    // Poisson of sparse box samples misses ~60 % of the box (rounded, trimmed edges), which
    // is why the hull is the default surface.
    for surface in [CoarseSurface::ConvexHull] {
        let options = MaskOptions {
            dilate_px: 0,
            bbox: Some(([-2.0; 3], [2.0; 3])),
            surface,
            ..Default::default()
        };
        let result = coarse_masks(&input, &options).unwrap();
        assert_eq!(result.masks.len(), 4);
        assert_eq!(result.points_kept, input.points.len());
        for (view, (name, mask)) in input.views.iter().zip(&result.masks) {
            assert_eq!(name, &view.name);
            let (mut agree, mut inside, mut extra) = (0usize, 0usize, 0usize);
            for row in 0..mask.height {
                for col in 0..mask.width {
                    let truth = ray_hits_box(view, col, row);
                    inside += truth as usize;
                    agree += (truth == mask.get(col, row)) as usize;
                    extra += (!truth && mask.get(col, row)) as usize;
                }
            }
            let share = agree as f64 / (mask.width * mask.height) as f64;
            assert!(inside > 300, "box too small in {name}");
            // The hull is the box exactly (pixels on its outline may differ).
            let bar = 0.99;
            assert!(
                share >= bar,
                "{surface:?} {name}: {share} of pixels agree, {extra} extra of {inside}"
            );
        }
    }
}

#[test]
fn bbox_crop_and_estimate_drop_outliers() {
    let far = Point3::new(0.0, 0.0, 4.5);
    let input = box_input(&[far]);
    // Given box: the outlier is cropped; the estimated box (quantiles) drops it too.
    for bbox in [Some(([-1.5; 3], [1.5; 3])), None] {
        let options = MaskOptions {
            dilate_px: 0,
            bbox,
            surface: CoarseSurface::ConvexHull,
            ..Default::default()
        };
        let result = coarse_masks(&input, &options).unwrap();
        assert_eq!(result.points_kept, input.points.len() - 1, "{bbox:?}");
        assert!(result.bbox.1[2] < 4.0, "{:?}", result.bbox);
        for (view, (_, mask)) in input.views.iter().zip(&result.masks) {
            let p = view
                .camera
                .project(&view.cam_from_world.transform_point(&far).coords)
                .unwrap();
            let inside_image = p.x >= 0.0 && p.y >= 0.0 && p.x < 80.0 && p.y < 60.0;
            let (col, row) = (p.x as u32, p.y as u32);
            if inside_image && !ray_hits_box(view, col, row) {
                assert!(!mask.get(col, row), "outlier pixel masked in {}", view.name);
            }
        }
    }
}

#[test]
fn dilation_grows_by_the_radius() {
    let input = box_input(&[]);
    let base = MaskOptions {
        dilate_px: 0,
        surface: CoarseSurface::ConvexHull,
        bbox: Some(([-2.0; 3], [2.0; 3])),
        ..Default::default()
    };
    let tight = coarse_masks(&input, &base).unwrap();
    let wide = coarse_masks(
        &input,
        &MaskOptions {
            dilate_px: 3,
            ..base
        },
    )
    .unwrap();
    for ((_, a), (_, b)) in tight.masks.iter().zip(&wide.masks) {
        // Brute force: b is set exactly where a set pixel lies within 3 px.
        for row in 0..a.height as i64 {
            for col in 0..a.width as i64 {
                let mut near = false;
                for dy in -3i64..=3 {
                    for dx in -3i64..=3 {
                        let (c, r) = (col + dx, row + dy);
                        if dx * dx + dy * dy <= 9 && c >= 0 && r >= 0 && a.get(c as u32, r as u32) {
                            near = true;
                        }
                    }
                }
                assert_eq!(b.get(col as u32, row as u32), near, "pixel {col},{row}");
            }
        }
    }
}

#[test]
fn written_masks_are_what_densify_reads() {
    let input = box_input(&[]);
    let options = MaskOptions {
        dilate_px: 2,
        surface: CoarseSurface::ConvexHull,
        ..Default::default()
    };
    let result = coarse_masks(&input, &options).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    assert_eq!(write_masks(tmp.path(), &result.masks).unwrap(), 4);
    let img_path = tmp.path().join("image.png");
    image::RgbImage::new(80, 60).save(&img_path).unwrap();
    for (name, mask) in &result.masks {
        let path = mask_path(tmp.path(), name);
        assert_eq!(path, tmp.path().join(format!("{name}.png")));
        let view = sherd_mvs::load_view_image(&img_path, (80, 60), (80, 60), Some(&path)).unwrap();
        let read = view.mask.unwrap();
        let expected: Vec<bool> = mask.data.iter().map(|&m| m != 0).collect();
        assert_eq!(read, expected, "{name}");
    }
}

#[test]
fn no_points_or_flat_points_are_clear_errors() {
    let mut input = box_input(&[]);
    input.points.clear();
    let err = coarse_masks(&input, &MaskOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no sparse points"), "{err}");
    let input = box_input(&[]);
    let options = MaskOptions {
        bbox: Some(([5.0; 3], [6.0; 3])),
        ..Default::default()
    };
    let err = coarse_masks(&input, &options).unwrap_err().to_string();
    assert!(err.contains("bounding box"), "{err}");
}

#[test]
fn sceaux_masks_cover_the_observations() {
    let rel = "oracles/sceaux_castle/colmap-3.8";
    let Some(shared) = sherd_testkit::shared(rel) else {
        return;
    };
    let dir = shared.join(rel);
    let mut rec = sherd_sfm::model::read_model(&dir).unwrap();
    // Three images keep the test fast; the others stay in the model, unregistered.
    for image in rec.images.values_mut().skip(3) {
        image.registered = false;
    }
    let options = MaskOptions::default();
    let result = coarse_masks_of_model(&rec, &options).unwrap();
    assert_eq!(result.masks.len(), rec.num_registered_images());
    let (lo, hi) = result.bbox;
    let (mut seen, mut covered) = (0usize, 0usize);
    let mut coverage = Vec::new();
    for (image, (name, mask)) in rec.registered_images().zip(&result.masks) {
        assert_eq!(&image.name, name);
        let camera = rec.camera_of(image).unwrap();
        assert_eq!((mask.width, mask.height), (camera.width, camera.height));
        coverage.push(mask.count() as f64 / (mask.width * mask.height) as f64);
        for p in &image.points2d {
            let Some(id) = p.point3d_id else { continue };
            let point = &rec.points3d[&id];
            let inside = (0..3).all(|k| point.xyz[k] >= lo[k] && point.xyz[k] <= hi[k]);
            let mut seen_by: Vec<_> = point
                .track
                .iter()
                .filter(|t| rec.images[&t.image_id].registered)
                .map(|t| t.image_id)
                .collect();
            seen_by.dedup();
            if inside && seen_by.len() >= options.min_track_length {
                seen += 1;
                covered += mask.get(p.xy.x as u32, p.xy.y as u32) as usize;
            }
        }
    }
    let share = covered as f64 / seen as f64;
    eprintln!(
        "Sceaux: {:?} surface, {} of {} points kept, observations covered {share:.4}, mask coverage {coverage:.2?}",
        result.surface, result.points_kept, result.points_total
    );
    assert!(
        share > 0.98,
        "only {share} of the kept observations are inside the masks"
    );
    assert!(coverage.iter().all(|&c| c < 0.999), "{coverage:?}");
}
