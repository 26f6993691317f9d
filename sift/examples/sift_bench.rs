//! The `sherd features` / `sherd match` work (extraction, then exhaustive matching) without
//! the rest of the CLI, so the benchmark builds only this crate. It keeps everything in memory
//! (no database: that lives in `sherd_sfm::database`, which depends on this crate):
//! `sift_bench [--threads N] --images DIR`.

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use sherd_sift::pairs::exhaustive_pairs;
use sherd_sift::{
    extract_file_sized, match_descriptors, SiftExtractionOptions, SiftMatchingOptions,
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
    let dir = PathBuf::from(
        arg(&args, "--images").ok_or("usage: sift_bench [--threads N] --images DIR")?,
    );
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
    let mut features = Vec::new();
    for (n, r) in names.iter().zip(results) {
        match r {
            Ok((f, _, _)) => features.push(f),
            Err(e) => eprintln!("skipped {n}: {e}"),
        }
    }
    let total: usize = features.iter().map(|f| f.keypoints.len()).sum();
    println!(
        "{} images, {total} keypoints in {secs:.2} s",
        features.len()
    );

    let pairs = exhaustive_pairs(features.len());
    let opts = SiftMatchingOptions::default();
    let t = Instant::now();
    let matches: Vec<_> = pairs
        .par_iter()
        .map(|&(a, b)| match_descriptors(&features[a].descriptors, &features[b].descriptors, &opts))
        .collect::<Result<_, _>>()?;
    let secs = t.elapsed().as_secs_f64();
    let total: usize = matches.iter().map(Vec::len).sum();
    println!("{} pairs, {total} matches in {secs:.2} s", pairs.len());
    Ok(())
}
