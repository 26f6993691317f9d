//! Recall of turntable pair selection on a synthetic 8 x 24 turntable (sherd_synth's D5.3
//! capture, rendered small to stay fast): extracts every view, matches all pairs, and calls a
//! pair "verified" when at least 15 matches, and at least a quarter of them, satisfy the true
//! epipolar geometry (Sampson distance below 2 px; COLMAP's verification minimums). Prints, per
//! strategy, the pairs it matches and the share of verified pairs it finds, the automatic
//! selection (`sherd sparse --pairs auto`) among them: with the scene's ring names and with
//! running numbers (its retrieval fallback), each before and after 3 track rounds (each image's
//! strongest predictions, as the pipeline, and once all predictions).
//! Usage: turntable_recall [WIDTH=320]

use std::collections::HashSet;
use std::time::Instant;

use image::DynamicImage;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use sherd_sift::grey::to_grey;
use sherd_sift::pairs::{
    auto_pairs, exhaustive_pairs, retrieval_pairs, sequential_pairs, turntable_pairs,
    RetrievalOptions, AUTO_MAX_EXHAUSTIVE,
};
use sherd_sift::track_pairs::pairs_from_tracks;
use sherd_sift::{
    extract_grey, match_descriptors, FeatureMatch, SiftExtractionOptions, SiftMatchingOptions,
};
use sherd_synth::{SceneSpec, SyntheticScene};

fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let width: u32 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(320);
    let mut spec = SceneSpec::turntable_default();
    let cam = &mut spec.turntable.camera;
    cam.height = width * 3 / 4;
    cam.focal_px *= width as f64 / cam.width as f64;
    cam.width = width;
    let (rings, azimuths) = (
        spec.turntable.elevations as usize,
        spec.turntable.azimuths as usize,
    );
    let t = Instant::now();
    let scene = SyntheticScene::generate(&spec)?;
    eprintln!(
        "rendered {} views in {:.1} s",
        scene.views.len(),
        t.elapsed().as_secs_f64()
    );

    let t = Instant::now();
    let opts = SiftExtractionOptions::default();
    let features: Vec<_> = scene
        .images
        .par_iter()
        .map(|img| extract_grey(&to_grey(&DynamicImage::ImageRgb8(img.clone())), &opts))
        .collect::<Result<_, _>>()?;
    let nkp: usize = features.iter().map(|f| f.keypoints.len()).sum();
    eprintln!(
        "extracted {nkp} features in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    // Fundamental matrices from the true cameras: x2^T F x1 = 0 in COLMAP pixels.
    let fundamental = |i: usize, j: usize| {
        let (a, b) = (&scene.views[i], &scene.views[j]);
        let rel = b.cam_from_world * a.cam_from_world.inverse();
        let e = skew(&rel.translation) * rel.rotation.to_rotation_matrix().into_inner();
        let (ka, kb) = (a.camera.calibration_matrix(), b.camera.calibration_matrix());
        let (Some(ka_inv), Some(kb_inv)) = (ka.try_inverse(), kb.try_inverse()) else {
            return Matrix3::zeros();
        };
        kb_inv.transpose() * e * ka_inv
    };
    let t = Instant::now();
    let mopts = SiftMatchingOptions::default();
    let all = exhaustive_pairs(features.len());
    let verified_matches: Vec<(usize, usize, Vec<FeatureMatch>)> = all
        .par_iter()
        .filter_map(|&(i, j)| {
            let m = match_descriptors(&features[i].descriptors, &features[j].descriptors, &mopts)
                .ok()?;
            let f = fundamental(i, j);
            let inliers: Vec<FeatureMatch> = m
                .iter()
                .filter(|mm| {
                    let (p, q) = (
                        features[i].keypoints[mm.idx1 as usize],
                        features[j].keypoints[mm.idx2 as usize],
                    );
                    let x1 = Vector3::new(p.x as f64, p.y as f64, 1.0);
                    let x2 = Vector3::new(q.x as f64, q.y as f64, 1.0);
                    let (fx1, ftx2) = (f * x1, f.transpose() * x2);
                    let num = x2.dot(&fx1);
                    let den = fx1.x.powi(2) + fx1.y.powi(2) + ftx2.x.powi(2) + ftx2.y.powi(2);
                    den > 0.0 && num * num / den < 4.0
                })
                .copied()
                .collect();
            (inliers.len() >= 15 && 4 * inliers.len() >= m.len()).then_some((i, j, inliers))
        })
        .collect();
    let verified: Vec<(usize, usize, usize)> = verified_matches
        .iter()
        .map(|v| (v.0, v.1, v.2.len()))
        .collect();
    eprintln!(
        "matched {} pairs in {:.1} s: {} verified",
        all.len(),
        t.elapsed().as_secs_f64(),
        verified.len()
    );
    let strong: Vec<_> = verified.iter().filter(|v| v.2 >= 100).collect();

    let retrieval = |k: usize| {
        retrieval_pairs(
            &features,
            &RetrievalOptions {
                num_neighbors: k,
                sequential_overlap: 0,
                ..Default::default()
            },
        )
    };
    let tt = turntable_pairs(rings, azimuths, 3, 1, 1);
    let union = |a: &[(usize, usize)], b: &[(usize, usize)]| {
        let s: HashSet<_> = a.iter().chain(b).copied().collect();
        s.into_iter().collect::<Vec<_>>()
    };
    // Rounds of matching the pairs predicted by the tracks of what verified so far (a pair that
    // was tested and did not verify contributes nothing, as in the real pipeline).
    let num_features: Vec<usize> = features.iter().map(|f| f.keypoints.len()).collect();
    let expand_capped =
        |initial: &[(usize, usize)], min_shared: usize, rounds: usize, cap: usize| {
            let mut tested: HashSet<(usize, usize)> = initial.iter().copied().collect();
            for _ in 0..rounds {
                let so_far: Vec<_> = verified_matches
                    .iter()
                    .filter(|v| tested.contains(&(v.0, v.1)))
                    .map(|v| ((v.0, v.1), v.2.iter().map(|m| (m.idx1, m.idx2))))
                    .collect();
                let new = pairs_from_tracks(&num_features, so_far, &tested, min_shared, cap);
                if new.is_empty() {
                    break;
                }
                tested.extend(new.into_iter().map(|p| p.0));
            }
            tested.into_iter().collect::<Vec<_>>()
        };
    // The pipeline's default: each image's strongest predictions only.
    let cap = sherd_sift::track_pairs::DEFAULT_PAIRS_PER_IMAGE;
    let expand = |initial: &[(usize, usize)], min_shared: usize, rounds: usize| {
        expand_capped(initial, min_shared, rounds, cap)
    };
    let tt_r5 = union(&tt, &retrieval(5));
    let names: Vec<&str> = scene.views.iter().map(|v| v.name.as_str()).collect();
    let (auto_named, choice) = auto_pairs(&features, &names, None, AUTO_MAX_EXHAUSTIVE, 3, 5);
    eprintln!("auto with the scene's names: {choice}");
    let numbered: Vec<String> = (0..names.len())
        .map(|i| format!("IMG_{i:04}.JPG"))
        .collect();
    let numbered: Vec<&str> = numbered.iter().map(|s| s.as_str()).collect();
    let (auto_numbered, choice) = auto_pairs(&features, &numbered, None, AUTO_MAX_EXHAUSTIVE, 3, 5);
    eprintln!("auto with running numbers: {choice}");
    let strategies: Vec<(String, Vec<(usize, usize)>)> = vec![
        (
            "sequential 3, loop".into(),
            sequential_pairs(features.len(), 3, true),
        ),
        (
            "turntable 2/1/1".into(),
            turntable_pairs(rings, azimuths, 2, 1, 1),
        ),
        ("turntable 3/1/1".into(), tt.clone()),
        (
            "turntable 3/2/1".into(),
            turntable_pairs(rings, azimuths, 3, 2, 1),
        ),
        (
            "turntable 4/2/2".into(),
            turntable_pairs(rings, azimuths, 4, 2, 2),
        ),
        ("retrieval 10".into(), retrieval(10)),
        (
            "turntable 3/1/1 + retrieval 5".into(),
            union(&tt, &retrieval(5)),
        ),
        (
            "turntable 3/1/1 + retrieval 10".into(),
            union(&tt, &retrieval(10)),
        ),
        (
            "turntable 3/1/1 + tracks 15, 1 round".into(),
            expand(&tt, 15, 1),
        ),
        (
            "turntable 3/1/1 + tracks 15, 3 rounds".into(),
            expand(&tt, 15, 3),
        ),
        (
            "turntable 3/1/1 + tracks 15, 3 rounds, all predictions".into(),
            expand_capped(&tt, 15, 3, 0),
        ),
        (
            "turntable 3/1/1 + tracks 40, 3 rounds".into(),
            expand(&tt, 40, 3),
        ),
        (
            "tt 3/1/1 + retr 5 + tracks 15, 3 rounds".into(),
            expand(&tt_r5, 15, 3),
        ),
        ("auto, named rings".into(), auto_named.clone()),
        (
            "auto, named rings + 3 rounds".into(),
            expand(&auto_named, 15, 3),
        ),
        ("auto, numbered (retrieval)".into(), auto_numbered.clone()),
        (
            "auto, numbered + 3 rounds".into(),
            expand(&auto_numbered, 15, 3),
        ),
    ];
    println!(
        "synthetic turntable {rings} x {azimuths} at {width} px: {} pairs, {} verified, {} with >= 100 inliers",
        all.len(),
        verified.len(),
        strong.len()
    );
    for (name, pairs) in strategies {
        let set: HashSet<_> = pairs.iter().copied().collect();
        let found = verified
            .iter()
            .filter(|v| set.contains(&(v.0, v.1)))
            .count();
        let found_strong = strong.iter().filter(|v| set.contains(&(v.0, v.1))).count();
        let found_inliers: usize = verified
            .iter()
            .filter(|v| set.contains(&(v.0, v.1)))
            .map(|v| v.2)
            .sum();
        let all_inliers: usize = verified.iter().map(|v| v.2).sum();
        println!(
            "{name:32} {:6} pairs ({:5.1} %): recall {:5.1} % of verified, {:5.1} % of >= 100 inliers, {:5.1} % of inlier matches",
            pairs.len(),
            100.0 * pairs.len() as f64 / all.len() as f64,
            100.0 * found as f64 / verified.len().max(1) as f64,
            100.0 * found_strong as f64 / strong.len().max(1) as f64,
            100.0 * found_inliers as f64 / all_inliers.max(1) as f64,
        );
    }
    Ok(())
}
