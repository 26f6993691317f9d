//! Extracts every image of a folder and prints, per image, the feature count, a hash of all
//! keypoint and descriptor bits (to check that an optimisation leaves results bit-identical)
//! and the extraction time: `features_digest IMAGE_DIR [THREADS]`.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::PathBuf;
use std::time::Instant;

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
    let mut total = 0.0;
    for name in &names {
        let t = Instant::now();
        let f = extract_file(&dir.join(name), None, &opts)?;
        let secs = t.elapsed().as_secs_f64();
        total += secs;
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
