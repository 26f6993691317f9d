//! Recall of retrieval-based pair selection against exhaustive matching: extracts the images
//! of a folder, matches all pairs, calls a pair "good" when it has at least MIN_MATCHES
//! mutual matches (a stand-in for geometric verification), and reports which share of the
//! good pairs each selection finds and how many pairs it matches.
//! Usage: pair_recall IMAGE_DIR [MIN_MATCHES=50]

use std::collections::HashSet;
use std::path::PathBuf;

use rayon::prelude::*;
use sherd_sift::pairs::{exhaustive_pairs, retrieval_pairs, sequential_pairs, RetrievalOptions};
use sherd_sift::{extract_file, match_descriptors, SiftExtractionOptions, SiftMatchingOptions};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(
        args.get(1)
            .expect("usage: pair_recall IMAGE_DIR [MIN_MATCHES]"),
    );
    let min_matches: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(50);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("list images")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter(|n| {
            let l = n.to_ascii_lowercase();
            l.ends_with(".jpg") || l.ends_with(".png")
        })
        .collect();
    names.sort();
    let opts = SiftExtractionOptions::default();
    let feats: Vec<_> = names
        .par_iter()
        .map(|n| extract_file(&dir.join(n), None, &opts).expect("extract"))
        .collect();
    let all = exhaustive_pairs(feats.len());
    let mopts = SiftMatchingOptions::default();
    let counts: Vec<usize> = all
        .par_iter()
        .map(|&(a, b)| {
            match_descriptors(&feats[a].descriptors, &feats[b].descriptors, &mopts)
                .map(|m| m.len())
                .unwrap_or(0)
        })
        .collect();
    let good: HashSet<(usize, usize)> = all
        .iter()
        .zip(&counts)
        .filter(|(_, &c)| c >= min_matches)
        .map(|(p, _)| *p)
        .collect();
    println!(
        "{} images, {} pairs, {} good (>= {min_matches} matches)",
        names.len(),
        all.len(),
        good.len()
    );
    let report = |label: &str, sel: &[(usize, usize)]| {
        let found = sel.iter().filter(|p| good.contains(p)).count();
        println!(
            "{label:32}: {:4} pairs ({:5.1} % of all), recall of good pairs {:5.1} %",
            sel.len(),
            100.0 * sel.len() as f64 / all.len() as f64,
            100.0 * found as f64 / good.len().max(1) as f64
        );
    };
    report(
        "sequential overlap 2 + loop",
        &sequential_pairs(feats.len(), 2, true),
    );
    for k in [3, 5, 8] {
        let ro = RetrievalOptions {
            num_neighbors: k,
            sequential_overlap: 1,
            ..Default::default()
        };
        report(
            &format!("retrieval top-{k} + sequential 1"),
            &retrieval_pairs(&feats, &ro),
        );
    }
}
