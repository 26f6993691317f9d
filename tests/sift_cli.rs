//! `sherd features` -> `sherd match` -> `sherd sfm` end to end on real images, through one
//! COLMAP database, and a truncated JPEG reported and skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

use sherd_sfm::database::{Database, TwoViewConfig};

const IMAGES: [&str; 4] = [
    "100_7100.JPG",
    "100_7101.JPG",
    "100_7102.JPG",
    "100_7103.JPG",
];

fn sceaux_images() -> Option<PathBuf> {
    let images = "data/sceaux_castle/images";
    for name in IMAGES {
        sherd_testkit::shared(&format!("{images}/{name}"))?;
    }
    sherd_testkit::shared(images).map(|s| s.join(images))
}

/// Runs the binary; returns (stdout, stderr) and asserts success.
fn sherd(args: &[&std::ffi::OsStr]) -> (String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "sherd {args:?} failed: {stderr}");
    (stdout, stderr)
}

fn json(stdout: &str) -> serde_json::Value {
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

fn copy_images(from: &Path, to: &Path, names: &[&str]) {
    for n in names {
        std::fs::copy(from.join(n), to.join(n)).unwrap();
    }
}

#[test]
fn features_match_sfm_register_all_images() {
    let Some(src) = sceaux_images() else { return };
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    copy_images(&src, &images, &IMAGES);
    let db_path = dir.path().join("database.db");
    let model = dir.path().join("sparse");

    let (out, _) = sherd(&[
        "features".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "--database".as_ref(),
        db_path.as_os_str(),
        "--max-image-size".as_ref(),
        "800".as_ref(),
        "--json".as_ref(),
    ]);
    let summary = json(&out);
    assert_eq!(summary["images"], 4, "{summary}");
    assert_eq!(summary["failed"].as_array().map(Vec::len), Some(0));
    let (out, _) = sherd(&[
        "match".as_ref(),
        "--database".as_ref(),
        db_path.as_os_str(),
        "--json".as_ref(),
    ]);
    let summary = json(&out);
    assert_eq!(summary["pairs"], 6, "{summary}");

    {
        let db = Database::open_read_only(&db_path).unwrap();
        let db_images = db.images().unwrap();
        assert_eq!(db_images.len(), 4);
        for image in &db_images {
            assert!(IMAGES.contains(&image.name.as_str()), "{}", image.name);
            let keypoints = db.read_keypoints(image.id).unwrap();
            let descriptors = db.read_descriptors(image.id).unwrap();
            assert!(keypoints.len() > 500, "{}: {}", image.name, keypoints.len());
            assert_eq!(keypoints.len(), descriptors.len());
        }
        // Four neighbouring views of one facade: every pair verifies (uncalibrated: no
        // prior focal length), inliers are a subset of the raw matches.
        let geometries = db.two_view_geometries().unwrap();
        assert_eq!(geometries.len(), 6);
        for (a, b, g) in &geometries {
            assert!(
                matches!(
                    g.config,
                    TwoViewConfig::Uncalibrated
                        | TwoViewConfig::Planar
                        | TwoViewConfig::PlanarOrPanoramic
                ),
                "pair {a} {b}: {:?}",
                g.config
            );
            assert!(
                g.inlier_matches.len() >= 100,
                "pair {a} {b}: {}",
                g.inlier_matches.len()
            );
            let raw = db.read_matches(*a, *b).unwrap();
            assert!(g.inlier_matches.iter().all(|m| raw.contains(m)));
            assert!(g.fundamental.is_some_and(|f| f.norm() > 0.0));
        }
        assert_eq!(
            summary["inlier_matches"].as_u64(),
            Some(db.total_inlier_matches().unwrap() as u64)
        );
    }

    sherd(&[
        "sfm".as_ref(),
        "--database".as_ref(),
        db_path.as_os_str(),
        "-o".as_ref(),
        model.as_os_str(),
    ]);
    let rec = sherd_sfm::model::read_model(&model).unwrap();
    assert_eq!(rec.num_registered_images(), 4);
    assert!(rec.points3d.len() > 500, "{} points", rec.points3d.len());
    let stats = rec.reprojection_stats();
    assert!(
        stats.mean < 1.0,
        "mean reprojection error {} px",
        stats.mean
    );
}

#[test]
fn truncated_jpeg_is_reported_and_skipped() {
    let Some(src) = sceaux_images() else { return };
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    copy_images(&src, &images, &IMAGES[..2]);
    let bytes = std::fs::read(src.join(IMAGES[2])).unwrap();
    std::fs::write(images.join("broken.jpg"), &bytes[..bytes.len() / 2]).unwrap();
    let db_path = dir.path().join("database.db");

    let (out, err) = sherd(&[
        "features".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "--database".as_ref(),
        db_path.as_os_str(),
        "--max-image-size".as_ref(),
        "400".as_ref(),
        "--json".as_ref(),
    ]);
    let summary = json(&out);
    assert_eq!(summary["images"], 2, "{summary}");
    let failed = summary["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1);
    assert!(
        failed[0].as_str().unwrap().contains("broken.jpg"),
        "{summary}"
    );
    assert!(err.contains("broken.jpg"), "stderr: {err}");

    let db = Database::open_read_only(&db_path).unwrap();
    let mut names: Vec<String> = db.images().unwrap().into_iter().map(|i| i.name).collect();
    names.sort();
    assert_eq!(names, IMAGES[..2]);
    for image in db.images().unwrap() {
        assert!(db.num_keypoints(image.id).unwrap() > 100);
    }
}

/// Verified pairs of a database, as image-name pairs.
fn verified_pairs(db_path: &Path) -> std::collections::BTreeSet<(String, String)> {
    let db = Database::open_read_only(db_path).unwrap();
    let names: std::collections::HashMap<_, _> = db
        .images()
        .unwrap()
        .into_iter()
        .map(|i| (i.id, i.name))
        .collect();
    db.two_view_geometries()
        .unwrap()
        .into_iter()
        .filter(|(_, _, g)| {
            !matches!(
                g.config,
                TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
            )
        })
        .map(|(a, b, _)| {
            let (a, b) = (names[&a].clone(), names[&b].clone());
            (a.clone().min(b.clone()), a.max(b))
        })
        .collect()
}

/// Track rounds from a chain of neighbours (each image with the next only) find the pairs that
/// exhaustive matching verifies on all eleven Sceaux photos.
#[test]
fn track_rounds_find_the_exhaustively_verified_pairs() {
    let Some(src) = sceaux_images() else { return };
    let names: Vec<String> = std::fs::read_dir(&src)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".JPG"))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    copy_images(
        &src,
        &images,
        &names.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    let all_db = dir.path().join("all.db");
    sherd(&[
        "features".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "--database".as_ref(),
        all_db.as_os_str(),
        "--max-image-size".as_ref(),
        "640".as_ref(),
    ]);
    let chain_db = dir.path().join("chain.db");
    std::fs::copy(&all_db, &chain_db).unwrap();
    sherd(&["match".as_ref(), "--database".as_ref(), all_db.as_os_str()]);
    let (out, _) = sherd(&[
        "match".as_ref(),
        "--database".as_ref(),
        chain_db.as_os_str(),
        "--strategy".as_ref(),
        "sequential".as_ref(),
        "--overlap".as_ref(),
        "1".as_ref(),
        "--no-loop-closure".as_ref(),
        "--track-rounds".as_ref(),
        "3".as_ref(),
        "--json".as_ref(),
    ]);
    let summary = json(&out);
    let exhaustive = verified_pairs(&all_db);
    let chain = verified_pairs(&chain_db);
    let found = exhaustive.intersection(&chain).count();
    eprintln!(
        "Sceaux: chain + track rounds matched {} pairs, verified {}; exhaustive verified {}, found {found}",
        summary["pairs"],
        chain.len(),
        exhaustive.len()
    );
    let pairs = summary["pairs"].as_u64().unwrap();
    assert!(pairs > names.len() as u64 - 1, "no pair was predicted");
    assert!(
        found as f64 >= 0.95 * exhaustive.len() as f64,
        "found {found} of {}",
        exhaustive.len()
    );
}
