//! `sherd sparse` and `sherd sfm` from the command line: an extra image with its own camera,
//! bad input (a corrupt database, images that do not overlap) giving a clear message or a
//! valid empty model, never a panic; `sherd run --colmap-compatible` reaching the mapper.

use std::path::PathBuf;
use std::process::{Command, Output};

use sherd_sfm::model::read_model;

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn sherd(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn corrupt_database_is_refused_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("broken.db");
    std::fs::write(
        &db,
        b"this is not an sqlite file, just some bytes\n".repeat(100),
    )
    .unwrap();
    let out = sherd(&[
        "sfm".as_ref(),
        "--database".as_ref(),
        db.as_os_str(),
        "-o".as_ref(),
        dir.path().join("sparse").as_os_str(),
    ]);
    let msg = text(&out);
    assert!(!out.status.success());
    assert!(msg.contains("broken.db"), "{msg}");
    assert!(!msg.contains("panicked"), "{msg}");
    assert!(!dir.path().join("sparse/cameras.bin").exists());
}

#[test]
fn images_that_do_not_overlap_give_a_warning_and_a_valid_empty_model() {
    let Some(shared) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    // A temple view and two random textures of the same size: no verified pair.
    let temple = shared.join("data/temple_sparse_ring/templeSR0001.png");
    std::fs::copy(&temple, images.join("a.png")).unwrap();
    let mut state = 12345u32;
    for name in ["b.png", "c.png"] {
        let img = image::GrayImage::from_fn(640, 480, |_, _| {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            image::Luma([(state >> 24) as u8])
        });
        img.save(images.join(name)).unwrap();
    }
    let out_dir = dir.path().join("sparse");
    let out = sherd(&[
        "sparse".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "-o".as_ref(),
        out_dir.as_os_str(),
    ]);
    let msg = text(&out);
    assert!(out.status.success(), "{msg}");
    assert!(msg.contains("no initial image pair"), "{msg}");
    let rec = read_model(&out_dir).unwrap();
    assert_eq!(rec.num_registered_images(), 0);
    assert_eq!(rec.cameras.len(), 1);
}

/// Temple views, one of them shrunk to 3/4 and given as `--extra-image`: it registers with its
/// own camera, whose focal length comes out 3/4 of the common one.
#[test]
fn extra_image_registers_with_its_own_camera() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    let extra_name = "templeSR0006.png";
    for k in 1..=16 {
        let name = format!("templeSR{k:04}.png");
        if name != extra_name {
            std::fs::copy(data.join(&name), images.join(&name)).unwrap();
        }
    }
    let full = image::open(data.join(extra_name)).unwrap();
    let small = full.resize_exact(480, 360, image::imageops::FilterType::Triangle);
    let extra = dir.path().join(extra_name);
    small.save(&extra).unwrap();
    let out_dir = dir.path().join("sparse");
    let out = sherd(&[
        "sparse".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "--extra-image".as_ref(),
        extra.as_os_str(),
        "-o".as_ref(),
        out_dir.as_os_str(),
    ]);
    let msg = text(&out);
    assert!(out.status.success(), "{msg}");
    let rec = read_model(&out_dir).unwrap();
    assert_eq!(rec.num_registered_images(), 16, "{msg}");
    assert_eq!(rec.cameras.len(), 2);
    let camera_of = |name: &str| {
        let image = rec.images.values().find(|i| i.name == name).unwrap();
        assert!(image.registered);
        rec.cameras[&image.camera_id].camera.clone()
    };
    let (own, common) = (camera_of(extra_name), camera_of("templeSR0001.png"));
    assert_eq!((own.width, own.height), (480, 360));
    assert_eq!((common.width, common.height), (640, 480));
    // The default refines the principal point of the 15 images' camera only: one image cannot
    // tell its own from its pose.
    assert_eq!(&own.params[1..3], &[240.0, 180.0]);
    let ratio = own.params[0] / common.params[0];
    eprintln!(
        "extra image: f = {:.1}, common f = {:.1}, ratio {ratio:.4} (truth 0.75)",
        own.params[0], common.params[0]
    );
    assert!((ratio - 0.75).abs() < 0.015, "{ratio}");
    // Against the ground truth, as good as without the extra camera (COLMAP: 0.79 deg).
    let gt = sherd_sfm::model::read_middlebury(&data.join("templeSR_par.txt")).unwrap();
    let cmp = sherd_sfm::model::compare(&gt, &rec, &Default::default()).unwrap();
    eprintln!(
        "temple with extra camera: rotation mean {:.3} deg, centres mean {:.2e} of extent",
        cmp.rotation_error_deg.mean, cmp.centre_error_rel_extent.mean
    );
    assert!(cmp.rotation_error_deg.mean < 1.0);
    assert!(cmp.centre_error_rel_extent.mean < 3e-3);
}

/// `sherd run --colmap-compatible` reaches the sparse stage through the artefact's options:
/// temple maps as COLMAP maps it (13 of 16, principal point held), where the defaults register
/// all 16 and refine the point.
#[test]
fn run_colmap_compatible_maps_temple_as_colmap() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/temple_sparse_ring");
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("temple/images");
    std::fs::create_dir_all(&images).unwrap();
    for k in 1..=16 {
        let name = format!("templeSR{k:04}.png");
        std::fs::copy(data.join(&name), images.join(&name)).unwrap();
    }
    let out_dir = dir.path().join("out");
    let out = sherd(&[
        "run".as_ref(),
        dir.path().join("temple").as_os_str(),
        "-o".as_ref(),
        out_dir.as_os_str(),
        "--last-stage".as_ref(),
        "02_sparse".as_ref(),
        "--colmap-compatible".as_ref(),
    ]);
    let msg = text(&out);
    assert!(out.status.success(), "{msg}");
    let rec = read_model(&out_dir.join("02_sparse/model")).unwrap();
    assert_eq!(rec.num_registered_images(), 13, "{msg}");
    let camera = &rec.cameras.values().next().unwrap().camera;
    assert_eq!(&camera.params[1..3], &[320.0, 240.0]);
}
