//! Property tests of the mesh readers (PLY, OBJ, glTF/GLB), the in-`cargo test` half of issue
//! 21 (the fuzz targets in `fuzz/` are the long-running half): a valid file written by our
//! writers reads back to the same mesh, and mutations of it (truncation, byte flips, lying
//! counts, huge numbers, NaN/Inf) give `Ok` or `Err`, never a panic, and never one allocation
//! beyond a bound proportional to the input.

use std::path::Path;

use nalgebra::{Point3, Vector2, Vector3};
use proptest::prelude::*;
use sherd_raster::io::glb::encode_glb;
use sherd_raster::io::{
    parse_gltf, parse_obj, parse_ply, parse_point_cloud, write_obj, write_ply, GlbOptions,
    PlyFormat,
};
use sherd_raster::Mesh;

/// Records the largest single allocation (see `bounded`).
#[global_allocator]
static ALLOC: sherd_io::fault::PeakAlloc = sherd_io::fault::PeakAlloc;

/// Runs `f` and fails if one allocation exceeded 1 MiB + 256 bytes per input byte.
fn bounded<T>(input_len: usize, f: impl FnOnce() -> T) -> T {
    let (out, peak) = sherd_io::fault::peak_allocation(f);
    let limit = (1 << 20) + 256 * input_len;
    assert!(
        peak <= limit,
        "an allocation of {peak} bytes for a {input_len}-byte input"
    );
    out
}

fn finite() -> impl Strategy<Value = f32> {
    -1000.0f32..1000.0
}

/// A small mesh with distinct corners per face and, optionally, each attribute.
fn mesh() -> impl Strategy<Value = Mesh> {
    (3usize..12, 1usize..12, any::<[bool; 4]>()).prop_flat_map(|(n, f, has)| {
        (
            proptest::collection::vec((finite(), finite(), finite()), n),
            proptest::collection::vec(
                proptest::sample::subsequence((0..n as u32).collect::<Vec<_>>(), 3).prop_shuffle(),
                f,
            ),
            proptest::collection::vec(any::<[u8; 4]>(), n),
            proptest::collection::vec((0.0f32..1.0, 0.0f32..1.0), n),
            proptest::collection::vec(-5i32..5, f),
        )
            .prop_map(move |(p, faces, colors, uvs, attr)| Mesh {
                positions: p.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect(),
                faces: faces.iter().map(|v| [v[0], v[1], v[2]]).collect(),
                normals: if has[0] {
                    p.iter().map(|&(x, y, z)| Vector3::new(z, x, y)).collect()
                } else {
                    vec![]
                },
                colors: if has[1] {
                    colors.iter().map(|c| [c[0], c[1], c[2], 255]).collect()
                } else {
                    vec![]
                },
                uvs: if has[2] {
                    uvs.iter().map(|&(u, v)| Vector2::new(u, v)).collect()
                } else {
                    vec![]
                },
                texture: None,
                face_attributes: if has[3] {
                    vec![("label".into(), attr)]
                } else {
                    vec![]
                },
            })
    })
}

/// One damage to a file.
#[derive(Debug, Clone)]
enum Mutation {
    Truncate(f64),
    Flip(f64, u8),
    /// Overwrites 4 or 8 bytes with a value that is a lie as a count or a size.
    Huge(f64, u64),
    /// Overwrites 4 bytes with a non-finite f32.
    NonFinite(f64, f32),
    /// Replaces the k-th decimal number of the text (header counts, JSON fields) with a value.
    Number(usize, String),
    Insert(f64, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = 0.0f64..1.0;
    let lie = prop_oneof![
        Just(0u64),
        Just(u64::from(u32::MAX)),
        Just(u64::MAX),
        Just(1 << 31),
        Just(1 << 40),
        any::<u64>()
    ];
    let number = prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("4294967295".to_string()),
        Just("18446744073709551615".to_string()),
        Just("99999999999999999999999".to_string()),
        Just("1e300".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        (0u32..100).prop_map(|v| v.to_string()),
    ];
    prop_oneof![
        at.clone().prop_map(Mutation::Truncate),
        (at.clone(), any::<u8>()).prop_map(|(a, b)| Mutation::Flip(a, b)),
        (at.clone(), lie).prop_map(|(a, v)| Mutation::Huge(a, v)),
        (
            at.clone(),
            prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)]
        )
            .prop_map(|(a, v)| Mutation::NonFinite(a, v)),
        (0usize..64, number).prop_map(|(k, s)| Mutation::Number(k, s)),
        (at, proptest::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(a, b)| Mutation::Insert(a, b)),
    ]
}

/// Applies `m` to `bytes`; `text_end` bounds `Number` to the text part (a PLY header, GLB JSON).
fn apply(bytes: &mut Vec<u8>, m: &Mutation, text_end: usize) {
    let pos = |f: f64, len: usize| ((f * len as f64) as usize).min(len.saturating_sub(1));
    if bytes.is_empty() {
        return;
    }
    match m {
        Mutation::Truncate(f) => bytes.truncate(pos(*f, bytes.len())),
        Mutation::Flip(f, b) => {
            let i = pos(*f, bytes.len());
            bytes[i] ^= b | 1;
        }
        Mutation::Huge(f, v) => {
            let i = pos(*f, bytes.len());
            let le = v.to_le_bytes();
            let n = if *v > u64::from(u32::MAX) { 8 } else { 4 };
            for (k, b) in le.iter().take(n).enumerate() {
                if let Some(x) = bytes.get_mut(i + k) {
                    *x = *b;
                }
            }
        }
        Mutation::NonFinite(f, v) => {
            let i = pos(*f, bytes.len());
            for (k, b) in v.to_le_bytes().iter().enumerate() {
                if let Some(x) = bytes.get_mut(i + k) {
                    *x = *b;
                }
            }
        }
        Mutation::Number(k, s) => {
            let end = text_end.min(bytes.len());
            let mut starts = Vec::new();
            let mut i = 0;
            while i < end {
                if bytes[i].is_ascii_digit() {
                    let s0 = i;
                    while i < end && bytes[i].is_ascii_digit() {
                        i += 1;
                    }
                    starts.push((s0, i));
                } else {
                    i += 1;
                }
            }
            if let Some(&(a, b)) = starts.get(k % starts.len().max(1)) {
                bytes.splice(a..b, s.bytes());
            }
        }
        Mutation::Insert(f, ins) => {
            let i = pos(*f, bytes.len());
            bytes.splice(i..i, ins.iter().copied());
        }
    }
}

fn close(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-5 * (1.0 + x.abs()))
}

fn assert_same_mesh(read: &Mesh, written: &Mesh) {
    let flat = |v: &[Point3<f32>]| {
        v.iter()
            .flat_map(|p| p.coords.data.0[0])
            .collect::<Vec<_>>()
    };
    assert!(close(&flat(&read.positions), &flat(&written.positions)));
    assert_eq!(read.faces, written.faces);
    assert_eq!(read.colors, written.colors);
    let n = |v: &[Vector3<f32>]| v.iter().flat_map(|p| p.data.0[0]).collect::<Vec<_>>();
    assert!(close(&n(&read.normals), &n(&written.normals)));
    let uv = |v: &[Vector2<f32>]| v.iter().flat_map(|p| p.data.0[0]).collect::<Vec<_>>();
    assert!(close(&uv(&read.uvs), &uv(&written.uvs)));
}

/// Header length of a PLY file (where `Number` mutations go).
fn ply_header_len(bytes: &[u8]) -> usize {
    bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .map_or(bytes.len(), |p| p + 11)
}

fn ply_bytes(mesh: &Mesh, format: PlyFormat, dir: &Path) -> Vec<u8> {
    let path = dir.join("m.ply");
    write_ply(&path, mesh, format).expect("write PLY");
    std::fs::read(&path).expect("read PLY back")
}

fn format() -> impl Strategy<Value = PlyFormat> {
    prop_oneof![
        Just(PlyFormat::Ascii),
        Just(PlyFormat::BinaryLittleEndian),
        Just(PlyFormat::BinaryBigEndian)
    ]
}

/// GLB container of a JSON chunk and a BIN chunk (lengths made consistent).
fn pack_glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

/// Splits a GLB into its JSON and BIN chunks.
fn unpack_glb(glb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let u32_at = |i: usize| u32::from_le_bytes(glb[i..i + 4].try_into().unwrap()) as usize;
    let jl = u32_at(12);
    let json = glb[20..20 + jl].to_vec();
    let bl = u32_at(20 + jl);
    let bin = glb[28 + jl..28 + jl + bl].to_vec();
    (json, bin)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn ply_round_trips(m in mesh(), f in format()) {
        let dir = tempfile::tempdir().unwrap();
        let bytes = ply_bytes(&m, f, dir.path());
        let read = parse_ply(&bytes, Path::new("m.ply")).unwrap();
        assert_same_mesh(&read, &m);
        prop_assert_eq!(read.face_attributes, m.face_attributes);
    }

    #[test]
    fn ply_mutations_never_panic(
        m in mesh(),
        f in format(),
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = ply_bytes(&m, f, dir.path());
        for mu in &muts {
            let h = ply_header_len(&bytes);
            apply(&mut bytes, mu, h);
        }
        let path = Path::new("m.ply");
        if let Ok(mesh) = bounded(bytes.len(), || parse_ply(&bytes, path)) {
            prop_assert!(mesh.faces.iter().flatten().all(|&v| (v as usize) < mesh.positions.len()));
            for len in [mesh.normals.len(), mesh.colors.len(), mesh.uvs.len()] {
                prop_assert!(len == 0 || len == mesh.positions.len());
            }
        }
        let _ = bounded(bytes.len(), || parse_point_cloud(&bytes, path));
    }

    #[test]
    fn obj_round_trips_and_mutations_never_panic(
        m in mesh(),
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        let m = Mesh { face_attributes: vec![], ..m };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.obj");
        write_obj(&path, &m).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let read = parse_obj(&bytes, &path).unwrap();
        // OBJ splits vertices per (v, vt, vn) corner: compare the corners' positions.
        let corner = |mesh: &Mesh| -> Vec<f32> {
            mesh.faces.iter().flatten().flat_map(|&v| mesh.positions[v as usize].coords.data.0[0]).collect()
        };
        prop_assert!(close(&corner(&read), &corner(&m)));
        prop_assert_eq!(read.faces.len(), m.faces.len());
        for mu in &muts {
            let len = bytes.len();
            apply(&mut bytes, mu, len);
        }
        let _ = bounded(bytes.len(), || parse_obj(&bytes, Path::new("m.obj")));
    }

    #[test]
    fn glb_round_trips_and_mutations_never_panic(
        m in mesh(),
        muts in proptest::collection::vec(mutation(), 1..4),
        json_level in any::<bool>(),
    ) {
        let glb = encode_glb(&m, &GlbOptions::default()).unwrap();
        let read = parse_gltf(&glb, Path::new("m.glb")).unwrap();
        let corner = |mesh: &Mesh| -> Vec<f32> {
            mesh.faces.iter().flatten().flat_map(|&v| mesh.positions[v as usize].coords.data.0[0]).collect()
        };
        prop_assert!(close(&corner(&read), &corner(&m)));
        prop_assert_eq!(&read.face_attributes, &m.face_attributes);
        let bytes = if json_level {
            // Lying accessor counts, offsets, strides and lengths in a well-formed container.
            let (mut json, bin) = unpack_glb(&glb);
            for mu in &muts {
                let len = json.len();
                apply(&mut json, mu, len);
            }
            pack_glb(&json, &bin)
        } else {
            let mut b = glb.clone();
            for mu in &muts {
                apply(&mut b, mu, 0);
            }
            b
        };
        let _ = bounded(bytes.len(), || parse_gltf(&bytes, Path::new("m.glb")));
    }
}

/// Regressions found by the fuzz targets and the properties above, kept as plain cases.
#[test]
fn ply_element_without_properties_and_a_huge_count_is_instant() {
    let text = b"ply\nformat binary_little_endian 1.0\nelement junk 18446744073709551615\n\
                 element vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let mesh = parse_ply(text, Path::new("junk.ply")).unwrap();
    assert!(mesh.positions.is_empty());
    let ascii = b"ply\nformat ascii 1.0\nelement junk 18446744073709551615\nend_header\n";
    assert!(parse_ply(ascii, Path::new("junk.ply")).is_ok());
}

#[test]
fn ply_with_two_vertex_elements_is_refused() {
    let text = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                 property float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
                 element vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                 end_header\n0 0 0 0 0 1\n1 1 1\n";
    let err = parse_ply(text, Path::new("two.ply"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("two.ply") && err.contains("more than one vertex element"),
        "{err}"
    );
}

#[test]
fn gltf_with_a_wrongly_typed_or_oversized_accessor_is_an_error() {
    let m = Mesh {
        positions: vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ],
        faces: vec![[0, 1, 2]],
        ..Mesh::default()
    };
    let glb = encode_glb(&m, &GlbOptions::default()).unwrap();
    let (json, bin) = unpack_glb(&glb);
    let json = String::from_utf8(json).unwrap();
    for (from, to) in [
        // POSITION as UNSIGNED_BYTE: the gltf crate would reach `unreachable!()` / a mis-sized read.
        ("\"componentType\":5126", "\"componentType\":5121"),
        // Indices as FLOAT.
        ("\"componentType\":5125", "\"componentType\":5126"),
        // A count far past the buffer view.
        ("\"count\":3", "\"count\":4000000000"),
        ("\"count\":3", "\"count\":0"),
    ] {
        assert!(json.contains(from), "{from} not in {json}");
        let bad = pack_glb(json.replacen(from, to, 1).as_bytes(), &bin);
        let err = parse_gltf(&bad, Path::new("bad.glb"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("bad.glb"), "{err}");
    }
}

#[test]
fn gltf_uri_that_does_not_percent_decode_is_an_error() {
    let json = br#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"%FF.bin"}]}"#;
    let err = parse_gltf(json, Path::new("uri.gltf"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("percent-decode"), "{err}");
}

#[test]
fn gltf_shared_child_node_is_an_error() {
    // Node 1 is a child of node 0 twice: without the visited check, 64 levels of this would
    // take 2^64 visits.
    let m = Mesh {
        positions: vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ],
        faces: vec![[0, 1, 2]],
        ..Mesh::default()
    };
    let glb = encode_glb(&m, &GlbOptions::default()).unwrap();
    let (json, bin) = unpack_glb(&glb);
    let mut doc: serde_json::Value = serde_json::from_slice(&json).unwrap();
    doc["nodes"] = serde_json::json!([{"children": [1, 1]}, {"mesh": 0}]);
    doc["scenes"] = serde_json::json!([{"nodes": [0]}]);
    doc["scene"] = serde_json::json!(0);
    let bad = pack_glb(&serde_json::to_vec(&doc).unwrap(), &bin);
    let err = parse_gltf(&bad, Path::new("dag.glb"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("reached twice"), "{err}");
}

#[test]
fn glb_header_with_a_length_under_12_is_an_error() {
    // Found by the `glb` fuzz target: gltf computed `length - 12` unchecked.
    for len in [0u32, 11] {
        let mut glb = b"glTF".to_vec();
        glb.extend_from_slice(&2u32.to_le_bytes());
        glb.extend_from_slice(&len.to_le_bytes());
        let err = parse_gltf(&glb, Path::new("short.glb"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("short.glb") && err.contains("12 bytes"),
            "{err}"
        );
    }
    assert!(parse_gltf(b"glTF\x02\0\0", Path::new("short.glb")).is_err());
}
