//! Bad input gives clear errors naming the problem (and the file where there is one).

use std::path::Path;

use sherd_mvs::{densify, read_scene, DensifyOptions, Scene};

fn write_model(dir: &Path, focal: f64, with_points: bool) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("cameras.txt"),
        format!("# Camera list\n1 PINHOLE 32 24 {focal} {focal} 16 12\n"),
    )
    .unwrap();
    // 2D points observe the 3D points (the model reader checks both sides of each track).
    let obs = if with_points {
        "16 12 1 20 14 2 12 14 3"
    } else {
        ""
    };
    std::fs::write(
        dir.join("images.txt"),
        format!(
            "# Image list\n1 1 0 0 0 0 0 0 1 a.png\n{obs}\n2 1 0 0 0 -0.5 0 0 1 b.png\n{obs}\n"
        ),
    )
    .unwrap();
    let points = if with_points {
        "1 0 0 5 128 128 128 0.5 1 0 2 0\n2 0.2 0.1 5 128 128 128 0.5 1 1 2 1\n3 -0.2 0.1 6 128 128 128 0.5 1 2 2 2\n"
    } else {
        ""
    };
    std::fs::write(
        dir.join("points3D.txt"),
        format!("# 3D point list\n{points}"),
    )
    .unwrap();
}

fn write_image(path: &Path, w: u32, h: u32) {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 7 % 256) as u8, (y * 11 % 256) as u8, 90])
    });
    img.save(path).unwrap();
}

/// The two-view scene under `dir` (`sparse/`, focal 30) with both 32x24 images in `images/`:
/// the scene and the images folder.
fn two_view_scene(dir: &Path, with_points: bool) -> (Scene, std::path::PathBuf) {
    let model = dir.join("sparse");
    write_model(&model, 30.0, with_points);
    let images = dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    write_image(&images.join("a.png"), 32, 24);
    write_image(&images.join("b.png"), 32, 24);
    (read_scene(&model).unwrap(), images)
}

fn options() -> DensifyOptions {
    DensifyOptions {
        resolution_level: 0,
        min_resolution: 8,
        ..Default::default()
    }
}

#[test]
fn missing_image_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("sparse");
    write_model(&model, 30.0, true);
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    write_image(&images.join("a.png"), 32, 24);
    let scene = read_scene(&model).unwrap();
    let err = densify(&scene, &images, None, &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("b.png") && err.contains("missing"), "{err}");
}

#[test]
fn zero_focal_length_is_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("sparse");
    write_model(&model, 0.0, true);
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    write_image(&images.join("a.png"), 32, 24);
    write_image(&images.join("b.png"), 32, 24);
    // The model reader may reject it already; otherwise densification must.
    let err = match read_scene(&model) {
        Err(e) => e.to_string(),
        Ok(scene) => densify(&scene, &images, None, &options())
            .unwrap_err()
            .to_string(),
    };
    assert!(err.to_lowercase().contains("focal"), "{err}");
}

#[test]
fn model_without_points_needs_a_depth_range() {
    let tmp = tempfile::tempdir().unwrap();
    let (scene, images) = two_view_scene(tmp.path(), false);
    let err = densify(&scene, &images, None, &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no sparse points"), "{err}");
}

#[test]
fn wrong_size_mask_and_image_are_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let (scene, images) = two_view_scene(tmp.path(), true);
    let masks = tmp.path().join("masks");
    std::fs::create_dir_all(&masks).unwrap();
    write_image(&masks.join("a.png.png"), 32, 24);
    write_image(&masks.join("b.png.png"), 16, 12);
    let err = densify(&scene, &images, Some(&masks), &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("b.png.png") && err.contains("16x12"), "{err}");

    write_image(&images.join("b.png"), 30, 24);
    let err = densify(&scene, &images, None, &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("b.png") && err.contains("30x24"), "{err}");
}

#[test]
fn a_densification_that_cannot_fit_in_memory_is_refused_before_any_work() {
    if std::fs::read_to_string("/proc/meminfo").is_err() {
        eprintln!("no /proc/meminfo: the memory check cannot run here");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (scene, images) = two_view_scene(tmp.path(), true);
    // A cache larger than any machine's memory.
    let options = DensifyOptions {
        cache_mb: usize::MAX / 2,
        ..options()
    };
    let err = densify(&scene, &images, None, &options)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("not enough memory") && err.contains("densify needs about"),
        "{err}"
    );
    assert!(
        err.contains("cache_mb"),
        "the message names what to change: {err}"
    );
}
