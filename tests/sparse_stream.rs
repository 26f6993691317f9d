//! The sparse chain reading photos from files: sizes checked from the headers before any
//! extraction, a bad file named, and the automatic pair selection exhaustive for few photos.

use std::path::{Path, PathBuf};

use image::codecs::jpeg::JpegEncoder;
use sherd::pipeline::sparse::{default_camera, run_sparse, SparseImage, SparseOptions};

/// A deterministic textured photo (blobs of a hashed lattice, shifted by `shift` pixels).
fn texture(width: u32, height: u32, shift: u32) -> image::RgbImage {
    let cell = |i: u32, j: u32| -> f32 {
        let mut h = (i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663)) as u64;
        h = h.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        ((h >> 40) & 0xFF) as f32
    };
    image::RgbImage::from_fn(width, height, |x, y| {
        let (fx, fy) = ((x + shift) as f32 / 12.0, y as f32 / 12.0);
        let (i, j) = (fx.floor() as u32, fy.floor() as u32);
        let (tx, ty) = (fx.fract(), fy.fract());
        let v = cell(i, j) * (1.0 - tx) * (1.0 - ty)
            + cell(i + 1, j) * tx * (1.0 - ty)
            + cell(i, j + 1) * (1.0 - tx) * ty
            + cell(i + 1, j + 1) * tx * ty;
        let v = v as u8;
        image::Rgb([v, v, v])
    })
}

fn write_jpeg(img: &image::RgbImage, path: &Path) {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    JpegEncoder::new_with_quality(&mut file, 92)
        .encode_image(img)
        .unwrap();
}

fn photos(dir: &Path, n: u32) -> Vec<PathBuf> {
    (0..n)
        .map(|i| {
            let p = dir.join(format!("photo_{i:02}.jpg"));
            write_jpeg(&texture(320, 240, 6 * i), &p);
            p
        })
        .collect()
}

fn quiet() {
    std::env::set_var("SHERD_QUIET", "1");
}

/// A photo of another size in the middle fails before any extraction: the first photo is
/// truncated (its extraction would fail), yet the error is the size of the odd one.
#[test]
fn a_photo_of_another_size_fails_before_extraction() {
    quiet();
    let dir = tempfile::tempdir().unwrap();
    let paths = photos(dir.path(), 5);
    let bytes = std::fs::read(&paths[0]).unwrap();
    std::fs::write(&paths[0], &bytes[..bytes.len() / 3]).unwrap();
    write_jpeg(&texture(300, 240, 0), &paths[2]);
    let images: Vec<SparseImage> = paths.iter().map(SparseImage::from_path).collect();
    let camera = default_camera(320, 240);
    let e = match run_sparse(&images, &camera, &SparseOptions::default()) {
        Ok(_) => panic!("a photo of another size was accepted"),
        Err(e) => format!("{:#}", anyhow::Error::from(e)),
    };
    assert!(
        e.contains("photo_02.jpg") && e.contains("300x240") && e.contains("320x240"),
        "{e}"
    );
    assert!(!e.contains("truncated"), "{e}");
}

/// A truncated JPEG among good ones stops the run with its name.
#[test]
fn a_truncated_photo_is_named() {
    quiet();
    let dir = tempfile::tempdir().unwrap();
    let paths = photos(dir.path(), 6);
    let bytes = std::fs::read(&paths[3]).unwrap();
    std::fs::write(&paths[3], &bytes[..bytes.len() / 2]).unwrap();
    let images: Vec<SparseImage> = paths.iter().map(SparseImage::from_path).collect();
    let e = match run_sparse(
        &images,
        &default_camera(320, 240),
        &SparseOptions::default(),
    ) {
        Ok(_) => panic!("a truncated photo was accepted"),
        Err(e) => format!("{:#}", anyhow::Error::from(e)),
    };
    assert!(e.contains("photo_03.jpg") && e.contains("truncated"), "{e}");
}

/// Few photos: the automatic selection matches every pair, from files or from memory alike.
#[test]
fn auto_matches_few_photos_exhaustively() {
    quiet();
    let dir = tempfile::tempdir().unwrap();
    let paths = photos(dir.path(), 5);
    let from_files: Vec<SparseImage> = paths.iter().map(SparseImage::from_path).collect();
    let camera = default_camera(320, 240);
    let opts = SparseOptions::default();
    let a = run_sparse(&from_files, &camera, &opts).unwrap();
    assert_eq!(a.pair_selection, "exhaustive");
    assert_eq!(a.num_matched_pairs, 10);
    let in_memory: Vec<SparseImage> = paths
        .iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            SparseImage::from_grey(name, sherd_sift::grey::read_grey(p).unwrap())
        })
        .collect();
    let b = run_sparse(&in_memory, &camera, &opts).unwrap();
    assert_eq!(a.features, b.features);
    assert!(a.features.iter().all(|f| !f.keypoints.is_empty()));
}
