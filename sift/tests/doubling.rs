//! `max_doubled_size`: an image larger than it starts at octave 0 (exactly the features of
//! `first_octave = 0`), one at most that size is doubled as COLMAP does; the size is the
//! image's as given, before `max_image_size` downscales it.

use sherd_sift::{extract_grey, GreyImage, SiftExtractionOptions};

/// Blobs of random size, position and contrast on grey: plenty of keypoints at every scale.
fn blobs(width: usize, height: usize) -> GreyImage {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut img = vec![128.0f64; width * height];
    for _ in 0..300 {
        let (cx, cy) = (next() * width as f64, next() * height as f64);
        let sigma = 1.0 + 8.0 * next();
        let amp = 120.0 * (next() - 0.5);
        let r = (3.0 * sigma) as isize;
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx as isize + dx, cy as isize + dy);
                if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
                    continue;
                }
                let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                img[y as usize * width + x as usize] += amp * (-d2 / (2.0 * sigma * sigma)).exp();
            }
        }
    }
    GreyImage {
        width,
        height,
        data: img
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

#[test]
fn images_above_the_doubling_size_start_at_octave_zero() {
    let img = blobs(400, 300);
    let extract = |opts: SiftExtractionOptions| extract_grey(&img, &opts).unwrap();
    let doubled = extract(SiftExtractionOptions {
        max_doubled_size: u32::MAX,
        ..Default::default()
    });
    let octave0 = extract(SiftExtractionOptions {
        first_octave: 0,
        ..Default::default()
    });
    assert!(
        octave0.keypoints.len() >= 50,
        "{} keypoints",
        octave0.keypoints.len()
    );
    assert!(
        doubled.keypoints.len() > octave0.keypoints.len(),
        "doubling finds the small blobs too: {} vs {}",
        doubled.keypoints.len(),
        octave0.keypoints.len()
    );
    let above = extract(SiftExtractionOptions {
        max_doubled_size: 399,
        ..Default::default()
    });
    assert_eq!(above, octave0);
    let at = extract(SiftExtractionOptions {
        max_doubled_size: 400,
        ..Default::default()
    });
    assert_eq!(at, doubled);

    // Downscaled from 400 to 200 pixels: doubled or not by the given size.
    let small = |max_doubled_size| {
        extract(SiftExtractionOptions {
            max_image_size: 200,
            max_doubled_size,
            ..Default::default()
        })
    };
    let small_octave0 = extract(SiftExtractionOptions {
        max_image_size: 200,
        first_octave: 0,
        ..Default::default()
    });
    assert_eq!(small(399), small_octave0);
    assert_ne!(small(400), small_octave0);
}
