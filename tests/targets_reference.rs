//! Agreement of sherd-targets' reference mode with an independent port of the Python reference
//! (targets/tests/reference/xrf_reference.py, written from shared/spec/reference_targets.md
//! §3.1, §5, §6 with numpy and scipy) on the same real meshes and visible faces: descriptors,
//! rim map, candidates and the selected pXRF squares.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{UnitQuaternion, Vector3};
use sherd_raster::{Camera, CameraModelId, Rigid3};
use sherd_targets::{select_targets, HsiCamera, MeshDescriptors, TargetOptions};

#[path = "../targets/tests/reference/port_io.rs"]
mod port_io;
use port_io::{python_ok, write_f8, write_i8, write_mesh};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

/// A minimal .npy reader for the little-endian f8 / i8 arrays the port writes.
fn read_npy(path: &Path) -> Vec<f64> {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY", "{}", path.display());
    let (hlen, start) = if b[6] == 1 {
        (u16::from_le_bytes([b[8], b[9]]) as usize, 10)
    } else {
        (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
    };
    let header = std::str::from_utf8(&b[start..start + hlen]).unwrap();
    let data = &b[start + hlen..];
    let words = data
        .chunks_exact(8)
        .map(|c| <[u8; 8]>::try_from(c).unwrap());
    if header.contains("'<f8'") {
        words.map(f64::from_le_bytes).collect()
    } else if header.contains("'<i8'") {
        words.map(|w| i64::from_le_bytes(w) as f64).collect()
    } else {
        panic!("{}: unexpected dtype in {header}", path.display())
    }
}

struct Agreement {
    normals_max_diff: f64,
    h_local_max_rel: f64,
    concave_max_diff: f64,
    steep_ours: usize,
    steep_theirs: usize,
    steep_common: usize,
    candidates_equal: bool,
    ours: Vec<(u32, f64)>,
    theirs: Vec<(u32, f64)>,
}

fn compare(name: &str, mesh_path: &Path, units_per_cm: f64, camera: &HsiCamera) -> Agreement {
    let mesh = sherd_raster::io::read_mesh(mesh_path).unwrap();
    let desc = MeshDescriptors::compute(&mesh, units_per_cm).unwrap();
    let sel = select_targets(desc, camera, None, None, &TargetOptions::reference()).unwrap();
    let d = &sel.descriptors;
    let dir = tempfile::tempdir().unwrap();
    let (src, dst) = (dir.path().join("in"), dir.path().join("out"));
    std::fs::create_dir_all(&src).unwrap();
    std::fs::create_dir_all(&dst).unwrap();
    write_mesh(&src, d);
    let vis: Vec<i64> = sel.visible_face.iter().map(|&b| b as i64).collect();
    write_i8(&src.join("visible.npy"), &[vis.len()], &vis);
    // The reference's view direction: from the bounding-box centre towards the camera.
    let (lo, hi) = d.positions_cm.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(l, h), p| (l.inf(&p.coords), h.sup(&p.coords)),
    );
    let view = (camera.centre_in_world().coords - 0.5 * (lo + hi)).normalize();
    write_f8(&src.join("view_dir.npy"), &[3], view.as_slice());
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/targets/tests/reference/xrf_reference.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .arg(&src)
        .arg(&dst)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let normals = read_npy(&dst.join("normals.npy"));
    let normals_max_diff = d
        .normals
        .iter()
        .flat_map(|n| [n.x, n.y, n.z])
        .zip(&normals)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let h = read_npy(&dst.join("h_local.npy"));
    let h_scale = h.iter().cloned().fold(0.0, f64::max).max(1e-12);
    let h_local_max_rel = d
        .curvature_local
        .iter()
        .zip(&h)
        .map(|(a, b)| (a - b).abs() / h_scale)
        .fold(0.0, f64::max);
    let concave = read_npy(&dst.join("concave.npy"));
    let concave_max_diff = d
        .concavity
        .iter()
        .zip(&concave)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let theirs_steep: std::collections::HashSet<u32> = read_npy(&dst.join("steep.npy"))
        .into_iter()
        .map(|v| v as u32)
        .collect();
    let steep_common = sel
        .rim
        .steep_vertices
        .iter()
        .filter(|v| theirs_steep.contains(v))
        .count();
    let cand_theirs: Vec<u32> = read_npy(&dst.join("cand.npy"))
        .into_iter()
        .map(|v| v as u32)
        .collect();
    let cand_ours =
        sherd_targets::xrf::candidates(d, &sel.visible_face, &TargetOptions::reference().xrf);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dst.join("xrf.json")).unwrap()).unwrap();
    let theirs: Vec<(u32, f64)> = json
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["vertex"].as_u64().unwrap() as u32,
                t["half_size"].as_f64().unwrap(),
            )
        })
        .collect();
    let ours: Vec<(u32, f64)> = sel.xrf.iter().map(|t| (t.vertex, t.half_size)).collect();
    let a = Agreement {
        normals_max_diff,
        h_local_max_rel,
        concave_max_diff,
        steep_ours: sel.rim.steep_vertices.len(),
        steep_theirs: theirs_steep.len(),
        steep_common,
        candidates_equal: cand_ours == cand_theirs,
        ours,
        theirs,
    };
    eprintln!(
        "{name}: normals max diff {:.2e}, H_local max rel diff {:.2e}, concavity max diff {:.2e}, \
         steep ours {} / port {} / common {}, candidates equal {}, pXRF ours {:?} port {:?}",
        a.normals_max_diff,
        a.h_local_max_rel,
        a.concave_max_diff,
        a.steep_ours,
        a.steep_theirs,
        a.steep_common,
        a.candidates_equal,
        a.ours,
        a.theirs
    );
    a
}

fn assert_agrees(name: &str, a: &Agreement) {
    assert!(a.normals_max_diff < 1e-9, "{name}: normals");
    assert!(a.h_local_max_rel < 1e-9, "{name}: local curvature");
    // parry's hull is computed in f32, Qhull's in f64.
    assert!(a.concave_max_diff < 1e-3, "{name}: concavity");
    let union = a.steep_ours + a.steep_theirs - a.steep_common;
    assert!(
        (union - a.steep_common) as f64 <= 0.001 * union.max(1) as f64,
        "{name}: steep sets differ"
    );
    assert!(a.candidates_equal, "{name}: candidates");
    assert_eq!(a.ours, a.theirs, "{name}: pXRF squares");
}

#[test]
fn reference_mode_selects_the_same_xrf_squares_as_a_port_of_the_reference() {
    let Some(shared) = shared() else { return };
    if !python_ok() {
        return;
    }
    // The bunny (metres) seen from 60 cm in front, as in tests/targets_real.rs.
    let bunny_camera = HsiCamera::from_colmap(
        &Camera {
            model: CameraModelId::Pinhole,
            width: 512,
            height: 512,
            params: vec![1400.0, 1400.0, 256.0, 256.0],
        },
        &Rigid3 {
            rotation: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                0.0, 1.0, 0.0, 0.0,
            )),
            translation: Vector3::new(0.017, 0.11, 0.6),
        },
        0.01,
    )
    .unwrap();
    let a = compare(
        "bunny",
        &shared.join("data/mesh/bunny/bun_zipper.ply"),
        0.01,
        &bunny_camera,
    );
    assert_agrees("bunny", &a);

    // The OpenMVS Sceaux mesh seen by one COLMAP camera of the undistorted model.
    let und = shared.join("oracles/sceaux_castle/colmap-3.8-undistorted/sparse");
    let model = sherd_sfm::model::read_model(&und).unwrap();
    let image = model
        .images
        .values()
        .find(|i| i.name == "100_7100.JPG")
        .unwrap();
    let cam = &model.cameras[&image.camera_id].camera;
    let sceaux_camera = HsiCamera::from_colmap(cam, &image.cam_from_world, 0.01).unwrap();
    let a = compare(
        "sceaux",
        &shared.join("oracles/sceaux_castle/openmvs-2.3.0/scene_dense_mesh.ply"),
        0.01,
        &sceaux_camera,
    );
    assert_agrees("sceaux", &a);
}
