//! COLMAP database.db: the oracle database of COLMAP 3.8, round trips, and COLMAP itself
//! reading a database we wrote (when the `colmap` binary is installed).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use sherd_sfm::database::{Database, DbImage, TwoViewConfig, TwoViewGeometry};
use sherd_sfm::model::{CameraId, ImageId};
use sherd_sift::{FeatureMatch, Keypoint};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn oracle_db(shared: &Path) -> Database {
    Database::open_read_only(&shared.join("oracles/sceaux_castle/colmap-3.8/database.db")).unwrap()
}

fn keypoint_xy1(k: &Keypoint) -> Vector3<f64> {
    Vector3::new(k.x as f64, k.y as f64, 1.0)
}

#[test]
fn oracle_database_reads_with_readme_counts() {
    let Some(shared) = shared() else { return };
    let db = oracle_db(&shared);
    // oracles/README.md and db_stats.txt: 119,004 keypoints, 67,989 raw and 64,128 inlier
    // matches over 55 pairs, one SIMPLE_RADIAL camera with a focal prior.
    assert_eq!(db.total_keypoints().unwrap(), 119_004);
    assert_eq!(db.total_matches().unwrap(), 67_989);
    assert_eq!(db.total_inlier_matches().unwrap(), 64_128);
    assert_eq!(db.match_pairs().unwrap().len(), 55);
    let cams = db.cameras().unwrap();
    assert_eq!(cams.len(), 1);
    assert_eq!(cams[0].camera.model, CameraModelId::SimpleRadial);
    assert_eq!((cams[0].camera.width, cams[0].camera.height), (1416, 1064));
    assert!(cams[0].prior_focal_length);
    let images = db.images().unwrap();
    assert_eq!(images.len(), 11);
    assert_eq!(images[0].name, "100_7100.JPG");
    assert!(images[0].prior_cam_from_world.is_none());

    let mut total = 0;
    for image in &images {
        let kps = db.read_keypoints(image.id).unwrap();
        let desc = db.read_descriptors(image.id).unwrap();
        assert_eq!(kps.len(), desc.len());
        assert_eq!(kps.len(), db.num_keypoints(image.id).unwrap());
        total += kps.len();
    }
    assert_eq!(total, 119_004);
    let k0 = db.read_keypoints(ImageId(1)).unwrap()[0];
    // The first keypoint of 100_7100.JPG, as Python's sqlite3 + struct decode it.
    assert_eq!((k0.x, k0.y), (549.0272_f32, 2.1887152_f32));
    assert_eq!(db.read_keypoints(ImageId(1)).unwrap().len(), 11_827);
}

#[test]
fn oracle_geometries_satisfy_their_epipolar_constraint_in_both_orders() {
    let Some(shared) = shared() else { return };
    let db = oracle_db(&shared);
    let geometries = db.two_view_geometries().unwrap();
    assert_eq!(geometries.len(), 55);
    let inliers: usize = geometries.iter().map(|g| g.2.inlier_matches.len()).sum();
    assert_eq!(inliers, 64_128);
    let (a, b, g) = &geometries[0];
    assert_eq!((a.0, b.0), (1, 2));
    // The oracle's pairs are CALIBRATED (2) or UNCALIBRATED (3).
    assert!(matches!(
        g.config,
        TwoViewConfig::Calibrated | TwoViewConfig::Uncalibrated
    ));
    let k1 = db.read_keypoints(*a).unwrap();
    let k2 = db.read_keypoints(*b).unwrap();
    // Sampson distance of the inliers under F: small only if F is decoded row-major and the
    // match columns are in the right order.
    let sampson = |f: &Matrix3<f64>, x1: Vector3<f64>, x2: Vector3<f64>| {
        let fx1 = f * x1;
        let ftx2 = f.transpose() * x2;
        let num = x2.dot(&fx1);
        num * num / (fx1.x.powi(2) + fx1.y.powi(2) + ftx2.x.powi(2) + ftx2.y.powi(2))
    };
    let mean: f64 = g
        .inlier_matches
        .iter()
        .map(|m| {
            sampson(
                &g.fundamental.unwrap(),
                keypoint_xy1(&k1[m.idx1 as usize]),
                keypoint_xy1(&k2[m.idx2 as usize]),
            )
        })
        .sum::<f64>()
        / g.inlier_matches.len() as f64;
    assert!(mean < 4.0, "mean Sampson distance {mean} px^2");
    // Read from the other side: matches swapped, F transposed; the constraint still holds.
    let g21 = db.read_two_view_geometry(*b, *a).unwrap().unwrap();
    let mean21: f64 = g21
        .inlier_matches
        .iter()
        .map(|m| {
            sampson(
                &g21.fundamental.unwrap(),
                keypoint_xy1(&k2[m.idx1 as usize]),
                keypoint_xy1(&k1[m.idx2 as usize]),
            )
        })
        .sum::<f64>()
        / g21.inlier_matches.len() as f64;
    assert!((mean21 - mean).abs() < 1e-9 * mean.max(1.0));
    // COLMAP 3.8's matcher stores no relative pose (a zero quaternion).
    assert!(g.cam2_from_cam1.is_none());
}

#[test]
fn schema_of_a_created_database_is_colmap38s() {
    let Some(shared) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.db");
    drop(Database::create(&path).unwrap());
    let schema = |p: &Path, ro: bool| -> Vec<(String, Option<String>)> {
        let conn = if ro {
            rusqlite::Connection::open_with_flags(
                format!("file:{}?immutable=1", p.display()),
                rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_URI,
            )
            .unwrap()
        } else {
            rusqlite::Connection::open(p).unwrap()
        };
        let mut s = conn
            .prepare("SELECT name, sql FROM sqlite_master ORDER BY name")
            .unwrap();
        let rows = s
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        rows
    };
    let ours = schema(&path, false);
    let theirs = schema(
        &shared.join("oracles/sceaux_castle/colmap-3.8/database.db"),
        true,
    );
    assert_eq!(ours, theirs);
}

fn sample_keypoints(n: usize, seed: f32) -> Vec<Keypoint> {
    (0..n)
        .map(|i| {
            let t = i as f32 * 0.37 + seed;
            Keypoint {
                x: 10.0 + t * 3.0,
                y: 20.0 + t * 1.5,
                a11: t.cos() * 2.0,
                a12: -t.sin() * 2.0,
                a21: t.sin() * 2.0,
                a22: t.cos() * 2.0,
            }
        })
        .collect()
}

#[test]
fn write_then_read_round_trips_every_table() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.db");
    let db = Database::create(&path).unwrap();
    assert!(
        Database::create(&path).is_err(),
        "create must refuse an existing file"
    );
    let camera = Camera {
        model: CameraModelId::SimpleRadial,
        width: 640,
        height: 480,
        params: vec![500.0, 320.0, 240.0, -0.01],
    };
    let (kps1, kps2) = (sample_keypoints(50, 0.0), sample_keypoints(40, 1.0));
    let desc: Vec<[u8; 128]> = (0..50).map(|i| [i as u8; 128]).collect();
    let matches: Vec<FeatureMatch> = (0..30)
        .map(|i| FeatureMatch {
            idx1: i,
            idx2: 39 - i,
        })
        .collect();
    let pose = Rigid3::new(
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        Vector3::new(1.0, 0.0, 0.2),
    );
    let geometry = TwoViewGeometry {
        config: TwoViewConfig::Calibrated,
        inlier_matches: matches[..20].to_vec(),
        fundamental: Some(Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0)),
        essential: Some(Matrix3::new(
            0.0, -1.0, 0.5, 1.0, 0.0, -0.25, -0.5, 0.25, 0.0,
        )),
        homography: Some(Matrix3::new(1.0, 0.1, 5.0, -0.1, 1.0, 3.0, 0.0, 0.0, 1.0)),
        cam2_from_cam1: Some(pose),
        tri_angle: None,
    };
    let (i1, i2) = db
        .transaction(|db| -> Result<_, sherd_sfm::database::DatabaseError> {
            let c = db.add_camera(&camera, true)?;
            let i1 = db.add_image("a.png", c)?;
            let i2 = db.add_image("b.png", c)?;
            db.write_keypoints(i1, &kps1)?;
            db.write_keypoints(i2, &kps2)?;
            db.write_descriptors(i1, &desc)?;
            // Given in the "wrong" order: stored as (i1, i2) with columns swapped.
            db.write_matches(i2, i1, &matches)?;
            db.write_two_view_geometry(i1, i2, &geometry)?;
            Ok((i1, i2))
        })
        .unwrap();
    assert_eq!((i1, i2), (ImageId(1), ImageId(2)));
    drop(db);

    let db = Database::open(&path).unwrap();
    let cams = db.cameras().unwrap();
    assert_eq!(cams.len(), 1);
    assert_eq!(cams[0].camera, camera);
    assert!(cams[0].prior_focal_length);
    assert_eq!(db.read_keypoints(i1).unwrap(), kps1);
    assert_eq!(db.read_keypoints(i2).unwrap(), kps2);
    assert_eq!(db.read_descriptors(i1).unwrap(), desc);
    assert!(db.read_descriptors(i2).unwrap().is_empty());
    assert_eq!(db.read_matches(i2, i1).unwrap(), matches);
    let swapped: Vec<FeatureMatch> = matches
        .iter()
        .map(|m| FeatureMatch {
            idx1: m.idx2,
            idx2: m.idx1,
        })
        .collect();
    assert_eq!(db.read_matches(i1, i2).unwrap(), swapped);
    assert_eq!(
        db.read_two_view_geometry(i1, i2).unwrap().unwrap(),
        geometry
    );
    let back = db.read_two_view_geometry(i2, i1).unwrap().unwrap();
    assert_eq!(
        back.fundamental,
        geometry.fundamental.map(|f| f.transpose())
    );
    let (back_h, h) = (back.homography.unwrap(), geometry.homography.unwrap());
    assert!((back_h * h - Matrix3::identity()).norm() < 1e-12);
    let p = back.cam2_from_cam1.unwrap() * pose;
    assert!(p.translation.norm() < 1e-12 && p.rotation.angle() < 1e-12);
    assert_eq!(db.match_pairs().unwrap(), vec![(i1, i2)]);
    assert_eq!(db.total_keypoints().unwrap(), 90);

    // Explicit ids and pose priors.
    db.write_image(&DbImage {
        id: ImageId(7),
        name: "c.png".into(),
        camera_id: CameraId(1),
        prior_cam_from_world: Some(pose),
    })
    .unwrap();
    let img = db.image_by_name("c.png").unwrap().unwrap();
    assert_eq!(img.id, ImageId(7));
    assert_eq!(img.prior_cam_from_world, Some(pose));
    // A failing transaction leaves nothing behind.
    let r = db.transaction(|db| -> Result<(), sherd_sfm::database::DatabaseError> {
        db.add_image("d.png", CameraId(1))?;
        db.add_image("d.png", CameraId(1))?; // duplicate name: fails
        Ok(())
    });
    assert!(r.is_err());
    assert!(db.image_by_name("d.png").unwrap().is_none());
}

#[test]
fn four_and_two_column_keypoints_are_read_like_colmap() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.db");
    drop(Database::create(&path).unwrap());
    let conn = rusqlite::Connection::open(&path).unwrap();
    let four: Vec<u8> = [5.0f32, 6.0, 2.0, std::f32::consts::FRAC_PI_2]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let two: Vec<u8> = [7.0f32, 8.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    conn.execute_batch("INSERT INTO cameras VALUES(1, 0, 10, 10, NULL, 0); INSERT INTO images(image_id, name, camera_id) VALUES(1, 'a', 1), (2, 'b', 1);")
        .unwrap();
    conn.execute("INSERT INTO keypoints VALUES(1, 1, 4, ?)", [four])
        .unwrap();
    conn.execute("INSERT INTO keypoints VALUES(2, 1, 2, ?)", [two])
        .unwrap();
    drop(conn);
    let db = Database::open(&path).unwrap();
    let k = db.read_keypoints(ImageId(1)).unwrap()[0];
    assert!((k.scale() - 2.0).abs() < 1e-6);
    assert!((k.orientation() - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    let k = db.read_keypoints(ImageId(2)).unwrap()[0];
    assert_eq!(
        (k.x, k.y, k.a11, k.a12, k.a21, k.a22),
        (7.0, 8.0, 1.0, 0.0, 0.0, 1.0)
    );
    // The camera row above has no params: a clear error, not a panic.
    let err = db.cameras().unwrap_err().to_string();
    assert!(err.contains("camera 1") && err.contains("params"), "{err}");
}

#[test]
fn non_colmap_files_are_refused_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = dir.path().join("notes.db");
    std::fs::write(
        &text,
        "this is not sqlite at all, just some text padding it out".repeat(20),
    )
    .unwrap();
    let err = Database::open(&text).unwrap_err().to_string();
    assert!(err.contains("notes.db") && err.contains("not"), "{err}");
    let other = dir.path().join("other.db");
    rusqlite::Connection::open(&other)
        .unwrap()
        .execute_batch("CREATE TABLE t(x)")
        .unwrap();
    let err = Database::open(&other).unwrap_err().to_string();
    assert!(err.contains("missing table"), "{err}");
    let err = Database::open(&dir.path().join("absent.db"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("absent.db"), "{err}");
}

/// Copies `image_ids` of the oracle database (features, matches and geometries among them)
/// into a new database written by us.
fn copy_subset(src: &Database, dst: &Database, image_ids: &[u32]) {
    dst.transaction(|db| -> Result<(), sherd_sfm::database::DatabaseError> {
        for c in src.cameras()? {
            db.write_camera(&c)?;
        }
        for image in src
            .images()?
            .into_iter()
            .filter(|i| image_ids.contains(&i.id.0))
        {
            db.write_image(&image)?;
            db.write_keypoints(image.id, &src.read_keypoints(image.id)?)?;
            db.write_descriptors(image.id, &src.read_descriptors(image.id)?)?;
        }
        for (a, b, g) in src.two_view_geometries()? {
            if image_ids.contains(&a.0) && image_ids.contains(&b.0) {
                db.write_matches(a, b, &src.read_matches(a, b)?)?;
                db.write_two_view_geometry(a, b, &g)?;
            }
        }
        Ok(())
    })
    .unwrap();
}

#[test]
fn colmap_mapper_reconstructs_from_a_database_we_wrote() {
    let Some(shared) = shared() else { return };
    let colmap = std::process::Command::new("colmap").arg("help").output();
    if colmap.map(|o| !o.status.success()).unwrap_or(true) {
        eprintln!("skipping: no colmap binary (apt-get install -y --no-install-recommends colmap)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours.db");
    let src = oracle_db(&shared);
    let dst = Database::create(&path).unwrap();
    copy_subset(&src, &dst, &[1, 2, 3, 4]);
    drop(dst);
    let sparse = dir.path().join("sparse");
    std::fs::create_dir_all(&sparse).unwrap();
    let out = std::process::Command::new("colmap")
        .args(["mapper", "--database_path"])
        .arg(&path)
        .arg("--image_path")
        .arg(shared.join("data/sceaux_castle/images"))
        .arg("--output_path")
        .arg(&sparse)
        .args(["--Mapper.num_threads", "1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "colmap mapper failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rec = sherd_sfm::model::read_model(&sparse.join("0")).unwrap();
    assert_eq!(rec.num_registered_images(), 4);
    assert!(rec.points3d.len() > 1000, "{} points", rec.points3d.len());
    // And COLMAP's database, after its own use, still reads back identically here.
    let again = Database::open_read_only(&path).unwrap();
    assert_eq!(
        again.total_keypoints().unwrap(),
        (1..=4)
            .map(|i| src.num_keypoints(ImageId(i)).unwrap())
            .sum::<usize>()
    );
}
