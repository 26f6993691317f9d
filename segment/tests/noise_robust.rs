//! Issue 17: clusters that are materials, not noise. The default recipe on Specim-like cubes
//! (`synthetic_materials`) with 12, 50 and 204 bands, 2 to 5 materials, a noisy first band
//! (and last, at 50 bands), shading and highlights: ARI >= 0.95 against the painted regions
//! and exactly one cluster per material; two materials 3 noise levels apart stay apart, a
//! material painted twice is one cluster; a cube of noise is an error, not an empty map.

use sherd_segment::default_features::NoiseRegime;
use sherd_segment::mask::mask_from_array;
use sherd_segment::metrics::adjusted_rand_index;
use sherd_segment::recipe::{cluster_cube, ClusterOptions, ClusterOutcome, CubeData, Recipe};
use sherd_segment::synthetic_materials::{generate_materials, CubeUnits, MaterialCubeSpec};
use sherd_segment::SegmentError;

/// The default (or reference) recipe on a generated cube: the outcome and its ARI against
/// the painted materials over the clustered mask (unclustered pixels count as one label).
fn cluster(spec: &MaterialCubeSpec, recipe: Recipe) -> (ClusterOutcome, f64) {
    let cube = generate_materials(spec).unwrap();
    let data = CubeData {
        bip: &cube.bip,
        lines: spec.lines,
        samples: spec.samples,
        bands: spec.bands,
        bbl: None,
        ignore_value: None,
    };
    let mask = mask_from_array(&cube.mask, spec.lines, spec.samples).unwrap();
    let out = cluster_cube(&data, Some(&mask), &ClusterOptions::for_recipe(recipe)).unwrap();
    let (ours, truth): (Vec<i32>, Vec<i32>) = out
        .post
        .labels
        .iter()
        .zip(&cube.truth)
        .zip(&out.mask.data)
        .filter(|(_, inside)| **inside)
        .map(|((l, &t), _)| (l.map_or(-1, |v| v.max(-1)), t as i32))
        .unzip();
    let ari = adjusted_rand_index(&ours, &truth);
    (out, ari)
}

/// The cube of one test case: 128 x 128 below 204 bands, 96 x 96 at 204 (speed).
fn spec(bands: usize, materials: usize, noisy: bool, similar: Option<f64>) -> MaterialCubeSpec {
    let size = if bands >= 204 { 96 } else { 128 };
    MaterialCubeSpec {
        lines: size,
        samples: size,
        bands,
        materials,
        noisy_first_band: noisy,
        noisy_last_band: noisy && bands == 50,
        similar_pair: similar,
        seed: 11 + (bands * 10 + materials) as u64,
        ..Default::default()
    }
}

/// Every case of one band count: 2..=5 materials with and without the noisy band, and the
/// similar pair (3 x noise) with the noisy band at 3..=5 materials. Checks all, then fails
/// with the whole table if any case misses a bar.
fn check_band_count(bands: usize) {
    let mut cases = Vec::new();
    for materials in 2..=5 {
        for noisy in [false, true] {
            cases.push((materials, noisy, None));
        }
        if materials >= 3 {
            cases.push((materials, true, Some(3.0)));
        }
    }
    let mut table = Vec::new();
    let mut failed = false;
    for (materials, noisy, similar) in cases {
        let (out, ari) = cluster(&spec(bands, materials, noisy, similar), Recipe::Default);
        let ok = ari >= 0.95 && out.post.n_clusters == materials;
        failed |= !ok;
        let line = format!(
            "{bands} bands, {materials} materials, noisy band {noisy}, similar pair {similar:?}: \
             {} clusters, ARI {ari:.3}, {} MNF components{}",
            out.post.n_clusters,
            out.pca_components,
            if ok { "" } else { "  <- FAIL" }
        );
        eprintln!("{line}");
        assert_eq!(out.regime, Some(NoiseRegime::Noise), "{line}");
        table.push(line);
        if noisy {
            assert!(
                out.warnings
                    .iter()
                    .any(|w| w.contains("noisy bands") && w.contains(" 0 (")),
                "the noisy first band is reported: {:?}",
                out.warnings
            );
        }
    }
    assert!(!failed, "bars missed:\n{}", table.join("\n"));
}

#[test]
fn materials_not_noise_at_12_bands() {
    check_band_count(12);
}

#[test]
fn materials_not_noise_at_50_bands() {
    check_band_count(50);
}

#[test]
fn materials_not_noise_at_204_bands() {
    check_band_count(204);
}

#[test]
fn similar_materials_stay_apart_and_one_material_painted_twice_is_one_cluster() {
    // 12 bands (the fewest, so the smallest distance in noise units): the fourth material
    // is the body plus 3 noise levels per band (positive in the short half of the range,
    // negative in the long half).
    let (out, ari) = cluster(&spec(12, 4, true, Some(3.0)), Recipe::Default);
    eprintln!(
        "similar pair at 3 x noise: {} clusters, ARI {ari:.3}",
        out.post.n_clusters
    );
    assert_eq!(out.post.n_clusters, 4);
    assert!(ari >= 0.95, "ARI {ari}");
    // The same region painted with the body's own spectrum: one material, one cluster.
    let (out, ari) = cluster(&spec(12, 4, true, Some(0.0)), Recipe::Default);
    eprintln!(
        "the body painted twice: {} clusters, ARI {ari:.3} (against 4 painted regions)",
        out.post.n_clusters
    );
    assert_eq!(out.post.n_clusters, 3);
}

#[test]
fn raw_dn_cube_without_highlights_is_clustered_as_well() {
    // Raw DN (dark level 100, the lamp-times-sensor response): the shapes remove the offset.
    // Highlights in raw DN carry the lamp's spectrum and are not removed (see the docs of
    // `default_features`): this case has none.
    let s = MaterialCubeSpec {
        units: CubeUnits::RawDn,
        specular: 0.0,
        ..spec(50, 4, true, Some(3.0))
    };
    let (out, ari) = cluster(&s, Recipe::Default);
    eprintln!("raw DN: {} clusters, ARI {ari:.3}", out.post.n_clusters);
    assert_eq!(out.post.n_clusters, 4);
    assert!(ari >= 0.95, "ARI {ari}");
}

#[test]
fn a_cube_of_noise_is_an_error_not_an_empty_map() {
    // Every band independent noise around a constant: no shading, no material.
    let (rows, cols, bands) = (64, 64, 24);
    let mut state = 7u64;
    let mut normal = move || {
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let bip: Vec<f32> = (0..rows * cols * bands)
        .map(|_| (1000.0 + 10.0 * normal()) as f32)
        .collect();
    let data = CubeData {
        bip: &bip,
        lines: rows,
        samples: cols,
        bands,
        bbl: None,
        ignore_value: None,
    };
    match cluster_cube(&data, None, &ClusterOptions::for_recipe(Recipe::Default)) {
        Err(SegmentError::NoSignal(message)) => {
            eprintln!("default recipe on noise: error: {message}");
            assert!(message.contains("noise"), "{message}");
        }
        Err(e) => panic!("expected NoSignal, got {e}"),
        Ok(out) => panic!(
            "expected an error, got {} clusters and warnings {:?}",
            out.post.n_clusters, out.warnings
        ),
    }
    // The reference recipe keeps its exact behaviour and says so in its warnings.
    let out = cluster_cube(&data, None, &ClusterOptions::for_recipe(Recipe::Reference)).unwrap();
    eprintln!(
        "reference recipe on noise: {} clusters, warnings {:?}",
        out.post.n_clusters, out.warnings
    );
    assert!(
        out.warnings
            .iter()
            .any(|w| w.contains("no band varies more than its noise")),
        "{:?}",
        out.warnings
    );
}
