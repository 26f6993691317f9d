//! Property tests of the COLMAP readers (binary and text models, database blobs), the
//! in-`cargo test` half of issue 21 (the `colmap_binary`, `colmap_text` and `database_blobs`
//! fuzz targets in `fuzz/` are the long-running half): what we write reads back the same, and
//! mutations (truncation, byte flips, lying counts, huge numbers, NaN/Inf) give `Ok` or `Err`,
//! never a panic, and never one allocation beyond a bound proportional to the input.

use std::path::Path;

use nalgebra::{Matrix3, Point2, Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use sherd_sfm::database::{
    decode_camera_params, decode_descriptors, decode_keypoints, decode_matches,
    decode_two_view_geometry, Database, TwoViewConfig, TwoViewGeometry, TwoViewGeometryRow,
};
use sherd_sfm::model::{
    parse_binary, parse_text, write_binary, write_text, BinaryModelFiles, CameraId, CameraRecord,
    Image, ImageId, Point2d, Point3d, Point3dId, Reconstruction, TextModelFiles, TrackElement,
};
use sherd_sift::{FeatureMatch, Keypoint};

/// Records the largest single allocation (see `bounded`).
#[global_allocator]
static ALLOC: sherd_io::fault::PeakAlloc = sherd_io::fault::PeakAlloc;

/// Runs `f` and fails if one allocation exceeded 1 MiB + 64 bytes per input byte.
fn bounded<T>(input_len: usize, f: impl FnOnce() -> T) -> T {
    let (out, peak) = sherd_io::fault::peak_allocation(f);
    let limit = (1 << 20) + 64 * input_len;
    assert!(
        peak <= limit,
        "an allocation of {peak} bytes for a {input_len}-byte input"
    );
    out
}

fn model_id() -> impl Strategy<Value = CameraModelId> {
    (0i32..11).prop_filter_map("a COLMAP model id", CameraModelId::from_id)
}

/// A consistent model: every referenced camera, image, 2D point and 3D point exists.
fn reconstruction() -> impl Strategy<Value = Reconstruction> {
    (1u32..4, 1u32..5, 0u64..6).prop_flat_map(|(nc, ni, np)| {
        (
            proptest::collection::vec(
                (model_id(), 1u32..5000, 1u32..5000, -2.0f64..2.0),
                nc as usize,
            ),
            proptest::collection::vec(
                (
                    any::<[i8; 3]>(),
                    (-9.0f64..9.0, -9.0f64..9.0, -9.0f64..9.0),
                    0..nc,
                    proptest::collection::vec((0.0f64..5000.0, 0.0f64..5000.0, 0..=np), 0..6),
                    // Text models split names at whitespace runs: one inner space at most.
                    "[a-z0-9_.]{1,6}( [a-z0-9_.]{1,6})?",
                ),
                ni as usize,
            ),
            proptest::collection::vec(
                (
                    (-9.0f64..9.0, -9.0f64..9.0, -9.0f64..9.0),
                    any::<[u8; 3]>(),
                    0.0f64..3.0,
                    proptest::collection::vec((0..ni, 0u32..6), 0..4),
                ),
                np as usize,
            ),
        )
            .prop_map(move |(cams, images, points)| {
                let mut rec = Reconstruction::new();
                for (i, (model, w, h, p)) in cams.into_iter().enumerate() {
                    let id = CameraId(i as u32 + 1);
                    let params = (0..model.num_params()).map(|k| p + k as f64).collect();
                    let camera = Camera {
                        model,
                        width: w,
                        height: h,
                        params,
                    };
                    rec.cameras.insert(id, CameraRecord { id, camera });
                }
                for (i, (angles, t, cam, pts, name)) in images.into_iter().enumerate() {
                    let id = ImageId(i as u32 + 1);
                    let [a, b, c] = angles.map(|v| f64::from(v) / 40.0);
                    let rotation = UnitQuaternion::from_euler_angles(a, b, c);
                    let points2d = pts
                        .into_iter()
                        .map(|(x, y, p)| Point2d {
                            xy: Point2::new(x, y),
                            // `p == np` means no 3D point.
                            point3d_id: (p < np).then_some(Point3dId(p + 1)),
                        })
                        .collect();
                    let image = Image {
                        id,
                        name: format!("{name}{i}"),
                        camera_id: CameraId(cam + 1),
                        cam_from_world: Rigid3::new(rotation, Vector3::new(t.0, t.1, t.2)),
                        registered: true,
                        points2d,
                    };
                    rec.images.insert(id, image);
                }
                for (k, (xyz, color, error, track)) in points.into_iter().enumerate() {
                    let track = track
                        .into_iter()
                        .filter_map(|(im, idx)| {
                            let image = &rec.images[&ImageId(im + 1)];
                            (idx < image.points2d.len() as u32).then_some(TrackElement {
                                image_id: image.id,
                                point2d_idx: idx,
                            })
                        })
                        .collect();
                    let point = Point3d {
                        xyz: Point3::new(xyz.0, xyz.1, xyz.2),
                        color,
                        error,
                        track,
                    };
                    rec.points3d.insert(Point3dId(k as u64 + 1), point);
                }
                rec
            })
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(f64),
    Flip(f64, u8),
    /// Overwrites 8 bytes (a count, an id, an f64) with a lie.
    Word(f64, u64),
    /// Replaces the k-th token of a text file.
    Token(usize, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let lie = prop_oneof![
        Just(u64::MAX),
        Just(u64::MAX / 24),
        Just(1u64 << 32),
        Just(f64::NAN.to_bits()),
        Just(f64::INFINITY.to_bits()),
        Just(0),
        any::<u64>()
    ];
    let token = proptest::sample::select(vec![
        "-1",
        "0",
        "nan",
        "inf",
        "-inf",
        "1e309",
        "4294967295",
        "4294967296",
        "18446744073709551615",
        "99999999999999999999",
        "SIMPLE_PINHOLE",
        "FOO",
        "",
        "#",
    ])
    .prop_map(String::from);
    prop_oneof![
        (0.0f64..1.0).prop_map(Mutation::Truncate),
        (0.0f64..1.0, any::<u8>()).prop_map(|(a, b)| Mutation::Flip(a, b)),
        (0.0f64..1.0, lie).prop_map(|(a, v)| Mutation::Word(a, v)),
        (0usize..200, token).prop_map(|(k, s)| Mutation::Token(k, s)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let pos = |f: f64, len: usize| ((f * len as f64) as usize).min(len - 1);
    match m {
        Mutation::Truncate(f) => bytes.truncate(pos(*f, bytes.len())),
        Mutation::Flip(f, b) => {
            let i = pos(*f, bytes.len());
            bytes[i] ^= b | 1;
        }
        Mutation::Word(f, v) => {
            let i = pos(*f, bytes.len());
            for (k, b) in v.to_le_bytes().iter().enumerate() {
                if let Some(x) = bytes.get_mut(i + k) {
                    *x = *b;
                }
            }
        }
        Mutation::Token(k, s) => {
            let mut spans = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                if !bytes[i].is_ascii_whitespace() {
                    let a = i;
                    while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
                        i += 1;
                    }
                    spans.push((a, i));
                } else {
                    i += 1;
                }
            }
            if let Some(&(a, b)) = spans.get(k % spans.len().max(1)) {
                bytes.splice(a..b, s.bytes());
            }
        }
    }
}

const BIN: [&str; 3] = ["cameras.bin", "images.bin", "points3D.bin"];
const TXT: [&str; 3] = ["cameras.txt", "images.txt", "points3D.txt"];

fn files(dir: &Path, names: [&str; 3]) -> [Vec<u8>; 3] {
    names.map(|n| std::fs::read(dir.join(n)).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn binary_model_round_trips_and_mutations_never_panic(
        rec in reconstruction(),
        which in 0usize..3,
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        let dir = tempfile::tempdir().unwrap();
        write_binary(&rec, dir.path()).unwrap();
        let mut f = files(dir.path(), BIN);
        fn model(f: &[Vec<u8>; 3]) -> BinaryModelFiles<'_> {
            BinaryModelFiles { cameras: &f[0], images: &f[1], points3d: &f[2] }
        }
        prop_assert_eq!(&parse_binary(&model(&f), dir.path()).unwrap(), &rec);
        for m in &muts {
            apply(&mut f[which], m);
        }
        let len = f.iter().map(Vec::len).sum();
        let _ = bounded(len, || parse_binary(&model(&f), dir.path()));
    }

    #[test]
    fn text_model_round_trips_and_mutations_never_panic(
        rec in reconstruction(),
        which in 0usize..5,
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        let dir = tempfile::tempdir().unwrap();
        write_text(&rec, dir.path()).unwrap();
        let [c, i, p] = files(dir.path(), TXT);
        // COLMAP 4.x files, so that their parsers are mutated too.
        let mut f = [c, i, p, b"1 2 CAMERA 1 CAMERA 2 1 1 0 0 0 0 0 0\n".to_vec(),
                     b"1 1 1 0 0 0 0 0 0 2 CAMERA 1 1 CAMERA 2 2\n".to_vec()];
        let text = |f: &[Vec<u8>; 5]| f.clone().map(|b| String::from_utf8_lossy(&b).into_owned());
        let t = text(&f);
        let plain = TextModelFiles { cameras: &t[0], images: &t[1], points3d: &t[2], rigs: None, frames: None };
        prop_assert_eq!(&parse_text(&plain, dir.path()).unwrap(), &rec);
        for m in &muts {
            apply(&mut f[which], m);
        }
        let t = text(&f);
        let mutated = TextModelFiles {
            cameras: &t[0], images: &t[1], points3d: &t[2], rigs: Some(&t[3]), frames: Some(&t[4]),
        };
        let len = t.iter().map(String::len).sum();
        let _ = bounded(len, || parse_text(&mutated, dir.path()));
    }

    #[test]
    fn blob_decoders_never_panic(
        rows in prop_oneof![Just(i64::MAX), Just(i64::MIN), Just(-1i64), Just(1 << 61), 0i64..8],
        cols in prop_oneof![Just(i64::MAX), Just(-2i64), Just(2), Just(4), Just(6), Just(128), 0i64..200],
        blob in proptest::collection::vec(any::<u8>(), 0..300),
        config in -2i64..10,
    ) {
        let n = blob.len();
        if let Ok(k) = bounded(n, || decode_keypoints(rows, cols, &blob)) {
            prop_assert_eq!(k.len() as i64, rows);
        }
        if let Ok(d) = bounded(n, || decode_descriptors(rows, cols, &blob)) {
            prop_assert_eq!(d.len() as i64, rows);
        }
        if let Ok(m) = bounded(n, || decode_matches(rows, cols, &blob)) {
            prop_assert_eq!(m.len() as i64, rows);
        }
        let _ = bounded(n, || decode_camera_params(rows, &blob));
        let cut = |a: usize, b: usize| Some(blob[a.min(n)..b.min(n)].to_vec());
        let row = TwoViewGeometryRow {
            pair_id: 2_147_483_649,
            rows,
            cols,
            data: cut(0, 16),
            config,
            f: cut(16, 88),
            e: cut(88, 160),
            h: cut(160, 232),
            qvec: cut(232, 264),
            tvec: cut(264, 288),
        };
        if let Ok(g) = bounded(n, || decode_two_view_geometry(&row)) {
            let _ = g.inverted();
        }
    }

    #[test]
    fn database_blobs_round_trip(
        kps in proptest::collection::vec(any::<[i16; 6]>(), 0..20),
        matches in proptest::collection::vec(any::<(u32, u32)>(), 0..20),
        angles in any::<[i8; 3]>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let db = Database::create(&dir.path().join("db.db")).unwrap();
        let cam = Camera { model: CameraModelId::SimpleRadial, width: 640, height: 480, params: vec![500.0, 320.0, 240.0, 0.01] };
        let c = db.add_camera(&cam, false).unwrap();
        let a = db.add_image("a.jpg", c).unwrap();
        let b = db.add_image("b.jpg", c).unwrap();
        let keypoints: Vec<Keypoint> = kps.iter().map(|k| {
            let [x, y, a11, a12, a21, a22] = k.map(|v| f32::from(v) / 8.0);
            Keypoint { x, y, a11, a12, a21, a22 }
        }).collect();
        db.write_keypoints(a, &keypoints).unwrap();
        prop_assert_eq!(db.read_keypoints(a).unwrap(), keypoints.clone());
        let descriptors: Vec<[u8; 128]> = kps.iter().map(|k| [k[0] as u8; 128]).collect();
        db.write_descriptors(a, &descriptors).unwrap();
        prop_assert_eq!(db.read_descriptors(a).unwrap(), descriptors);
        let matches: Vec<FeatureMatch> = matches.iter().map(|&(idx1, idx2)| FeatureMatch { idx1, idx2 }).collect();
        db.write_matches(b, a, &matches).unwrap();
        prop_assert_eq!(db.read_matches(b, a).unwrap(), matches.clone());
        let [x, y, z] = angles.map(|v| f64::from(v) / 40.0);
        let g = TwoViewGeometry {
            config: TwoViewConfig::Calibrated,
            inlier_matches: matches,
            fundamental: Some(Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0)),
            essential: Some(Matrix3::identity()),
            homography: Some(Matrix3::identity() * 2.0),
            cam2_from_cam1: Some(Rigid3::new(UnitQuaternion::from_euler_angles(x, y, z), Vector3::new(x, y, 1.0))),
            tri_angle: None,
        };
        db.write_two_view_geometry(a, b, &g).unwrap();
        prop_assert_eq!(db.read_two_view_geometry(a, b).unwrap(), Some(g));
        prop_assert_eq!(db.cameras().unwrap()[0].camera.clone(), cam);
    }
}

/// Regressions found by the properties above, kept as plain cases.
#[test]
fn rig_with_a_huge_sensor_count_is_an_error_not_an_allocation() {
    let dir = Path::new("model");
    let rigs = "1 18446744073709551615 CAMERA 1\n";
    let files = TextModelFiles {
        cameras: "",
        images: "",
        points3d: "",
        rigs: Some(rigs),
        frames: None,
    };
    let err = bounded(rigs.len(), || parse_text(&files, dir))
        .unwrap_err()
        .to_string();
    assert!(err.contains("rigs.txt"), "{err}");
}

#[test]
fn blob_shapes_that_overflow_are_errors() {
    // rows * cols * 4 overflowed (a panic in debug builds, a wrong size check in release).
    assert!(decode_keypoints(1 << 62, 6, &[]).is_err());
    assert!(decode_keypoints(i64::MAX, i64::MAX, &[]).is_err());
    assert!(decode_descriptors(1 << 62, 128, &[]).is_err());
    assert!(decode_matches(i64::MAX, 2, &[]).is_err());
    assert!(decode_matches(-1, 2, &[]).is_err());
    // A model id that `as i32` wrapped to SIMPLE_RADIAL (2).
    assert!(decode_camera_params((1 << 32) + 2, &[0; 32]).is_err());
    assert!(decode_camera_params(2, &[0; 32]).is_ok());
}
