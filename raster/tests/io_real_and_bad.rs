//! Real files (Stanford bunny, OpenMVS outputs for Sceaux castle) checked against their headers
//! and raw bytes, and bad input (truncated, lying, malicious, garbage) that must give errors
//! naming the file, never a panic.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector2};
use rand::{Rng, SeedableRng};
use sherd_raster::io::{read_mesh, read_obj, read_ply, read_point_cloud, write_ply, PlyFormat};
use sherd_raster::{Mesh, RasterError};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

/// Element counts from the header text, by a naive parse independent of the reader.
fn header_counts(path: &Path) -> Vec<(String, usize)> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.windows(10).position(|w| w == b"end_header").unwrap();
    String::from_utf8_lossy(&bytes[..end])
        .lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.first() == Some(&"element")).then(|| (w[1].to_string(), w[2].parse().unwrap()))
        })
        .collect()
}

fn count_of(counts: &[(String, usize)], name: &str) -> usize {
    counts.iter().find(|(n, _)| n == name).map(|c| c.1).unwrap()
}

#[test]
fn bunny_ascii_ply_counts_and_first_vertex() {
    let Some(shared) = shared() else { return };
    for name in [
        "bun_zipper_res4.ply",
        "bun_zipper_res3.ply",
        "bun_zipper_res2.ply",
        "bun_zipper.ply",
    ] {
        let path = shared.join("data/mesh/bunny").join(name);
        let mesh = read_ply(&path).unwrap();
        let counts = header_counts(&path);
        assert_eq!(mesh.num_vertices(), count_of(&counts, "vertex"), "{name}");
        // The bunny's faces are all triangles.
        assert_eq!(mesh.num_faces(), count_of(&counts, "face"), "{name}");
        mesh.validate().unwrap();
        // First vertex line of the body, parsed by hand (x y z confidence intensity).
        let text = std::fs::read_to_string(&path).unwrap();
        let body = text.split("end_header").nth(1).unwrap();
        let first: Vec<f32> = body
            .lines()
            .nth(1)
            .unwrap()
            .split_whitespace()
            .map(|w| w.parse().unwrap())
            .collect();
        assert_eq!(mesh.positions[0], Point3::new(first[0], first[1], first[2]));
    }
}

#[test]
fn openmvs_dense_cloud_with_view_lists() {
    let Some(shared) = shared() else { return };
    let path = shared.join("oracles/sceaux_castle/openmvs-2.3.0/scene_dense.ply");
    let cloud = read_point_cloud(&path).unwrap();
    assert_eq!(cloud.len(), count_of(&header_counts(&path), "vertex"));
    assert_eq!(cloud.len(), 340_670);
    assert_eq!(cloud.normals.len(), cloud.len());
    assert_eq!(cloud.colors.len(), cloud.len());
    let views = cloud.views.as_ref().unwrap();
    assert_eq!(views.offsets.len(), cloud.len() + 1);
    assert_eq!(views.weights.len(), views.indices.len());
    // 11 images: every view index is one of them, every point is seen by at least two views.
    assert!(views.indices.iter().all(|&v| v < 11));
    assert!((0..cloud.len()).all(|i| views.views_of(i).len() >= 2));
    // First record decoded by hand: x y z (f32) r g b (u8) nx ny nz (f32) lists.
    let bytes = std::fs::read(&path).unwrap();
    let start = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let f = |o: usize| f32::from_le_bytes(bytes[start + o..start + o + 4].try_into().unwrap());
    assert_eq!(cloud.positions[0], Point3::new(f(0), f(4), f(8)));
    assert_eq!(
        cloud.colors[0],
        [bytes[start + 12], bytes[start + 13], bytes[start + 14], 255]
    );
    assert_eq!(cloud.normals[0].x, f(15));
    let k = bytes[start + 27] as usize;
    assert_eq!(views.views_of(0).len(), k);
    assert_eq!(
        views.views_of(0)[0],
        u32::from_le_bytes(bytes[start + 28..start + 32].try_into().unwrap())
    );
    // As a mesh: same points, no faces.
    assert_eq!(read_mesh(&path).unwrap().positions, cloud.positions);
}

#[test]
fn openmvs_meshes() {
    let Some(shared) = shared() else { return };
    for rel in [
        "oracles/sceaux_castle/openmvs-2.3.0/scene_dense_mesh.ply",
        "data/mesh/sceaux_castle/scene_mesh_refine.ply",
    ] {
        let path = shared.join(rel);
        let mesh = read_ply(&path).unwrap();
        let counts = header_counts(&path);
        assert_eq!(mesh.num_vertices(), count_of(&counts, "vertex"), "{rel}");
        assert_eq!(mesh.num_faces(), count_of(&counts, "face"), "{rel}");
        mesh.validate().unwrap();
    }
    let sparse = read_point_cloud(shared.join("data/mesh/sceaux_castle/Sparse.ply")).unwrap();
    assert_eq!(sparse.len(), 12_683);
    assert_eq!(sparse.colors.len(), sparse.len());
}

fn sample(tex: &sherd_raster::Texture, uv: Vector2<f32>) -> [f32; 3] {
    let x = ((uv.x * tex.width as f32) as i64).clamp(0, tex.width as i64 - 1) as usize;
    let y = ((uv.y * tex.height as f32) as i64).clamp(0, tex.height as i64 - 1) as usize;
    let p = &tex.rgba[4 * (y * tex.width as usize + x)..];
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

#[test]
fn openmvs_textured_mesh_uvs_match_cloud_colours() {
    let Some(shared) = shared() else { return };
    let dir = shared.join("oracles/sceaux_castle/openmvs-2.3.0");
    let path = dir.join("scene_dense_mesh_refine_texture.ply");
    let mesh = read_ply(&path).unwrap();
    assert_eq!(mesh.num_faces(), count_of(&header_counts(&path), "face"));
    mesh.validate().unwrap();
    let tex = mesh.texture.as_ref().unwrap();
    assert_eq!((tex.width, tex.height), (2048, 2048));
    assert_eq!(mesh.uvs.len(), mesh.num_vertices());
    assert!(mesh
        .uvs
        .iter()
        .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y)));
    // UV orientation: the texture colour at a face centre must match the colour of the nearest
    // dense-cloud point much better with our v flip than without it.
    let cloud = read_point_cloud(dir.join("scene_dense.ply")).unwrap();
    let (mut err_ours, mut err_unflipped) = (0.0f64, 0.0f64);
    let step = mesh.num_faces() / 300;
    for f in mesh.faces.iter().step_by(step) {
        let c = Point3::from(
            f.iter()
                .map(|&v| mesh.positions[v as usize].coords)
                .sum::<nalgebra::Vector3<f32>>()
                / 3.0,
        );
        let uv: Vector2<f32> = f
            .iter()
            .map(|&v| mesh.uvs[v as usize])
            .sum::<Vector2<f32>>()
            / 3.0;
        let nearest = (0..cloud.len())
            .min_by(|&a, &b| {
                (cloud.positions[a] - c)
                    .norm_squared()
                    .total_cmp(&(cloud.positions[b] - c).norm_squared())
            })
            .unwrap();
        let truth = cloud.colors[nearest];
        let diff = |s: [f32; 3]| {
            (0..3)
                .map(|k| (s[k] - truth[k] as f32).abs() as f64)
                .sum::<f64>()
        };
        err_ours += diff(sample(tex, uv));
        err_unflipped += diff(sample(tex, Vector2::new(uv.x, 1.0 - uv.y)));
    }
    eprintln!("mean colour error: ours {err_ours:.0}, unflipped {err_unflipped:.0}");
    assert!(
        err_ours * 1.5 < err_unflipped,
        "ours {err_ours}, unflipped {err_unflipped}"
    );
}

fn assert_file_error(result: Result<Mesh, RasterError>, path: &Path, what: &str) {
    match result {
        Ok(_) => panic!("{what}: accepted bad input"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains(&path.display().to_string()),
                "{what}: message does not name the file: {msg}"
            );
        }
    }
}

fn small_mesh() -> Mesh {
    Mesh {
        positions: vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(1.0, 1.0, 1.0),
        ],
        faces: vec![[0, 1, 2], [1, 3, 2]],
        colors: vec![[1, 2, 3, 4]; 4],
        ..Mesh::default()
    }
}

#[test]
fn bad_ply_files_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);
    let header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.ply", vec![]),
        ("garbage.ply", b"\x00\x01garbage\xff\xfe".to_vec()),
        ("no_end_header.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n".to_vec()),
        ("bad_type.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quux x\nend_header\n0\n".to_vec()),
        ("truncated_ascii.ply", format!("{header}0 0 0\n1 0 0\n").into_bytes()),
        ("out_of_range.ply", format!("{header}0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").into_bytes()),
        ("nan.ply", format!("{header}0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n").into_bytes()),
        ("not_number.ply", format!("{header}0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").into_bytes()),
        ("two_corners.ply", format!("{header}0 0 0\n1 0 0\n0 1 0\n2 0 1\n").into_bytes()),
        ("negative_index.ply", format!("{header}0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n").into_bytes()),
        ("no_xyz.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n".to_vec()),
        (
            "lying_binary.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0".to_vec(),
        ),
        (
            "huge_list.ply",
            {
                let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n".to_vec();
                b.extend_from_slice(&u32::MAX.to_le_bytes());
                b
            },
        ),
    ];
    for (name, bytes) in &cases {
        std::fs::write(p(name), bytes).unwrap();
        assert_file_error(read_ply(p(name)), &p(name), name);
    }
    assert_file_error(read_ply(p("missing.ply")), &p("missing.ply"), "missing");
    assert_file_error(read_mesh(p("x.stl")), &p("x.stl"), "unknown extension");
}

#[test]
fn truncated_and_corrupted_binary_ply_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.ply");
    write_ply(&good, &small_mesh(), PlyFormat::BinaryBigEndian).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let path = dir.path().join("bad.ply");
    // Every truncation is an error (the body has no slack), and never a panic.
    for len in 0..bytes.len() {
        std::fs::write(&path, &bytes[..len]).unwrap();
        assert_file_error(read_ply(&path), &path, &format!("truncated to {len}"));
    }
    // Random byte corruption: may or may not parse, must not panic; if it parses, it is valid.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for _ in 0..500 {
        let mut b = bytes.clone();
        for _ in 0..rng.random_range(1..4) {
            let i = rng.random_range(0..b.len());
            b[i] = rng.random();
        }
        std::fs::write(&path, &b).unwrap();
        if let Ok(m) = read_ply(&path) {
            assert!(m
                .faces
                .iter()
                .flatten()
                .all(|&v| (v as usize) < m.positions.len()));
            assert!(m
                .positions
                .iter()
                .all(|p| p.coords.iter().all(|c| c.is_finite())));
        }
    }
}

#[test]
fn bad_obj_and_gltf_files_give_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);
    let cases = [
        ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"),
        ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
        ("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n"),
        (
            "vt.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/2 2/1 3/1\n",
        ),
        ("nan.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        ("text.obj", "v a b c\n"),
        ("short.obj", "v 1 2\n"),
        ("mtl.obj", "mtllib missing.mtl\nv 0 0 0\n"),
        ("g.glb", "glTF\x02\0\0\0garbage"),
        (
            "g.gltf",
            "{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [{}]",
        ),
    ];
    for (name, text) in cases {
        std::fs::write(p(name), text).unwrap();
        assert_file_error(read_mesh(p(name)), &p(name), name);
    }
    // A texture-less OBJ with a non-existent texture in its MTL names the texture.
    std::fs::write(p("m.mtl"), "newmtl a\nmap_Kd nope.png\n").unwrap();
    std::fs::write(
        p("t.obj"),
        "mtllib m.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    assert_file_error(read_obj(p("t.obj")), &p("nope.png"), "missing texture");
}

#[test]
fn truncated_and_corrupted_glb_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.glb");
    let mut mesh = small_mesh();
    mesh.uvs = vec![
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(1.0, 1.0),
    ];
    mesh.texture = Some(sherd_raster::Texture {
        width: 2,
        height: 2,
        rgba: vec![200; 16],
    });
    sherd_raster::io::write_glb(&good, &mesh, &Default::default()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let path = dir.path().join("bad.glb");
    for len in (0..bytes.len()).step_by(7) {
        std::fs::write(&path, &bytes[..len]).unwrap();
        assert_file_error(read_mesh(&path), &path, &format!("truncated to {len}"));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let i = rng.random_range(0..b.len());
        b[i] = rng.random();
        std::fs::write(&path, &b).unwrap();
        if let Ok(m) = read_mesh(&path) {
            assert!(m
                .faces
                .iter()
                .flatten()
                .all(|&v| (v as usize) < m.positions.len()));
        }
    }
}
