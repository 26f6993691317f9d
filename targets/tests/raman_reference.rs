//! Agreement of sherd-targets' Raman stage with an independent numpy/scipy port of the Python
//! reference's Raman rules (targets/tests/reference/raman_reference.py, spec §7) on the same
//! inputs: the Stanford bunny and the Sceaux mesh with a 512-px label image each.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use sherd_targets::{select_targets, HsiCamera, MeshDescriptors, TargetOptions};

#[path = "reference/port_io.rs"]
mod port_io;
use port_io::{python_ok, write_f8, write_i8, write_mesh};

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"));
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: /work/shared is absent");
        None
    }
}

/// The PINHOLE camera and pose of image `name` in a COLMAP text model.
fn colmap_text_camera(dir: &Path, name: &str) -> (Camera, Rigid3) {
    let cams = std::fs::read_to_string(dir.join("cameras.txt")).unwrap();
    let line = cams.lines().find(|l| !l.starts_with('#')).unwrap();
    let f: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(f[1], "PINHOLE");
    let camera = Camera {
        model: CameraModelId::Pinhole,
        width: f[2].parse().unwrap(),
        height: f[3].parse().unwrap(),
        params: f[4..8].iter().map(|v| v.parse().unwrap()).collect(),
    };
    let images = std::fs::read_to_string(dir.join("images.txt")).unwrap();
    let line = images
        .lines()
        .filter(|l| !l.starts_with('#'))
        .find(|l| l.split_whitespace().nth(9) == Some(name))
        .unwrap();
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .take(7)
        .map(|x| x.parse().unwrap())
        .collect();
    let pose = Rigid3 {
        rotation: UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3])),
        translation: Vector3::new(v[4], v[5], v[6]),
    };
    (camera, pose)
}

// ---------------------------------------------------------------------------------------------
// Raman agreement.
//
// Method: our Raman stage (on the reference-mode pXRF targets) and an independent numpy/scipy
// port of the reference's Raman rules (targets/tests/reference/raman_reference.py, written from
// spec §7) run on the same inputs: mesh, H_local and rim vertices (shown identical to the port's
// above), a 512-px label image, the face buffer of the HSI camera at that resolution, the camera
// and the pXRF targets. The port runs twice: with the reference's rules as they are
// ("reference"), and with each documented deviation of sherd-targets switched on ("sherd"):
// half_pixel (§11.8: the reference looks pXRF points up half a pixel off), split (§11.15: its
// principal-axis split drops the pixels at the maximum projection), xrf_label (a pXRF point is
// not adopted by a cluster whose closed mask merely covers another cluster's pixel), surface
// (the point is the ray's hit, not the face vertex nearest the face centroid), consistent (the
// hit face's centre must project into the same cluster) and centroid (the fallback's centroid
// pixel must be in the cluster). Ours must equal the "sherd" port exactly (same clusters, skips,
// sources, pXRF ranks, blob sizes, and points to 1e-6 cm), so every difference from the
// reference's rules is one of the listed deviations; the size of that difference is printed.

/// (source, pXRF rank, blob pixels, point in cm).
type RamanPoint = (String, Option<u64>, Option<u64>, [f64; 3]);

#[derive(Debug, Clone, PartialEq)]
struct RamanRow {
    label_id: u16,
    skipped: bool,
    reason: Option<String>,
    targets: Vec<RamanPoint>,
}

fn rows_from_port(path: &Path) -> Vec<RamanRow> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|c| RamanRow {
            label_id: c["label_id"].as_u64().unwrap() as u16,
            skipped: c["skipped"].as_bool().unwrap(),
            reason: c["reason"].as_str().map(str::to_string),
            targets: c["targets"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| {
                    let p = t["point"].as_array().unwrap();
                    (
                        t["source"].as_str().unwrap().to_string(),
                        t["xrf_rank"].as_u64(),
                        t["n_px"].as_u64(),
                        [0, 1, 2].map(|k| p[k].as_f64().unwrap()),
                    )
                })
                .collect(),
        })
        .collect()
}

fn rows_from_ours(sel: &sherd_targets::Selection) -> Vec<RamanRow> {
    sel.raman
        .iter()
        .map(|c| RamanRow {
            label_id: c.label_id,
            skipped: c.skipped,
            reason: c.reason.clone(),
            targets: c
                .targets
                .iter()
                .map(|t| {
                    (
                        match t.source {
                            sherd_targets::raman::RamanSource::Xrf => "xrf".to_string(),
                            sherd_targets::raman::RamanSource::Auto => "auto".to_string(),
                        },
                        t.xrf_rank.map(|r| r as u64),
                        t.n_px.map(|n| n as u64),
                        [t.point_cm.x, t.point_cm.y, t.point_cm.z],
                    )
                })
                .collect(),
        })
        .collect()
}

fn compact(rows: &[RamanRow]) -> String {
    let mut s = String::new();
    for r in rows {
        s += &format!(
            "\n  id {} skipped {} {:?}:",
            r.label_id, r.skipped, r.reason
        );
        for t in &r.targets {
            s += &format!(
                " [{} {:?} {:?} ({:.4}, {:.4}, {:.4})]",
                t.0, t.1, t.2, t.3[0], t.3[1], t.3[2]
            );
        }
    }
    s
}

/// Same clusters, skips, sources, ranks and blob sizes, and points within `tol` cm.
fn rows_equal(a: &[RamanRow], b: &[RamanRow], tol: f64) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.label_id == y.label_id
                && x.skipped == y.skipped
                && x.reason == y.reason
                && x.targets.len() == y.targets.len()
                && x.targets.iter().zip(&y.targets).all(|(s, t)| {
                    s.0 == t.0
                        && s.1 == t.1
                        && s.2 == t.2
                        && (0..3).all(|k| (s.3[k] - t.3[k]).abs() <= tol)
                })
        })
}

/// Targets of `a` without an equal target (source, rank, n_px, point to 1e-6 cm) at the same
/// place in `b`, and the median distance of same-place targets.
fn difference(a: &[RamanRow], b: &[RamanRow]) -> (usize, usize, f64) {
    let (mut total, mut differ) = (0, 0);
    let mut dists = Vec::new();
    for (x, y) in a.iter().zip(b) {
        for (k, s) in x.targets.iter().enumerate() {
            total += 1;
            match y.targets.get(k) {
                Some(t) => {
                    let d = (0..3)
                        .map(|i| (s.3[i] - t.3[i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    dists.push(d);
                    if s.0 != t.0 || s.1 != t.1 || s.2 != t.2 || d > 1e-6 {
                        differ += 1;
                    }
                }
                None => differ += 1,
            }
        }
    }
    dists.sort_by(f64::total_cmp);
    let median = dists.get(dists.len() / 2).copied().unwrap_or(0.0);
    (total, differ, median)
}

/// (cluster, target) positions where `a` and `b` differ (source, rank, n_px, point to 1e-6 cm).
fn differing(a: &[RamanRow], b: &[RamanRow]) -> std::collections::BTreeSet<(usize, usize)> {
    let mut out = std::collections::BTreeSet::new();
    for (ci, (x, y)) in a.iter().zip(b).enumerate() {
        for k in 0..x.targets.len().max(y.targets.len()) {
            let same = match (x.targets.get(k), y.targets.get(k)) {
                (Some(s), Some(t)) => {
                    s.0 == t.0
                        && s.1 == t.1
                        && s.2 == t.2
                        && (0..3).all(|i| (s.3[i] - t.3[i]).abs() <= 1e-6)
                }
                _ => false,
            };
            if !same {
                out.insert((ci, k));
            }
        }
    }
    out
}

fn compare_raman(
    name: &str,
    mesh_path: &Path,
    units_per_cm: f64,
    camera: &HsiCamera,
    labels: &sherd_targets::LabelImage,
) {
    let mesh = sherd_raster::io::read_mesh(mesh_path).unwrap();
    let desc = MeshDescriptors::compute(&mesh, units_per_cm).unwrap();
    let sel = select_targets(
        desc,
        camera,
        Some(labels),
        None,
        &TargetOptions::reference(),
    )
    .unwrap();
    let d = &sel.descriptors;
    let dir = tempfile::tempdir().unwrap();
    let (src, dst) = (dir.path().join("in"), dir.path().join("out"));
    std::fs::create_dir_all(&src).unwrap();
    std::fs::create_dir_all(&dst).unwrap();
    write_mesh(&src, d);
    write_f8(
        &src.join("h_local.npy"),
        &[d.num_vertices()],
        &d.curvature_local,
    );
    let steep: Vec<i64> = sel.rim.steep_vertices.iter().map(|&v| v as i64).collect();
    write_i8(&src.join("steep.npy"), &[steep.len()], &steep);
    let (w, h) = (labels.width as usize, labels.height as usize);
    let lab: Vec<i64> = labels.labels.iter().map(|&l| l as i64).collect();
    write_i8(&src.join("labels.npy"), &[h, w], &lab);
    let face: Vec<i64> = sel.buffer.face.iter().map(|&f| f as i64).collect();
    write_i8(&src.join("face.npy"), &[h, w], &face);
    let (fx, fy) = camera.camera.focal_lengths();
    let pp = camera.camera.principal_point();
    let rot = camera.cam_from_world.rotation.to_rotation_matrix();
    let mut cam = vec![fx, fy, pp.x, pp.y];
    for r in 0..3 {
        for c in 0..3 {
            cam.push(rot[(r, c)]);
        }
    }
    cam.extend(camera.cam_from_world.translation.iter());
    write_f8(&src.join("camera.npy"), &[cam.len()], &cam);
    let xrf: Vec<i64> = sel.xrf.iter().map(|t| t.vertex as i64).collect();
    write_i8(&src.join("xrf.npy"), &[xrf.len()], &xrf);
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/raman_reference.py"
    );
    let modes = [
        "reference",
        "sherd",
        "half_pixel",
        "xrf_label",
        "split",
        "surface",
        "consistent",
        "centroid",
    ];
    let out = Command::new("python3")
        .arg(script)
        .arg(&src)
        .arg(&dst)
        .args(modes)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours = rows_from_ours(&sel);
    let port = |m: &str| rows_from_port(&dst.join(format!("raman_{m}.json")));
    let reference = port("reference");
    let kept = ours.iter().filter(|c| !c.skipped).count();
    let (total, differ, median) = difference(&ours, &reference);
    eprintln!(
        "{name}: {} clusters ({kept} with targets, {total} targets); vs the reference's rules: \
         {differ} targets differ, median distance {median:.3} cm; skips equal: {}",
        ours.len(),
        ours.iter()
            .zip(&reference)
            .all(|(a, b)| a.skipped == b.skipped && a.label_id == b.label_id)
    );
    for m in &modes[2..] {
        let (_, k, med) = difference(&port(m), &reference);
        eprintln!("{name}:   deviation {m} alone changes {k} targets (median {med:.3} cm)");
    }
    assert!(total > 0, "{name}: no Raman target at all");
    // Every difference from the reference's rules is one that a single listed deviation makes.
    let explained: std::collections::BTreeSet<(usize, usize)> = modes[2..]
        .iter()
        .flat_map(|m| differing(&port(m), &reference))
        .collect();
    let unexplained: Vec<_> = differing(&ours, &reference)
        .difference(&explained)
        .cloned()
        .collect();
    assert!(
        unexplained.is_empty(),
        "{name}: (cluster, target) {unexplained:?} differ from the reference's rules but no single deviation does it"
    );
    let sherd = port("sherd");
    assert!(
        rows_equal(&ours, &sherd, 1e-6),
        "{name}: ours differs from the port with our deviations:\nours {}\nport {}",
        compact(&ours),
        compact(&sherd)
    );
}

/// k-means (k = 4, fixed initial centres spread over the grey range, 8 rounds) on an RGB image:
/// labels 1..=4, as tests/targets_real.rs does for the Sceaux photo.
fn kmeans_labels(img: &image::RgbImage) -> sherd_targets::LabelImage {
    let px: Vec<[f32; 3]> = img
        .pixels()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    let mut centres: Vec<[f32; 3]> = (0..4).map(|i| [40.0 + 60.0 * i as f32; 3]).collect();
    let mut assign = vec![0u16; px.len()];
    for _ in 0..8 {
        let mut sum = [[0f64; 4]; 4];
        for (a, p) in assign.iter_mut().zip(&px) {
            let d = |c: &[f32; 3]| (0..3).map(|t| (p[t] - c[t]).powi(2)).sum::<f32>();
            let k = (0..4)
                .min_by(|&i, &j| d(&centres[i]).total_cmp(&d(&centres[j])))
                .unwrap();
            *a = k as u16;
            for t in 0..3 {
                sum[k][t] += p[t] as f64;
            }
            sum[k][3] += 1.0;
        }
        for k in 0..4 {
            if sum[k][3] > 0.0 {
                centres[k] = [0, 1, 2].map(|t| (sum[k][t] / sum[k][3]) as f32);
            }
        }
    }
    sherd_targets::LabelImage::new(
        img.width(),
        img.height(),
        assign.iter().map(|a| a + 1).collect(),
    )
    .unwrap()
}

#[test]
fn raman_selection_agrees_with_a_port_of_the_reference_up_to_documented_deviations() {
    let Some(shared) = shared() else { return };
    if !python_ok() {
        return;
    }
    // The bunny seen from 60 cm (as above), painted by position: a band at the bottom, the left
    // and right halves above it, and a small disc on the body.
    let mesh_path = shared.join("data/mesh/bunny/bun_zipper.ply");
    let camera = HsiCamera::from_colmap(
        &Camera {
            model: CameraModelId::Pinhole,
            width: 512,
            height: 512,
            params: vec![1400.0, 1400.0, 256.0, 256.0],
        },
        &Rigid3 {
            rotation: UnitQuaternion::from_quaternion(Quaternion::new(0.0, 1.0, 0.0, 0.0)),
            translation: Vector3::new(0.017, 0.11, 0.6),
        },
        0.01,
    )
    .unwrap();
    let mesh = sherd_raster::io::read_mesh(&mesh_path).unwrap();
    let desc = MeshDescriptors::compute(&mesh, 0.01).unwrap();
    let caster = sherd_targets::facebuffer::ray_caster(&desc.positions_cm, &desc.faces).unwrap();
    let buf = sherd_targets::facebuffer::face_buffer(&caster, &camera).unwrap();
    let mut lab = vec![0u16; 512 * 512];
    for r in 0..512u32 {
        for c in 0..512u32 {
            if let Some(h) =
                sherd_targets::facebuffer::hit(&buf, &camera, &desc.positions_cm, &desc.faces, c, r)
            {
                let p = h.point_in_world;
                lab[(r * 512 + c) as usize] = if (p.x + 1.0).hypot(p.y - 11.0) < 1.5 {
                    4
                } else if p.y < 7.0 {
                    1
                } else if p.x < -2.0 {
                    2
                } else {
                    3
                };
            }
        }
    }
    let labels = sherd_targets::LabelImage::new(512, 512, lab).unwrap();
    compare_raman("bunny", &mesh_path, 0.01, &camera, &labels);

    // The Sceaux mesh and one COLMAP camera scaled to a 512-px image, k-means labels of that
    // photo at the same size.
    let und = shared.join("oracles/sceaux_castle/colmap-3.8-undistorted");
    let (full, cam_from_world) = colmap_text_camera(&und.join("sparse"), "100_7100.JPG");
    let s = 512.0 / full.width as f64;
    let (w, h) = (512u32, (full.height as f64 * s).round() as u32);
    let p = &full.params;
    let small = Camera {
        model: CameraModelId::Pinhole,
        width: w,
        height: h,
        params: vec![p[0] * s, p[1] * s, p[2] * s, p[3] * s],
    };
    let camera = HsiCamera::from_colmap(&small, &cam_from_world, 0.01).unwrap();
    let photo = image::open(und.join("images/100_7100.JPG"))
        .unwrap()
        .to_rgb8();
    let photo = image::imageops::resize(&photo, w, h, image::imageops::FilterType::Triangle);
    compare_raman(
        "sceaux",
        &shared.join("oracles/sceaux_castle/openmvs-2.3.0/scene_dense_mesh.ply"),
        0.01,
        &camera,
        &kmeans_labels(&photo),
    );
}
