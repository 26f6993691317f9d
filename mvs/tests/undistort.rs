//! Undistortion against COLMAP 3.8's `image_undistorter` output for Sceaux castle, and
//! synthetic checks of the camera and the remap.

use nalgebra::Point2;
use sherd_mvs::{
    undistort_camera, undistort_folder, undistort_model, UndistortMap, UndistortOptions,
};
use sherd_raster::{Camera, CameraModelId};

fn shared() -> Option<std::path::PathBuf> {
    sherd_testkit::shared("oracles/sceaux_castle/colmap-3.8-undistorted")
}

#[test]
fn sceaux_cameras_match_colmap() {
    let Some(shared) = shared() else { return };
    let rec =
        sherd_sfm::model::read_model(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let oracle = sherd_sfm::model::read_model(
        &shared.join("oracles/sceaux_castle/colmap-3.8-undistorted/sparse"),
    )
    .unwrap();
    let ours = undistort_model(&rec, &UndistortOptions::default()).unwrap();
    assert_eq!(ours.reconstruction.cameras.len(), oracle.cameras.len());
    for (id, theirs) in &oracle.cameras {
        let mine = &ours.reconstruction.cameras[id].camera;
        assert_eq!(mine.model, CameraModelId::Pinhole);
        assert_eq!(
            (mine.width, mine.height),
            (theirs.camera.width, theirs.camera.height)
        );
        for (a, b) in mine.params.iter().zip(&theirs.camera.params) {
            assert!(
                (a - b).abs() < 1e-6,
                "{:?} vs {:?}",
                mine.params,
                theirs.camera.params
            );
        }
    }
    // 2D points: COLMAP maps them through the same cameras.
    let mut worst = 0f64;
    for image in oracle.images.values() {
        let mine = ours.reconstruction.image_by_name(&image.name).unwrap();
        assert_eq!(mine.points2d.len(), image.points2d.len());
        for (a, b) in mine.points2d.iter().zip(&image.points2d) {
            worst = worst.max((a.xy - b.xy).norm());
        }
    }
    assert!(worst < 1e-3, "worst 2D point difference {worst} px");
}

#[test]
fn sceaux_images_match_colmap() {
    let Some(shared) = shared() else { return };
    let base = shared.join("oracles/sceaux_castle");
    let mut rec = sherd_sfm::model::read_model(&base.join("colmap-3.8")).unwrap();
    // Two images keep the test fast.
    let keep: Vec<_> = rec.images.keys().copied().take(2).collect();
    rec.images.retain(|id, _| keep.contains(id));
    let tmp = tempfile::tempdir().unwrap();
    let summary = undistort_folder(
        &rec,
        &shared.join("data/sceaux_castle/images"),
        tmp.path(),
        &UndistortOptions::default(),
    )
    .unwrap();
    assert_eq!(summary.images, 2);
    let written = sherd_sfm::model::read_model(&summary.model_dir).unwrap();
    assert_eq!(written.images.len(), 2);
    for image in rec.images.values() {
        let ours = image::open(summary.images_dir.join(&image.name))
            .unwrap()
            .to_rgb8();
        let theirs = image::open(base.join("colmap-3.8-undistorted/images").join(&image.name))
            .unwrap()
            .to_rgb8();
        assert_eq!(ours.dimensions(), theirs.dimensions());
        let (mut sum, mut n) = (0f64, 0usize);
        for (a, b) in ours.as_raw().iter().zip(theirs.as_raw()) {
            sum += (*a as f64 - *b as f64).abs();
            n += 1;
        }
        let mean = sum / n as f64;
        eprintln!(
            "{}: mean abs difference to COLMAP {mean:.3} grey levels",
            image.name
        );
        // Both are JPEG re-encodings of the same bilinear remap.
        assert!(mean < 2.5, "{}: mean abs difference {mean}", image.name);
    }
}

#[test]
fn blank_pixels_bracket_the_image() {
    // Barrel distortion: with blank_pixels = 1 every distorted pixel lands inside the
    // undistorted image; with 0 every undistorted pixel comes from inside the distorted one.
    let camera = Camera::new(
        CameraModelId::SimpleRadial,
        200,
        150,
        vec![180.0, 100.0, 75.0, -0.2],
    )
    .unwrap();
    for blank in [0.0, 1.0] {
        let options = UndistortOptions {
            blank_pixels: blank,
            ..Default::default()
        };
        let pinhole = undistort_camera(&camera, &options).unwrap();
        let map = UndistortMap::new(&camera, &pinhole);
        let (w, h) = (camera.width as f32, camera.height as f32);
        if blank == 0.0 {
            // Allow half a pixel: the bounds are taken at border pixel centres.
            let outside = map
                .source_xy
                .iter()
                .filter(|p| p[0] < 0.0 || p[1] < 0.0 || p[0] > w || p[1] > h)
                .count();
            assert_eq!(outside, 0, "{pinhole:?}");
        } else {
            for (x, y) in [
                (0.5, 0.5),
                (199.5, 0.5),
                (0.5, 149.5),
                (199.5, 149.5),
                (100.0, 0.5),
            ] {
                let xy = camera.cam_from_img(Point2::new(x, y));
                let p = pinhole.img_from_cam(xy);
                assert!(
                    p.x >= -0.5
                        && p.y >= -0.5
                        && p.x <= pinhole.width as f64 + 0.5
                        && p.y <= pinhole.height as f64 + 0.5,
                    "{p:?} outside {pinhole:?}"
                );
            }
        }
    }
}

#[test]
fn remap_of_a_pinhole_camera_is_the_identity() {
    let camera = Camera::new(CameraModelId::SimplePinhole, 40, 30, vec![50.0, 20.0, 15.0]).unwrap();
    let pinhole = undistort_camera(&camera, &UndistortOptions::default()).unwrap();
    assert_eq!((pinhole.width, pinhole.height), (40, 30));
    let img =
        image::RgbImage::from_fn(40, 30, |x, y| image::Rgb([(x * 6) as u8, (y * 8) as u8, 7]));
    let out = UndistortMap::new(&camera, &pinhole).warp(&img).unwrap();
    assert_eq!(out, img);
}

#[test]
fn max_image_size_rescales() {
    let camera = Camera::new(
        CameraModelId::SimpleRadial,
        400,
        300,
        vec![350.0, 200.0, 150.0, -0.1],
    )
    .unwrap();
    let options = UndistortOptions {
        max_image_size: Some(100),
        ..Default::default()
    };
    let pinhole = undistort_camera(&camera, &options).unwrap();
    assert!(pinhole.width.max(pinhole.height) <= 100, "{pinhole:?}");
    let full = undistort_camera(&camera, &UndistortOptions::default()).unwrap();
    let s = pinhole.width as f64 / full.width as f64;
    assert!((pinhole.params[0] / full.params[0] - s).abs() < 1e-9);
    assert!(UndistortOptions {
        blank_pixels: 2.0,
        ..Default::default()
    }
    .validate()
    .is_err());
}
