//! COLMAP model I/O against the oracle models in /work/shared/oracles.

use std::path::{Path, PathBuf};

use sherd_sfm::model::{
    detect_format, read_binary, read_model, read_text, write_binary, write_text,
    write_text_dialect, ModelFormat, Reconstruction, TextDialect,
};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

/// Data lines of a COLMAP text file as records (an image record is its two lines), sorted, so
/// files written in different entry orders compare equal exactly when every record is equal.
fn sorted_records(path: &Path, lines_per_record: usize) -> (Vec<String>, Vec<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut header = Vec::new();
    let mut records = Vec::new();
    let mut lines = text.split('\n').peekable();
    while let Some(l) = lines.peek() {
        if l.starts_with('#') {
            header.push(lines.next().unwrap().to_string());
        } else {
            break;
        }
    }
    let body: Vec<&str> = lines.collect();
    // split('\n') gives a final empty piece after the last newline.
    assert_eq!(
        body.last(),
        Some(&""),
        "{} must end with a newline",
        path.display()
    );
    for chunk in body[..body.len() - 1].chunks(lines_per_record) {
        records.push(chunk.join("\n"));
    }
    records.sort();
    (header, records)
}

#[test]
fn colmap38_text_reads_with_oracle_counts() {
    let Some(shared) = shared() else { return };
    let rec = read_text(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    // Counts from oracles/README.md: 11/11 registered, 7,633 points, track 4.77, 0.39 px.
    assert_eq!(rec.cameras.len(), 1);
    assert_eq!(rec.num_registered_images(), 11);
    assert_eq!(rec.points3d.len(), 7633);
    // The header values of points3D.txt and images.txt.
    let header = |s: &str| s.parse::<f64>().unwrap();
    assert!((rec.mean_track_length() - header("4.7695532556006812")).abs() < 1e-12);
    assert!(
        (rec.mean_observations_per_registered_image() - header("3309.6363636363635")).abs() < 1e-9
    );
    let stored = rec.mean_stored_reprojection_error();
    assert!(
        (stored - 0.39).abs() < 0.01,
        "stored reprojection error {stored}"
    );
    // Recomputed with our camera model: close to the stored errors (COLMAP stores per-point
    // means after the last bundle adjustment).
    let recomputed = rec.reprojection_stats();
    assert_eq!(recomputed.num_observations, rec.num_observations());
    assert!(
        (recomputed.mean - stored).abs() < 0.05,
        "recomputed {} vs stored {stored}",
        recomputed.mean
    );
    let camera = &rec.cameras.values().next().unwrap().camera;
    assert_eq!(camera.model.name(), "SIMPLE_RADIAL");
    assert_eq!(camera.params[0], header("1486.5275404204451"));
}

#[test]
fn text_written_by_us_matches_colmap38_record_for_record() {
    let Some(shared) = shared() else { return };
    for dataset in [
        "sceaux_castle/colmap-3.8",
        "temple_sparse_ring/colmap-3.8",
        "fountain_p11/colmap-3.8",
    ] {
        let src = shared.join("oracles").join(dataset);
        let rec = read_text(&src).unwrap();
        let out = tempfile::tempdir().unwrap();
        write_text(&rec, out.path()).unwrap();
        for (file, lines) in [("cameras.txt", 1), ("images.txt", 2), ("points3D.txt", 1)] {
            let theirs = sorted_records(&src.join(file), lines);
            let ours = sorted_records(&out.path().join(file), lines);
            assert_eq!(ours.0, theirs.0, "{dataset}/{file} header");
            assert_eq!(ours.1.len(), theirs.1.len(), "{dataset}/{file} records");
            for (a, b) in ours.1.iter().zip(&theirs.1) {
                assert_eq!(a, b, "{dataset}/{file}");
            }
        }
        // Our own output is sorted by id, so a second round trip is byte-identical.
        let again = read_text(out.path()).unwrap();
        assert_eq!(again, rec);
        let out2 = tempfile::tempdir().unwrap();
        write_text(&again, out2.path()).unwrap();
        for file in ["cameras.txt", "images.txt", "points3D.txt"] {
            assert_eq!(
                std::fs::read(out.path().join(file)).unwrap(),
                std::fs::read(out2.path().join(file)).unwrap()
            );
        }
    }
}

#[test]
fn binary_round_trip_is_byte_identical_and_lossless() {
    let Some(shared) = shared() else { return };
    let rec = read_text(&shared.join("oracles/sceaux_castle/colmap-3.8")).unwrap();
    let a = tempfile::tempdir().unwrap();
    write_binary(&rec, a.path()).unwrap();
    assert_eq!(detect_format(a.path()).unwrap(), ModelFormat::Binary);
    let back = read_binary(a.path()).unwrap();
    assert_eq!(back, rec, "binary must hold every value exactly");
    let b = tempfile::tempdir().unwrap();
    write_binary(&back, b.path()).unwrap();
    for file in ["cameras.bin", "images.bin", "points3D.bin"] {
        let x = std::fs::read(a.path().join(file)).unwrap();
        let y = std::fs::read(b.path().join(file)).unwrap();
        assert_eq!(x, y, "{file} differs after a round trip");
    }
    // Layout check against the format: header count, then the first camera record.
    let cams = std::fs::read(a.path().join("cameras.bin")).unwrap();
    assert_eq!(cams.len(), 8 + 4 + 4 + 8 + 8 + 4 * 8);
    assert_eq!(u64::from_le_bytes(cams[0..8].try_into().unwrap()), 1);
    assert_eq!(i32::from_le_bytes(cams[12..16].try_into().unwrap()), 2); // SIMPLE_RADIAL
    assert_eq!(u64::from_le_bytes(cams[16..24].try_into().unwrap()), 1416);
}

#[test]
fn pycolmap42_text_with_rigs_and_frames_reads_and_round_trips() {
    let Some(shared) = shared() else { return };
    for dataset in ["pycolmap-4.2.1", "pycolmap-4.2.1-global"] {
        let src = shared.join("oracles/sceaux_castle").join(dataset);
        let rec = read_model(&src).unwrap();
        assert_eq!(rec.num_registered_images(), 11);
        assert_eq!(rec.rigs.len(), 1);
        assert_eq!(rec.frames.len(), 11);
        // Each frame's pose (single-camera rig) is its image's pose.
        for frame in rec.frames.values() {
            let (_, data_id) = &frame.data_ids[0];
            let image = &rec.images[&sherd_sfm::model::ImageId(*data_id as u32)];
            let d = (image.cam_from_world.translation - frame.rig_from_world.translation).norm();
            assert!(d < 1e-12, "{dataset} frame {}", frame.id);
        }
        let out = tempfile::tempdir().unwrap();
        // A model with rigs is written in COLMAP 4.x conventions.
        write_text(&rec, out.path()).unwrap();
        for (file, lines) in [
            ("cameras.txt", 1),
            ("images.txt", 2),
            ("points3D.txt", 1),
            ("rigs.txt", 1),
            ("frames.txt", 1),
        ] {
            let theirs = sorted_records(&src.join(file), lines);
            let ours = sorted_records(&out.path().join(file), lines);
            assert_eq!(ours.0, theirs.0, "{dataset}/{file} header");
            assert_eq!(ours.1.len(), theirs.1.len(), "{dataset}/{file} records");
            for (a, b) in ours.1.iter().zip(&theirs.1) {
                assert!(a == b, "{dataset}/{file}: records differ");
            }
        }
        if dataset == "pycolmap-4.2.1" {
            assert_eq!(rec.points3d.len(), 7561);
        }
    }
}

#[test]
fn pycolmap42_text_without_rigs_matches_in_colmap4_dialect() {
    let Some(shared) = shared() else { return };
    for dataset in [
        "temple_sparse_ring/pycolmap-4.2.1",
        "fountain_p11/pycolmap-4.2.1",
    ] {
        let src = shared.join("oracles").join(dataset);
        let rec = read_text(&src).unwrap();
        let out = tempfile::tempdir().unwrap();
        write_text_dialect(&rec, out.path(), TextDialect::Colmap4).unwrap();
        for (file, lines) in [("cameras.txt", 1), ("images.txt", 2), ("points3D.txt", 1)] {
            let theirs = sorted_records(&src.join(file), lines);
            let ours = sorted_records(&out.path().join(file), lines);
            assert_eq!(ours.0, theirs.0, "{dataset}/{file} header");
            assert!(ours.1 == theirs.1, "{dataset}/{file}: records differ");
        }
    }
}

#[test]
fn corrupt_models_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let err = read_model(dir.path()).unwrap_err().to_string();
    assert!(err.contains("no COLMAP model"), "{err}");

    let rec = synthetic_model();
    write_binary(&rec, dir.path()).unwrap();
    let images = dir.path().join("images.bin");
    let bytes = std::fs::read(&images).unwrap();
    std::fs::write(&images, &bytes[..bytes.len() - 5]).unwrap();
    let err = read_binary(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("images.bin") && err.contains("truncated"),
        "{err}"
    );
    // A count far beyond the file size is refused before allocating.
    let mut huge = bytes.clone();
    huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&images, &huge).unwrap();
    let err = read_binary(dir.path()).unwrap_err().to_string();
    assert!(err.contains("images.bin"), "{err}");

    let t = tempfile::tempdir().unwrap();
    write_text(&rec, t.path()).unwrap();
    std::fs::write(
        t.path().join("cameras.txt"),
        "# x\n1 SIMPLE_RADIAL 100 100 1 2 3\n",
    )
    .unwrap();
    let err = read_text(t.path()).unwrap_err().to_string();
    assert!(
        err.contains("cameras.txt:2") && err.contains("parameters"),
        "{err}"
    );
    std::fs::write(t.path().join("cameras.txt"), "1 NOPE 100 100 1 2 3\n").unwrap();
    let err = read_text(t.path()).unwrap_err().to_string();
    assert!(err.contains("unknown camera model"), "{err}");
}

/// A small model with every kind of entry, including a camera model we cannot project.
fn synthetic_model() -> Reconstruction {
    use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
    use sherd_geometry::{Camera, CameraModelId, Rigid3};
    use sherd_sfm::model::*;
    let mut rec = Reconstruction::new();
    rec.cameras.insert(
        CameraId(3),
        CameraRecord {
            id: CameraId(3),
            camera: Camera {
                model: CameraModelId::Fov,
                width: 640,
                height: 480,
                params: vec![500.0, 501.0, 320.0, 240.0, 0.9],
            },
        },
    );
    for i in 1..=2u32 {
        rec.images.insert(
            ImageId(i),
            Image {
                id: ImageId(i),
                name: format!("img {i}.png"),
                camera_id: CameraId(3),
                cam_from_world: Rigid3::new(
                    UnitQuaternion::from_euler_angles(0.1 * i as f64, 0.2, 0.3),
                    Vector3::new(1.0, -2.0, 0.5 * i as f64),
                ),
                registered: true,
                points2d: vec![
                    Point2d {
                        xy: Point2::new(1.5, 2.25),
                        point3d_id: Some(Point3dId(7)),
                    },
                    Point2d {
                        xy: Point2::new(1e-7, 3e6),
                        point3d_id: None,
                    },
                ],
            },
        );
    }
    rec.points3d.insert(
        Point3dId(7),
        Point3d {
            xyz: Point3::new(0.1, 0.2, 0.3),
            color: [1, 2, 255],
            error: 0.5,
            track: vec![
                TrackElement {
                    image_id: ImageId(1),
                    point2d_idx: 0,
                },
                TrackElement {
                    image_id: ImageId(2),
                    point2d_idx: 0,
                },
            ],
        },
    );
    rec
}

#[test]
fn synthetic_model_round_trips_in_both_formats() {
    let rec = synthetic_model();
    for format in [ModelFormat::Text, ModelFormat::Binary] {
        let dir = tempfile::tempdir().unwrap();
        sherd_sfm::model::write_model(&rec, dir.path(), format).unwrap();
        assert_eq!(detect_format(dir.path()).unwrap(), format);
        assert_eq!(read_model(dir.path()).unwrap(), rec, "{format:?}");
    }
}

#[test]
fn colmap_reads_our_binary_and_we_read_colmaps() {
    let Some(shared) = shared() else { return };
    let ok = std::process::Command::new("colmap").arg("help").output();
    if ok.map(|o| !o.status.success()).unwrap_or(true) {
        eprintln!("skipping: no colmap binary (apt-get install -y --no-install-recommends colmap)");
        return;
    }
    let src = shared.join("oracles/sceaux_castle/colmap-3.8");
    let rec = read_text(&src).unwrap();
    let convert = |input: &Path, output: &Path, kind: &str| {
        std::fs::create_dir_all(output).unwrap();
        let out = std::process::Command::new("colmap")
            .args(["model_converter", "--input_path"])
            .arg(input)
            .arg("--output_path")
            .arg(output)
            .args(["--output_type", kind])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // COLMAP's binary of the oracle text reads back to the same model here.
    let dir = tempfile::tempdir().unwrap();
    let theirs_bin = dir.path().join("theirs_bin");
    convert(&src, &theirs_bin, "BIN");
    assert_eq!(read_binary(&theirs_bin).unwrap(), rec);
    // Our binary, converted to text by COLMAP, gives the oracle's records exactly.
    let ours_bin = dir.path().join("ours_bin");
    write_binary(&rec, &ours_bin).unwrap();
    let back_txt = dir.path().join("back_txt");
    convert(&ours_bin, &back_txt, "TXT");
    for (file, lines) in [("cameras.txt", 1), ("images.txt", 2), ("points3D.txt", 1)] {
        let a = sorted_records(&src.join(file), lines);
        let b = sorted_records(&back_txt.join(file), lines);
        assert!(a == b, "{file} differs after COLMAP read our binary");
    }
    // COLMAP's binary files hold the same bytes per record as ours, in its hash-map order:
    // sorted by id, its records are our file byte for byte.
    for (file, split) in [
        (
            "cameras.bin",
            split_cameras as fn(&[u8]) -> Vec<(u64, Vec<u8>)>,
        ),
        ("images.bin", split_images),
        ("points3D.bin", split_points),
    ] {
        let theirs = std::fs::read(theirs_bin.join(file)).unwrap();
        let ours = std::fs::read(ours_bin.join(file)).unwrap();
        let mut records = split(&theirs[8..]);
        records.sort_by_key(|r| r.0);
        let mut sorted = theirs[..8].to_vec();
        for (_, r) in records {
            sorted.extend_from_slice(&r);
        }
        assert!(sorted == ours, "{file}: records differ from COLMAP's");
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// Splits record bytes by the documented layout (independently of our reader).
fn split_records(b: &[u8], id_size: usize, len: impl Fn(&[u8]) -> usize) -> Vec<(u64, Vec<u8>)> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < b.len() {
        let n = len(&b[at..]);
        let id = if id_size == 4 {
            u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as u64
        } else {
            u64_at(b, at)
        };
        out.push((id, b[at..at + n].to_vec()));
        at += n;
    }
    out
}

fn split_cameras(b: &[u8]) -> Vec<(u64, Vec<u8>)> {
    split_records(b, 4, |r| {
        let model = i32::from_le_bytes(r[4..8].try_into().unwrap());
        let num_params = sherd_geometry::CameraModelId::from_id(model)
            .unwrap()
            .num_params();
        24 + 8 * num_params
    })
}

fn split_images(b: &[u8]) -> Vec<(u64, Vec<u8>)> {
    split_records(b, 4, |r| {
        let name_end = 64 + r[64..].iter().position(|&c| c == 0).unwrap() + 1;
        name_end + 8 + 24 * u64_at(r, name_end) as usize
    })
}

fn split_points(b: &[u8]) -> Vec<(u64, Vec<u8>)> {
    split_records(b, 8, |r| 51 + 8 * u64_at(r, 43) as usize)
}
