//! Every subcommand and documented option of the README's command-line section that no other
//! test runs, run once on tiny synthetic inputs (the fixtures of `tests/hostile`): it must
//! succeed and write what it says. `--help` of every subcommand is run too.

#[path = "hostile/fixtures.rs"]
mod fixtures;

use std::ffi::OsString;
use std::path::Path;
use std::process::Command;

use fixtures::*;

/// Runs `sherd ARGS`; returns stdout, or the failure with its stderr.
fn run(label: &str, args: &[OsString]) -> Result<String, String> {
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(args)
        .env("SHERD_QUIET", "1")
        .output()
        .map_err(|e| format!("[{label}] cannot start sherd: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "[{label}] sherd {:?} failed ({:?}): {}",
            args,
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

macro_rules! a {
    ($($x:expr),* $(,)?) => {{
        let v: Vec<OsString> = vec![$(OsString::from($x)),*];
        v
    }};
}

/// Runs each (label, args, files that must exist afterwards) and reports every failure.
struct Smoke {
    failures: Vec<String>,
    count: usize,
}

impl Smoke {
    fn check(&mut self, label: &str, args: Vec<OsString>, outputs: &[&Path]) -> String {
        self.count += 1;
        match run(label, &args) {
            Ok(stdout) => {
                for o in outputs {
                    if !o.exists() {
                        self.failures
                            .push(format!("[{label}] {} was not written", o.display()));
                    }
                }
                stdout
            }
            Err(e) => {
                self.failures.push(e);
                String::new()
            }
        }
    }
}

const SUBCOMMANDS: &[&[&str]] = &[
    &["raster", "depth"],
    &["raster", "mask"],
    &["raster", "facebuffer"],
    &["model", "info"],
    &["model", "convert"],
    &["model", "compare"],
    &["features"],
    &["match"],
    &["sparse"],
    &["sfm"],
    &["hsi", "info"],
    &["hsi", "rgb"],
    &["hsi", "cluster"],
    &["densify"],
    &["undistort"],
    &["masks"],
    &["mesh"],
    &["texture"],
    &["refine-mesh"],
    &["dense"],
    &["run"],
    &["config", "check"],
    &["config", "print-defaults"],
    &["eval", "cloud"],
    &["eval", "mesh"],
    &["targets"],
    &["demo"],
];

#[test]
fn every_subcommand_has_help() {
    let mut failures = Vec::new();
    for cmd in SUBCOMMANDS {
        let mut args: Vec<OsString> = cmd.iter().map(OsString::from).collect();
        args.push("--help".into());
        match run(&cmd.join(" "), &args) {
            Ok(text) if text.contains("Usage") => {}
            Ok(text) => failures.push(format!("{cmd:?}: no usage in {text}")),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn documented_commands_run_on_tiny_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let f = Fixtures::write(&tmp.path().join("fixtures"));
    let o = tmp.path().join("out");
    std::fs::create_dir_all(&o).unwrap();
    let mut s = Smoke {
        failures: Vec::new(),
        count: 0,
    };

    // model info | convert | compare
    s.check("model info", a!["model", "info", &f.model_txt], &[]);
    let info = s.check(
        "model info --json",
        a!["model", "info", &f.model_bin, "--json"],
        &[],
    );
    if !info.is_empty() {
        let v: serde_json::Value = serde_json::from_str(&info).unwrap_or_default();
        if v["points3d"] != 4 {
            s.failures.push(format!("model info --json: {info}"));
        }
    }
    let bin = o.join("conv_bin");
    s.check(
        "model convert bin",
        a![
            "model",
            "convert",
            &f.model_txt,
            "-o",
            &bin,
            "--output-type",
            "bin"
        ],
        &[&bin.join("images.bin")],
    );
    let txt = o.join("conv_txt");
    s.check(
        "model convert txt",
        a!["model", "convert", &bin, "-o", &txt, "--output-type", "txt"],
        &[&txt.join("images.txt")],
    );
    s.check(
        "model compare",
        a!["model", "compare", &f.model_txt, &bin],
        &[],
    );
    s.check(
        "model compare --robust --json",
        a![
            "model",
            "compare",
            &f.model_txt,
            &bin,
            "--robust",
            "--inlier-threshold",
            "0.05",
            "--json"
        ],
        &[],
    );

    // raster depth | mask | facebuffer, from a model and from a camera JSON
    let r = o.join("raster");
    s.check(
        "raster depth",
        a![
            "raster",
            "depth",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "-o",
            &r,
            "--depth-png-scale",
            "100"
        ],
        &[&r.join("a.depth.npy"), &r.join("a.depth.png")],
    );
    s.check(
        "raster mask --image --dilate --scale",
        a![
            "raster",
            "mask",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--image",
            "b.png",
            "--dilate",
            "2",
            "--scale",
            "0.5",
            "-o",
            &r
        ],
        &[&r.join("b.mask.png")],
    );
    s.check(
        "raster facebuffer --camera-json",
        a![
            "raster",
            "facebuffer",
            "--mesh",
            &f.mesh,
            "--camera-json",
            &f.camera_json,
            "-o",
            &r
        ],
        &[
            &r.join("hsi.faces.npy"),
            &r.join("hsi.bary.npy"),
            &r.join("hsi.faces.png"),
        ],
    );

    // hsi info | rgb | cluster, from an ENVI header and from a Specim capture folder
    s.check("hsi info", a!["hsi", "info", "--cube", &f.cube_hdr], &[]);
    s.check(
        "hsi info --json (Specim)",
        a!["hsi", "info", "--cube", &f.specim, "--json"],
        &[],
    );
    let rgb = o.join("rgb.png");
    s.check(
        "hsi rgb --wavelengths",
        a![
            "hsi",
            "rgb",
            "--cube",
            &f.cube_hdr,
            "-o",
            &rgb,
            "--wavelengths",
            "650,550,450",
            "--byte-order",
            "little"
        ],
        &[&rgb],
    );
    let rgb2 = o.join("rgb_specim.png");
    s.check(
        "hsi rgb (Specim folder)",
        a!["hsi", "rgb", "--cube", &f.specim, "-o", &rgb2],
        &[&rgb2],
    );

    // undistort, masks
    let u = o.join("undistorted");
    s.check(
        "undistort --max-image-size --text --json",
        a![
            "undistort",
            "--model",
            &f.model_radial,
            "--images",
            &f.images,
            "-o",
            &u,
            "--max-image-size",
            "32",
            "--text",
            "--json",
            "--blank-pixels",
            "0.5"
        ],
        &[&u.join("images/a.png"), &u.join("sparse/cameras.txt")],
    );
    let m = o.join("masks");
    let coarse = o.join("coarse.ply");
    s.check(
        "masks --bbox --dilate --mesh",
        a![
            "masks",
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            &m,
            "--bbox",
            "-1,-1,4,1,1,6",
            "--dilate",
            "1",
            "--surface",
            "hull",
            "--mesh",
            &coarse,
            "--json"
        ],
        &[&m.join("a.png.png"), &coarse],
    );

    // mesh (PLY, OBJ, GLB outputs)
    for (name, extra) in [
        ("mesh.ply", a!["--depth", "5", "--json"]),
        (
            "mesh.obj",
            a!["--depth", "5", "--trim", "none", "--keep-components", "1"],
        ),
        (
            "mesh.glb",
            a![
                "--depth",
                "5",
                "--min-component-share",
                "0",
                "--trim-spacings",
                "0"
            ],
        ),
    ] {
        let out = o.join(name);
        let mut args = a!["mesh", "--input", &f.cloud, "-o", &out];
        args.extend(extra);
        s.check(&format!("mesh -o {name}"), args, &[&out]);
    }

    // texture (GLB with JPEG, OBJ)
    let glb = o.join("textured.glb");
    s.check(
        "texture --jpeg-quality",
        a![
            "texture",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            &glb,
            "--jpeg-quality",
            "80",
            "--max-texture-size",
            "256",
            "--padding",
            "2",
            "--json"
        ],
        &[&glb],
    );
    let obj = o.join("textured.obj");
    s.check(
        "texture -o .obj --no-seam-levelling",
        a![
            "texture",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            &obj,
            "--no-seam-levelling",
            "--smoothness",
            "0"
        ],
        &[&obj],
    );

    // refine-mesh
    let refined = o.join("refined.ply");
    s.check(
        "refine-mesh",
        a![
            "refine-mesh",
            "--mesh",
            &f.mesh,
            "--model",
            &f.model_txt,
            "--images",
            &f.images,
            "-o",
            &refined,
            "--scales",
            "1",
            "--iterations",
            "1",
            "--json"
        ],
        &[&refined],
    );

    // config --print-defaults | check
    let defaults = s.check(
        "config --print-defaults",
        a!["config", "--print-defaults"],
        &[],
    );
    let toml = o.join("sherd.toml");
    std::fs::write(&toml, &defaults).unwrap();
    s.check("config check", a!["config", "check", &toml], &[]);

    // eval cloud | mesh
    s.check(
        "eval cloud --tau --json",
        a!["eval", "cloud", &f.cloud, &f.cloud, "--tau", "0.01,0.1", "--json"],
        &[],
    );
    s.check(
        "eval mesh --tolerance",
        a![
            "eval",
            "mesh",
            &f.mesh,
            &f.mesh,
            "--model",
            &f.model_txt,
            "--truth-model",
            &f.model_txt,
            "--tolerance",
            "0.02"
        ],
        &[],
    );

    // features + match + sfm on the tiny photos (too small to register: a valid empty model)
    let db = o.join("db.db");
    s.check(
        "features",
        a![
            "features",
            "--images",
            &f.images,
            "--database",
            &db,
            "--max-image-size",
            "64",
            "--json"
        ],
        &[&db],
    );
    s.check(
        "match --strategy sequential",
        a![
            "match",
            "--database",
            &db,
            "--strategy",
            "sequential",
            "--overlap",
            "2",
            "--json"
        ],
        &[],
    );
    let pairs = o.join("pairs.txt");
    std::fs::write(&pairs, "a.png b.png\nb.png c.png\n").unwrap();
    for (label, extra) in [
        (
            "match exhaustive",
            a![
                "--strategy",
                "exhaustive",
                "--no-cross-check",
                "--max-ratio",
                "0.9",
                "--max-distance",
                "0.8"
            ],
        ),
        (
            "match retrieval",
            a![
                "--strategy",
                "retrieval",
                "--neighbors",
                "2",
                "--overlap",
                "1"
            ],
        ),
        (
            "match turntable",
            a![
                "--strategy",
                "turntable",
                "--rings",
                "2",
                "--overlap",
                "1",
                "--neighbors",
                "0"
            ],
        ),
        (
            "match pairs",
            a!["--strategy", "pairs", "--pairs", &pairs, "--no-verify"],
        ),
        (
            "match track rounds",
            a![
                "--track-rounds",
                "1",
                "--track-min-shared",
                "5",
                "--track-pairs-per-image",
                "4",
                "--no-loop-closure"
            ],
        ),
    ] {
        let mut args = a!["match", "--database", &db];
        args.extend(extra);
        s.check(label, args, &[]);
    }
    for (label, extra) in [
        (
            "sparse --pairs sequential",
            a![
                "--pairs",
                "sequential",
                "--overlap",
                "2",
                "--focal",
                "40",
                "--output-type",
                "txt"
            ],
        ),
        (
            "sparse --pairs turntable",
            a![
                "--pairs",
                "turntable",
                "--rings",
                "2",
                "--neighbors",
                "1",
                "--principal-point",
                "final"
            ],
        ),
        (
            "sparse --pairs retrieval",
            a![
                "--pairs",
                "retrieval",
                "--camera-model",
                "PINHOLE",
                "--camera-params",
                "40,40,20,15",
                "--fix-intrinsics"
            ],
        ),
        (
            "sparse --colmap-compatible",
            a!["--colmap-compatible", "--min-features", "100"],
        ),
        (
            "sparse --pairs auto",
            a![
                "--max-exhaustive",
                "2",
                "--track-rounds",
                "1",
                "--max-doubled-size",
                "32",
                "--seed",
                "3",
                "--min-model-size",
                "2"
            ],
        ),
    ] {
        let out = o.join(label.replace([' ', '-'], "_"));
        let mut args = a!["sparse", "--images", &f.images, "-o", &out];
        args.extend(extra);
        s.check(label, args, &[&out]);
    }
    let sfm = o.join("sfm");
    s.check(
        "sfm",
        a!["sfm", "--database", &db, "-o", &sfm],
        &[&sfm.join("cameras.bin")],
    );
    let sfm_colmap = o.join("sfm_colmap");
    s.check(
        "sfm --colmap-compatible",
        a![
            "sfm",
            "--database",
            &db,
            "-o",
            &sfm_colmap,
            "--colmap-compatible",
            "--principal-point",
            "auto"
        ],
        &[&sfm_colmap.join("cameras.bin")],
    );

    assert!(
        s.failures.is_empty(),
        "{} of {}:\n{}",
        s.failures.len(),
        s.count,
        s.failures.join("\n")
    );
}
