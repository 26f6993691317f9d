//! Speed of our HDBSCAN against the Python `hdbscan` package on the same points (10-dim
//! blobs, 100k and 262k), and of the whole clustering of a synthetic 512 x 512 x 204 cube.
//! Run: cargo run --release -p sherd-segment --example hsi_bench -- [--threads 2] [--skip-python] [--skip-cube] [--n N] [--approx 0|1] [--dump-labels DIR]
//! `--write-cube DIR`: also write the synthetic cube (ENVI BIL float32) and its mask PNG to
//! DIR and stop, to time the whole `sherd hsi cluster DIR/synthetic.hdr --mask DIR/mask.png`.
//! `--approx`: only that `approx_min_span_tree` mode of the package (default both).
//! `--dump-features DIR`: write each recipe's HDBSCAN features (float64) to DIR;
//! `--features FILE --dim D`: time ours and the package on such a file instead of the blobs
//! (reference recipe parameters).
//! `--prim`: our Prim tree against the package's `prims_kdtree` with numpy's portable
//! argsort (identical labels expected) instead of the default trees.
//! `--repeat R`: run ours R times (default 1) and take the median for the ratio: one run of
//! ours lasts a few seconds, so on a shared machine a load spike can double it, while the
//! package's run lasts long enough to average the load out.
#![allow(clippy::needless_range_loop)]

use std::process::Command;
use std::time::Instant;

use sherd_segment::hdbscan::{hdbscan_timed, HdbscanParams, MstAlgorithm, Selection};
use sherd_segment::metrics::adjusted_rand_index;
use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
use sherd_segment::synthetic::{generate, SyntheticSpec};

fn blobs(n: usize, dim: usize, seed: u64) -> Vec<f64> {
    // SplitMix-based normal blobs, 12 centres, 5 % uniform background.
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let centres: Vec<f64> = (0..12 * dim).map(|_| next() * 20.0 - 10.0).collect();
    let mut pts = Vec::with_capacity(n * dim);
    for i in 0..n {
        let c = (next() * 12.0) as usize % 12;
        for k in 0..dim {
            if i % 20 == 0 {
                pts.push(next() * 24.0 - 12.0);
            } else {
                let z = (-2.0 * next().max(1e-300).ln()).sqrt()
                    * (std::f64::consts::TAU * next()).cos();
                pts.push(centres[c * dim + k] + z);
            }
        }
    }
    pts
}

/// VmHWM of this process (Linux), e.g. "123456 kB".
fn peak_rss() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l["VmHWM:".len()..].trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let threads = args
        .iter()
        .position(|a| a == "--threads")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let skip_py = args.iter().any(|a| a == "--skip-python");
    let prim = args.iter().any(|a| a == "--prim");
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/hdbscan_oracle.py");
    let tmp = tempfile::tempdir().expect("tempdir");
    let algorithm = if prim {
        MstAlgorithm::Prim
    } else {
        MstAlgorithm::Auto
    };
    let mut params = HdbscanParams {
        min_cluster_size: 30,
        min_samples: Some(8),
        selection: Selection::Eom,
        cluster_selection_epsilon: 0.0,
        allow_single_cluster: false,
        algorithm,
    };
    // `--features FILE --dim D`: points from a file (e.g. `--dump-features`) with the
    // reference recipe's production parameters instead of the blobs.
    let given = args
        .iter()
        .position(|a| a == "--features")
        .and_then(|i| args.get(i + 1))
        .map(|path| {
            let dim: usize = args
                .iter()
                .position(|a| a == "--dim")
                .and_then(|i| args.get(i + 1))
                .and_then(|s| s.parse().ok())
                .expect("--features needs --dim D");
            let bytes = std::fs::read(path).expect("read features");
            let pts: Vec<f64> = bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect();
            (pts, dim)
        });
    if let Some((pts, dim)) = &given {
        let n = pts.len() / dim;
        params = HdbscanParams {
            min_cluster_size: (n / 400).clamp(10, 30),
            min_samples: Some((n / 1000).clamp(3, 8)),
            cluster_selection_epsilon: 0.3,
            allow_single_cluster: true,
            ..params
        };
    }
    let sizes: Vec<usize> = match (&given, args.iter().position(|a| a == "--n")) {
        (Some((pts, dim)), _) => vec![pts.len() / dim],
        (None, Some(i)) => vec![args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .unwrap_or(100_000)],
        (None, None) => vec![100_000, 262_144],
    };
    let skip_cube = args.iter().any(|a| a == "--skip-cube") || given.is_some();
    for &n in &sizes {
        let (pts, dim) = match &given {
            Some((pts, dim)) => (pts.clone(), *dim),
            None => (blobs(n, 10, 11), 10),
        };
        let repeat: usize = args
            .iter()
            .position(|a| a == "--repeat")
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse().ok())
            .unwrap_or(1)
            .max(1);
        let mut runs = Vec::with_capacity(repeat);
        let mut ours = Vec::new();
        for _ in 0..repeat {
            let t = Instant::now();
            let (labels, tm) = hdbscan_timed(&pts, dim, &params).expect("hdbscan");
            let secs = t.elapsed().as_secs_f64();
            println!(
                "ours   n={n} d={dim}: {secs:.2}s (tree {:.2}, core {:.2}, mst {:.2}, hierarchy {:.2}), {threads} threads",
                tm.tree, tm.core, tm.mst, tm.hierarchy
            );
            runs.push(secs);
            ours = labels;
        }
        runs.sort_by(f64::total_cmp);
        let secs = runs[runs.len() / 2];
        if repeat > 1 {
            println!(
                "ours   n={n}: median {secs:.2}s, min {:.2}s, max {:.2}s of {repeat} runs",
                runs[0],
                runs[runs.len() - 1]
            );
        }
        println!("ours peak RSS so far: {}", peak_rss());
        if let Some(dir) = args
            .iter()
            .position(|a| a == "--dump-labels")
            .and_then(|i| args.get(i + 1))
        {
            // Labels as text, to compare two builds.
            let text: String = ours.iter().map(|l| format!("{l}\n")).collect();
            std::fs::write(format!("{dir}/labels_{n}.txt"), text).expect("write labels");
        }
        if skip_py {
            continue;
        }
        let p = tmp.path().join("pts.f64");
        let out = tmp.path().join("labels.i64");
        let bytes: Vec<u8> = pts.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&p, bytes).expect("write points");
        let modes: Vec<&str> = match args.iter().position(|a| a == "--approx") {
            Some(i) if args.get(i + 1).map(String::as_str) == Some("0") => vec!["0"],
            Some(i) if args.get(i + 1).map(String::as_str) == Some("1") => vec!["1"],
            _ if prim => vec!["0"],
            _ => vec!["0", "1"],
        };
        for approx in modes {
            let mut cmd = Command::new("python3");
            if prim {
                cmd.env("NPY_DISABLE_CPU_FEATURES", "X86_V3 X86_V4 AVX2 AVX512F");
            }
            let o = cmd
                .arg(script)
                .arg(&p)
                .arg(n.to_string())
                .arg(dim.to_string())
                .arg(&out)
                .arg(params.min_cluster_size.to_string())
                .arg(
                    params
                        .min_samples
                        .unwrap_or(params.min_cluster_size)
                        .to_string(),
                )
                .arg("eom")
                .arg(params.cluster_selection_epsilon.to_string())
                .arg(if params.allow_single_cluster {
                    "1"
                } else {
                    "0"
                })
                .arg(approx)
                .arg(if prim { "prims_kdtree" } else { "best" })
                .output();
            match o {
                Ok(o) if o.status.success() => {
                    let py: f64 = String::from_utf8_lossy(&o.stdout)
                        .trim()
                        .parse()
                        .unwrap_or(f64::NAN);
                    let labels: Vec<i32> = std::fs::read(&out)
                        .unwrap_or_default()
                        .chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as i32)
                        .collect();
                    let noise_diff = ours
                        .iter()
                        .zip(&labels)
                        .filter(|(a, b)| (**a == -1) != (**b == -1))
                        .count();
                    // Same numbering only when the trees are the same (Prim).
                    let differ = ours.iter().zip(&labels).filter(|(a, b)| a != b).count();
                    let call = if prim {
                        format!("algorithm=prims_kdtree (labels differ at {differ})")
                    } else {
                        format!("approx_min_span_tree={approx}")
                    };
                    println!(
                        "python n={n} {call}: {py:.2}s (core_dist_n_jobs=2), ratio {:.1}x (to ours' median; {:.1}x to our min), ARI vs ours {:.6}, noise differs at {noise_diff}; {}",
                        py / secs,
                        py / runs[0],
                        adjusted_rand_index(&ours, &labels),
                        String::from_utf8_lossy(&o.stderr).trim()
                    );
                }
                _ => println!("python hdbscan not available; skipped"),
            }
        }
    }
    if skip_cube {
        return;
    }
    let t = Instant::now();
    let syn = generate(&SyntheticSpec::default());
    let gen = t.elapsed().as_secs_f64();
    let s = &syn.spec;
    let cube = CubeData {
        bip: &syn.bip,
        lines: s.lines,
        samples: s.samples,
        bands: s.bands,
        bbl: None,
        ignore_value: None,
    };
    let mask = sherd_segment::mask::mask_from_array(&syn.mask, s.lines, s.samples).expect("mask");
    if let Some(dir) = args
        .iter()
        .position(|a| a == "--write-cube")
        .and_then(|i| args.get(i + 1))
    {
        let dir = std::path::Path::new(dir);
        syn.write_files(
            &dir.join("synthetic.hdr"),
            &dir.join("synthetic.raw"),
            &dir.join("mask.png"),
        )
        .expect("write cube");
        println!("wrote {}", dir.join("synthetic.hdr").display());
        return;
    }
    for recipe in [Recipe::Default, Recipe::Reference] {
        let t = Instant::now();
        let out =
            cluster_cube(&cube, Some(&mask), &ClusterOptions::for_recipe(recipe)).expect("cluster");
        let secs = t.elapsed().as_secs_f64();
        let idx: Vec<usize> = (0..syn.mask.len()).filter(|&i| out.mask.data[i]).collect();
        let a: Vec<i32> = idx
            .iter()
            .map(|&i| out.post.labels[i].map_or(-1, |v| v.max(-1)))
            .collect();
        let b: Vec<i32> = idx.iter().map(|&i| syn.truth[i] as i32).collect();
        println!(
            "cluster 512x512x204 {recipe:?}: {secs:.2}s for {} px ({} clusters, ARI vs painted regions {:.3}); cube generation {gen:.2}s",
            out.n_masked,
            out.post.n_clusters,
            adjusted_rand_index(&a, &b)
        );
        if let Some(dir) = args
            .iter()
            .position(|a| a == "--dump-features")
            .and_then(|i| args.get(i + 1))
        {
            // The recipe's HDBSCAN input, to time the Python package on it.
            let bytes: Vec<u8> = out.features.iter().flat_map(|v| v.to_le_bytes()).collect();
            let path = format!("{dir}/features_{recipe:?}_{}d.f64", out.feature_dim);
            std::fs::write(&path, bytes).expect("write features");
            println!("  features: {path}");
        }
        let tm = &out.timings;
        println!(
            "  steps: select {:.2}s, features {:.2}s ({} dims), hdbscan {:.2}s, merge {:.2}s, post {:.2}s",
            tm.select, tm.features, out.feature_dim, tm.hdbscan, tm.merge, tm.post
        );
    }
}
