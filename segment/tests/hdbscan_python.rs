//! Our HDBSCAN against the Python `hdbscan` package (exact MST mode) on synthetic blobs:
//! identical labels to its `prims_kdtree` (numpy's portable argsort), and within ties of
//! its default Boruvka call; our Boruvka tree within ties of both.
#![allow(clippy::needless_range_loop)]

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_segment::hdbscan::kdtree::KdTree;
use sherd_segment::hdbscan::mst::{core_distances, mutual_reachability_mst};
use sherd_segment::hdbscan::{hdbscan, HdbscanParams, MstAlgorithm, Selection};
use sherd_segment::metrics::adjusted_rand_index;

/// Gaussian blobs with different spreads plus a uniform background.
pub fn blobs(n: usize, dim: usize, centers: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cs: Vec<Vec<f64>> = (0..centers)
        .map(|_| (0..dim).map(|_| rng.random_range(-10.0..10.0)).collect())
        .collect();
    let spreads: Vec<f64> = (0..centers).map(|_| rng.random_range(0.3..1.5)).collect();
    let mut pts = Vec::with_capacity(n * dim);
    for i in 0..n {
        if i % 20 == 0 {
            for _ in 0..dim {
                pts.push(rng.random_range(-12.0..12.0));
            }
            continue;
        }
        let c = rng.random_range(0..centers);
        for k in 0..dim {
            // Box-Muller normal.
            let u1: f64 = rng.random_range(1e-12..1.0);
            let u2: f64 = rng.random::<f64>();
            let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            pts.push(cs[c][k] + spreads[c] * z);
        }
    }
    pts
}

/// Our labels must equal the package's `prims_kdtree` labels exactly.
fn compare_exact(name: &str, pts: &[f64], dim: usize, params: &HdbscanParams) {
    let tmp = tempfile::tempdir().unwrap();
    let ours = hdbscan(pts, dim, params).unwrap();
    let op = common::OracleParams {
        algorithm: "prims_kdtree",
        portable_sort: true,
        ..oracle_params(params)
    };
    let (theirs, secs) = common::python_hdbscan(pts, dim, &op, tmp.path());
    let differ = ours.iter().zip(&theirs).filter(|(a, b)| a != b).count();
    let k = theirs.iter().max().map_or(0, |m| m + 1);
    eprintln!("{name}: vs prims_kdtree, labels differ at {differ} of {} points, {k} clusters, python {secs:.2}s", ours.len());
    assert_eq!(
        differ, 0,
        "{name}: labels differ from the package's prims_kdtree"
    );
}

fn oracle_params(params: &HdbscanParams) -> common::OracleParams<'static> {
    common::OracleParams {
        mcs: params.min_cluster_size,
        ms: params.min_samples.unwrap_or(params.min_cluster_size),
        method: match params.selection {
            Selection::Eom => "eom",
            Selection::Leaf => "leaf",
        },
        eps: params.cluster_selection_epsilon,
        single: params.allow_single_cluster,
        ..Default::default()
    }
}

/// Our labels (any tree) against the package's default call: equal up to tied splits.
fn compare(name: &str, pts: &[f64], dim: usize, params: &HdbscanParams) {
    let tmp = tempfile::tempdir().unwrap();
    let ours = hdbscan(pts, dim, params).unwrap();
    let op = oracle_params(params);
    let (theirs, secs) = common::python_hdbscan(pts, dim, &op, tmp.path());
    let ari = adjusted_rand_index(&ours, &theirs);
    let noise_diff = ours
        .iter()
        .zip(&theirs)
        .filter(|(a, b)| (**a == -1) != (**b == -1))
        .count();
    let k_ours = ours.iter().max().map_or(0, |m| m + 1);
    let k_theirs = theirs.iter().max().map_or(0, |m| m + 1);
    eprintln!(
        "{name}: ARI {ari:.6}, noise set differs at {noise_diff} points, clusters {k_ours} vs {k_theirs}, python {secs:.2}s"
    );
    if noise_diff > 0 {
        let bad: Vec<(usize, i32, i32)> = ours
            .iter()
            .zip(&theirs)
            .enumerate()
            .filter(|(_, (a, b))| (**a == -1) != (**b == -1))
            .map(|(i, (a, b))| (i, *a, *b))
            .collect();
        eprintln!("{name}: differing points (index, ours, python): {bad:?}");
    }
    assert!(ari >= 0.999, "{name}: ARI {ari}");
    // The package sorts MST edges with numpy's unstable (SIMD on AVX2 / AVX-512) argsort, so the merge order of
    // equal-weight edges is arbitrary there; a point whose two MST edges have exactly the
    // same weight may then leave at a split either way. Any noise difference must be such a
    // tie, and rare.
    if noise_diff > 0 {
        let ms = params.min_samples.unwrap_or(params.min_cluster_size);
        let tree = KdTree::build(pts, dim);
        let cd = core_distances(&tree, ms);
        let mst = mutual_reachability_mst(&tree, &cd);
        for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
            if (*a == -1) == (*b == -1) {
                continue;
            }
            let mut w: Vec<f64> = mst
                .iter()
                .filter(|e| e.a as usize == i || e.b as usize == i)
                .map(|e| e.weight)
                .collect();
            w.sort_by(f64::total_cmp);
            let tied = w.windows(2).any(|p| p[0] == p[1]);
            assert!(
                tied,
                "{name}: point {i} differs without an equal-weight tie: {w:?}"
            );
        }
        assert!(
            noise_diff * 2000 <= ours.len(),
            "{name}: {noise_diff} noise differences"
        );
    }
    assert_eq!(k_ours, k_theirs, "{name}");
}

#[test]
fn blobs_match_python_hdbscan() {
    if !common::python_has("hdbscan") {
        return;
    }
    let sets: [(usize, usize, u64, HdbscanParams); 3] = [
        (
            2,
            6,
            1,
            HdbscanParams {
                min_cluster_size: 15,
                min_samples: Some(5),
                ..Default::default()
            },
        ),
        (
            8,
            10,
            2,
            HdbscanParams {
                min_cluster_size: 25,
                min_samples: Some(8),
                selection: Selection::Eom,
                cluster_selection_epsilon: 0.3,
                allow_single_cluster: true,
                ..Default::default()
            },
        ),
        (
            20,
            15,
            3,
            HdbscanParams {
                min_cluster_size: 30,
                min_samples: Some(4),
                selection: Selection::Leaf,
                ..Default::default()
            },
        ),
    ];
    for (dim, centers, seed, params) in sets {
        let pts = blobs(10_000, dim, centers, seed);
        if let Ok(dir) = std::env::var("SHERD_DUMP") {
            // For tests/hdbscan_self_agreement.py.
            let bytes: Vec<u8> = pts.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(format!("{dir}/blobs_{dim}d.f64"), bytes).unwrap();
        }
        // Auto takes Prim at this size.
        compare_exact(&format!("blobs {dim}d"), &pts, dim, &params);
        compare(&format!("blobs {dim}d"), &pts, dim, &params);
        let boruvka = HdbscanParams {
            algorithm: MstAlgorithm::Boruvka,
            ..params
        };
        compare(&format!("blobs {dim}d boruvka"), &pts, dim, &boruvka);
    }
}

/// `npsort::argsort` against numpy's portable argsort (the order the package's tied edges
/// get): ties at several densities and sizes, presorted, reversed, all equal, and keys that
/// drive the introsort into its heapsort.
#[test]
fn numpy_portable_argsort_is_reproduced() {
    use sherd_segment::hdbscan::npsort::{adversarial_keys, argsort};
    if !common::python_has("numpy") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut cases: Vec<(String, Vec<f64>)> = Vec::new();
    for n in [17usize, 100, 1000, 18_062] {
        for levels in [3u32, 50, 1 << 30] {
            let keys = (0..n).map(|_| rng.random_range(0..levels) as f64).collect();
            cases.push((format!("random n {n} levels {levels}"), keys));
        }
    }
    let sorted: Vec<f64> = (0..3000).map(|i| (i / 7) as f64).collect();
    let reversed: Vec<f64> = sorted.iter().rev().copied().collect();
    cases.push(("sorted with runs".into(), sorted));
    cases.push(("reversed with runs".into(), reversed));
    cases.push(("all equal".into(), vec![0.5; 777]));
    cases.push(("adversarial (heapsort)".into(), adversarial_keys(2000)));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/numpy_argsort.py");
    for (name, keys) in cases {
        let (kp, op) = (tmp.path().join("k.f64"), tmp.path().join("p.i64"));
        let bytes: Vec<u8> = keys.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&kp, bytes).unwrap();
        let o = std::process::Command::new("python3")
            .env("NPY_DISABLE_CPU_FEATURES", "X86_V3 X86_V4 AVX2 AVX512F")
            .arg(script)
            .arg(&kp)
            .arg(&op)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let theirs: Vec<u32> = std::fs::read(&op)
            .unwrap()
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as u32)
            .collect();
        assert_eq!(argsort(&keys), theirs, "{name}");
    }
}
