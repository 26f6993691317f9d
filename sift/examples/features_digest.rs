//! Extracts every image of a folder and prints, per image, the feature count, a hash of all
//! keypoint and descriptor bits (to check that an optimisation leaves results bit-identical)
//! and the extraction time: `features_digest IMAGE_DIR [THREADS]`. Images run in parallel;
//! the total is the wall time of all of them.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use sherd_sift::{extract_file, SiftExtractionOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(
        args.get(1)
            .ok_or("usage: features_digest IMAGE_DIR [THREADS]")?,
    );
    if let Some(n) = args.get(2) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.parse()?)
            .build_global()?;
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter(|n| {
            let l = n.to_ascii_lowercase();
            l.ends_with(".jpg") || l.ends_with(".jpeg") || l.ends_with(".png")
        })
        .collect();
    names.sort();
    let opts = SiftExtractionOptions::default();
    // Images in parallel (as `sherd features` and COLMAP's extractor threads), each image's
    // work also split over rows and keypoints.
    let t = Instant::now();
    let results: Vec<_> = names
        .par_iter()
        .map(|name| {
            let t = Instant::now();
            extract_file(&dir.join(name), None, &opts).map(|f| (f, t.elapsed().as_secs_f64()))
        })
        .collect();
    let total = t.elapsed().as_secs_f64();
    for (name, r) in names.iter().zip(results) {
        let (f, secs) = r?;
        let mut hasher = DefaultHasher::new();
        for k in &f.keypoints {
            [k.x, k.y, k.a11, k.a12, k.a21, k.a22]
                .map(f32::to_bits)
                .hash(&mut hasher);
        }
        f.descriptors.hash(&mut hasher);
        println!(
            "{name}: {} features, digest {:016x}, {secs:.3} s",
            f.keypoints.len(),
            hasher.finish()
        );
    }
    println!("total {total:.3} s");
    Ok(())
}
