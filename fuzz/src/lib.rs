//! Shared pieces of the fuzz targets: how one fuzz input is split into several files, the
//! invariants a successfully parsed value must hold, and one entry point per target (so the
//! targets themselves are one line and `make_seeds` writes inputs in the same layout).

use std::path::Path;

use sherd_raster::Mesh;

/// Splits `data` into `n` parts: each part but the last is a 2-byte little-endian length and
/// that many bytes (fewer at the end of the input); the last part is the rest.
pub fn split(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts = Vec::with_capacity(n);
    let mut rest = data;
    for _ in 1..n {
        let len = match rest {
            [a, b, tail @ ..] => {
                rest = tail;
                usize::from(u16::from_le_bytes([*a, *b]))
            }
            _ => {
                rest = &[];
                0
            }
        };
        let (part, tail) = rest.split_at(len.min(rest.len()));
        parts.push(part);
        rest = tail;
    }
    parts.push(rest);
    parts
}

/// The inverse of [`split`]: joins parts (all but the last at most 65535 bytes).
pub fn join(parts: &[&[u8]]) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, p) in parts.iter().enumerate() {
        if i + 1 < parts.len() {
            let len = u16::try_from(p.len()).expect("seed part longer than 65535 bytes");
            out.extend_from_slice(&len.to_le_bytes());
        }
        out.extend_from_slice(p);
    }
    out
}

/// Panics when a mesh a reader accepted breaks `Mesh`'s invariants (the fuzzer reports the
/// panic as a crash): attributes empty or one per vertex, face indices in range, one face
/// attribute value per face, finite positions, texture size consistent.
pub fn check_mesh(mesh: &Mesh) {
    let n = mesh.positions.len();
    assert!(mesh
        .positions
        .iter()
        .all(|p| p.coords.iter().all(|c| c.is_finite())));
    for len in [mesh.normals.len(), mesh.colors.len(), mesh.uvs.len()] {
        assert!(
            len == 0 || len == n,
            "attribute of {len} entries for {n} vertices"
        );
    }
    assert!(mesh.faces.iter().flatten().all(|&v| (v as usize) < n));
    for (name, values) in &mesh.face_attributes {
        assert_eq!(values.len(), mesh.faces.len(), "face attribute {name}");
    }
    if let Some(t) = &mesh.texture {
        assert_eq!(t.rgba.len(), t.width as usize * t.height as usize * 4);
    }
}

/// `ply`: the input is a PLY file, read as a mesh and as a point cloud.
pub fn fuzz_ply(data: &[u8]) {
    let path = Path::new("fuzz.ply");
    if let Ok(mesh) = sherd_raster::io::parse_ply(data, path) {
        check_mesh(&mesh);
    }
    if let Ok(cloud) = sherd_raster::io::parse_point_cloud(data, path) {
        let n = cloud.positions.len();
        assert!(cloud.normals.is_empty() || cloud.normals.len() == n);
        assert!(cloud.colors.is_empty() || cloud.colors.len() == n);
        if let Some(v) = &cloud.views {
            assert_eq!(v.offsets.len(), n + 1);
            for i in 0..n {
                let _ = v.views_of(i);
            }
        }
    }
}

/// `obj`: the input is an OBJ file (material libraries are not opened).
pub fn fuzz_obj(data: &[u8]) {
    if let Ok(mesh) = sherd_raster::io::parse_obj(data, Path::new("fuzz.obj")) {
        check_mesh(&mesh);
    }
}

/// `glb`: the input is a GLB or a glTF JSON file with embedded buffers.
pub fn fuzz_glb(data: &[u8]) {
    if let Ok(mesh) = sherd_raster::io::parse_gltf(data, Path::new("fuzz.glb")) {
        check_mesh(&mesh);
    }
}

/// `envi_header`: the input is split into a header and a data file. The header is parsed;
/// when it parses, both files are written to a temporary folder, the cube is opened and read
/// through every accessor.
pub fn fuzz_envi(data: &[u8]) {
    use sherd_segment::envi::{EnviCube, EnviHeader, OpenOptions};
    let parts = split(data, 2);
    let text = String::from_utf8_lossy(parts[0]);
    let Ok(header) = EnviHeader::parse(&text) else {
        return;
    };
    // What we write must parse again.
    let again = EnviHeader::parse(&header.to_text());
    if let Ok(h) = &again {
        assert_eq!(
            (h.samples, h.lines, h.bands),
            (header.samples, header.lines, header.bands)
        );
    }
    let Ok(dir) = tempfile::tempdir() else {
        return;
    };
    let hdr = dir.path().join("cube.hdr");
    let raw = dir.path().join("cube.raw");
    if std::fs::write(&hdr, parts[0]).is_err() || std::fs::write(&raw, parts[1]).is_err() {
        return;
    }
    let Ok(cube) = EnviCube::open(&hdr, &OpenOptions::default()) else {
        return;
    };
    let (ls, ss, bs) = (cube.lines(), cube.samples(), cube.bands());
    let _ = cube.value(ls, 0, 0);
    let _ = cube.value(ls - 1, ss - 1, bs - 1);
    let _ = cube.band(bs - 1);
    let _ = cube.band(bs);
    let _ = cube.pixel(ls - 1, ss - 1);
    let _ = cube.line(ls - 1);
    assert_eq!(cube.to_bip_f32().len(), ls * ss * bs);
}

/// `colmap_binary`: the input is split into `cameras.bin`, `images.bin` and `points3D.bin`.
pub fn fuzz_colmap_binary(data: &[u8]) {
    use sherd_sfm::model::{parse_binary, BinaryModelFiles};
    let p = split(data, 3);
    let files = BinaryModelFiles {
        cameras: p[0],
        images: p[1],
        points3d: p[2],
    };
    let _ = parse_binary(&files, Path::new("fuzz"));
}

/// `colmap_text`: the input is split into `cameras.txt`, `images.txt`, `points3D.txt`,
/// `rigs.txt` and `frames.txt` (the last two absent when empty).
pub fn fuzz_colmap_text(data: &[u8]) {
    use sherd_sfm::model::{parse_text, TextModelFiles};
    let p: Vec<String> = split(data, 5)
        .into_iter()
        .map(|b| String::from_utf8_lossy(b).into_owned())
        .collect();
    let files = TextModelFiles {
        cameras: &p[0],
        images: &p[1],
        points3d: &p[2],
        rigs: optional(&p[3]),
        frames: optional(&p[4]),
    };
    let _ = parse_text(&files, Path::new("fuzz"));
}

/// `Some(s)` unless `s` is empty (an absent optional file).
fn optional(s: &str) -> Option<&str> {
    (!s.is_empty()).then_some(s)
}

/// `database_blobs`: byte 0 picks the decoder (keypoints, descriptors, matches, two-view
/// geometry, camera params), bytes 1..17 are the row's `rows` and `cols` (i64 LE), the rest is
/// the blob (split into the seven blobs of a two-view geometry row).
pub fn fuzz_database_blobs(data: &[u8]) {
    use sherd_sfm::database::{
        decode_camera_params, decode_descriptors, decode_keypoints, decode_matches,
        decode_two_view_geometry, TwoViewGeometryRow,
    };
    let [kind, rest @ ..] = data else { return };
    let Some((head, blob)) = rest.split_at_checked(16) else {
        return;
    };
    let i64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&head[i..i + 8]);
        i64::from_le_bytes(b)
    };
    let (rows, cols) = (i64_at(0), i64_at(8));
    match kind % 5 {
        0 => {
            if let Ok(k) = decode_keypoints(rows, cols, blob) {
                assert_eq!(k.len() as i64, rows);
            }
        }
        1 => {
            if let Ok(d) = decode_descriptors(rows, cols, blob) {
                assert_eq!(d.len() as i64, rows);
            }
        }
        2 => {
            if let Ok(m) = decode_matches(rows, cols, blob) {
                assert_eq!(m.len() as i64, rows);
            }
        }
        3 => {
            let p = split(blob, 7);
            let opt = |b: &[u8]| (!b.is_empty()).then(|| b.to_vec());
            let row = TwoViewGeometryRow {
                pair_id: rows as u64,
                rows: cols & 0xffff,
                cols: cols >> 16,
                data: opt(p[0]),
                config: rows & 0xf,
                f: opt(p[1]),
                e: opt(p[2]),
                h: opt(p[3]),
                qvec: opt(p[4]),
                tvec: opt(p[5]),
            };
            if let Ok(g) = decode_two_view_geometry(&row) {
                let _ = g.inverted();
            }
        }
        _ => {
            let _ = decode_camera_params(rows, blob);
        }
    }
}
