//! Benchmark of two-view geometric verification (`estimate_two_view_geometry`) on the input the
//! real pipeline gives it.
//!
//! `cargo run --release -p sherd-sfm --example verify_bench -- [--sceaux DIR] [--cache FILE]
//! [--synthetic-only] [--sceaux-only] [--runs N]`
//!
//! Cases:
//! - `sceaux`: SIFT (COLMAP defaults) on the 11 Sceaux photos (`../shared/data/sceaux_castle/
//!   images` from the workspace root), all 55 exhaustive pairs matched as `sherd sparse` does;
//!   the pixel matches are cached in `--cache` (default `/tmp/sherd_verify_bench_sceaux.bin`)
//!   so reruns skip extraction.
//! - `synthetic`: a turntable (`sherd_synth::turntable_views`, 2 rings x 12 azimuths) around a
//!   blob of surface points; each of the 36 pairs of neighbouring views gets the visible points' noisy
//!   projections plus 30-70 % uniformly random outlier matches (no data needed).
//!
//! Each case is verified with the default SIMPLE_RADIAL camera of `sherd sparse` (f = 1.2 max(w,
//! h), principal point at the centre), `calibrated=false` and `calibrated=true`, on 1 and 2
//! threads; the figures are the medians over `--runs` (default 3) of the wall time and of the
//! process CPU time per pair (the CPU time is the steadier one on a loaded machine). The pairs
//! are printed as `verified CASE MODE I J CONFIG NUM_INLIERS of NUM_MATCHES mask HASH` lines
//! (HASH: FNV-1a of the inlier indices) for diffing.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use sherd_geometry::{Camera, CameraModelId};
use sherd_sfm::estimators::{estimate_two_view_geometry, TwoViewGeometry, TwoViewGeometryOptions};
use sherd_sift::FeatureMatch;

struct PairInput {
    i: usize,
    j: usize,
    camera1: Camera,
    camera2: Camera,
    pixels1: Vec<Vector2<f64>>,
    pixels2: Vec<Vector2<f64>>,
}

fn write_cache(path: &Path, pairs: &[PairInput]) -> std::io::Result<()> {
    let mut out = Vec::new();
    out.extend_from_slice(&(pairs.len() as u64).to_le_bytes());
    for p in pairs {
        for v in [
            p.i as u64,
            p.j as u64,
            p.camera1.width as u64,
            p.camera1.height as u64,
            p.camera2.width as u64,
            p.camera2.height as u64,
            p.pixels1.len() as u64,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for (a, b) in p.pixels1.iter().zip(&p.pixels2) {
            for v in [a.x, a.y, b.x, b.y] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let tmp = path.with_extension("tmp");
    std::fs::File::create(&tmp)?.write_all(&out)?;
    std::fs::rename(&tmp, path)
}

fn read_cache(path: &Path) -> std::io::Result<Vec<PairInput>> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.read_to_end(&mut bytes)?;
    let mut at = 0usize;
    let mut next = || -> std::io::Result<[u8; 8]> {
        let b = bytes
            .get(at..at + 8)
            .ok_or_else(|| std::io::Error::other("truncated cache"))?;
        at += 8;
        Ok(b.try_into().unwrap())
    };
    let n = u64::from_le_bytes(next()?) as usize;
    let mut pairs = Vec::with_capacity(n);
    for _ in 0..n {
        let mut h = [0u64; 7];
        for v in &mut h {
            *v = u64::from_le_bytes(next()?);
        }
        let mut pixels1 = Vec::with_capacity(h[6] as usize);
        let mut pixels2 = Vec::with_capacity(h[6] as usize);
        for _ in 0..h[6] {
            let mut v = [0.0; 4];
            for x in &mut v {
                *x = f64::from_le_bytes(next()?);
            }
            pixels1.push(Vector2::new(v[0], v[1]));
            pixels2.push(Vector2::new(v[2], v[3]));
        }
        pairs.push(PairInput {
            i: h[0] as usize,
            j: h[1] as usize,
            camera1: Camera::colmap_default(h[2] as u32, h[3] as u32),
            camera2: Camera::colmap_default(h[4] as u32, h[5] as u32),
            pixels1,
            pixels2,
        });
    }
    Ok(pairs)
}

fn sceaux_pairs(dir: &Path, cache: &Path) -> Result<Vec<PairInput>, Box<dyn std::error::Error>> {
    if let Ok(pairs) = read_cache(cache) {
        eprintln!("sceaux: {} pairs from {}", pairs.len(), cache.display());
        return Ok(pairs);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("png"))
        })
        .collect();
    files.sort();
    let start = Instant::now();
    let extraction = sherd_sift::SiftExtractionOptions::default();
    let images: Vec<(u32, u32, Vec<Vector2<f64>>, sherd_sift::Features)> = files
        .par_iter()
        .map(|f| -> Result<_, sherd_sift::SiftError> {
            let grey = sherd_sift::grey::read_grey(f)?;
            let features = sherd_sift::extract_grey(&grey, &extraction)?;
            let keypoints = features
                .keypoints
                .iter()
                .map(|k| Vector2::new(k.x as f64, k.y as f64))
                .collect();
            Ok((grey.width as u32, grey.height as u32, keypoints, features))
        })
        .collect::<Result<_, _>>()?;
    eprintln!(
        "sceaux: extracted {} images in {:.1} s",
        images.len(),
        start.elapsed().as_secs_f64()
    );
    let matching = sherd_sift::SiftMatchingOptions::default();
    let mut pairs = Vec::new();
    for i in 0..images.len() {
        for j in i + 1..images.len() {
            let matches = sherd_sift::match_descriptors(
                &images[i].3.descriptors,
                &images[j].3.descriptors,
                &matching,
            )?;
            pairs.push(PairInput {
                i,
                j,
                camera1: Camera::colmap_default(images[i].0, images[i].1),
                camera2: Camera::colmap_default(images[j].0, images[j].1),
                pixels1: matches
                    .iter()
                    .map(|m| images[i].2[m.idx1 as usize])
                    .collect(),
                pixels2: matches
                    .iter()
                    .map(|m| images[j].2[m.idx2 as usize])
                    .collect(),
            });
        }
    }
    eprintln!(
        "sceaux: matched {} pairs in {:.1} s total",
        pairs.len(),
        start.elapsed().as_secs_f64()
    );
    write_cache(cache, &pairs)?;
    Ok(pairs)
}

/// Turntable of 2 x 12 views around a bumpy blob; neighbouring views (one azimuth step, or the
/// same azimuth on the other ring) are paired.
fn synthetic_pairs() -> Vec<PairInput> {
    let spec = sherd_synth::TurntableSpec {
        elevations: 2,
        azimuths: 12,
        min_elevation_deg: -20.0,
        max_elevation_deg: 20.0,
        radius: 0.3,
        azimuth_offset_deg: 0.0,
        camera: sherd_synth::CameraSpec {
            model: CameraModelId::Pinhole,
            width: 1416,
            height: 1064,
            focal_px: 1600.0,
            distortion: Vec::new(),
            principal_point_offset: [0.0, 0.0],
        },
    };
    let views = sherd_synth::turntable_views(&spec).expect("turntable spec");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Surface points of a bumpy sphere of radius ~0.08 with outward normals.
    let points: Vec<(Vector3<f64>, Vector3<f64>)> = (0..6_000)
        .map(|_| {
            let d = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0f64),
            )
            .normalize();
            let r = 0.08 * (1.0 + 0.15 * (5.0 * d.x).sin() * (4.0 * d.y).cos());
            (d * r, d)
        })
        .collect();
    let visible = |v: &sherd_synth::SynthView, p: &Vector3<f64>, n: &Vector3<f64>| {
        let centre = v.centre_in_world().coords;
        if n.dot(&(centre - p)) <= 0.0 {
            return None;
        }
        let in_cam = v.cam_from_world.transform_point(&Point3::from(*p)).coords;
        let px = sherd_synth::correspondences::project_to_pixel(&v.camera, &in_cam)?;
        let (w, h) = (v.camera.width as f64, v.camera.height as f64);
        (px.x >= 0.0 && px.y >= 0.0 && px.x < w && px.y < h).then_some(px)
    };
    let az = spec.azimuths as usize;
    let mut pairs = Vec::new();
    for a in 0..views.len() {
        for b in a + 1..views.len() {
            let (ea, aa) = (a / az, a % az);
            let (eb, ab) = (b / az, b % az);
            let step = (aa + az - ab) % az;
            let step = step.min(az - step);
            if !((ea == eb && step == 1) || (ea != eb && step == 0)) {
                continue;
            }
            let (va, vb) = (&views[a], &views[b]);
            let mut p1 = Vec::new();
            let mut p2 = Vec::new();
            // Keep a random subset so that pairs carry several hundred to ~2000 matches.
            let keep = rng.random_range(0.2..0.7);
            for (p, n) in &points {
                if let (Some(x1), Some(x2)) = (visible(va, p, n), visible(vb, p, n)) {
                    if rng.random::<f64>() < keep {
                        let noise = |rng: &mut ChaCha8Rng| {
                            Vector2::new(rng.random_range(-0.7..0.7), rng.random_range(-0.7..0.7))
                        };
                        p1.push(x1 + noise(&mut rng));
                        p2.push(x2 + noise(&mut rng));
                    }
                }
            }
            let outlier_ratio = rng.random_range(0.3..0.7);
            let num_outliers = (p1.len() as f64 * outlier_ratio / (1.0 - outlier_ratio)) as usize;
            let (w, h) = (spec.camera.width as f64, spec.camera.height as f64);
            for _ in 0..num_outliers {
                p1.push(Vector2::new(
                    rng.random_range(0.0..w),
                    rng.random_range(0.0..h),
                ));
                p2.push(Vector2::new(
                    rng.random_range(0.0..w),
                    rng.random_range(0.0..h),
                ));
            }
            // Shuffle jointly (matching output has no order by inlier status).
            for k in (1..p1.len()).rev() {
                let s = rng.random_range(0..=k);
                p1.swap(k, s);
                p2.swap(k, s);
            }
            pairs.push(PairInput {
                i: a,
                j: b,
                camera1: Camera::colmap_default(spec.camera.width, spec.camera.height),
                camera2: Camera::colmap_default(spec.camera.width, spec.camera.height),
                pixels1: p1,
                pixels2: p2,
            });
        }
    }
    pairs
}

/// `matches[k]` pairs `pixels1[i]` with `pixels2[i]` of pair `k` (the identity).
fn verify_all(
    pairs: &[PairInput],
    matches: &[Vec<FeatureMatch>],
    calibrated: bool,
    options: &TwoViewGeometryOptions,
) -> Vec<TwoViewGeometry> {
    pairs
        .par_iter()
        .zip(matches)
        .map(|(p, m)| {
            estimate_two_view_geometry(
                &p.camera1, &p.pixels1, &p.camera2, &p.pixels2, m, calibrated, options,
            )
            .expect("valid input")
        })
        .collect()
}

/// One match per correspondence: `pixels1[i] <-> pixels2[i]`.
fn identity_matches(pair: &PairInput) -> Vec<FeatureMatch> {
    (0..pair.pixels1.len() as u32)
        .map(|i| FeatureMatch { idx1: i, idx2: i })
        .collect()
}

/// CPU time (user + system) of this process in seconds, from `/proc/self/stat` (10 ms ticks);
/// robust to other load on the machine, unlike the wall time. 0 where unavailable.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// FNV-1a over the inlier indices (to diff inlier sets, not just their sizes).
fn inliers_hash(inliers: &[FeatureMatch]) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    for m in inliers {
        for b in m.idx1.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100000001b3);
        }
    }
    h
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn run_case(name: &str, pairs: &[PairInput], runs: usize) {
    let options = TwoViewGeometryOptions::default();
    let matches: Vec<usize> = pairs.iter().map(|p| p.pixels1.len()).collect();
    let identity: Vec<Vec<FeatureMatch>> = pairs.iter().map(identity_matches).collect();
    println!(
        "case {name}: {} pairs, matches per pair min {} median {} max {}",
        pairs.len(),
        matches.iter().min().unwrap_or(&0),
        median(matches.iter().map(|&m| m as f64).collect()),
        matches.iter().max().unwrap_or(&0)
    );
    for calibrated in [false, true] {
        let mode = if calibrated {
            "calibrated"
        } else {
            "uncalibrated"
        };
        let mut reference: Option<Vec<TwoViewGeometry>> = None;
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool");
            let mut times = Vec::with_capacity(runs);
            let mut cpu_times = Vec::with_capacity(runs);
            for _ in 0..runs {
                let start = Instant::now();
                let cpu_start = cpu_seconds();
                let result = pool.install(|| verify_all(pairs, &identity, calibrated, &options));
                times.push(start.elapsed().as_secs_f64());
                cpu_times.push(cpu_seconds() - cpu_start);
                match &reference {
                    None => reference = Some(result),
                    Some(r) => {
                        let same = r.iter().zip(&result).all(|(a, b)| {
                            a.config == b.config && a.inlier_matches == b.inlier_matches
                        });
                        assert!(same, "results differ between runs or thread counts");
                    }
                }
            }
            println!(
                "time {name} {mode} threads={threads}: {:.3} ms/pair wall, {:.3} ms/pair cpu (median of {runs}: {:.3} s wall, {:.2} s cpu for {} pairs)",
                1e3 * median(times.clone()) / pairs.len() as f64,
                1e3 * median(cpu_times.clone()) / pairs.len() as f64,
                median(times),
                median(cpu_times),
                pairs.len()
            );
        }
        let reference = reference.unwrap_or_default();
        let mut num_verified = 0;
        for (p, g) in pairs.iter().zip(&reference) {
            use sherd_sfm::estimators::TwoViewConfig as C;
            let ok = !matches!(g.config, C::Undefined | C::Degenerate | C::Watermark);
            num_verified += ok as usize;
            println!(
                "verified {name} {mode} {} {} {:?} {} of {} mask {:016x}",
                p.i,
                p.j,
                g.config,
                g.inlier_matches.len(),
                p.pixels1.len(),
                inliers_hash(&g.inlier_matches)
            );
        }
        println!(
            "summary {name} {mode}: {num_verified} of {} pairs verify",
            pairs.len()
        );
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut sceaux = root.join("shared/data/sceaux_castle/images");
    let mut cache = PathBuf::from("/tmp/sherd_verify_bench_sceaux.bin");
    let mut runs = 3usize;
    let (mut do_sceaux, mut do_synthetic) = (true, true);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--sceaux" => sceaux = PathBuf::from(args.next().ok_or("--sceaux DIR")?),
            "--cache" => cache = PathBuf::from(args.next().ok_or("--cache FILE")?),
            "--runs" => runs = args.next().ok_or("--runs N")?.parse()?,
            "--synthetic-only" => do_sceaux = false,
            "--sceaux-only" => do_synthetic = false,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    if do_sceaux {
        let pairs = sceaux_pairs(&sceaux, &cache)?;
        run_case("sceaux", &pairs, runs);
    }
    if do_synthetic {
        let pairs = synthetic_pairs();
        run_case("synthetic", &pairs, runs);
    }
    Ok(())
}
