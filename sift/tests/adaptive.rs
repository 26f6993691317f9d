//! The adaptive peak threshold: a texture-poor image is detected as at the largest halved
//! threshold that reaches the feature count, bit for bit; a textured image is unchanged.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_sift::{extract_grey, Features, GreyImage, SiftExtractionOptions};

/// A mid-grey image with soft blobs of `amplitude` grey levels and a grey level of noise.
fn blobs(width: usize, height: usize, count: usize, amplitude: f64, seed: u64) -> GreyImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let spots: Vec<(f64, f64, f64, f64)> = (0..count)
        .map(|_| {
            (
                rng.random::<f64>() * width as f64,
                rng.random::<f64>() * height as f64,
                rng.random_range(2.0..12.0),
                amplitude * if rng.random::<bool>() { 1.0 } else { -1.0 },
            )
        })
        .collect();
    let mut data = Vec::with_capacity(width * height);
    for y in 0..height {
        for x in 0..width {
            let mut v = 128.0 + rng.random_range(-1.0..1.0);
            for &(cx, cy, r, a) in &spots {
                let d2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (r * r);
                if d2 < 9.0 {
                    v += a * (-0.5 * d2).exp();
                }
            }
            data.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    GreyImage {
        width,
        height,
        data,
    }
}

fn extract(img: &GreyImage, opts: &SiftExtractionOptions) -> Features {
    extract_grey(img, opts).unwrap()
}

#[test]
fn a_texture_poor_image_is_detected_at_the_largest_threshold_that_reaches_the_count() {
    let img = blobs(360, 270, 600, 2.5, 1);
    let colmap = SiftExtractionOptions::colmap();
    let adaptive = SiftExtractionOptions::default();
    let at = |t: f64| {
        extract(
            &img,
            &SiftExtractionOptions {
                peak_threshold: t,
                ..colmap.clone()
            },
        )
    };
    let few = at(colmap.peak_threshold);
    assert!(
        few.keypoints.len() < adaptive.adaptive_min_num_features,
        "the case must be texture-poor: {} features",
        few.keypoints.len()
    );
    // The candidates: the halved thresholds down to the floor.
    let mut candidates = Vec::new();
    let mut t = colmap.peak_threshold;
    while t > adaptive.min_peak_threshold {
        t = (t / 2.0).max(adaptive.min_peak_threshold);
        candidates.push(t);
    }
    let got = extract(&img, &adaptive);
    let found: Vec<Features> = candidates.iter().map(|&t| at(t)).collect();
    // Bit for bit the extraction at one of them ...
    let chosen = found
        .iter()
        .position(|f| *f == got)
        .expect("adaptive extraction equals extraction at one halved threshold");
    // ... the first that reaches the count (it counts keypoints before orientations, of
    // which each gets one or two: so a larger threshold had fewer than twice the count after).
    let min = adaptive.adaptive_target_num_features;
    assert!(chosen + 1 == candidates.len() || got.keypoints.len() >= min);
    for f in &found[..chosen] {
        assert!(f.keypoints.len() < 2 * min, "{}", f.keypoints.len());
    }
    assert!(got.keypoints.len() > 4 * few.keypoints.len());
}

#[test]
fn a_textured_image_is_unchanged() {
    // The synthetic scenes' procedural texture (noise, blobs, strokes) as a grey image.
    let t = sherd_synth::procedural_texture(&sherd_synth::TextureSpec {
        width: 512,
        height: 384,
        ..Default::default()
    });
    let data = t
        .rgba
        .chunks_exact(4)
        .map(|p| ((p[0] as u32 + p[1] as u32 + p[2] as u32) / 3) as u8)
        .collect();
    let img = GreyImage {
        width: 512,
        height: 384,
        data,
    };
    let colmap = extract(&img, &SiftExtractionOptions::colmap());
    assert!(
        colmap.keypoints.len() >= SiftExtractionOptions::default().adaptive_target_num_features,
        "the case must be textured: {}",
        colmap.keypoints.len()
    );
    assert_eq!(extract(&img, &SiftExtractionOptions::default()), colmap);
}

#[test]
fn a_threshold_at_the_floor_is_not_adapted_and_a_bad_floor_is_refused() {
    let img = blobs(360, 270, 600, 2.5, 1);
    let low = SiftExtractionOptions {
        peak_threshold: 0.0003,
        ..SiftExtractionOptions::colmap()
    };
    let adaptive = SiftExtractionOptions {
        adaptive_min_num_features: 1_000_000,
        ..low.clone()
    };
    assert_eq!(extract(&img, &adaptive), extract(&img, &low));
    let opts = SiftExtractionOptions {
        min_peak_threshold: 0.0,
        ..SiftExtractionOptions::default()
    };
    assert!(opts.validate().is_err());
    let off = SiftExtractionOptions {
        adaptive_min_num_features: 0,
        ..opts
    };
    assert!(off.validate().is_ok());
}
