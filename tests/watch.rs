//! `sherd watch` on the demo's small capture (2 rings of 12 photos + the HSI capture), the
//! photos copied into the watched folder one by one while it runs: the model grows as they
//! arrive and ends as the batch run's (rotations compared after alignment); a kill -9 in the
//! middle of the capture and a restart lose no photo and redo no photo's work; bad input (a
//! half-written photo, files that are no photos, a corrupt JPEG, a photo of another size) is
//! handled as the docs say, and a photo replaced by new content is taken again.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use sherd::sfm::model::{compare, read_model, CompareOptions, Reconstruction};

mod support;

/// The small demo capture, written once per test binary.
fn capture() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        support::small_demo_capture(dir.path());
        dir
    })
    .path()
}

fn photos() -> Vec<PathBuf> {
    let mut p: Vec<PathBuf> = std::fs::read_dir(capture().join("artefact/images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    p.sort();
    p
}

/// An empty artefact folder with the capture's HSI files (photos are copied in later).
fn live_artefact(root: &Path) -> PathBuf {
    let live = root.join("artefact");
    std::fs::create_dir_all(live.join("images")).unwrap();
    copy_dir(&capture().join("artefact/hsi"), &live.join("hsi"));
    live
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &target);
        } else {
            std::fs::copy(&p, target).unwrap();
        }
    }
}

/// Copies a photo in as a camera tool does: a hidden name, then a rename into place.
fn drop_photo(live: &Path, photo: &Path) {
    let name = photo.file_name().unwrap().to_string_lossy().into_owned();
    let tmp = live.join("images").join(format!(".{name}.part"));
    std::fs::copy(photo, &tmp).unwrap();
    std::fs::rename(&tmp, live.join("images").join(name)).unwrap();
}

fn start_watch(live: &Path, out: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "watch"])
        .arg(live)
        .arg("-o")
        .arg(out)
        .args(["--sparse-only", "--settle", "0.3", "--poll", "0.05"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sherd watch starts")
}

fn finish(child: Child) -> (String, String) {
    let out = child.wait_with_output().expect("sherd watch ends");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "sherd watch failed:\n{stderr}");
    (String::from_utf8_lossy(&out.stdout).into_owned(), stderr)
}

fn status(out: &Path) -> Option<serde_json::Value> {
    let bytes = std::fs::read(out.join("watch/status.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// Photos taken and registered, the HSI image (its own "ring") left out.
fn photo_counts(s: &serde_json::Value) -> (u64, u64) {
    let rings = s["rings"].as_array().unwrap();
    let photos = rings.iter().filter(|r| r["ring"] != "hsi");
    photos.fold((0, 0), |(p, r), ring| {
        (
            p + ring["photos"].as_u64().unwrap(),
            r + ring["registered"].as_u64().unwrap(),
        )
    })
}

/// Waits until the watch has taken `n` photos (or fails after two minutes).
fn wait_for_photos(out: &Path, n: u64) {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(120) {
        if status(out).is_some_and(|s| photo_counts(&s).0 >= n) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the watch did not take {n} photos: {:?}", status(out));
}

fn model(out: &Path) -> Reconstruction {
    read_model(&out.join("02_sparse/model")).expect("the sparse model")
}

fn rotation_difference(a: &Reconstruction, b: &Reconstruction) -> f64 {
    compare(a, b, &CompareOptions::default())
        .expect("models compare")
        .rotation_error_deg
        .mean
}

fn batch_model(live: &Path, root: &Path) -> Reconstruction {
    let out = root.join("batch");
    let run = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "run"])
        .arg(live)
        .arg("-o")
        .arg(&out)
        .args(["--last-stage", "02_sparse"])
        .output()
        .expect("sherd run");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        !out.join("03_undistort").exists(),
        "--last-stage stops after 02"
    );
    model(&out)
}

#[test]
fn the_model_grows_as_photos_arrive_and_ends_as_the_batch_model() {
    let root = tempfile::tempdir().unwrap();
    let live = live_artefact(root.path());
    let out = root.path().join("out");
    let child = start_watch(&live, &out, &["--json"]);
    let photos = photos();
    for (k, p) in photos.iter().enumerate() {
        drop_photo(&live, p);
        // Each photo is in the model before the next arrives (from the third on; the first
        // pair waits for an angle wide enough).
        wait_for_photos(&out, k as u64 + 1);
        let s = status(&out).unwrap();
        if k >= 2 {
            assert_eq!(photo_counts(&s).1, k as u64 + 1, "{s}");
        }
    }
    std::fs::write(live.join("images/capture.done"), b"").unwrap();
    let (stdout, stderr) = finish(child);
    let summary: serde_json::Value = serde_json::from_str(&stdout).expect("JSON summary");
    assert_eq!(summary["watch"]["photos"].as_u64(), Some(24), "{stderr}");
    assert_eq!(summary["watch"]["end"], "Marker");
    let watched = model(&out);
    // 24 photos and the HSI image, all registered; the HSI image with its own camera.
    assert_eq!(watched.images.len(), 25);
    assert_eq!(watched.num_registered_images(), 25, "{stderr}");
    assert_eq!(watched.cameras.len(), 2);
    let truth = read_model(&capture().join("artefact/truth/sparse")).unwrap();
    let batch = batch_model(&live, root.path());
    let (to_truth, batch_to_truth) = (
        rotation_difference(&truth, &watched),
        rotation_difference(&truth, &batch),
    );
    let to_batch = rotation_difference(&batch, &watched);
    eprintln!(
        "rotation: watch vs truth {to_truth:.3} deg, batch vs truth {batch_to_truth:.3}, watch vs batch {to_batch:.3}"
    );
    // As close to the truth as the batch model; the two differ by about what either differs
    // from the truth on this small, shallow capture (0.11 deg here; on the 192-photo demo the
    // acquisition benchmark measures 0.034 deg).
    assert!(
        to_truth <= batch_to_truth + 0.05,
        "{to_truth} vs {batch_to_truth}"
    );
    assert!(to_batch < 0.25, "{to_batch}");
    // The status says it is done, with every ring complete.
    let s = status(&out).unwrap();
    assert_eq!(s["state"], "done");
    for ring in s["rings"].as_array().unwrap() {
        assert_eq!(ring["photos"], ring["registered"], "{ring}");
    }
    // A later `sherd run` reuses the watched sparse stage.
    let rerun = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .arg("run")
        .arg(&live)
        .arg("-o")
        .arg(&out)
        .args(["--last-stage", "02_sparse", "--json"])
        .output()
        .unwrap();
    let summary: serde_json::Value = serde_json::from_slice(&rerun.stdout).expect("JSON");
    let stages = summary["stages"].as_array().unwrap();
    let sparse = stages.iter().find(|s| s["stage"] == "02_sparse").unwrap();
    assert_eq!(sparse["status"], "reused", "{summary}");
}

#[test]
fn a_watch_killed_mid_capture_resumes_without_losing_or_redoing_a_photo() {
    let root = tempfile::tempdir().unwrap();
    let live = live_artefact(root.path());
    let out = root.path().join("out");
    let photos = photos();
    let mut child = start_watch(&live, &out, &[]);
    for p in &photos[..12] {
        drop_photo(&live, p);
    }
    wait_for_photos(&out, 12);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let child = start_watch(&live, &out, &[]);
    for p in &photos[12..] {
        drop_photo(&live, p);
    }
    wait_for_photos(&out, 24);
    std::fs::write(live.join("images/capture.done"), b"").unwrap();
    let (_, stderr) = finish(child);
    // The restart took only the twelve new photos (one line each).
    for (k, p) in photos.iter().enumerate() {
        let name = p.file_name().unwrap().to_string_lossy();
        let taken = stderr.contains(&format!("watch: {name}: "));
        assert_eq!(taken, k >= 12, "{name} in:\n{stderr}");
    }
    let m = model(&out);
    assert_eq!(m.num_registered_images(), 25, "{stderr}");
}

#[test]
fn bad_input_is_skipped_named_or_waited_for() {
    let root = tempfile::tempdir().unwrap();
    let live = live_artefact(root.path());
    let out = root.path().join("out");
    let photos = photos();
    let child = start_watch(&live, &out, &[]);
    let images = live.join("images");
    // Not photos: ignored.
    std::fs::write(images.join("notes.txt"), b"turntable at 15 deg").unwrap();
    std::fs::write(images.join(".hidden.jpg"), b"not yet").unwrap();
    for p in &photos[..6] {
        drop_photo(&live, p);
    }
    // A photo written in two halves within the settle time: read once, complete.
    let bytes = std::fs::read(&photos[6]).unwrap();
    let name6 = photos[6]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    std::fs::write(images.join(&name6), &bytes[..bytes.len() / 2]).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    std::fs::write(images.join(&name6), &bytes).unwrap();
    // A corrupt JPEG: reported and skipped.
    std::fs::write(images.join("el00_az500.jpg"), b"\xFF\xD8\xFF\xE0 broken").unwrap();
    // A photo of another size: its own camera.
    let other = image::open(&photos[7]).unwrap().resize_exact(
        400,
        300,
        image::imageops::FilterType::Triangle,
    );
    let name7 = photos[7]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    other.save(images.join(format!(".{name7}"))).unwrap();
    std::fs::rename(images.join(format!(".{name7}")), images.join(&name7)).unwrap();
    for p in &photos[8..13] {
        drop_photo(&live, p);
    }
    wait_for_photos(&out, 13);
    // A photo replaced by new content under its name (one pixel changed): taken again.
    let name3 = photos[3]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let mut changed = image::open(&photos[3]).unwrap().to_rgb8();
    let p = changed.get_pixel_mut(10, 10);
    p.0[0] = p.0[0].wrapping_add(40);
    changed.save(images.join(format!(".{name3}"))).unwrap();
    std::fs::rename(images.join(format!(".{name3}")), images.join(&name3)).unwrap();
    let start = Instant::now();
    while status(&out).is_none_or(|s| s["last_photo"] != name3.as_str()) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the replaced photo was not taken"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::fs::write(live.join("capture.done"), b"").unwrap();
    let (_, stderr) = finish(child);
    assert_eq!(
        stderr.matches(&format!("watch: {name3}: ")).count(),
        2,
        "taken once, then again after the replacement:\n{stderr}"
    );
    assert!(
        stderr.contains(&format!("watch: {name3}: registered")),
        "{stderr}"
    );
    assert!(
        stderr.contains("el00_az500.jpg: skipped"),
        "the corrupt photo is named:\n{stderr}"
    );
    assert!(!stderr.contains("notes.txt") && !stderr.contains(".hidden.jpg"));
    assert!(
        !stderr.contains(&format!("{name6}: skipped")),
        "the photo written in halves was read complete:\n{stderr}"
    );
    let s = status(&out).unwrap();
    let failed = s["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1, "{s}");
    assert_eq!(failed[0]["name"], "el00_az500.jpg");
    let m = model(&out);
    let resized = m.image_by_name(&name7).expect("the resized photo");
    let common = m.image_by_name(&name6).unwrap();
    assert_ne!(resized.camera_id, common.camera_id, "its own camera");
    assert_eq!(m.cameras[&resized.camera_id].camera.width, 400);
    // 13 photos and the HSI image; the resized one registers with its own camera.
    assert_eq!(m.images.len(), 14, "{stderr}");
    assert!(m.num_registered_images() >= 13, "{stderr}");
}

#[test]
fn a_finished_session_reopens_with_every_pair_and_photo_it_stored() {
    use sherd::pipeline::run::{sparse_options, RunConfig};
    use sherd::pipeline::sparse::{default_camera, SparseImage};
    use sherd::pipeline::watch::WatchSession;
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("watch");
    let photos = photos();
    let (w, h) = image::image_dimensions(&photos[0]).unwrap();
    let camera = default_camera(w, h);
    let opts = sparse_options(&RunConfig::default(), false);
    let control = sherd_io::Control::default();
    let mut session = WatchSession::open(&dir, &camera, &opts, &control).unwrap();
    for p in &photos {
        session
            .add(&SparseImage::from_path(p), p, &control)
            .unwrap();
    }
    let finished = session.finish(&control).unwrap();
    let pairs = session.pair_counts();
    assert_eq!(finished.num_registered_images(), 24);
    drop(session);
    // Reopened: the photos, every tested and verified pair (those the finish added too) and
    // the model, from disk alone.
    let reopened = WatchSession::open(&dir, &camera, &opts, &control).unwrap();
    assert_eq!(reopened.photos().len(), 24);
    assert_eq!(reopened.pair_counts(), pairs);
    assert_eq!(reopened.model().num_registered_images(), 24);
    for p in &photos {
        let name = p.file_name().unwrap().to_string_lossy();
        assert!(reopened.is_known(&name, p), "{name}");
    }
    // Another camera is refused, naming the session's database.
    let other = default_camera(w / 2, h / 2);
    let err = WatchSession::open(&dir, &other, &opts, &control)
        .err()
        .expect("refused");
    assert!(format!("{err:#}").contains("database.db"), "{err:#}");
}
