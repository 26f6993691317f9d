//! Hostile input for every `sherd` command and reader (issue 21): truncated files, headers that
//! lie, NaN/Inf and zero/negative/huge numbers, names that are not UTF-8, dangling links,
//! folders where files belong, wrong JSON fields, missing files.
//!
//! Every case runs the binary and asserts: a non-zero exit that is not a panic or a signal,
//! stderr naming the offending path (or the option, for flags), and no new file anywhere in the
//! suite's folder (no output under its final name, no leftovers). The cases run in one test
//! function, in a loop, each with its label in the failure message; `--nocapture` prints the
//! count. Cases in the lead's area (the writer, the size guard) are listed in
//! `hostile/suite.rs::LEAD_AREA`.

#[path = "hostile/fixtures.rs"]
mod fixtures;
#[path = "hostile/suite.rs"]
#[macro_use]
mod suite;

use std::path::Path;

use fixtures::*;
use suite::{os, Suite};

const NAN: &str = "NaN";

/// Breaks one file of a model copy.
type Damage = Box<dyn Fn(&Path)>;

/// A model folder copied from `from` into the case folder, as `name`.
fn model_copy(s: &Suite, label: &str, from: &Path, name: &str) -> std::path::PathBuf {
    let d = s.dir(label).join(name);
    copy_tree(from, &d);
    d
}

fn model_cases(s: &mut Suite, f: &Fixtures) {
    // Readers, through `model info`: text.
    let text_cases: &[(&str, &str, &str, &str)] = &[
        (
            "cameras.txt",
            CAMERAS_TXT,
            "1 BOGUS 40 30 1 2 3\n",
            "cameras.txt",
        ),
        (
            "cameras.txt",
            CAMERAS_TXT,
            "1 PINHOLE 40 30 40 40\n",
            "cameras.txt",
        ),
        (
            "cameras.txt",
            CAMERAS_TXT,
            "1 PINHOLE 40 30 nan 40 20 15\n",
            "model",
        ),
        (
            "cameras.txt",
            CAMERAS_TXT,
            "1 PINHOLE -40 30 40 40 20 15\n",
            "cameras.txt",
        ),
        (
            "cameras.txt",
            CAMERAS_TXT,
            "\u{0}\u{1}garbage\n",
            "cameras.txt",
        ),
        (
            "cameras.txt",
            CAMERAS_TXT,
            "1 PINHOLE 40 30 40 40 20 15 inf\n",
            "cameras.txt",
        ),
        (
            "images.txt",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 1 nan 0 0 0 0 0 1 a.png",
            "a.png",
        ),
        (
            "images.txt",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 0 0 0 0 0 0 0 1 a.png",
            "a.png",
        ),
        (
            "images.txt",
            "2 1 0 0 0 -0.5 0 0 1 b.png",
            "2 1 0 0 0 nan 0 0 1 b.png",
            "b.png",
        ),
        (
            "images.txt",
            "20 15 1 24 15 2 20 19 3",
            "20 15 1 24 15",
            "images.txt",
        ),
        (
            "images.txt",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 1 0 0 0 0 0 0 1",
            "images.txt",
        ),
        (
            "images.txt",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 1 0 0 0 0 0 0 7 a.png",
            "camera 7",
        ),
        ("images.txt", "20 15 1", "20 15 99", "99"),
        (
            "images.txt",
            "1 1 0 0 0 0 0 0 1 a.png",
            "x 1 0 0 0 0 0 0 1 a.png",
            "images.txt",
        ),
        ("points3D.txt", "1 0 0 5", "1 nan 0 5", "3D point 1"),
        ("points3D.txt", "0.1 1 0 2 0", "0.1 1 0 9 0", "image 9"),
        ("points3D.txt", "0.1 1 0 2 0", "0.1 1 7 2 0", "points3D"),
        ("points3D.txt", "0.1 1 0 2 0", "0.1 1 0 2", "points3D.txt"),
        ("points3D.txt", "1 0 0 5 128", "1 0 0 5 999", "points3D.txt"),
    ];
    for (i, (file, from, to, token)) in text_cases.iter().enumerate() {
        let label = format!("model info txt {i}: {file} {to:?}");
        let m = model_copy(s, &label, &f.model_txt, "bad_model");
        edit(&m.join(file), from, to);
        let token = if *token == "model" {
            m.display().to_string()
        } else {
            token.to_string()
        };
        s.case(&label, args!["model", "info", &m], token);
    }
    let m = s.dir("model info: missing folder").join("no_such_model");
    s.case(
        "model info: missing folder",
        args!["model", "info", &m],
        "no_such_model",
    );
    s.case(
        "model info: a file, not a folder",
        args!["model", "info", f.cloud.as_os_str()],
        "cloud.ply",
    );
    let m = s.dir("model info: empty folder").join("empty_model");
    std::fs::create_dir_all(&m).unwrap();
    s.case(
        "model info: empty folder",
        args!["model", "info", &m],
        "empty_model",
    );
    let m = model_copy(s, "model info: images.txt is a folder", &f.model_txt, "m");
    std::fs::remove_file(m.join("images.txt")).unwrap();
    std::fs::create_dir_all(m.join("images.txt")).unwrap();
    s.case(
        "model info: images.txt is a folder",
        args!["model", "info", &m],
        "m",
    );
    let m = model_copy(s, "model info: bad Middlebury", &f.model_txt, "x");
    std::fs::write(m.join("bad_par.txt"), "3\nimg.png 1 2 3\n").unwrap();
    s.case(
        "model info: bad Middlebury",
        args!["model", "info", m.join("bad_par.txt")],
        "bad_par.txt",
    );
    let d = s.dir("model info: bad Strecha").join("strecha");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("0000.png.camera"), "1 0 0\nnot numbers\n").unwrap();
    s.case(
        "model info: bad Strecha",
        args!["model", "info", &d],
        "0000.png.camera",
    );

    // Binary readers.
    let nan = f64::NAN.to_le_bytes();
    let bin_cases: Vec<(&str, Damage, &str)> = vec![
        (
            "cameras.bin",
            Box::new(|p: &Path| truncate(p, 10)),
            "cameras.bin",
        ),
        (
            "images.bin",
            Box::new(|p: &Path| truncate(p, 50)),
            "images.bin",
        ),
        (
            "points3D.bin",
            Box::new(|p: &Path| truncate(p, 30)),
            "points3D.bin",
        ),
        (
            "cameras.bin",
            Box::new(|p: &Path| truncate(p, 0)),
            "cameras.bin",
        ),
        // A count that promises more cameras than the file can hold.
        (
            "cameras.bin",
            Box::new(|p: &Path| patch(p, 0, &(1u64 << 62).to_le_bytes())),
            "cameras.bin",
        ),
        (
            "images.bin",
            Box::new(|p: &Path| patch(p, 0, &u64::MAX.to_le_bytes())),
            "images.bin",
        ),
        (
            "points3D.bin",
            Box::new(|p: &Path| patch(p, 0, &(1u64 << 40).to_le_bytes())),
            "points3D.bin",
        ),
        (
            "cameras.bin",
            Box::new(|p: &Path| patch(p, 12, &99i32.to_le_bytes())),
            "cameras.bin",
        ),
        (
            "cameras.bin",
            Box::new(|p: &Path| patch(p, 16, &0u64.to_le_bytes())),
            "model_b",
        ),
        (
            "cameras.bin",
            Box::new(move |p: &Path| patch(p, 32, &nan)),
            "model_b",
        ),
        // The first image's quaternion zeroed, then its translation NaN.
        (
            "images.bin",
            Box::new(|p: &Path| patch(p, 12, &[0u8; 32])),
            "a.png",
        ),
        (
            "images.bin",
            Box::new(move |p: &Path| patch(p, 44, &nan)),
            "a.png",
        ),
        (
            "images.bin",
            Box::new(|p: &Path| patch(p, 68, &9u32.to_le_bytes())),
            "camera 9",
        ),
        (
            "points3D.bin",
            Box::new(move |p: &Path| patch(p, 8 + 8, &nan)),
            "3D point",
        ),
        (
            "points3D.bin",
            Box::new(|p: &Path| {
                let mut b = std::fs::read(p).unwrap();
                b.extend_from_slice(b"trailing garbage");
                std::fs::write(p, b).unwrap();
            }),
            "points3D.bin",
        ),
        (
            "images.bin",
            Box::new(|p: &Path| {
                // The name's NUL terminator and everything after it cut off.
                truncate(p, 8 + 4 + 56 + 4 + 3)
            }),
            "images.bin",
        ),
    ];
    for (i, (file, damage, token)) in bin_cases.iter().enumerate() {
        let label = format!("model info bin {i}: {file}");
        let m = model_copy(s, &label, &f.model_bin, "model_b");
        damage(&m.join(file));
        let token = if *token == "model_b" {
            m.display().to_string()
        } else {
            token.to_string()
        };
        s.case(&label, args!["model", "info", &m], token);
    }

    // model convert: refuses what info refuses, and writes nothing.
    for (label, from, to) in [
        (
            "model convert: NaN pose",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 nan 0 0 0 0 0 0 1 a.png",
        ),
        (
            "model convert: zero quaternion",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 0 0 0 0 0 0 0 1 a.png",
        ),
        (
            "model convert: NaN translation",
            "1 1 0 0 0 0 0 0 1 a.png",
            "1 1 0 0 0 0 nan 0 1 a.png",
        ),
    ] {
        let m = model_copy(s, label, &f.model_txt, "in");
        edit(&m.join("images.txt"), from, to);
        let out = m.parent().unwrap().join("out");
        s.case(
            label,
            args!["model", "convert", &m, "-o", &out, "--output-type", "bin"],
            "a.png",
        );
    }
    let d = s.dir("model convert: missing input");
    s.case(
        "model convert: missing input",
        args![
            "model",
            "convert",
            d.join("nothing"),
            "-o",
            d.join("out"),
            "--output-type",
            "txt"
        ],
        "nothing",
    );
    let d = s.dir("model convert: output is a file");
    std::fs::write(d.join("taken"), "x").unwrap();
    s.case(
        "model convert: output is a file",
        args![
            "model",
            "convert",
            &f.model_txt,
            "-o",
            d.join("taken"),
            "--output-type",
            "txt"
        ],
        "taken",
    );
    let d = s.dir("model compare: missing A");
    s.case(
        "model compare: missing A",
        args!["model", "compare", d.join("gone_a"), &f.model_txt],
        "gone_a",
    );
    let m = model_copy(s, "model compare: broken B", &f.model_txt, "broken_b");
    edit(&m.join("points3D.txt"), "1 0 0 5", "1 0 0");
    s.case(
        "model compare: broken B",
        args!["model", "compare", &f.model_txt, &m],
        "broken_b",
    );
    for v in [NAN, "-1", "0", "inf"] {
        s.case(
            &format!("model compare --inlier-threshold {v}"),
            args![
                "model",
                "compare",
                &f.model_txt,
                &f.model_bin,
                "--robust",
                "--inlier-threshold",
                v
            ],
            "--inlier-threshold",
        );
    }
}

/// Photo folders with one bad entry each: (label, make it, token).
fn bad_photo_folders(s: &Suite, prefix: &str) -> Vec<(String, std::path::PathBuf, String)> {
    let mut out = Vec::new();
    let mk = |what: &str| {
        let label = format!("{prefix}: {what}");
        let d = s.dir(&label).join("images");
        std::fs::create_dir_all(&d).unwrap();
        for (i, n) in ["a.png", "b.png"].iter().enumerate() {
            noise_png(&d.join(n), 40, 30, i as u32 + 1);
        }
        (label, d)
    };
    let (l, d) = mk("name not UTF-8");
    noise_png(&d.join(os(b"bad\xff.png")), 40, 30, 9);
    out.push((l, d, "bad".to_string()));
    let (l, d) = mk("dangling symlink");
    std::os::unix::fs::symlink(d.join("gone_photo.png"), d.join("c.png")).unwrap();
    out.push((l, d, "gone_photo.png".to_string()));
    let (l, d) = mk("folder named like a photo");
    std::fs::create_dir_all(d.join("folder.jpg")).unwrap();
    out.push((l, d, "folder.jpg".to_string()));
    out
}

fn feature_cases(s: &mut Suite, f: &Fixtures) {
    for (label, photos, token) in bad_photo_folders(s, "features") {
        let db = photos.parent().unwrap().join("db.db");
        s.case(
            &label,
            args!["features", "--images", &photos, "--database", &db],
            token,
        );
    }
    let d = s.dir("features: missing images");
    s.case(
        "features: missing images",
        args![
            "features",
            "--images",
            d.join("no_photos"),
            "--database",
            d.join("db.db")
        ],
        "no_photos",
    );
    let d = s.dir("features: images is a file");
    s.case(
        "features: images is a file",
        args![
            "features",
            "--images",
            &f.mesh,
            "--database",
            d.join("db.db")
        ],
        "mesh.ply",
    );
    let d = s.dir("features: empty folder").join("empty_photos");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "features: empty folder",
        args![
            "features",
            "--images",
            &d,
            "--database",
            d.parent().unwrap().join("db.db")
        ],
        "empty_photos",
    );
    let d = s.dir("features: truncated png").join("photos");
    std::fs::create_dir_all(&d).unwrap();
    noise_png(&d.join("cut.png"), 40, 30, 1);
    truncate(&d.join("cut.png"), 60);
    s.case(
        "features: truncated png",
        args![
            "features",
            "--images",
            &d,
            "--database",
            d.parent().unwrap().join("db.db")
        ],
        "cut.png",
    );
    let d = s.dir("features: text named jpg").join("photos");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("notes.jpg"), "not a jpeg at all").unwrap();
    s.case(
        "features: text named jpg",
        args![
            "features",
            "--images",
            &d,
            "--database",
            d.parent().unwrap().join("db.db")
        ],
        "notes.jpg",
    );
    for (flag, v) in [
        ("--max-image-size", "0"),
        ("--max-features", "0"),
        ("--peak-threshold", NAN),
        ("--peak-threshold", "-1"),
        ("--edge-threshold", "0"),
        ("--edge-threshold", "inf"),
        ("--first-octave", "9"),
    ] {
        let label = format!("features {flag} {v}");
        let d = s.dir(&label);
        // Ranges SIFT's own options check name the option as its field.
        let token = if flag == "--first-octave" {
            "first_octave"
        } else {
            flag
        };
        s.case(
            &label,
            args![
                "features",
                "--images",
                &f.images,
                "--database",
                d.join("db.db"),
                flag,
                v
            ],
            token,
        );
    }
    let d = s.dir("features: database is a folder").join("db_dir");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "features: database is a folder",
        args!["features", "--images", &f.images, "--database", &d],
        "db_dir",
    );
    let d = s.dir("features: database is garbage");
    std::fs::write(d.join("junk.db"), b"not sqlite ".repeat(200)).unwrap();
    s.case(
        "features: database is garbage",
        args![
            "features",
            "--images",
            &f.images,
            "--database",
            d.join("junk.db")
        ],
        "junk.db",
    );
    let d = s.dir("features: mask folder missing");
    s.case(
        "features: mask folder missing",
        args![
            "features",
            "--images",
            &f.images,
            "--database",
            d.join("db.db"),
            "--mask",
            d.join("no_masks")
        ],
        "no_masks",
    );
    let d = s.dir("features: mask of another size").join("masks");
    std::fs::create_dir_all(&d).unwrap();
    for n in ["a.png", "b.png", "c.png", "d.png"] {
        image::GrayImage::new(7, 5)
            .save(d.join(format!("{n}.png")))
            .unwrap();
    }
    s.case(
        "features: mask of another size",
        args![
            "features",
            "--images",
            &f.images,
            "--database",
            d.parent().unwrap().join("db.db"),
            "--mask",
            &d
        ],
        "a.png.png",
    );
}

fn match_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("match: missing database");
    s.case(
        "match: missing database",
        args!["match", "--database", d.join("none.db")],
        "none.db",
    );
    let d = s.dir("match: garbage database");
    std::fs::write(d.join("junk.db"), b"\x00garbage".repeat(300)).unwrap();
    s.case(
        "match: garbage database",
        args!["match", "--database", d.join("junk.db")],
        "junk.db",
    );
    let d = s.dir("match: database is a folder").join("db_dir");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "match: database is a folder",
        args!["match", "--database", &d],
        "db_dir",
    );
    let db = |s: &Suite, label: &str| {
        let d = s.dir(label).join("database.db");
        std::fs::copy(&f.database, &d).unwrap();
        d
    };
    let x = db(s, "match: pairs strategy without a list");
    s.case(
        "match: pairs strategy without a list",
        args!["match", "--database", &x, "--strategy", "pairs"],
        "--pairs",
    );
    let x = db(s, "match: pair list missing");
    s.case(
        "match: pair list missing",
        args![
            "match",
            "--database",
            &x,
            "--strategy",
            "pairs",
            "--pairs",
            x.with_file_name("no_pairs.txt")
        ],
        "no_pairs.txt",
    );
    let x = db(s, "match: pair list with unknown names");
    std::fs::write(x.with_file_name("pairs.txt"), "a.png zzz.png\n").unwrap();
    s.case(
        "match: pair list with unknown names",
        args![
            "match",
            "--database",
            &x,
            "--strategy",
            "pairs",
            "--pairs",
            x.with_file_name("pairs.txt")
        ],
        "zzz.png",
    );
    for (flag, v, extra) in [
        ("--max-ratio", NAN, None),
        ("--max-ratio", "2", None),
        ("--max-distance", "-1", None),
        ("--overlap", "0", Some("sequential")),
        ("--rings", "0", Some("turntable")),
        ("--track-min-shared", "0", None),
    ] {
        let label = format!("match {flag} {v}");
        let x = db(s, &label);
        let mut a = args!["match", "--database", &x, flag, v];
        if let Some(st) = extra {
            a.extend(args!["--strategy", st]);
        }
        let token = if flag.starts_with("--max") {
            &flag[6..]
        } else {
            flag
        };
        s.case(&label, a, token);
    }
    let d = s.dir("match: database without features");
    let x = d.join("empty.db");
    drop(sherd_sfm::database::Database::create(&x).unwrap());
    s.case(
        "match: database without features",
        args!["match", "--database", &x],
        "empty.db",
    );
}

fn sparse_cases(s: &mut Suite, f: &Fixtures) {
    for v in [NAN, "0", "-5", "inf"] {
        let label = format!("sparse --focal {v}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "sparse",
                "--images",
                &f.images,
                "-o",
                d.join("sparse"),
                "--focal",
                v
            ],
            "--focal",
        );
    }
    for (label, model, params, token) in [
        (
            "sparse: PINHOLE with two parameters",
            "PINHOLE",
            "40,40",
            "PINHOLE",
        ),
        ("sparse: unknown camera model", "BOGUS", "1,2,3", "BOGUS"),
        (
            "sparse: NaN camera parameter",
            "PINHOLE",
            "NaN,40,20,15",
            "--camera-params",
        ),
        (
            "sparse: negative focal parameter",
            "PINHOLE",
            "-40,40,20,15",
            "focal",
        ),
    ] {
        let d = s.dir(label);
        s.case(
            label,
            args![
                "sparse",
                "--images",
                &f.images,
                "-o",
                d.join("sparse"),
                "--camera-model",
                model,
                "--camera-params",
                params
            ],
            token,
        );
    }
    for (label, photos, token) in bad_photo_folders(s, "sparse") {
        let out = photos.parent().unwrap().join("sparse");
        s.case(
            &label,
            args!["sparse", "--images", &photos, "-o", &out],
            token,
        );
    }
    let d = s.dir("sparse: missing images");
    s.case(
        "sparse: missing images",
        args![
            "sparse",
            "--images",
            d.join("no_photos"),
            "-o",
            d.join("sparse")
        ],
        "no_photos",
    );
    let d = s.dir("sparse: no readable image").join("photos");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("x.png"), "not a png").unwrap();
    std::fs::write(d.join("y.png"), "not a png").unwrap();
    s.case(
        "sparse: no readable image",
        args![
            "sparse",
            "--images",
            &d,
            "-o",
            d.parent().unwrap().join("sparse")
        ],
        "photos",
    );
    let d = s.dir("sparse: extra image missing");
    s.case(
        "sparse: extra image missing",
        args![
            "sparse",
            "--images",
            &f.images,
            "-o",
            d.join("sparse"),
            "--extra-image",
            d.join("no_hsi.png")
        ],
        "no_hsi.png",
    );
    let d = s.dir("sparse: extra image bad camera");
    noise_png(&d.join("hsi.png"), 40, 30, 7);
    let spec = format!("{}:PINHOLE:1,2", d.join("hsi.png").display());
    s.case(
        "sparse: extra image bad camera",
        args![
            "sparse",
            "--images",
            &f.images,
            "-o",
            d.join("sparse"),
            "--extra-image",
            spec
        ],
        "hsi.png",
    );
    let d = s.dir("sparse: extra image name taken");
    s.case(
        "sparse: extra image name taken",
        args![
            "sparse",
            "--images",
            &f.images,
            "-o",
            d.join("sparse"),
            "--extra-image",
            f.images.join("a.png")
        ],
        "a.png",
    );
    for (flag, v) in [
        ("--abs-pose-min-num-inliers", "0"),
        ("--overlap", "0"),
        ("--rings", "0"),
        ("--track-min-shared", "0"),
    ] {
        let label = format!("sparse {flag} {v}");
        let d = s.dir(&label);
        let token = if flag == "--abs-pose-min-num-inliers" {
            "abs_pose_min_num_inliers"
        } else {
            flag
        };
        s.case(
            &label,
            args![
                "sparse",
                "--images",
                &f.images,
                "-o",
                d.join("sparse"),
                flag,
                v
            ],
            token,
        );
    }
}

fn sfm_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("sfm: missing database");
    s.case(
        "sfm: missing database",
        args![
            "sfm",
            "--database",
            d.join("none.db"),
            "-o",
            d.join("sparse")
        ],
        "none.db",
    );
    let d = s.dir("sfm: database is a folder").join("db_dir");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "sfm: database is a folder",
        args![
            "sfm",
            "--database",
            &d,
            "-o",
            d.parent().unwrap().join("sparse")
        ],
        "db_dir",
    );
    let d = s.dir("sfm: image with a missing camera");
    let db = d.join("lost_camera.db");
    std::fs::copy(&f.database, &db).unwrap();
    {
        // With foreign keys off: what another tool may have written.
        let conn = rusqlite::Connection::open(&db).unwrap();
        conn.execute_batch("PRAGMA foreign_keys=OFF;").unwrap();
        conn.execute("UPDATE images SET camera_id = 7 WHERE name = 'b.png'", [])
            .unwrap();
    }
    s.case(
        "sfm: image with a missing camera",
        args!["sfm", "--database", &db, "-o", d.join("sparse")],
        "camera 7",
    );
    let d = s.dir("sfm: abs pose inliers 2");
    let db = d.join("database.db");
    std::fs::copy(&f.database, &db).unwrap();
    s.case(
        "sfm: abs pose inliers 2",
        args![
            "sfm",
            "--database",
            &db,
            "-o",
            d.join("sparse"),
            "--abs-pose-min-num-inliers",
            "2"
        ],
        "abs_pose_min_num_inliers",
    );
}

/// A cube folder copied from the fixtures (header + data) with the header edited.
fn cube_copy(s: &Suite, label: &str, f: &Fixtures) -> std::path::PathBuf {
    let d = s.dir(label);
    std::fs::copy(&f.cube_hdr, d.join("bad_cube.hdr")).unwrap();
    std::fs::copy(f.dir.join("cube.raw"), d.join("bad_cube.raw")).unwrap();
    d.join("bad_cube.hdr")
}

fn hsi_cases(s: &mut Suite, f: &Fixtures) {
    let header_edits: &[(&str, &str)] = &[
        ("samples = 8", "samples = 80"),
        ("bands = 6", "bands = 0"),
        ("samples = 8", "samples = -1"),
        ("data type = 4", "data type = 99"),
        ("interleave = bsq", "interleave = xyz"),
        (
            "samples = 8\nlines = 8",
            "samples = 4000000000\nlines = 4000000000",
        ),
        (
            "wavelength = {450, 500, 550, 600, 650, 700}",
            "wavelength = {450, 500}",
        ),
        ("byte order = 0", "byte order = 7"),
        ("header offset = 0", "header offset = 100000"),
        ("ENVI\n", "NOT ENVI\n"),
        (
            "wavelength = {450, 500, 550, 600, 650, 700}",
            "wavelength = {450, nan, 550, 600, 650, 700}",
        ),
    ];
    for (i, (from, to)) in header_edits.iter().enumerate() {
        for cmd in ["info", "rgb", "cluster"] {
            let label = format!("hsi {cmd} header {i}: {to:?}");
            let hdr = cube_copy(s, &label, f);
            edit(&hdr, from, to);
            let out = hdr.with_file_name("out");
            let a = match cmd {
                "info" => args!["hsi", "info", "--cube", &hdr],
                "rgb" => args![
                    "hsi",
                    "rgb",
                    "--cube",
                    &hdr,
                    "-o",
                    out.with_extension("png")
                ],
                _ => args!["hsi", "cluster", "--cube", &hdr, "-o", &out],
            };
            s.case(&label, a, "bad_cube");
        }
    }
    let hdr = cube_copy(s, "hsi info: data truncated", f);
    truncate(&hdr.with_extension("raw"), 100);
    s.case(
        "hsi info: data truncated",
        args!["hsi", "info", "--cube", &hdr],
        "bad_cube",
    );
    let hdr = cube_copy(s, "hsi rgb: data missing", f);
    std::fs::remove_file(hdr.with_extension("raw")).unwrap();
    s.case(
        "hsi rgb: data missing",
        args![
            "hsi",
            "rgb",
            "--cube",
            &hdr,
            "-o",
            hdr.with_file_name("x.png")
        ],
        "bad_cube",
    );
    let d = s.dir("hsi info: missing cube");
    s.case(
        "hsi info: missing cube",
        args!["hsi", "info", "--cube", d.join("gone.hdr")],
        "gone.hdr",
    );
    for w in ["NaN,500,450", "-1,500,450", "600,inf,450"] {
        let label = format!("hsi rgb --wavelengths {w}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "hsi",
                "rgb",
                "--cube",
                &f.cube_hdr,
                "-o",
                d.join("rgb.png"),
                "--wavelengths",
                w
            ],
            "--wavelengths",
        );
    }
    let d = s
        .dir("hsi rgb: folder that is no capture")
        .join("not_a_capture");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "hsi rgb: folder that is no capture",
        args![
            "hsi",
            "rgb",
            "--cube",
            &d,
            "-o",
            d.parent().unwrap().join("rgb.png")
        ],
        "not_a_capture",
    );
    let d = s
        .dir("hsi rgb: Specim capture with truncated data")
        .join("capture_x");
    copy_tree(&f.specim, &d);
    truncate(&d.join("results/REFLECTANCE_cap.dat"), 10);
    s.case(
        "hsi rgb: Specim capture with truncated data",
        args![
            "hsi",
            "rgb",
            "--cube",
            &d,
            "-o",
            d.parent().unwrap().join("rgb.png")
        ],
        "REFLECTANCE_cap",
    );
    let d = s.dir("hsi rgb: output folder missing");
    s.case(
        "hsi rgb: output folder missing",
        args![
            "hsi",
            "rgb",
            "--cube",
            &f.cube_hdr,
            "-o",
            d.join("no_dir/rgb.png")
        ],
        "no_dir",
    );
    for (flag, v) in [
        ("--pca-variance", "0"),
        ("--pca-variance", NAN),
        ("--pca-variance", "1.5"),
        ("--smooth", "-1"),
        ("--smooth", "inf"),
        ("--angle", "45"),
    ] {
        let label = format!("hsi cluster {flag} {v}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "hsi",
                "cluster",
                "--cube",
                &f.cube_hdr,
                "-o",
                d.join("out"),
                flag,
                v
            ],
            flag,
        );
    }
    let d = s.dir("hsi cluster: mask missing");
    s.case(
        "hsi cluster: mask missing",
        args![
            "hsi",
            "cluster",
            "--cube",
            &f.cube_hdr,
            "-o",
            d.join("out"),
            "--mask",
            d.join("no_mask.png")
        ],
        "no_mask.png",
    );
    let d = s.dir("hsi cluster: mask of another size");
    image::GrayImage::from_pixel(5, 3, image::Luma([255]))
        .save(d.join("small_mask.png"))
        .unwrap();
    s.case(
        "hsi cluster: mask of another size",
        args![
            "hsi",
            "cluster",
            "--cube",
            &f.cube_hdr,
            "-o",
            d.join("out"),
            "--mask",
            d.join("small_mask.png")
        ],
        "small_mask.png",
    );
    let d = s.dir("hsi cluster: mask garbage");
    std::fs::write(d.join("junk_mask.png"), "junk").unwrap();
    s.case(
        "hsi cluster: mask garbage",
        args![
            "hsi",
            "cluster",
            "--cube",
            &f.cube_hdr,
            "-o",
            d.join("out"),
            "--mask",
            d.join("junk_mask.png")
        ],
        "junk_mask.png",
    );
}

fn raster_cases(s: &mut Suite, f: &Fixtures) {
    let mesh_damage: &[(&str, &str, &str)] = &[
        ("garbage.ply", "", "garbage, not a ply"),
        ("lying.ply", "element vertex 4", "element vertex 4000"),
        ("nan_vertex.ply", "-0.5 -0.5 4", "nan -0.5 4"),
        ("bad_index.ply", "3 0 1 2\n", "3 0 1 99\n"),
        ("cut.ply", "", ""),
    ];
    for (name, from, to) in mesh_damage {
        for kind in ["depth", "mask", "facebuffer"] {
            let label = format!("raster {kind}: mesh {name}");
            let d = s.dir(&label);
            let m = d.join(name);
            match (*from, *to) {
                ("", "") => std::fs::write(&m, &MESH_PLY[..120]).unwrap(),
                ("", t) => std::fs::write(&m, t).unwrap(),
                (a, b) => std::fs::write(&m, MESH_PLY.replacen(a, b, 1)).unwrap(),
            }
            s.case(
                &label,
                args![
                    "raster",
                    kind,
                    "--mesh",
                    &m,
                    "--model",
                    &f.model_txt,
                    "-o",
                    d.join("out")
                ],
                *name,
            );
        }
    }
    for (ext, text) in [
        ("obj", "v 1 2\nf 1 2 3\n"),
        ("glb", "glTF junk"),
        ("gltf", "{ not json"),
        ("xyz", "1 2 3"),
    ] {
        let label = format!("raster depth: mesh .{ext} garbage");
        let d = s.dir(&label);
        let m = d.join(format!("junk_mesh.{ext}"));
        std::fs::write(&m, text).unwrap();
        s.case(
            &label,
            args![
                "raster",
                "depth",
                "--mesh",
                &m,
                "--model",
                &f.model_txt,
                "-o",
                d.join("out")
            ],
            "junk_mesh",
        );
    }
    let d = s.dir("raster depth: missing mesh");
    s.case(
        "raster depth: missing mesh",
        args![
            "raster",
            "depth",
            "--mesh",
            d.join("no_mesh.ply"),
            "--model",
            &f.model_txt,
            "-o",
            d.join("out")
        ],
        "no_mesh.ply",
    );
    let d = s.dir("raster depth: missing model");
    s.case(
        "raster depth: missing model",
        args![
            "raster",
            "depth",
            "--mesh",
            &f.mesh,
            "--model",
            d.join("no_model"),
            "-o",
            d.join("out")
        ],
        "no_model",
    );
    let json_cases: &[(&str, &str, &str)] = &[
        ("\"width\"", "\"widht\"", "widht"),
        ("\"width\": 40", "\"width\": \"forty\"", "forty"),
        ("[1, 0, 0, 0]", "[0, 0, 0, 0]", "quaternion"),
        ("[40, 40, 20, 15]", "[40, 40]", "PINHOLE"),
        ("\"width\": 40", "\"width\": 0", "size"),
        ("\"width\": 40", "\"width\": -40", "width"),
        ("\"PINHOLE\"", "\"BOGUS\"", "BOGUS"),
        ("[40, 40, 20, 15]", "[-40, 40, 20, 15]", "focal"),
        ("{\"name\"", "[{\"name\"", "camera.json"),
    ];
    for (i, (from, to, token)) in json_cases.iter().enumerate() {
        let label = format!("raster mask: camera json {i} {to}");
        let d = s.dir(&label);
        let j = d.join("camera.json");
        std::fs::write(&j, CAMERA_JSON.replacen(from, to, 1)).unwrap();
        s.case(
            &label,
            args![
                "raster",
                "mask",
                "--mesh",
                &f.mesh,
                "--camera-json",
                &j,
                "-o",
                d.join("out")
            ],
            *token,
        );
    }
    let d = s.dir("raster mask: camera json is a list of nothing");
    std::fs::write(d.join("cams.json"), "[]").unwrap();
    s.case(
        "raster mask: camera json is a list of nothing",
        args![
            "raster",
            "mask",
            "--mesh",
            &f.mesh,
            "--camera-json",
            d.join("cams.json"),
            "-o",
            d.join("out")
        ],
        "cams.json",
    );
    for (flag, v) in [
        ("--scale", NAN),
        ("--scale", "0"),
        ("--scale", "-1"),
        ("--depth-png-scale", NAN),
        ("--depth-png-scale", "0"),
    ] {
        let label = format!("raster depth {flag} {v}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "raster",
                "depth",
                "--mesh",
                &f.mesh,
                "--model",
                &f.model_txt,
                "-o",
                d.join("out"),
                flag,
                v
            ],
            flag,
        );
    }
    let d = s.dir("raster depth: unknown image");
    s.case(
        "raster depth: unknown image",
        args![
            "raster",
            "depth",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "-o",
            d.join("out"),
            "--image",
            "zzz.png"
        ],
        "zzz.png",
    );
}

fn prep_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("undistort: missing model");
    s.case(
        "undistort: missing model",
        args![
            "undistort",
            "--model",
            d.join("no_model"),
            "--images",
            &f.images,
            "-o",
            d.join("out")
        ],
        "no_model",
    );
    let d = s.dir("undistort: image missing").join("photos");
    std::fs::create_dir_all(&d).unwrap();
    noise_png(&d.join("a.png"), 40, 30, 1);
    s.case(
        "undistort: image missing",
        args![
            "undistort",
            "--model",
            &f.model_radial,
            "--images",
            &d,
            "-o",
            d.parent().unwrap().join("out")
        ],
        "b.png",
    );
    let d = s.dir("undistort: image truncated").join("photos");
    copy_tree(&f.images, &d);
    truncate(&d.join("b.png"), 50);
    s.case(
        "undistort: image truncated",
        args![
            "undistort",
            "--model",
            &f.model_radial,
            "--images",
            &d,
            "-o",
            d.parent().unwrap().join("out")
        ],
        "b.png",
    );
    let d = s.dir("undistort: image of another size").join("photos");
    copy_tree(&f.images, &d);
    noise_png(&d.join("b.png"), 41, 30, 2);
    s.case(
        "undistort: image of another size",
        args![
            "undistort",
            "--model",
            &f.model_radial,
            "--images",
            &d,
            "-o",
            d.parent().unwrap().join("out")
        ],
        "b.png",
    );
    for (flag, v) in [
        ("--blank-pixels", "2"),
        ("--blank-pixels", NAN),
        ("--min-scale", "0"),
        ("--max-scale", NAN),
        ("--max-image-size", "0"),
    ] {
        let label = format!("undistort {flag} {v}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "undistort",
                "--model",
                &f.model_radial,
                "--images",
                &f.images,
                "-o",
                d.join("out"),
                flag,
                v
            ],
            flag,
        );
    }
    let d = s.dir("masks: missing model");
    s.case(
        "masks: missing model",
        args!["masks", "--model", d.join("no_model"), "-o", d.join("out")],
        "no_model",
    );
    for (label, bbox, token) in [
        ("masks: NaN bbox", "0,0,NaN,1,1,1", "--bbox"),
        ("masks: bbox min above max", "1,1,1,0,0,0", "bbox"),
        ("masks: bbox of five numbers", "0,0,0,1,1", "--bbox"),
    ] {
        let d = s.dir(label);
        s.case(
            label,
            args![
                "masks",
                "--model",
                &f.model_txt,
                "-o",
                d.join("out"),
                "--bbox",
                bbox
            ],
            token,
        );
    }
    let d = s.dir("masks: unknown surface");
    s.case(
        "masks: unknown surface",
        args![
            "masks",
            "--model",
            &f.model_txt,
            "-o",
            d.join("out"),
            "--surface",
            "blob"
        ],
        "--surface",
    );
    let m = model_copy(s, "masks: model without points", &f.model_txt, "no_points");
    std::fs::write(m.join("points3D.txt"), "").unwrap();
    std::fs::write(
        m.join("images.txt"),
        "1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 -0.5 0 0 1 b.png\n\n3 1 0 0 0 0 0.5 0 1 c.png\n\n",
    )
    .unwrap();
    s.case(
        "masks: model without points",
        args![
            "masks",
            "--model",
            &m,
            "-o",
            m.parent().unwrap().join("out")
        ],
        "no_points",
    );
}

fn densify_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("densify: missing model");
    s.case(
        "densify: missing model",
        args![
            "densify",
            "--model",
            d.join("no_model"),
            "--images",
            &f.images,
            "-o",
            d.join("dense.ply")
        ],
        "no_model",
    );
    for (flag, v) in [
        ("--num-views", "0"),
        ("--min-views", "0"),
        ("--iterations", "0"),
        ("--depth-range", "5,1"),
        ("--depth-range", "NaN,1"),
        ("--depth-range", "-1,2"),
        ("--max-megapixels", "-1"),
        ("--max-megapixels", NAN),
        ("--max-resolution", "0"),
        ("--max-fusion-neighbors", "0"),
    ] {
        let label = format!("densify {flag} {v}");
        let d = s.dir(&label);
        let token = if flag == "--depth-range" && v == "5,1" {
            "depth range"
        } else {
            flag
        };
        s.case(
            &label,
            args![
                "densify",
                "--model",
                &f.model_txt,
                "--images",
                &f.images,
                "-o",
                d.join("dense.ply"),
                flag,
                v
            ],
            token,
        );
    }
    let d = s.dir("densify: distorted model");
    s.case(
        "densify: distorted model",
        args![
            "densify",
            "--model",
            &f.model_radial,
            "--images",
            &f.images,
            "-o",
            d.join("dense.ply")
        ],
        "SIMPLE_RADIAL",
    );
    let d = s.dir("densify: masks folder missing");
    s.case(
        "densify: masks folder missing",
        args![
            "densify",
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            d.join("dense.ply"),
            "--masks",
            d.join("no_masks")
        ],
        "no_masks",
    );
    let d = s.dir("densify: images missing");
    s.case(
        "densify: images missing",
        args![
            "densify",
            "--model",
            &f.model_txt,
            "--images",
            d.join("no_photos"),
            "-o",
            d.join("dense.ply")
        ],
        "no_photos",
    );
}

fn mesh_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("mesh: missing input");
    s.case(
        "mesh: missing input",
        args![
            "mesh",
            "--input",
            d.join("no_cloud.ply"),
            "-o",
            d.join("mesh.ply")
        ],
        "no_cloud.ply",
    );
    let d = s.dir("mesh: garbage input");
    std::fs::write(
        d.join("junk_cloud.ply"),
        "ply\nformat ascii 1.0\nelement vertex 5\nend_header\n1 2\n",
    )
    .unwrap();
    s.case(
        "mesh: garbage input",
        args![
            "mesh",
            "--input",
            d.join("junk_cloud.ply"),
            "-o",
            d.join("mesh.ply")
        ],
        "junk_cloud.ply",
    );
    let d = s.dir("mesh: truncated binary cloud");
    std::fs::copy(&f.cloud, d.join("cut_cloud.ply")).unwrap();
    truncate(&d.join("cut_cloud.ply"), 400);
    s.case(
        "mesh: truncated binary cloud",
        args![
            "mesh",
            "--input",
            d.join("cut_cloud.ply"),
            "-o",
            d.join("mesh.ply")
        ],
        "cut_cloud.ply",
    );
    let d = s.dir("mesh: empty cloud");
    std::fs::write(
        d.join("empty_cloud.ply"),
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .unwrap();
    s.case(
        "mesh: empty cloud",
        args![
            "mesh",
            "--input",
            d.join("empty_cloud.ply"),
            "-o",
            d.join("mesh.ply")
        ],
        "empty_cloud.ply",
    );
    let d = s.dir("mesh: NaN point");
    std::fs::write(
        d.join("nan_cloud.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\nnan 1 0\n1 0 0\n",
    )
    .unwrap();
    s.case(
        "mesh: NaN point",
        args![
            "mesh",
            "--input",
            d.join("nan_cloud.ply"),
            "-o",
            d.join("mesh.ply")
        ],
        "nan_cloud.ply",
    );
    for (flag, v) in [
        ("--depth", "40"),
        ("--depth", "0"),
        ("--point-weight", NAN),
        ("--point-weight", "-1"),
        ("--trim", "abc"),
        ("--trim", NAN),
        ("--trim", "-1"),
        ("--trim-spacings", "inf"),
        ("--min-component-share", "2"),
        ("--keep-components", "0"),
        ("--normal-neighbours", "0"),
    ] {
        let label = format!("mesh {flag} {v}");
        let d = s.dir(&label);
        let token = if flag == "--depth" { "depth" } else { flag };
        s.case(
            &label,
            args![
                "mesh",
                "--input",
                &f.cloud,
                "-o",
                d.join("mesh.ply"),
                flag,
                v
            ],
            token,
        );
    }
    let d = s.dir("mesh: unknown output extension");
    s.case(
        "mesh: unknown output extension",
        args!["mesh", "--input", &f.cloud, "-o", d.join("mesh.xyz")],
        "mesh.xyz",
    );
    let d = s.dir("mesh: model missing");
    s.case(
        "mesh: model missing",
        args![
            "mesh",
            "--input",
            &f.cloud,
            "-o",
            d.join("mesh.ply"),
            "--model",
            d.join("no_model")
        ],
        "no_model",
    );
}

fn texture_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("texture: missing mesh");
    s.case(
        "texture: missing mesh",
        args![
            "texture",
            "--mesh",
            d.join("no_mesh.ply"),
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            d.join("t.glb")
        ],
        "no_mesh.ply",
    );
    let d = s.dir("texture: missing model");
    s.case(
        "texture: missing model",
        args![
            "texture",
            "--mesh",
            &f.mesh,
            "--model",
            d.join("no_model"),
            "--images",
            &f.images,
            "-o",
            d.join("t.glb")
        ],
        "no_model",
    );
    for (flag, v, token) in [
        ("--max-texture-size", "0", "max_texture_size"),
        ("--smoothness", NAN, "--smoothness"),
        ("--jpeg-quality", "0", "jpeg"),
        ("--jpeg-quality", "200", "--jpeg-quality"),
        ("--resolution-level", "20", "resolution_level"),
        ("--padding", "1000", "padding"),
    ] {
        let label = format!("texture {flag} {v}");
        let d = s.dir(&label);
        s.case(
            &label,
            args![
                "texture",
                "--mesh",
                &f.mesh,
                "--model",
                &f.model_txt,
                "--images",
                &f.images,
                "-o",
                d.join("t.glb"),
                flag,
                v
            ],
            token,
        );
    }
    let d = s.dir("texture: unknown output extension");
    s.case(
        "texture: unknown output extension",
        args![
            "texture",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            d.join("t.xyz")
        ],
        "t.xyz",
    );
}

fn write_toml(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("sherd.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// sherd.toml contents that `config check` and `run` must both refuse, with the key named.
const BAD_TOMLS: &[(&str, &str)] = &[
    ("[mesh]\ndepth = 40\n", "depth"),
    ("[densify]\nmin_views = 0\n", "min_views"),
    ("[texture]\nmax_texture_size = 0\n", "max_texture_size"),
    (
        "[camera]\nmodel = \"PINHOLE\"\nparams = [40.0, 40.0]\n",
        "PINHOLE",
    ),
    (
        "[camera]\nmodel = \"PINHOLE\"\nparams = [nan, 40.0, 20.0, 15.0]\n",
        "camera.params",
    ),
    ("[targets]\nstandoff_cm = nan\n", "standoff_cm"),
    ("[report]\nviews = 1000\n", "report.views"),
    ("[hsi]\ndatacube_angle = 45\n", "datacube_angle"),
    ("[sparse]\npairs = \"all\"\n", "sparse.pairs"),
    ("[densify]\nnum_views = 0\n", "num_views"),
    ("[densify]\nmax_megapixels = -1.0\n", "max_megapixels"),
    ("[densify]\nresolution_level = 30\n", "resolution_level"),
    (
        "[densify]\nmin_resolution = 5000\nmax_resolution = 100\n",
        "min_resolution",
    ),
    ("[mesh]\ntrim_cells = nan\n", "trim_cells"),
    ("[mesh]\npoint_weight = -1.0\n", "point_weight"),
    (
        "[sparse]\nabs_pose_min_num_inliers = 0\n",
        "abs_pose_min_num_inliers",
    ),
    ("[sparse]\ntrack_min_shared = 0\n", "track_min_shared"),
    ("[sparse]\nring_overlap = 0\n", "ring_overlap"),
    (
        "[hsi]\nrgb_wavelengths_nm = [598.6, inf, 449.35]\n",
        "rgb_wavelengths_nm",
    ),
    (
        "[hsi]\nprojection_range_nm = [560.0, 540.0]\n",
        "projection_range_nm",
    ),
    ("[texture]\nresolution_level = 9\n", "resolution_level"),
    ("[densify]\nnum_view = 3\n", "num_view"),
    ("[densify]\nnum_views = -3\n", "num_views"),
    ("not toml at all [[[", "sherd.toml"),
];

fn config_cases(s: &mut Suite, f: &Fixtures) {
    for (i, (text, token)) in BAD_TOMLS.iter().enumerate() {
        let label = format!("config check {i}: {}", text.trim());
        let d = s.dir(&label);
        let t = write_toml(&d, text);
        s.case(&label, args!["config", "check", &t], *token);
        // The same file must stop `sherd run` too, before any work.
        let label = format!("run sherd.toml {i}: {}", text.trim());
        let d = s.dir(&label).join("artefact");
        copy_tree(&f.artefact, &d);
        write_toml(&d, text);
        s.case(
            &label,
            args!["run", &d, "-o", d.with_file_name("out")],
            *token,
        );
    }
    let d = s.dir("config check: missing file");
    s.case(
        "config check: missing file",
        args!["config", "check", d.join("none.toml")],
        "none.toml",
    );
    let d = s.dir("config check: folder").join("dir.toml");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "config check: folder",
        args!["config", "check", &d],
        "dir.toml",
    );
}

fn run_cases(s: &mut Suite, f: &Fixtures) {
    let art = |s: &Suite, label: &str| {
        let d = s.dir(label).join("artefact");
        copy_tree(&f.artefact, &d);
        d
    };
    let d = s.dir("run: missing artefact");
    s.case(
        "run: missing artefact",
        args!["run", d.join("no_artefact"), "-o", d.join("out")],
        "no_artefact",
    );
    s.case(
        "run: artefact is a file",
        args!["run", &f.mesh, "-o", f.dir.join("never")],
        "mesh.ply",
    );
    let d = s.dir("run: empty artefact").join("empty_artefact");
    std::fs::create_dir_all(&d).unwrap();
    s.case(
        "run: empty artefact",
        args!["run", &d, "-o", d.with_file_name("out")],
        "empty_artefact",
    );
    for (label, file, text) in [
        ("run: bbox.json garbage", "bbox.json", "{ nope"),
        (
            "run: bbox.json min above max",
            "bbox.json",
            r#"{"min":[0,0,0],"max":[1,-1,1]}"#,
        ),
        (
            "run: bbox.json NaN",
            "bbox.json",
            r#"{"min":[0,0,0],"max":[1,NaN,1]}"#,
        ),
        ("run: robot.json garbage", "robot.json", "garbage"),
        (
            "run: robot.json zero scale",
            "robot.json",
            r#"{"scale":0,"rotation_wxyz":[1,0,0,0],"translation":[0,0,0]}"#,
        ),
        (
            "run: robot.json wrong field",
            "robot.json",
            r#"{"scael":1,"rotation_wxyz":[1,0,0,0],"translation":[0,0,0]}"#,
        ),
    ] {
        let d = art(s, label);
        std::fs::write(d.join(file), text).unwrap();
        s.case(label, args!["run", &d, "-o", d.with_file_name("out")], file);
    }
    let d = art(s, "run: robot.json is a folder");
    std::fs::create_dir_all(d.join("robot.json")).unwrap();
    s.case(
        "run: robot.json is a folder",
        args!["run", &d, "-o", d.with_file_name("out")],
        "robot.json",
    );
    let d = art(s, "run: sherd.toml dangling link");
    std::os::unix::fs::symlink(d.join("gone.toml"), d.join("sherd.toml")).unwrap();
    s.case(
        "run: sherd.toml dangling link",
        args!["run", &d, "-o", d.with_file_name("out")],
        "sherd.toml",
    );
    let d = art(s, "run: hsi folder with two headers");
    std::fs::create_dir_all(d.join("hsi")).unwrap();
    for n in ["one", "two"] {
        std::fs::write(d.join(format!("hsi/{n}.hdr")), CUBE_HEADER).unwrap();
    }
    s.case(
        "run: hsi folder with two headers",
        args!["run", &d, "-o", d.with_file_name("out")],
        "hsi",
    );
    let d = art(s, "run: empty hsi folder");
    std::fs::create_dir_all(d.join("hsi")).unwrap();
    s.case(
        "run: empty hsi folder",
        args!["run", &d, "-o", d.with_file_name("out")],
        "hsi",
    );
    for (label, photos, token) in bad_photo_folders(s, "run") {
        let root = photos.parent().unwrap();
        s.case(&label, args!["run", root, "-o", root.join("out")], token);
    }
    // Batches.
    let d = s.dir("run batch: two artefacts of one name");
    copy_tree(&f.artefact, &d.join("A"));
    copy_tree(&f.artefact, &d.join("other/A"));
    s.case(
        "run batch: two artefacts of one name",
        args!["run", d.join("A"), d.join("other/A"), "-o", d.join("OUT")],
        "other/A",
    );
    let d = s.dir("run batch: one artefact twice");
    copy_tree(&f.artefact, &d.join("B"));
    s.case(
        "run batch: one artefact twice",
        args!["run", d.join("B"), d.join("./B"), "-o", d.join("OUT")],
        "B",
    );
    let d = s.dir("run batch: twice without -o");
    copy_tree(&f.artefact, &d.join("C"));
    s.case(
        "run batch: twice without -o",
        args!["run", d.join("C"), d.join("C/../C")],
        "sherd_out",
    );
    let d = art(s, "run --jobs 0");
    s.case(
        "run --jobs 0",
        args!["run", &d, &d, "--jobs", "0"],
        "--jobs",
    );
    let d = art(s, "run: --config missing");
    s.case(
        "run: --config missing",
        args![
            "run",
            &d,
            "-o",
            d.with_file_name("out"),
            "--config",
            d.join("none.toml")
        ],
        "none.toml",
    );
    let d = art(s, "run: output is a file");
    std::fs::write(d.with_file_name("taken_out"), "x").unwrap();
    s.case(
        "run: output is a file",
        args!["run", &d, "-o", d.with_file_name("taken_out")],
        "taken_out",
    );
    let d = s.dir("dense: missing model");
    s.case(
        "dense: missing model",
        args![
            "dense",
            "--model",
            d.join("no_model"),
            "--images",
            &f.images,
            "-o",
            d.join("out")
        ],
        "no_model",
    );
    for (i, (text, token)) in BAD_TOMLS.iter().take(4).enumerate() {
        let label = format!("dense --config {i}");
        let d = s.dir(&label);
        let t = write_toml(&d, text);
        s.case(
            &label,
            args![
                "dense",
                "--model",
                &f.model_txt,
                "--images",
                &f.images,
                "-o",
                d.join("out"),
                "--config",
                &t
            ],
            *token,
        );
    }
}

fn eval_cases(s: &mut Suite, f: &Fixtures) {
    let d = s.dir("eval cloud: missing A");
    s.case(
        "eval cloud: missing A",
        args!["eval", "cloud", d.join("no_a.ply"), &f.cloud],
        "no_a.ply",
    );
    let d = s.dir("eval cloud: garbage B");
    std::fs::write(d.join("junk_b.ply"), "junk").unwrap();
    s.case(
        "eval cloud: garbage B",
        args!["eval", "cloud", &f.cloud, d.join("junk_b.ply")],
        "junk_b.ply",
    );
    for v in [NAN, "-1", "0", "0.1,inf"] {
        s.case(
            &format!("eval cloud --tau {v}"),
            args!["eval", "cloud", &f.cloud, &f.cloud, "--tau", v],
            "--tau",
        );
    }
    let d = s.dir("eval mesh: missing truth");
    s.case(
        "eval mesh: missing truth",
        args![
            "eval",
            "mesh",
            &f.mesh,
            d.join("no_truth.ply"),
            "--model",
            &f.model_txt,
            "--truth-model",
            &f.model_txt
        ],
        "no_truth.ply",
    );
    let d = s.dir("eval mesh: missing model");
    s.case(
        "eval mesh: missing model",
        args![
            "eval",
            "mesh",
            &f.mesh,
            &f.mesh,
            "--model",
            d.join("no_model"),
            "--truth-model",
            &f.model_txt
        ],
        "no_model",
    );
    for v in ["0", NAN, "-0.1"] {
        s.case(
            &format!("eval mesh --tolerance {v}"),
            args![
                "eval",
                "mesh",
                &f.mesh,
                &f.mesh,
                "--model",
                &f.model_txt,
                "--truth-model",
                &f.model_txt,
                "--tolerance",
                v
            ],
            "--tolerance",
        );
    }
}

fn targets_cases(s: &mut Suite, f: &Fixtures) {
    let base = |d: &Path| {
        args![
            "targets",
            "--mesh",
            &f.mesh,
            "--camera-json",
            &f.camera_json,
            "--labels",
            &f.labels,
            "-o",
            d.join("out")
        ]
    };
    let d = s.dir("targets: missing mesh");
    s.case(
        "targets: missing mesh",
        args![
            "targets",
            "--mesh",
            d.join("no_mesh.ply"),
            "--camera-json",
            &f.camera_json,
            "--units-per-cm",
            "1",
            "-o",
            d.join("out")
        ],
        "no_mesh.ply",
    );
    for (flag, v) in [
        ("--units-per-cm", "0"),
        ("--units-per-cm", NAN),
        ("--units-per-cm", "-1"),
        ("--hsi-focal-px", "-1"),
        ("--standoff-cm", NAN),
    ] {
        let label = format!("targets {flag} {v}");
        let d = s.dir(&label);
        let mut a = base(&d);
        if flag != "--units-per-cm" {
            a.extend(args!["--units-per-cm", "1"]);
        }
        a.extend(args![flag, v]);
        s.case(&label, a, flag);
    }
    let d = s.dir("targets --datacube-angle 45");
    let mut a = base(&d);
    a.extend(args!["--units-per-cm", "1", "--datacube-angle", "45"]);
    s.case("targets --datacube-angle 45", a, "45");
    for (label, file, text, token) in [
        (
            "targets: camera json wrong field",
            "cam.json",
            CAMERA_JSON.replace("\"width\"", "\"widht\""),
            "width",
        ),
        (
            "targets: camera json garbage",
            "cam.json",
            "{{{".to_string(),
            "cam.json",
        ),
        (
            "targets: camera json zero quaternion",
            "cam.json",
            CAMERA_JSON.replace("[1, 0, 0, 0]", "[0, 0, 0, 0]"),
            "cam.json",
        ),
    ] {
        let d = s.dir(label);
        std::fs::write(d.join(file), text).unwrap();
        s.case(
            label,
            args![
                "targets",
                "--mesh",
                &f.mesh,
                "--camera-json",
                d.join(file),
                "--units-per-cm",
                "1",
                "-o",
                d.join("out")
            ],
            token,
        );
    }
    let d = s.dir("targets: labels garbage");
    std::fs::write(d.join("junk_labels.png"), "junk").unwrap();
    s.case(
        "targets: labels garbage",
        args![
            "targets",
            "--mesh",
            &f.mesh,
            "--camera-json",
            &f.camera_json,
            "--labels",
            d.join("junk_labels.png"),
            "--units-per-cm",
            "1",
            "-o",
            d.join("out")
        ],
        "junk_labels.png",
    );
    let d = s.dir("targets: robot json garbage");
    std::fs::write(d.join("junk_robot.json"), "[1,2]").unwrap();
    let mut a = base(&d);
    a.extend(args![
        "--units-per-cm",
        "1",
        "--robot-from-model",
        d.join("junk_robot.json")
    ]);
    s.case("targets: robot json garbage", a, "junk_robot.json");
    let d = s.dir("targets: model without the image");
    s.case(
        "targets: model without the image",
        args![
            "targets",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--image",
            "hsi.png",
            "--units-per-cm",
            "1",
            "-o",
            d.join("out")
        ],
        "hsi.png",
    );
}

fn demo_cases(s: &mut Suite, f: &Fixtures) {
    for (flag, v) in [
        ("--elevations", "0"),
        ("--azimuths", "0"),
        ("--width", "0"),
        ("--distance", NAN),
        ("--distance", "-1"),
        ("--hsi-size", "0"),
    ] {
        let label = format!("demo {flag} {v}");
        let d = s.dir(&label);
        s.case(&label, args!["demo", "-o", d.join("demo"), flag, v], flag);
    }
    let d = s.dir("demo --elevation-range NaN");
    s.case(
        "demo --elevation-range NaN",
        args!["demo", "-o", d.join("demo"), "--elevation-range", NAN, "10"],
        "--elevation-range",
    );
    s.case(
        "demo: output is a file",
        args!["demo", "-o", &f.mesh, "--capture-only", "--small"],
        "mesh.ply",
    );
}

#[test]
fn hostile_inputs_fail_cleanly_with_the_offending_name() {
    let tmp = tempfile::tempdir().unwrap();
    let fixtures = Fixtures::write(&tmp.path().join("fixtures"));
    let mut suite = Suite::new(tmp.path());
    let start = std::time::Instant::now();
    model_cases(&mut suite, &fixtures);
    feature_cases(&mut suite, &fixtures);
    match_cases(&mut suite, &fixtures);
    sparse_cases(&mut suite, &fixtures);
    sfm_cases(&mut suite, &fixtures);
    hsi_cases(&mut suite, &fixtures);
    raster_cases(&mut suite, &fixtures);
    prep_cases(&mut suite, &fixtures);
    densify_cases(&mut suite, &fixtures);
    mesh_cases(&mut suite, &fixtures);
    texture_cases(&mut suite, &fixtures);
    config_cases(&mut suite, &fixtures);
    run_cases(&mut suite, &fixtures);
    eval_cases(&mut suite, &fixtures);
    targets_cases(&mut suite, &fixtures);
    demo_cases(&mut suite, &fixtures);
    println!(
        "{} cases in {:.1} s",
        suite.count(),
        start.elapsed().as_secs_f64()
    );
    assert!(suite.count() >= 150, "only {} cases", suite.count());
    suite.finish();
}
