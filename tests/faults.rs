//! Faults on every writer and bad sizes before every large allocation (issue 21): each case
//! runs the `sherd` binary and asserts no panic or abort, a non-zero exit with a message that
//! says what happened and names the path, and nothing under a final output name.
//!
//! - Disk full: a small tmpfs mounted for the test where it can be (root), and otherwise (and
//!   also) the atomic writer's injected fault (`SHERD_FAULT_DISK_FULL_AFTER=N` bytes).
//! - Sizes: cameras and images over the size guard's limit, huge `--scale`, `--dilate`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod support;
use support::tiny_artefact;

/// Inputs shared by the cases: a tiny artefact run through `sherd run`, a database, a cube.
struct Fixture {
    root: PathBuf,
}

impl Fixture {
    fn artefact(&self) -> PathBuf {
        self.root.join("art")
    }
    fn images(&self) -> PathBuf {
        self.root.join("art/images")
    }
    fn run(&self) -> PathBuf {
        self.root.join("run")
    }
    fn model(&self) -> PathBuf {
        self.root.join("run/02_sparse/model")
    }
    fn mesh(&self) -> PathBuf {
        self.root.join("run/06_mesh/mesh.ply")
    }
    fn cloud(&self) -> PathBuf {
        self.root.join("run/05_densify/fused.ply")
    }
    fn database(&self) -> PathBuf {
        self.root.join("db/database.db")
    }
    fn cube(&self) -> PathBuf {
        self.root.join("cube/cube.hdr")
    }
}

fn sherd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sherd"));
    c.args(["--threads", "2"]);
    c
}

fn ok(out: Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let root = tempfile::tempdir().unwrap().keep();
        let art = root.join("art");
        let (config, _) = tiny_artefact(&art);
        std::fs::write(art.join("sherd.toml"), toml::to_string(&config).unwrap()).unwrap();
        let f = Fixture { root };
        ok(
            sherd()
                .arg("run")
                .arg(&art)
                .arg("-o")
                .arg(f.run())
                .output()
                .unwrap(),
            "fixture run",
        );
        std::fs::create_dir_all(f.root.join("db")).unwrap();
        ok(
            sherd()
                .arg("features")
                .arg("--images")
                .arg(f.images())
                .arg("--database")
                .arg(f.database())
                .output()
                .unwrap(),
            "fixture features",
        );
        ok(
            sherd()
                .arg("match")
                .arg("--database")
                .arg(f.database())
                .output()
                .unwrap(),
            "fixture match",
        );
        let spec = sherd_segment::synthetic::SyntheticSpec {
            lines: 64,
            samples: 64,
            bands: 32,
            seed: 5,
            ..Default::default()
        };
        let cube_dir = f.root.join("cube");
        std::fs::create_dir_all(&cube_dir).unwrap();
        sherd_segment::synthetic::generate(&spec)
            .write_files(
                &cube_dir.join("cube.hdr"),
                &cube_dir.join("cube.raw"),
                &cube_dir.join("mask.png"),
            )
            .unwrap();
        f
    })
}

/// A command that writes outputs: how to run it with its outputs under `out`.
struct Writer {
    label: &'static str,
    /// Builds the command; `out` is the folder the outputs go to (created, empty).
    command: fn(&Fixture, &Path) -> Command,
    /// Puts the command's own inputs inside `out` first (false: they do not fit).
    prepare: Option<fn(&Fixture, &Path) -> bool>,
    /// A slow command: fewer fault points.
    heavy: bool,
}

fn writers() -> Vec<Writer> {
    vec![
        Writer {
            label: "hsi rgb",
            command: |f, out| {
                let mut c = sherd();
                c.args(["hsi", "rgb", "--cube"])
                    .arg(f.cube())
                    .arg("-o")
                    .arg(out.join("rgb.png"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "hsi cluster",
            command: |f, out| {
                let mut c = sherd();
                c.args(["hsi", "cluster", "--auto-mask", "--cube"])
                    .arg(f.cube())
                    .arg("-o")
                    .arg(out.join("clusters"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "model convert txt",
            command: |f, out| {
                let mut c = sherd();
                c.args(["model", "convert"])
                    .arg(f.model())
                    .args(["--output-type", "txt", "-o"])
                    .arg(out.join("model"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "model convert bin",
            command: |f, out| {
                let mut c = sherd();
                c.args(["model", "convert"])
                    .arg(f.model())
                    .args(["--output-type", "bin", "-o"])
                    .arg(out.join("model"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "raster depth",
            command: |f, out| {
                let mut c = sherd();
                c.args(["raster", "depth", "--mesh"])
                    .arg(f.mesh())
                    .arg("--model")
                    .arg(f.model())
                    .arg("-o")
                    .arg(out.join("depth"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "raster mask",
            command: |f, out| {
                let mut c = sherd();
                c.args(["raster", "mask", "--mesh"])
                    .arg(f.mesh())
                    .arg("--model")
                    .arg(f.model())
                    .arg("-o")
                    .arg(out.join("mask"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "undistort",
            command: |f, out| {
                let mut c = sherd();
                c.arg("undistort")
                    .arg("--model")
                    .arg(f.model())
                    .arg("--images")
                    .arg(f.images())
                    .arg("-o")
                    .arg(out.join("undistorted"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "masks",
            command: |f, out| {
                let mut c = sherd();
                c.arg("masks")
                    .arg("--model")
                    .arg(f.model())
                    .arg("-o")
                    .arg(out.join("masks"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "mesh",
            command: |f, out| {
                let mut c = sherd();
                c.arg("mesh")
                    .arg("--input")
                    .arg(f.cloud())
                    .args(["--depth", "6", "-o"])
                    .arg(out.join("mesh.ply"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "texture",
            command: |f, out| {
                let mut c = sherd();
                c.arg("texture")
                    .arg("--mesh")
                    .arg(f.mesh())
                    .arg("--model")
                    .arg(f.model())
                    .arg("--images")
                    .arg(f.images())
                    .args(["--resolution-level", "1", "-o"])
                    .arg(out.join("textured.glb"));
                c
            },
            prepare: None,
            heavy: true,
        },
        Writer {
            label: "densify",
            command: |f, out| {
                let mut c = sherd();
                c.arg("densify")
                    .arg("--model")
                    .arg(f.model())
                    .arg("--images")
                    .arg(f.images())
                    .args(["--resolution-level", "1", "--num-views", "3"])
                    .args(["--coarse-iterations", "2", "-o"])
                    .arg(out.join("dense.ply"));
                c
            },
            prepare: None,
            heavy: true,
        },
        Writer {
            label: "sparse",
            command: |f, out| {
                let mut c = sherd();
                c.arg("sparse")
                    .arg("--images")
                    .arg(f.images())
                    .arg("-o")
                    .arg(out.join("sparse"));
                c
            },
            prepare: None,
            heavy: true,
        },
        Writer {
            label: "features",
            command: |f, out| {
                let mut c = sherd();
                c.arg("features")
                    .arg("--images")
                    .arg(f.images())
                    .arg("--database")
                    .arg(out.join("fresh.db"));
                c
            },
            prepare: None,
            heavy: false,
        },
        Writer {
            label: "match",
            command: |_, out| {
                let mut c = sherd();
                c.arg("match")
                    .arg("--database")
                    .arg(out.join("database.db"));
                c
            },
            // The database to update lives on the full disk.
            prepare: Some(|f, out| std::fs::copy(f.database(), out.join("database.db")).is_ok()),
            heavy: false,
        },
        Writer {
            label: "run",
            command: |f, out| {
                let mut c = sherd();
                c.arg("run")
                    .arg(f.artefact())
                    .arg("-o")
                    .arg(out.join("run"));
                c
            },
            prepare: None,
            heavy: true,
        },
    ]
}

/// Every file under `dir` with its size (names relative to `dir`).
fn files(dir: &Path) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0)));
            }
        }
    }
    out.sort();
    out
}

/// What a failing case must satisfy; `Ok(true)` when the fault triggered, `Ok(false)` when the
/// command had room enough and succeeded.
fn judge(label: &str, out: &Output, dir: &Path, before: &[(String, u64)]) -> Result<bool, String> {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code();
    if stderr.contains("panicked at") || code.is_none() || code == Some(101) || code == Some(134) {
        return Err(format!("{label}: panic or abort ({code:?}): {stderr}"));
    }
    let after = files(dir);
    if out.status.success() {
        return Ok(false);
    }
    if !stderr.contains("disk full") {
        return Err(format!("{label}: no 'disk full' in: {stderr}"));
    }
    if !stderr.contains(&dir.display().to_string()) {
        return Err(format!(
            "{label}: the output path is not named in: {stderr}"
        ));
    }
    // `sherd run` keeps the stages it finished (that is its resume) and the failed stage's
    // hidden partial folder; neither is a final name of unfinished work.
    let committed = |rel: &str| {
        let mut parts = rel.split('/');
        let (top, stage) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
        top == "run"
            && (stage.starts_with('.') || dir.join(top).join(stage).join("stage.json").is_file())
    };
    let new: Vec<&(String, u64)> = after
        .iter()
        .filter(|f| !before.contains(f) && !committed(&f.0))
        .collect();
    if !new.is_empty() {
        return Err(format!("{label}: left {new:?} after failing: {stderr}"));
    }
    Ok(true)
}

fn try_mount_tmpfs(dir: &Path, bytes: u64) -> bool {
    std::fs::create_dir_all(dir).unwrap();
    Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
        .arg(dir)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn unmount(dir: &Path) {
    let _ = Command::new("umount").arg(dir).status();
}

#[test]
fn disk_full_on_every_writer() {
    let f = fixture();
    let work = tempfile::tempdir().unwrap();
    let mut triggered = 0usize;
    let mut succeeded = Vec::new();
    let mut failures = Vec::new();
    // Injected: the writer fails once the process has written this many bytes through it.
    let budgets = [0u64, 1, 5_000, 200_000];
    for w in writers() {
        let budgets = if w.heavy {
            &budgets[1..3]
        } else {
            &budgets[..]
        };
        for (k, budget) in budgets.iter().enumerate() {
            let label = format!("{} (injected after {budget} B)", w.label);
            let dir = work
                .path()
                .join(format!("{}_{k}", w.label.replace(' ', "_")));
            std::fs::create_dir_all(&dir).unwrap();
            if let Some(p) = w.prepare {
                assert!(p(f, &dir), "{label}: cannot prepare");
            }
            let before = files(&dir);
            let out = (w.command)(f, &dir)
                .env("SHERD_FAULT_DISK_FULL_AFTER", budget.to_string())
                .output()
                .unwrap();
            match judge(&label, &out, &dir, &before) {
                Ok(true) => triggered += 1,
                Ok(false) => succeeded.push(label),
                Err(e) => failures.push(e),
            }
        }
    }
    // Real: a tmpfs too small for the outputs (root only).
    let mut mounted = false;
    for w in writers() {
        // `match` needs its database (about 800 KB) on the small disk, and room for a copy.
        let sizes: &[u64] = match (w.heavy, w.prepare.is_some()) {
            (_, true) => &[1 << 20, 1200 << 10],
            (true, false) => &[16 << 10],
            (false, false) => &[16 << 10, 256 << 10],
        };
        for (k, size) in sizes.iter().enumerate() {
            let label = format!("{} (tmpfs of {} KiB)", w.label, size >> 10);
            let dir = work
                .path()
                .join(format!("tmpfs_{}_{k}", w.label.replace(' ', "_")));
            if !try_mount_tmpfs(&dir, *size) {
                break;
            }
            mounted = true;
            if w.prepare.is_some_and(|p| !p(f, &dir)) {
                // The input alone does not fit: the command's own copy is tested elsewhere.
                unmount(&dir);
                continue;
            }
            let before = files(&dir);
            let out = (w.command)(f, &dir).output().unwrap();
            let verdict = judge(&label, &out, &dir, &before);
            unmount(&dir);
            match verdict {
                Ok(true) => triggered += 1,
                Ok(false) => succeeded.push(label),
                Err(e) => failures.push(e),
            }
        }
    }
    println!(
        "disk-full cases: {triggered} faults handled, {} ran to the end (room enough), {} failed; \
         tmpfs mounted: {mounted}",
        succeeded.len(),
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    // Without root (no tmpfs) only the injected faults run.
    let least = if mounted { 40 } else { 20 };
    assert!(triggered >= least, "only {triggered} faults triggered");
}

/// A hostile input and the command that meets it.
struct SizeCase {
    label: String,
    args: Vec<std::ffi::OsString>,
    /// What stderr must name (the file, or the option).
    names: String,
    /// Expected to succeed (a huge but harmless value), else to fail with the size named.
    succeeds: bool,
}

fn os(parts: &[&dyn AsRef<std::ffi::OsStr>]) -> Vec<std::ffi::OsString> {
    parts.iter().map(|p| p.as_ref().to_os_string()).collect()
}

/// A COLMAP text model whose one camera is `w x h` (two images, no points).
fn model_with_camera(dir: &Path, w: u64, h: u64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("cameras.txt"),
        format!("1 PINHOLE {w} {h} 1000 1000 {} {}\n", w / 2, h / 2),
    )
    .unwrap();
    std::fs::write(
        dir.join("images.txt"),
        "1 1 0 0 0 0 0 2 1 el00_az000.png\n\n2 1 0 0 0 -0.1 0 2 1 el00_az001.png\n\n",
    )
    .unwrap();
    std::fs::write(dir.join("points3D.txt"), "").unwrap();
    dir.to_path_buf()
}

fn size_cases(f: &Fixture, work: &Path) -> Vec<SizeCase> {
    let mut cases = Vec::new();
    let out = work.join("out");
    // Cameras over the limit, in a COLMAP model, for every command that reads a model.
    for (w, h) in [
        (100_000u64, 100_000u64),
        (20_000, 20_000),
        (4_294_967_295, 2),
    ] {
        let model = model_with_camera(&work.join(format!("model_{w}x{h}")), w, h);
        let cameras = model.join("cameras.txt").display().to_string();
        let m = &model;
        let o = &out;
        let img = f.images();
        let mesh = f.mesh();
        for (cmd, args) in [
            ("model info", os(&[&"model", &"info", m])),
            (
                "model convert",
                os(&[&"model", &"convert", m, &"--output-type", &"bin", &"-o", o]),
            ),
            (
                "raster depth",
                os(&[
                    &"raster", &"depth", &"--mesh", &mesh, &"--model", m, &"-o", o,
                ]),
            ),
            (
                "raster mask",
                os(&[
                    &"raster", &"mask", &"--mesh", &mesh, &"--model", m, &"-o", o,
                ]),
            ),
            (
                "raster facebuffer",
                os(&[
                    &"raster",
                    &"facebuffer",
                    &"--mesh",
                    &mesh,
                    &"--model",
                    m,
                    &"-o",
                    o,
                ]),
            ),
            ("masks", os(&[&"masks", &"--model", m, &"-o", o])),
            (
                "undistort",
                os(&[&"undistort", &"--model", m, &"--images", &img, &"-o", o]),
            ),
            (
                "densify",
                os(&[
                    &"densify",
                    &"--model",
                    m,
                    &"--images",
                    &img,
                    &"-o",
                    &o.join("d.ply"),
                ]),
            ),
            (
                "texture",
                os(&[
                    &"texture",
                    &"--mesh",
                    &mesh,
                    &"--model",
                    m,
                    &"--images",
                    &img,
                    &"-o",
                    &o.join("t.glb"),
                ]),
            ),
            (
                "targets",
                os(&[
                    &"targets",
                    &"--mesh",
                    &mesh,
                    &"--model",
                    m,
                    &"--image",
                    &"el00_az000.png",
                    &"--units-per-cm",
                    &"100",
                    &"-o",
                    o,
                ]),
            ),
        ] {
            cases.push(SizeCase {
                label: format!("{cmd}: camera {w}x{h}"),
                args,
                names: cameras.clone(),
                succeeds: false,
            });
        }
    }
    // Cameras over the limit in a camera JSON.
    for (w, h) in [(100_000u32, 100_000u32), (65_535, 65_535)] {
        let json = work.join(format!("camera_{w}.json"));
        std::fs::write(
            &json,
            format!(
                r#"{{"model":"PINHOLE","width":{w},"height":{h},"params":[1000,1000,{},{}],
                   "cam_from_world":{{"rotation_wxyz":[1,0,0,0],"translation":[0,0,2]}}}}"#,
                w / 2,
                h / 2
            ),
        )
        .unwrap();
        for kind in ["depth", "mask", "facebuffer"] {
            cases.push(SizeCase {
                label: format!("raster {kind}: camera JSON {w}x{h}"),
                args: os(&[
                    &"raster",
                    &kind,
                    &"--mesh",
                    &f.mesh(),
                    &"--camera-json",
                    &json,
                    &"-o",
                    &out,
                ]),
                names: json.display().to_string(),
                succeeds: false,
            });
        }
    }
    // Options that size a buffer.
    for scale in ["100000", "1e30", "inf", "NaN", "0", "-1"] {
        for kind in ["depth", "mask"] {
            cases.push(SizeCase {
                label: format!("raster {kind} --scale {scale}"),
                args: os(&[
                    &"raster",
                    &kind,
                    &"--mesh",
                    &f.mesh(),
                    &"--model",
                    &f.model(),
                    &format!("--scale={scale}"),
                    &"-o",
                    &out,
                ]),
                names: if scale == "100000" {
                    "limit".into()
                } else {
                    "scale".into()
                },
                succeeds: false,
            });
        }
    }
    // A disk wider than the image: harmless, must not size anything by the radius.
    for dilate in ["4000000000", "4294967295"] {
        cases.push(SizeCase {
            label: format!("raster mask --dilate {dilate}"),
            args: os(&[
                &"raster",
                &"mask",
                &"--mesh",
                &f.mesh(),
                &"--model",
                &f.model(),
                &"--dilate",
                &dilate,
                &"-o",
                &work.join(format!("dilated_{dilate}")),
            ]),
            names: String::new(),
            succeeds: true,
        });
    }
    // Photos whose header claims more pixels than the limit (a few hundred bytes each).
    for (w, h) in [
        (16_000u32, 16_000u32),
        (100_000, 100_000),
        (1, 4_000_000_000),
    ] {
        let photos = work.join(format!("photos_{w}x{h}"));
        std::fs::create_dir_all(&photos).unwrap();
        for entry in std::fs::read_dir(f.images()).unwrap() {
            let p = entry.unwrap().path();
            std::fs::copy(&p, photos.join(p.file_name().unwrap())).unwrap();
        }
        let liar = photos.join("el00_az000.png");
        std::fs::write(&liar, sherd_io::fault::png_claiming(w, h)).unwrap();
        let db = work.join(format!("liar_{w}.db"));
        // features and sparse skip an unreadable photo, naming it, as COLMAP does; the others
        // need every photo of the model and refuse.
        for (cmd, args) in [
            (
                "features",
                os(&[&"features", &"--images", &photos, &"--database", &db]),
            ),
            (
                "sparse",
                os(&[&"sparse", &"--images", &photos, &"-o", &out]),
            ),
            (
                "undistort",
                os(&[
                    &"undistort",
                    &"--model",
                    &f.model(),
                    &"--images",
                    &photos,
                    &"-o",
                    &out,
                ]),
            ),
            (
                "texture",
                os(&[
                    &"texture",
                    &"--mesh",
                    &f.mesh(),
                    &"--model",
                    &f.model(),
                    &"--images",
                    &photos,
                    &"-o",
                    &out.join("t.glb"),
                ]),
            ),
            (
                "densify",
                os(&[
                    &"densify",
                    &"--model",
                    &f.model(),
                    &"--images",
                    &photos,
                    &"-o",
                    &out.join("d.ply"),
                ]),
            ),
        ] {
            cases.push(SizeCase {
                label: format!("{cmd}: photo header {w}x{h}"),
                args,
                names: liar.display().to_string(),
                succeeds: matches!(cmd, "features" | "sparse"),
            });
        }
    }
    // The limit itself: zero is refused; raising it lets the lying header through to the decoder,
    // which then refuses the truncated data (still naming the file).
    let photos = work.join("photos_16000x16000");
    cases.push(SizeCase {
        label: "--max-image-pixels 0".into(),
        args: os(&[
            &"--max-image-pixels",
            &"0",
            &"features",
            &"--images",
            &photos,
            &"--database",
            &work.join("zero.db"),
        ]),
        names: "--max-image-pixels".into(),
        succeeds: false,
    });
    cases.push(SizeCase {
        label: "undistort with --max-image-pixels raised".into(),
        args: os(&[
            &"--max-image-pixels",
            &"300000000",
            &"undistort",
            &"--model",
            &f.model(),
            &"--images",
            &photos,
            &"-o",
            &out,
        ]),
        names: photos.join("el00_az000.png").display().to_string(),
        succeeds: false,
    });
    // ENVI headers that claim huge cubes over a small data file.
    for (lines, samples, bands) in [
        (100_000u64, 100_000u64, 204u64),
        (512, 512, 1 << 40),
        (1 << 62, 4, 4),
    ] {
        let dir = work.join(format!("cube_{lines}_{samples}_{bands}"));
        std::fs::create_dir_all(&dir).unwrap();
        let hdr = dir.join("cube.hdr");
        std::fs::write(
            &hdr,
            format!(
                "ENVI\nsamples = {samples}\nlines = {lines}\nbands = {bands}\nheader offset = 0\n\
                 file type = ENVI Standard\ndata type = 12\ninterleave = bil\nbyte order = 0\n"
            ),
        )
        .unwrap();
        std::fs::write(dir.join("cube.raw"), vec![0u8; 4096]).unwrap();
        for (cmd, args) in [
            ("hsi info", os(&[&"hsi", &"info", &"--cube", &hdr])),
            (
                "hsi rgb",
                os(&[&"hsi", &"rgb", &"--cube", &hdr, &"-o", &out.join("rgb.png")]),
            ),
            (
                "hsi cluster",
                os(&[&"hsi", &"cluster", &"--cube", &hdr, &"-o", &out]),
            ),
        ] {
            cases.push(SizeCase {
                label: format!("{cmd}: ENVI {lines}x{samples}x{bands}"),
                args,
                names: "cube".into(),
                succeeds: false,
            });
        }
    }
    cases
}

#[test]
fn sizes_over_the_limits_are_refused_before_allocating() {
    let f = fixture();
    let work = tempfile::tempdir().unwrap();
    let cases = size_cases(f, work.path());
    let mut failures = Vec::new();
    for case in &cases {
        // Each case starts with no output folder.
        let _ = std::fs::remove_dir_all(work.path().join("out"));
        let t0 = std::time::Instant::now();
        let out = sherd().args(&case.args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        let seconds = t0.elapsed().as_secs_f64();
        let problem = if stderr.contains("panicked at") || code.is_none() || code == Some(101) {
            Some(format!("panic or abort ({code:?})"))
        } else if case.succeeds != out.status.success() {
            Some(format!("exit {code:?}"))
        } else if !stderr.contains(&case.names) {
            Some(format!("'{}' not named", case.names))
        } else if !case.succeeds
            && work.path().join("out").exists()
            && !files(&work.path().join("out")).is_empty()
        {
            Some(format!("left {:?}", files(&work.path().join("out"))))
        } else if seconds > 60.0 {
            Some(format!("took {seconds:.0} s"))
        } else {
            None
        };
        if let Some(p) = problem {
            failures.push(format!("{}: {p}: {stderr}", case.label));
        }
    }
    println!("size cases: {}, failed {}", cases.len(), failures.len());
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
