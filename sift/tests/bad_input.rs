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

/// The remaining cases of the list: empty files, truncated PNG, corrupt JPEG data,
/// a PNG header declaring 0x0 pixels, a directory in place of an image, a 16-bit RGB image,
/// and images one pixel under / at the minimum side.
#[test]
fn empty_truncated_png_corrupt_jpeg_zero_size_and_edge_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.jpg");
    std::fs::write(&empty, b"").unwrap();
    let e = err_of(&empty);
    assert!(e.contains("empty.jpg"), "{e}");

    let good_png = dir.path().join("good.png");
    blobs(200, 150).save(&good_png).unwrap();
    let bytes = std::fs::read(&good_png).unwrap();
    let truncated = dir.path().join("truncated.png");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = err_of(&truncated);
    assert!(e.contains("truncated.png"), "{e}");

    // A JPEG whose entropy-coded data is overwritten by garbage (headers and EOI intact).
    let good_jpg = dir.path().join("good.jpg");
    blobs(200, 150).save(&good_jpg).unwrap();
    let mut bytes = std::fs::read(&good_jpg).unwrap();
    let n = bytes.len();
    for (i, b) in bytes[n / 4..n - 2].iter_mut().enumerate() {
        *b = if i % 7 == 0 {
            0xFF
        } else {
            (i * 131 % 251) as u8
        };
    }
    let corrupt = dir.path().join("corrupt.jpg");
    std::fs::write(&corrupt, &bytes).unwrap();
    // Either a decoder error naming the file or (when the decoder resynchronises) a valid
    // result: never a panic.
    if let Err(e) = extract_file(&corrupt, None, &SiftExtractionOptions::default()) {
        assert!(e.to_string().contains("corrupt.jpg"), "{e}");
    }

    // PNG signature + IHDR with width = height = 0 (invalid per the PNG spec).
    let mut zero = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR".to_vec();
    zero.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0, 8, 0, 0, 0, 0]);
    zero.extend_from_slice(&[0, 0, 0, 0]); // CRC (wrong, as everything else here)
    let zero_path = dir.path().join("zero.png");
    std::fs::write(&zero_path, &zero).unwrap();
    let e = err_of(&zero_path);
    assert!(e.contains("zero.png"), "{e}");

    let sub = dir.path().join("folder.png");
    std::fs::create_dir(&sub).unwrap();
    let e = err_of(&sub);
    assert!(e.contains("folder.png"), "{e}");

    // 16-bit RGB: reduced to 8 bits as the 8-bit version.
    let rgb8 = blobs(160, 120);
    let rgb16: ImageBuffer<Rgb<u16>, Vec<u16>> = ImageBuffer::from_fn(160, 120, |x, y| {
        let p = rgb8.get_pixel(x, y);
        Rgb([p[0] as u16 * 257, p[1] as u16 * 257, p[2] as u16 * 257])
    });
    let (p8, p16) = (dir.path().join("rgb8.png"), dir.path().join("rgb16.png"));
    rgb8.save(&p8).unwrap();
    rgb16.save(&p16).unwrap();
    let opts = SiftExtractionOptions::default();
    let (f8, f16) = (
        extract_file(&p8, None, &opts).unwrap(),
        extract_file(&p16, None, &opts).unwrap(),
    );
    assert!(!f8.keypoints.is_empty());
    assert_eq!(f8, f16);

    let side = sherd_sift::MIN_IMAGE_SIDE;
    let under = dir.path().join("under.png");
    blobs(side - 1, 100).save(&under).unwrap();
    let e = extract_file(&under, None, &opts).unwrap_err();
    assert!(matches!(e, SiftError::TooSmall { .. }), "{e}");
    let at = dir.path().join("at.png");
    blobs(side, side).save(&at).unwrap();
    assert!(extract_file(&at, None, &opts).is_ok());
}
