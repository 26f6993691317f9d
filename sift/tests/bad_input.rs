//! Bad input gives clear errors naming the file; odd but valid input works.

mod common;

use std::path::Path;

use image::{ImageBuffer, Luma, Rgb};
use sherd_sift::{extract_file, SiftError, SiftExtractionOptions};

/// A textured test image: smooth blobs, so SIFT finds keypoints.
fn blobs(w: u32, h: u32) -> ImageBuffer<Rgb<u8>, Vec<u8>> {
    ImageBuffer::from_fn(w, h, |x, y| {
        let (fx, fy) = (x as f32, y as f32);
        let v = 128.0
            + 60.0 * ((fx * 0.11).sin() * (fy * 0.07).cos())
            + 50.0 * (((fx - 60.0).powi(2) + (fy - 40.0).powi(2)) / -300.0).exp();
        let v = v.clamp(0.0, 255.0) as u8;
        Rgb([v, v, v])
    })
}

fn err_of(path: &Path) -> String {
    match extract_file(path, None, &SiftExtractionOptions::default()) {
        Ok(f) => panic!(
            "{} should fail, got {} features",
            path.display(),
            f.keypoints.len()
        ),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_truncated_corrupt_and_tiny_images_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.jpg");
    assert!(err_of(&missing).contains("missing.jpg"));

    let good = dir.path().join("good.jpg");
    blobs(200, 150).save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.path().join("truncated.jpg");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let e = err_of(&truncated);
    assert!(e.contains("truncated.jpg"), "{e}");

    let corrupt = dir.path().join("corrupt.png");
    std::fs::write(&corrupt, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let e = err_of(&corrupt);
    assert!(e.contains("corrupt.png"), "{e}");

    let tiny = dir.path().join("tiny.png");
    blobs(8, 8).save(&tiny).unwrap();
    let e = extract_file(&tiny, None, &SiftExtractionOptions::default()).unwrap_err();
    assert!(
        matches!(e, SiftError::TooSmall { .. }) && e.to_string().contains("tiny.png"),
        "{e}"
    );
}

#[test]
fn sixteen_bit_images_match_their_eight_bit_version() {
    let dir = tempfile::tempdir().unwrap();
    let img8 = blobs(160, 120);
    let p8 = dir.path().join("g8.png");
    let p16 = dir.path().join("g16.png");
    let grey8: ImageBuffer<Luma<u8>, Vec<u8>> =
        ImageBuffer::from_fn(160, 120, |x, y| Luma([img8.get_pixel(x, y)[0]]));
    grey8.save(&p8).unwrap();
    let grey16: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(160, 120, |x, y| {
        Luma([grey8.get_pixel(x, y)[0] as u16 * 257])
    });
    grey16.save(&p16).unwrap();
    let opts = SiftExtractionOptions::default();
    let f8 = extract_file(&p8, None, &opts).unwrap();
    let f16 = extract_file(&p16, None, &opts).unwrap();
    assert!(!f8.keypoints.is_empty());
    assert_eq!(f8, f16);
}

#[test]
fn mask_keeps_only_features_on_nonzero_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("img.png");
    blobs(240, 180).save(&img).unwrap();
    let mask = dir.path().join("mask.png");
    ImageBuffer::from_fn(240, 180, |x, _| Luma([if x >= 120 { 255u8 } else { 0 }]))
        .save(&mask)
        .unwrap();
    let opts = SiftExtractionOptions::default();
    let all = extract_file(&img, None, &opts).unwrap();
    let masked = extract_file(&img, Some(&mask), &opts).unwrap();
    let want: Vec<_> = all
        .keypoints
        .iter()
        .filter(|k| k.x as u32 >= 120)
        .copied()
        .collect();
    assert!(!want.is_empty() && want.len() < all.keypoints.len());
    assert_eq!(masked.keypoints, want);

    let small_mask = dir.path().join("small_mask.png");
    ImageBuffer::from_fn(10, 10, |_, _| Luma([255u8]))
        .save(&small_mask)
        .unwrap();
    let e = extract_file(&img, Some(&small_mask), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("small_mask.png"), "{e}");
}

#[test]
fn domain_size_pooling_pools_descriptors_only() {
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("img.png");
    blobs(200, 150).save(&img).unwrap();
    let plain = extract_file(&img, None, &SiftExtractionOptions::default()).unwrap();
    let unit = SiftExtractionOptions {
        domain_size_pooling: true,
        dsp_min_scale: 1.0,
        dsp_max_scale: 1.0,
        dsp_num_scales: 1,
        ..Default::default()
    };
    // One scale of factor 1 is the plain descriptor.
    assert_eq!(extract_file(&img, None, &unit).unwrap(), plain);
    let dsp = SiftExtractionOptions {
        domain_size_pooling: true,
        ..Default::default()
    };
    let pooled = extract_file(&img, None, &dsp).unwrap();
    assert_eq!(pooled.keypoints, plain.keypoints);
    assert_ne!(pooled.descriptors, plain.descriptors);
}
