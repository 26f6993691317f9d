//! Bad input for undistortion, masks and densification's image reading: clear errors naming
//! the file, and nothing written before the inputs are checked.

use std::path::Path;

use sherd_mvs::{densify, read_scene, undistort_folder, DensifyOptions, UndistortOptions};

/// A PNG whose header claims `w` x `h` pixels (no image data: only the header is valid).
fn fake_png_header(path: &Path, w: u32, h: u32) {
    std::fs::write(path, sherd_io::fault::png_claiming(w, h)).unwrap();
}

fn write_model(dir: &Path, model: &str, w: u32, h: u32) {
    std::fs::create_dir_all(dir).unwrap();
    let params = if model == "SIMPLE_RADIAL" {
        "30 16 12 -0.1"
    } else {
        "30 30 16 12"
    };
    std::fs::write(
        dir.join("cameras.txt"),
        format!("1 {model} {w} {h} {params}\n"),
    )
    .unwrap();
    std::fs::write(
        dir.join("images.txt"),
        "1 1 0 0 0 0 0 0 1 a.png\n16 12 1 20 14 2 12 14 3\n2 1 0 0 0 -0.5 0 0 1 b.png\n16 12 1 20 14 2 12 14 3\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("points3D.txt"),
        "1 0 0 5 128 128 128 0.5 1 0 2 0\n2 0.2 0.1 5 128 128 128 0.5 1 1 2 1\n3 -0.2 0.1 6 128 128 128 0.5 1 2 2 2\n",
    )
    .unwrap();
}

fn write_image(path: &Path, w: u32, h: u32) {
    image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 7) as u8, (y * 11) as u8, 90]))
        .save(path)
        .unwrap();
}

fn files_under(dir: &Path) -> usize {
    if !dir.exists() {
        return 0;
    }
    walk(dir)
}

fn walk(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p)
            } else {
                1
            }
        })
        .sum()
}

#[test]
fn undistort_missing_image_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("sparse");
    write_model(&model, "SIMPLE_RADIAL", 32, 24);
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    write_image(&images.join("a.png"), 32, 24);
    let rec = sherd_sfm::model::read_model(&model).unwrap();
    let out = tmp.path().join("out");
    let err = undistort_folder(&rec, &images, &out, &UndistortOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("b.png") && err.contains("missing"), "{err}");
    assert_eq!(files_under(&out), 0, "partial output after an error");

    // Wrong size: named, nothing written either.
    write_image(&images.join("b.png"), 30, 24);
    let err = undistort_folder(&rec, &images, &out, &UndistortOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("b.png") && err.contains("30x24"), "{err}");
    assert_eq!(files_under(&out), 0);

    // Fixed: both images and the three model files.
    write_image(&images.join("b.png"), 32, 24);
    let summary = undistort_folder(&rec, &images, &out, &UndistortOptions::default()).unwrap();
    assert_eq!(summary.images, 2);
    assert_eq!(files_under(&out), 5);
}

#[test]
fn huge_images_are_refused_before_decoding() {
    let tmp = tempfile::tempdir().unwrap();
    // A model whose camera is over the size guard's limit is refused when it is read.
    let huge = tmp.path().join("huge");
    write_model(&huge, "PINHOLE", 40000, 30000);
    let err = read_scene(&huge).unwrap_err().to_string();
    assert!(
        err.contains("cameras.txt") && err.contains("40000 x 30000") && err.contains("limit"),
        "{err}"
    );
    // Photos whose headers claim more than the limit, for a model of a plausible size.
    let model = tmp.path().join("sparse");
    write_model(&model, "PINHOLE", 8000, 6000);
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    fake_png_header(&images.join("a.png"), 40000, 30000);
    fake_png_header(&images.join("b.png"), 40000, 30000);
    let scene = read_scene(&model).unwrap();
    let err = densify(&scene, &images, None, &DensifyOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(".png") && err.contains("40000x30000") && err.contains("limit"),
        "{err}"
    );
    let rec = sherd_sfm::model::read_model(&model).unwrap();
    let out = tmp.path().join("out");
    let err = undistort_folder(&rec, &images, &out, &UndistortOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("40000x30000") && err.contains("limit"),
        "{err}"
    );
    assert_eq!(files_under(&out), 0);
}

#[test]
fn masks_of_a_model_without_points_or_images() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("sparse");
    write_model(&model, "PINHOLE", 32, 24);
    let mut rec = sherd_sfm::model::read_model(&model).unwrap();
    let options = sherd_mvs::masks::MaskOptions::default();
    rec.points3d.clear();
    for image in rec.images.values_mut() {
        for p in &mut image.points2d {
            p.point3d_id = None;
        }
    }
    let err = sherd_mvs::masks::coarse_masks_of_model(&rec, &options)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no sparse points"), "{err}");
    for image in rec.images.values_mut() {
        image.registered = false;
    }
    let err = sherd_mvs::masks::coarse_masks_of_model(&rec, &options)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no registered images"), "{err}");
    let err = undistort_folder(
        &rec,
        tmp.path(),
        &tmp.path().join("o"),
        &UndistortOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no registered images"), "{err}");
}
