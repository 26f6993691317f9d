//! Real-data bars against COLMAP 3.8's own database of the Sceaux castle images.

mod common;

use std::collections::HashSet;

use sherd_sift::oracle::compare_keypoints;
use sherd_sift::{extract_file, match_descriptors, SiftExtractionOptions, SiftMatchingOptions};

#[test]
fn keypoints_and_descriptors_match_colmap() {
    let Some(shared) = common::shared() else {
        return;
    };
    let db = common::colmap_db(&shared);
    let name = "100_7105.JPG";
    let ours = extract_file(
        &shared.join("data/sceaux_castle/images").join(name),
        None,
        &SiftExtractionOptions::default(),
    )
    .expect("extract");
    let (rk, rd) = common::colmap_features(&db, name);
    let a = compare_keypoints((&rk, &rd), (&ours.keypoints, &ours.descriptors), 1.5, 0.2);
    let count_ratio = a.num_ours as f64 / a.num_reference as f64;
    eprintln!(
        "{name}: colmap {} ours {} repeated {:.3} median descriptor distance {:.4}",
        a.num_reference, a.num_ours, a.repeated_fraction, a.median_descriptor_distance
    );
    assert!(
        (count_ratio - 1.0).abs() <= 0.15,
        "count ratio {count_ratio}"
    );
    assert!(
        a.repeated_fraction >= 0.80,
        "repeated {}",
        a.repeated_fraction
    );
    assert!(
        a.median_descriptor_distance < 0.2,
        "median distance {}",
        a.median_descriptor_distance
    );
    assert_eq!(ours.keypoints.len(), ours.descriptors.len());
}

#[test]
fn matcher_on_colmap_features_reproduces_colmap_matches() {
    let Some(shared) = common::shared() else {
        return;
    };
    let db = common::colmap_db(&shared);
    let opts = SiftMatchingOptions::default();
    for (a, b) in [
        ("100_7100.JPG", "100_7101.JPG"),
        ("100_7103.JPG", "100_7108.JPG"),
    ] {
        let (_, da) = common::colmap_features(&db, a);
        let (_, dbb) = common::colmap_features(&db, b);
        let ours = match_descriptors(&da, &dbb, &opts).expect("match");
        let theirs: HashSet<_> = common::colmap_matches(&db, a, b).into_iter().collect();
        let same = ours.iter().filter(|m| theirs.contains(m)).count();
        let recall = same as f64 / theirs.len() as f64;
        let precision = same as f64 / ours.len() as f64;
        eprintln!(
            "{a}-{b}: colmap {} ours {} recall {recall:.4} precision {precision:.4}",
            theirs.len(),
            ours.len()
        );
        // COLMAP 3.8 searches with FLANN (approximate); ours is exact, so a few percent differ.
        assert!(
            recall >= 0.95 && precision >= 0.95,
            "recall {recall} precision {precision}"
        );
    }
}
