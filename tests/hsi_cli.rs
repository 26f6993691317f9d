//! `sherd hsi cluster` on a small synthetic Specim-like cube: both HDBSCAN trees, the
//! labels image against the painted regions, and a bad option value.

use std::path::Path;
use std::process::Command;

use sherd_segment::metrics::adjusted_rand_index;
use sherd_segment::synthetic::{generate, SyntheticSpec};

fn write_cube(dir: &Path) -> (Vec<bool>, Vec<u8>) {
    let spec = SyntheticSpec {
        lines: 160,
        samples: 160,
        bands: 64,
        seed: 3,
        ..Default::default()
    };
    let syn = generate(&spec);
    syn.write_files(
        &dir.join("cube.hdr"),
        &dir.join("cube.raw"),
        &dir.join("mask.png"),
    )
    .unwrap();
    (syn.mask, syn.truth)
}

fn cluster(dir: &Path, out: &str, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "hsi", "cluster", "--cube"])
        .arg(dir.join("cube.hdr"))
        .arg("--mask")
        .arg(dir.join("mask.png"))
        .args(extra)
        .arg("-o")
        .arg(dir.join(out))
        .output()
        .unwrap()
}

fn labels(path: &Path) -> Vec<i32> {
    let img = image::open(path).unwrap().to_luma16();
    img.as_raw().iter().map(|&v| v as i32).collect()
}

#[test]
fn both_hdbscan_trees_find_the_painted_regions() {
    let tmp = tempfile::tempdir().unwrap();
    let (mask, truth) = write_cube(tmp.path());
    let mut runs = Vec::new();
    for tree in ["prim", "boruvka"] {
        let out = cluster(tmp.path(), tree, &["--hdbscan-mst", tree]);
        assert!(
            out.status.success(),
            "{tree}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value = serde_json::from_slice(
            &std::fs::read(tmp.path().join(tree).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["hdbscan_tree"], tree);
        let used = summary["hdbscan_points"].as_u64().unwrap();
        assert!(used > 1000 && used <= summary["masked_pixels"].as_u64().unwrap());
        let l = labels(&tmp.path().join(tree).join("labels.png"));
        assert_eq!(l.len(), mask.len());
        // Ids only inside the mask (the edge band and erosion may leave some at 0).
        assert!(l.iter().zip(&mask).all(|(&v, &m)| m || v == 0), "{tree}");
        let idx: Vec<usize> = (0..l.len()).filter(|&i| mask[i] && l[i] > 0).collect();
        assert!(
            idx.len() * 2 > mask.iter().filter(|&&m| m).count(),
            "{tree}"
        );
        let a: Vec<i32> = idx.iter().map(|&i| l[i]).collect();
        let t: Vec<i32> = idx.iter().map(|&i| truth[i] as i32).collect();
        let ari = adjusted_rand_index(&a, &t);
        eprintln!(
            "{tree}: ARI vs painted regions {ari:.3} on {} px",
            idx.len()
        );
        assert!(ari >= 0.95, "{tree}: ARI {ari}");
        runs.push(l);
    }
    // The two trees differ at most at tied merges.
    let agree = adjusted_rand_index(&runs[0], &runs[1]);
    assert!(agree >= 0.99, "prim vs boruvka ARI {agree}");
}

#[test]
fn an_unknown_tree_is_refused_before_any_output() {
    let tmp = tempfile::tempdir().unwrap();
    write_cube(tmp.path());
    let out = cluster(tmp.path(), "bad", &["--hdbscan-mst", "kruskal"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kruskal") && err.contains("boruvka"), "{err}");
    assert!(!tmp.path().join("bad").exists());
}

#[test]
fn auto_mask_finds_the_sherd_without_a_mask_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (mask, _) = write_cube(tmp.path());
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "hsi", "cluster", "--auto-mask", "--cube"])
        .arg(tmp.path().join("cube.hdr"))
        .arg("-o")
        .arg(tmp.path().join("auto"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("automatic mask"), "{stderr}");
    let found = image::open(tmp.path().join("auto/mask.png"))
        .unwrap()
        .to_luma8();
    let (mut inter, mut union) = (0usize, 0usize);
    for (f, &m) in found.as_raw().iter().zip(&mask) {
        inter += (*f > 0 && m) as usize;
        union += (*f > 0 || m) as usize;
    }
    let iou = inter as f64 / union as f64;
    eprintln!("automatic mask IoU {iou:.4}");
    assert!(iou > 0.97, "IoU {iou}");
    // --mask and --auto-mask together are refused.
    let both = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args([
            "hsi",
            "cluster",
            "--auto-mask",
            "--mask",
            "m.png",
            "--cube",
            "c.hdr",
            "-o",
            "x",
        ])
        .output()
        .unwrap();
    assert!(!both.status.success());
}
