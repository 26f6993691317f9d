//! The `sherd features` / `sherd match` stages without the rest of the CLI (so the benchmark
//! builds only this crate): `sift_bench [--threads N] features --images DIR --database FILE`
//! and `sift_bench [--threads N] match --database FILE` (exhaustive).

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use sherd_sift::colmap_db::FeatureDb;
use sherd_sift::pairs::exhaustive_pairs;
use sherd_sift::{
    extract_file_sized, match_descriptors, Features, SiftExtractionOptions, SiftMatchingOptions,
};

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if let Some(n) = arg(&args, "--threads") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.parse()?)
            .build_global()?;
    }
    let db_path = PathBuf::from(arg(&args, "--database").ok_or("--database FILE")?);
    if args.iter().any(|a| a == "features") {
        let dir = PathBuf::from(arg(&args, "--images").ok_or("--images DIR")?);
        let mut names: Vec<String> = std::fs::read_dir(&dir)?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
            .filter(|n| {
                let l = n.to_ascii_lowercase();
                l.ends_with(".jpg") || l.ends_with(".jpeg") || l.ends_with(".png")
            })
            .collect();
        names.sort();
        let t = Instant::now();
        let opts = SiftExtractionOptions::default();
        let results: Vec<_> = names
            .par_iter()
            .map(|n| extract_file_sized(&dir.join(n), None, &opts))
            .collect();
        let secs = t.elapsed().as_secs_f64();
        let mut db = FeatureDb::open(&db_path)?;
        let mut total = 0;
        db.transaction(|db| {
            let mut cam = None;
            for (n, r) in names.iter().zip(&results) {
                let Ok((f, w, h)) = r else { continue };
                let c = match cam {
                    Some(c) => c,
                    None => {
                        let c = db.add_default_camera(*w, *h)?;
                        cam = Some(c);
                        c
                    }
                };
                let id = db.add_image(n, c)?;
                db.write_features(id, f)?;
                total += f.keypoints.len();
            }
            Ok(())
        })?;
        println!("{} images, {total} keypoints in {secs:.2} s", names.len());
    } else {
        let mut db = FeatureDb::open(&db_path)?;
        let images = db.images()?;
        let feats: Vec<Features> = images
            .iter()
            .map(|(id, _)| db.read_features(*id))
            .collect::<Result<_, _>>()?;
        let pairs = exhaustive_pairs(images.len());
        let opts = SiftMatchingOptions::default();
        let t = Instant::now();
        let matches: Vec<_> = pairs
            .par_iter()
            .map(|&(a, b)| match_descriptors(&feats[a].descriptors, &feats[b].descriptors, &opts))
            .collect::<Result<_, _>>()?;
        let secs = t.elapsed().as_secs_f64();
        let mut total = 0;
        db.transaction(|db| {
            for (&(a, b), m) in pairs.iter().zip(&matches) {
                total += m.len();
                db.write_matches(images[a].0, images[b].0, m)?;
            }
            Ok(())
        })?;
        println!("{} pairs, {total} matches in {secs:.2} s", pairs.len());
    }
    Ok(())
}
