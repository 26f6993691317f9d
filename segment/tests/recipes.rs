//! Clustering recipes: quality on the synthetic capture and on the labelled Potsdam mosaic,
//! and HDBSCAN on the Potsdam PCA features against the Python package.
#![allow(clippy::needless_range_loop)]

mod common;

use sherd_segment::envi::{EnviCube, OpenOptions};
use sherd_segment::hdbscan::{hdbscan, HdbscanParams, MstAlgorithm, Selection};
use sherd_segment::metrics::{adjusted_rand_index, normalized_mutual_info};
use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
use sherd_segment::synthetic::{generate, SyntheticSpec};

fn flat_labels(post: &sherd_segment::postprocess::PostResult) -> Vec<i32> {
    post.labels
        .iter()
        .map(|l| l.map_or(-1, |v| v.max(-1)))
        .collect()
}

#[test]
fn default_recipe_recovers_synthetic_regions() {
    let spec = SyntheticSpec {
        lines: 192,
        samples: 192,
        ..Default::default()
    };
    let syn = generate(&spec);
    let cube = CubeData {
        bip: &syn.bip,
        lines: spec.lines,
        samples: spec.samples,
        bands: spec.bands,
        bbl: None,
        ignore_value: None,
    };
    let mask = sherd_segment::mask::mask_from_array(&syn.mask, spec.lines, spec.samples).unwrap();
    let mut aris = Vec::new();
    for recipe in [Recipe::Default, Recipe::Reference] {
        let out = cluster_cube(&cube, Some(&mask), &ClusterOptions::for_recipe(recipe)).unwrap();
        let ours = flat_labels(&out.post);
        let idx: Vec<usize> = (0..ours.len()).filter(|&i| out.mask.data[i]).collect();
        let a: Vec<i32> = idx.iter().map(|&i| ours[i]).collect();
        let t: Vec<i32> = idx.iter().map(|&i| syn.truth[i] as i32).collect();
        let ari = adjusted_rand_index(&a, &t);
        eprintln!(
            "synthetic {recipe:?}: {} clusters, ARI {ari:.3}, NMI {:.3}",
            out.post.n_clusters,
            normalized_mutual_info(&a, &t)
        );
        aris.push((recipe, ari, out.post.n_clusters));
    }
    for (recipe, ari, clusters) in aris {
        if recipe == Recipe::Default {
            assert!(ari >= 0.9, "default recipe ARI {ari}");
            // Issue 17: one cluster per painted region (the brightest pixels, left out as
            // specular, used to form a seventh cluster).
            assert_eq!(clusters, syn.n_regions, "default recipe cluster count");
        }
    }
}

#[test]
fn potsdam_quality_and_hdbscan_vs_python() {
    let Some(shared) = common::shared() else {
        return;
    };
    let dir = shared.join("data/hsi/enmap_potsdam");
    let cube = EnviCube::open(&dir.join("potsdam_mosaic.hdr"), &OpenOptions::default()).unwrap();
    let bip = cube.to_bip_f32();
    let labels_img = image::open(dir.join("potsdam_labels.png"))
        .unwrap()
        .to_luma8();
    let truth: Vec<i32> = labels_img.as_raw().iter().map(|&v| v as i32).collect();
    let data = CubeData {
        bip: &bip,
        lines: cube.lines(),
        samples: cube.samples(),
        bands: cube.bands(),
        bbl: cube.header.bbl.as_deref(),
        ignore_value: cube.header.data_ignore_value,
    };
    let mut scores = Vec::new();
    for recipe in [Recipe::Reference, Recipe::Default] {
        let mut opts = ClusterOptions::for_recipe(recipe);
        // The mosaic's bad bands are -32768 inside the tiles: drop them in both recipes.
        opts.use_bbl = true;
        let out = cluster_cube(&data, None, &opts).unwrap();
        let ours = flat_labels(&out.post);
        let idx: Vec<usize> = (0..ours.len()).filter(|&i| truth[i] > 0).collect();
        let a: Vec<i32> = idx.iter().map(|&i| ours[i]).collect();
        let t: Vec<i32> = idx.iter().map(|&i| truth[i]).collect();
        let (ari, nmi) = (adjusted_rand_index(&a, &t), normalized_mutual_info(&a, &t));
        eprintln!(
            "potsdam {recipe:?}: {} covered px, {} clusters (hdbscan {}), PCA {} comps, ARI {ari:.3}, NMI {nmi:.3}",
            out.n_masked, out.post.n_clusters, out.hdbscan_clusters, out.pca_components
        );
        scores.push(ari);
        if let (Recipe::Reference, Ok(dir)) = (recipe, std::env::var("SHERD_DUMP")) {
            // The reference features, to study the package's tie handling outside this test.
            let bytes: Vec<u8> = out.features.iter().flat_map(|v| v.to_le_bytes()).collect();
            let path = format!("{dir}/potsdam_features_{}d.f64", out.feature_dim);
            std::fs::write(path, bytes).unwrap();
        }
        if recipe == Recipe::Reference
            && common::python_has("hdbscan")
            && std::env::var("SHERD_SKIP_PY").is_err()
        {
            // Same features into the Python package with the production parameters.
            let n = out.valid_index.len();
            let params = HdbscanParams {
                min_cluster_size: (n / 400).clamp(10, 30),
                min_samples: Some((n / 1000).clamp(3, 8)),
                selection: Selection::Eom,
                cluster_selection_epsilon: 0.3,
                allow_single_cluster: true,
                ..Default::default()
            };
            // Auto: Prim at this size, the package's tie order.
            let l_ours = hdbscan(&out.features, out.feature_dim, &params).unwrap();
            let l_boruvka = hdbscan(
                &out.features,
                out.feature_dim,
                &HdbscanParams {
                    algorithm: MstAlgorithm::Boruvka,
                    ..params.clone()
                },
            )
            .unwrap();
            let tmp = tempfile::tempdir().unwrap();
            let default_call = common::OracleParams {
                mcs: params.min_cluster_size,
                ms: params.min_samples.unwrap(),
                method: "eom",
                eps: 0.3,
                single: true,
                ..Default::default()
            };
            let prims = common::OracleParams {
                algorithm: "prims_kdtree",
                portable_sort: true,
                ..default_call
            };
            let (l_prims, _) =
                common::python_hdbscan(&out.features, out.feature_dim, &prims, tmp.path());
            let differ = l_ours.iter().zip(&l_prims).filter(|(a, b)| a != b).count();
            eprintln!("potsdam features vs python hdbscan prims_kdtree (portable argsort): labels differ at {differ} of {n}");
            assert_eq!(differ, 0, "labels differ from the package's prims_kdtree");
            let (l_py, secs) =
                common::python_hdbscan(&out.features, out.feature_dim, &default_call, tmp.path());
            for (name, l) in [("prim", &l_ours), ("boruvka", &l_boruvka)] {
                let ari_py = adjusted_rand_index(l, &l_py);
                let noise_diff = l
                    .iter()
                    .zip(&l_py)
                    .filter(|(a, b)| (**a == -1) != (**b == -1))
                    .count();
                eprintln!("potsdam features, our {name} tree vs python hdbscan default call: ARI {ari_py:.6}, noise differs at {noise_diff} of {n}, python {secs:.2}s");
                // The default call (Boruvka, numpy's CPU-specific argsort) may order tied
                // edges differently from its own prims_kdtree (see hdbscan_python.rs).
                assert!(ari_py >= 0.998, "{name}: ARI {ari_py}");
                assert!(
                    noise_diff * 1000 <= n,
                    "{name}: noise differs at {noise_diff}"
                );
            }
        }
    }
    assert!(
        scores[1] > scores[0],
        "default {} must beat reference {}",
        scores[1],
        scores[0]
    );
    // Issue 6: the default must reach 0.3 on the labelled pixels (0.393 measured); issue 17
    // (noise-aware features) must not lose any of it: Potsdam is in the texture regime,
    // whose features are the previous default's.
    assert!(scores[1] >= 0.39, "default Potsdam ARI {}", scores[1]);
}
