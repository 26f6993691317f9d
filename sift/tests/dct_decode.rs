//! Decoding at the size SIFT needs: a JPEG at least twice `max_image_size` is decoded with DCT
//! scaling, and its keypoints come back in the full-size frame close to the full decode's;
//! smaller images give exactly the features of a full decode; headers give the sizes.

use std::path::{Path, PathBuf};

use image::codecs::jpeg::JpegEncoder;
use image::imageops::FilterType;
use sherd_sift::grey::{dct_reduction, image_dimensions, read_grey, read_grey_for_sift};
use sherd_sift::{extract_file_sized, extract_grey, SiftExtractionOptions};

fn sceaux_photo() -> Option<PathBuf> {
    let rel = "data/sceaux_castle/images/100_7100.JPG";
    sherd_testkit::shared(rel).map(|s| s.join(rel))
}

fn write_jpeg(img: &image::RgbImage, path: &Path) {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    JpegEncoder::new_with_quality(&mut file, 95)
        .encode_image(img)
        .unwrap();
}

#[test]
fn reductions_keep_the_larger_side_at_least_the_maximum() {
    assert_eq!(dct_reduction(8256, 3200), 2);
    assert_eq!(dct_reduction(6400, 3200), 2);
    assert_eq!(dct_reduction(6399, 3200), 1);
    assert_eq!(dct_reduction(3200, 3200), 1);
    assert_eq!(dct_reduction(12800, 3200), 4);
    assert_eq!(dct_reduction(30000, 3200), 8);
    assert_eq!(dct_reduction(30000, 0), 1);
}

/// A 4x upsampled photo decoded at 1/4 then resampled: most keypoints within 2 px (full scale)
/// of one of the full decode's, at a similar scale; the sizes and factors are the full decode's.
#[test]
fn dct_scaled_keypoints_are_in_the_full_frame() {
    let Some(photo) = sceaux_photo() else { return };
    let src = image::open(&photo).unwrap().to_rgb8();
    let crop = image::imageops::crop_imm(&src, 300, 200, 600, 450).to_image();
    let big = image::imageops::resize(&crop, 2400, 1800, FilterType::Triangle);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.jpg");
    write_jpeg(&big, &path);
    let opts = SiftExtractionOptions {
        max_image_size: 600,
        ..Default::default()
    };
    assert_eq!(image_dimensions(&path).unwrap(), (2400, 1800));
    let scaled = read_grey_for_sift(&path, opts.max_image_size).unwrap();
    assert_eq!(scaled.dct_reduction, 4);
    assert_eq!((scaled.full_width, scaled.full_height), (2400, 1800));
    assert_eq!((scaled.grey.width, scaled.grey.height), (600, 450));
    assert_eq!((scaled.scale_x, scaled.scale_y), (0.25, 0.25));

    let (fast, w, h) = extract_file_sized(&path, None, &opts).unwrap();
    assert_eq!((w, h), (2400, 1800));
    let full = extract_grey(&read_grey(&path).unwrap(), &opts).unwrap();
    assert!(fast.keypoints.len() > 300, "{}", fast.keypoints.len());
    let ratio = fast.keypoints.len() as f64 / full.keypoints.len() as f64;
    assert!((0.8..1.25).contains(&ratio), "{ratio}");
    let mut close = 0;
    for k in &fast.keypoints {
        let near = full.keypoints.iter().any(|q| {
            let d = ((k.x - q.x).powi(2) + (k.y - q.y).powi(2)).sqrt();
            d < 2.0 && (k.scale() / q.scale() - 1.0).abs() < 0.2
        });
        close += near as usize;
    }
    let share = close as f64 / fast.keypoints.len() as f64;
    eprintln!(
        "{} keypoints (full decode {}), {:.1} % within 2 px of one of the full decode's",
        fast.keypoints.len(),
        full.keypoints.len(),
        100.0 * share
    );
    assert!(share > 0.7, "{share}");
    assert!(fast
        .keypoints
        .iter()
        .all(|k| k.x >= 0.0 && k.y >= 0.0 && k.x <= 2400.0 && k.y <= 1800.0));
}

/// Below twice the maximum size nothing changes: the same features as decoding in full.
#[test]
fn smaller_images_are_decoded_exactly_as_before() {
    let Some(photo) = sceaux_photo() else { return };
    let opts = SiftExtractionOptions {
        max_image_size: 800,
        ..Default::default()
    };
    let scaled = read_grey_for_sift(&photo, opts.max_image_size).unwrap();
    assert_eq!(scaled.dct_reduction, 1);
    let (a, w, h) = extract_file_sized(&photo, None, &opts).unwrap();
    let b = extract_grey(&read_grey(&photo).unwrap(), &opts).unwrap();
    assert_eq!((w, h), (1416, 1064));
    assert_eq!(image_dimensions(&photo).unwrap(), (1416, 1064));
    assert_eq!(a, b);
}

/// Headers of PNG files too; a truncated JPEG decodes to an error naming it, while its header
/// still gives its size.
#[test]
fn headers_give_sizes_and_bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let img =
        image::RgbImage::from_fn(96, 64, |x, y| image::Rgb([(x * 2) as u8, (y * 3) as u8, 7]));
    let png = dir.path().join("a.png");
    img.save(&png).unwrap();
    assert_eq!(image_dimensions(&png).unwrap(), (96, 64));
    let big = image::imageops::resize(&img, 960, 640, FilterType::Triangle);
    let jpg = dir.path().join("cut.jpg");
    write_jpeg(&big, &jpg);
    let bytes = std::fs::read(&jpg).unwrap();
    std::fs::write(&jpg, &bytes[..bytes.len() / 3]).unwrap();
    assert_eq!(image_dimensions(&jpg).unwrap(), (960, 640));
    let e = read_grey_for_sift(&jpg, 200).unwrap_err().to_string();
    assert!(e.contains("cut.jpg") && e.contains("truncated"), "{e}");
    let missing = dir.path().join("missing.jpg");
    let e = image_dimensions(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.jpg"), "{e}");
}
