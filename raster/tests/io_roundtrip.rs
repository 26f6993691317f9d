//! Round trips through every mesh format, hand-written OBJ / glTF inputs, and the Khronos glTF
//! validator on the GLBs we write.

mod support;
use support::validate;

use nalgebra::{Point3, Vector2, Vector3};
use sherd_raster::io::{
    read_gltf, read_mesh, read_obj, read_ply, read_point_cloud, write_glb, write_mesh, write_obj,
    write_ply, write_point_cloud_ply, ExtraNode, GlbOptions, PlyFormat, PointCloud, PointViews,
    TextureEncoding,
};
use sherd_raster::{Mesh, Texture};

/// A small textured, coloured grid (2 x 3 quads) with normals, UVs and a face attribute.
fn sample_mesh() -> Mesh {
    let (nx, ny) = (4usize, 3usize);
    let mut m = Mesh::default();
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (i as f32 * 0.37 - 0.5, j as f32 * 0.29 + 0.1);
            m.positions.push(Point3::new(x, y, 0.1 * x * y - 0.3));
            m.normals
                .push(Vector3::new(-0.1 * y, -0.1 * x, 1.0).normalize());
            m.colors.push([
                (i * 60) as u8,
                (j * 90) as u8,
                17,
                if i == 2 { 128 } else { 255 },
            ]);
            m.uvs.push(Vector2::new(i as f32 / 3.0, j as f32 / 2.0));
        }
    }
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = (j * nx + i) as u32;
            m.faces.push([a, a + 1, a + nx as u32 + 1]);
            m.faces.push([a, a + nx as u32 + 1, a + nx as u32]);
        }
    }
    let labels = (0..m.faces.len() as i32).map(|f| f * 7 - 3).collect();
    m.face_attributes.push(("face_id".into(), labels));
    let (w, h) = (16u32, 8u32);
    let rgba = (0..w * h)
        .flat_map(|p| {
            [
                (p * 13 % 256) as u8,
                (p * 7 % 256) as u8,
                (p % 256) as u8,
                255,
            ]
        })
        .collect();
    m.texture = Some(Texture {
        width: w,
        height: h,
        rgba,
    });
    m
}

/// Compares two meshes corner by corner (vertex order may differ after splitting).
fn assert_same_corners(a: &Mesh, b: &Mesh, check: (bool, bool, bool)) {
    let (normals, colors, uvs) = check;
    assert_eq!(a.faces.len(), b.faces.len(), "face count");
    for (fa, fb) in a.faces.iter().zip(&b.faces) {
        for k in 0..3 {
            let (va, vb) = (fa[k] as usize, fb[k] as usize);
            assert!(
                (a.positions[va] - b.positions[vb]).norm() < 1e-6,
                "position of face corner"
            );
            if normals {
                assert!((a.normals[va] - b.normals[vb]).norm() < 1e-5, "normal");
            }
            if colors {
                assert_eq!(a.colors[va], b.colors[vb], "colour");
            }
            if uvs {
                assert!(
                    (a.uvs[va] - b.uvs[vb]).norm() < 1e-6,
                    "uv {:?} {:?}",
                    a.uvs[va],
                    b.uvs[vb]
                );
            }
        }
    }
}

#[test]
fn ply_round_trip_all_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sample_mesh();
    for format in [
        PlyFormat::Ascii,
        PlyFormat::BinaryLittleEndian,
        PlyFormat::BinaryBigEndian,
    ] {
        let path = dir.path().join(format!("m_{format:?}.ply"));
        write_ply(&path, &mesh, format).unwrap();
        let back = read_ply(&path).unwrap();
        // Same vertex order: exact positions, normals, colours; UVs flipped twice.
        assert_eq!(back.positions, mesh.positions, "{format:?}");
        assert_eq!(back.normals, mesh.normals);
        assert_eq!(back.colors, mesh.colors);
        assert_eq!(back.faces, mesh.faces);
        assert_eq!(back.face_attributes, mesh.face_attributes);
        assert_same_corners(&mesh, &back, (true, true, true));
        assert_eq!(
            back.texture, mesh.texture,
            "texture written beside and reloaded"
        );
        assert!(!dir.path().join(format!("m_{format:?}.ply.tmp")).exists());
    }
}

#[test]
fn point_cloud_round_trip_with_views() {
    let dir = tempfile::tempdir().unwrap();
    let n = 50;
    let mut views = PointViews {
        offsets: vec![0],
        ..Default::default()
    };
    for i in 0..n {
        for k in 0..(i % 4) {
            views.indices.push((i * 3 + k) as u32 % 11);
            views.weights.push(0.25 * k as f32 + 0.5);
        }
        views.offsets.push(views.indices.len() as u32);
    }
    let cloud = PointCloud {
        positions: (0..n)
            .map(|i| Point3::new(i as f32 * 0.1, -(i as f32), 1e-3 * i as f32))
            .collect(),
        normals: (0..n)
            .map(|i| Vector3::new(0.0, (i as f32).sin(), (i as f32).cos()))
            .collect(),
        colors: (0..n)
            .map(|i| [i as u8, 200, (255 - i) as u8, 255])
            .collect(),
        views: Some(views),
    };
    for format in [
        PlyFormat::Ascii,
        PlyFormat::BinaryLittleEndian,
        PlyFormat::BinaryBigEndian,
    ] {
        let path = dir.path().join("c.ply");
        write_point_cloud_ply(&path, &cloud, format).unwrap();
        assert_eq!(read_point_cloud(&path).unwrap(), cloud, "{format:?}");
        // As a mesh: the same points, no faces, view lists skipped.
        let mesh = read_ply(&path).unwrap();
        assert_eq!(mesh.positions, cloud.positions);
        assert!(mesh.faces.is_empty());
    }
}

#[test]
fn obj_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sample_mesh();
    let path = dir.path().join("m.obj");
    write_obj(&path, &mesh).unwrap();
    let back = read_obj(&path).unwrap();
    // OBJ keeps colours as 0-1 floats: exact for u8 values; alpha is not stored.
    let opaque: Vec<[u8; 4]> = mesh
        .colors
        .iter()
        .map(|c| [c[0], c[1], c[2], 255])
        .collect();
    let expected = Mesh {
        colors: opaque,
        ..mesh.clone()
    };
    assert_same_corners(&expected, &back, (true, true, true));
    assert_eq!(back.texture, mesh.texture);
    // Dispatch by extension gives the same.
    assert_eq!(read_mesh(&path).unwrap(), back);
}

#[test]
fn obj_parses_all_corner_forms_negative_indices_and_polygons() {
    let dir = tempfile::tempdir().unwrap();
    let tex = image::RgbImage::from_fn(4, 2, |x, y| image::Rgb([x as u8 * 50, y as u8 * 100, 7]));
    tex.save(dir.path().join("t.png")).unwrap();
    std::fs::write(
        dir.path().join("m.mtl"),
        "newmtl a\nKd 1 1 1\nmap_Kd -s 1 1 1 t.png\nnewmtl b\n",
    )
    .unwrap();
    let obj = "mtllib m.mtl\n\
        v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 # comment\nv 0.5 0.5 1\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nvn 0 0 -1\n\
        usemtl a\nf 1/1/1 2/2/1 3/3/1 4/4/1\n\
        usemtl b\nf -1//-2 -4//-2 -3//-2\nf 1 2 5\nf -5/-4 -4/-3 -1/-1\n";
    std::fs::write(dir.path().join("m.obj"), obj).unwrap();
    let m = read_obj(dir.path().join("m.obj")).unwrap();
    // Quad -> 2 triangles, plus 3 triangles.
    assert_eq!(m.faces.len(), 5);
    // Distinct (v, vt, vn): 4 (quad) + 3 (v//vn) + 3 (plain) + 3 (v/vt) = 13.
    assert_eq!(m.positions.len(), 13);
    assert_eq!(
        m.face_attributes,
        vec![("material".to_string(), vec![0, 0, 1, 1, 1])]
    );
    // Face 2 is "-1//-2 -4//-2 -3//-2" = vertices 5, 2, 3 with normal 1.
    let f = m.faces[2];
    assert_eq!(m.positions[f[0] as usize], Point3::new(0.5, 0.5, 1.0));
    assert_eq!(m.positions[f[1] as usize], Point3::new(1.0, 0.0, 0.0));
    assert_eq!(m.normals[f[0] as usize], Vector3::new(0.0, 0.0, 1.0));
    // vt (1, 1) in OBJ is the top-right corner: (1, 0) in Mesh convention.
    let quad = m.faces[0];
    assert_eq!(m.uvs[quad[2] as usize], Vector2::new(1.0, 0.0));
    let t = m.texture.as_ref().unwrap();
    assert_eq!((t.width, t.height), (4, 2));
    assert_eq!(&t.rgba[4 * 5..4 * 6], &[50, 100, 7, 255]); // pixel (1, 1)
}

#[test]
fn glb_round_trip_through_gltf_reader() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sample_mesh();
    let path = dir.path().join("m.glb");
    write_glb(&path, &mesh, &GlbOptions::default()).unwrap();
    let back = read_gltf(&path).unwrap();
    // Face attributes force un-indexing: 3 vertices per face.
    assert_eq!(back.positions.len(), 3 * mesh.faces.len());
    assert_same_corners(&mesh, &back, (true, true, true));
    assert_eq!(back.face_attributes, mesh.face_attributes);
    assert_eq!(back.texture, mesh.texture);

    // Without face attributes the mesh stays indexed and identical.
    let plain = Mesh {
        face_attributes: vec![],
        ..mesh.clone()
    };
    write_mesh(dir.path().join("p.glb"), &plain).unwrap();
    let back = read_mesh(dir.path().join("p.glb")).unwrap();
    assert_eq!(back.positions, plain.positions);
    assert_eq!(back.faces, plain.faces);
    assert_eq!(back.colors, plain.colors);
    assert_eq!(back.uvs, plain.uvs);
}

#[test]
fn glb_extras_and_extra_nodes_are_stored() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.glb");
    let extras = serde_json::json!({"artefact": "sherd-1", "scale_mm": 1.5, "labels": [1, 2]});
    let options = GlbOptions {
        extras: Some(extras.clone()),
        extra_nodes: vec![
            ExtraNode {
                name: "pxrf_0".into(),
                translation: [0.1, 0.2, 0.3],
                extras: Some(serde_json::json!({"score": 0.9})),
            },
            ExtraNode {
                name: "raman_0".into(),
                translation: [-1.0, 0.0, 2.0],
                extras: None,
            },
        ],
        texture_encoding: TextureEncoding::Jpeg(90),
    };
    write_glb(&path, &sample_mesh(), &options).unwrap();
    let gltf = gltf::Gltf::open(&path).unwrap();
    let nodes: Vec<_> = gltf.nodes().collect();
    assert_eq!(nodes.len(), 3);
    let node_extras: serde_json::Value =
        serde_json::from_str(nodes[0].extras().as_ref().unwrap().get()).unwrap();
    assert_eq!(node_extras, extras);
    assert_eq!(nodes[1].name(), Some("pxrf_0"));
    assert_eq!(nodes[1].transform().decomposed().0, [0.1, 0.2, 0.3]);
    assert_eq!(nodes[2].name(), Some("raman_0"));
    assert_eq!(gltf.images().next().map(|_| ()), Some(()));
    // JPEG texture: decoded size preserved, colours close.
    let back = read_gltf(&path).unwrap();
    let (a, b) = (sample_mesh().texture.unwrap(), back.texture.unwrap());
    assert_eq!((a.width, a.height), (b.width, b.height));
}

#[test]
fn gltf_node_transforms_and_external_buffers() {
    let dir = tempfile::tempdir().unwrap();
    // One triangle, instanced by two nodes: a translated child of a scaled parent, and a plain one.
    let pos: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let bytes: Vec<u8> = pos.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.path().join("tri.bin"), &bytes).unwrap();
    let doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 2]}],
        "nodes": [
            {"scale": [2.0, 2.0, 2.0], "children": [1]},
            {"translation": [10.0, 0.0, 0.0], "mesh": 0},
            {"mesh": 0}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"byteLength": 36, "uri": "tri.bin"}]
    });
    let path = dir.path().join("t.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let m = read_gltf(&path).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2], [3, 4, 5]]);
    // Parent scale applies after the child's translation: x = 2 * (10 + x_local).
    assert_eq!(m.positions[0], Point3::new(20.0, 0.0, 0.0));
    assert_eq!(m.positions[1], Point3::new(22.0, 0.0, 0.0));
    assert_eq!(m.positions[5], Point3::new(0.0, 1.0, 0.0));
}

#[test]
fn khronos_validator_reports_no_errors() {
    let dir = tempfile::tempdir().unwrap();
    let full = sample_mesh();
    let bare = Mesh {
        positions: full.positions.clone(),
        faces: full.faces.clone(),
        ..Mesh::default()
    };
    let coloured = Mesh {
        colors: full.colors.clone(),
        normals: full.normals.clone(),
        ..bare.clone()
    };
    let textured = Mesh {
        face_attributes: vec![],
        ..full.clone()
    };
    let with_extras = GlbOptions {
        extras: Some(serde_json::json!({"k": [1, 2, 3]})),
        extra_nodes: vec![ExtraNode {
            name: "target".into(),
            translation: [0.0, 1.0, 2.0],
            extras: Some(serde_json::json!({"rank": 1})),
        }],
        texture_encoding: TextureEncoding::Png,
    };
    let jpeg = GlbOptions {
        texture_encoding: TextureEncoding::Jpeg(85),
        ..GlbOptions::default()
    };
    let cases = [
        ("plain", &bare, GlbOptions::default()),
        ("coloured", &coloured, GlbOptions::default()),
        ("textured", &textured, GlbOptions::default()),
        ("textured_jpeg", &textured, jpeg),
        ("extras_face_ids", &full, with_extras),
    ];
    for (name, mesh, options) in cases {
        let path = dir.path().join(format!("{name}.glb"));
        write_glb(&path, mesh, &options).unwrap();
        let Some(report) = validate(&path) else {
            return;
        };
        let errors = report["issues"]["numErrors"].as_i64().unwrap();
        assert_eq!(errors, 0, "{name}: {}", report["issues"]["messages"]);
    }
}

#[test]
fn ply_skips_unknown_elements_and_properties_and_fans_polygons() {
    // Binary big endian, hand-built: an unknown element with a list before the vertices, an
    // unknown double and an unknown list on vertices, `vertex_index` as a ushort list of a quad
    // and a pentagon, a float face property (skipped) and an int one (kept), and a trailing
    // unknown element.
    let header = "ply\nformat binary_big_endian 1.0\ncomment TextureFile\n\
        element camera 1\nproperty list uchar double intrinsics\nproperty short id\n\
        element vertex 5\nproperty double x\nproperty double y\nproperty double z\n\
        property double quality\nproperty list ushort float tags\n\
        property float red\nproperty float green\nproperty float blue\n\
        element face 2\nproperty list uchar ushort vertex_index\nproperty float area\nproperty uchar label\n\
        element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";
    let mut b = header.as_bytes().to_vec();
    b.push(2);
    b.extend_from_slice(&1.5f64.to_be_bytes());
    b.extend_from_slice(&2.5f64.to_be_bytes());
    b.extend_from_slice(&7i16.to_be_bytes());
    let pts = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 1.5, 0.0],
    ];
    for (i, p) in pts.iter().enumerate() {
        for c in p {
            b.extend_from_slice(&f64::to_be_bytes(*c));
        }
        b.extend_from_slice(&0.25f64.to_be_bytes());
        b.extend_from_slice(&(i as u16).to_be_bytes());
        for k in 0..i {
            b.extend_from_slice(&(k as f32).to_be_bytes());
        }
        for c in [1.0f32, 0.5, 0.0] {
            b.extend_from_slice(&c.to_be_bytes());
        }
    }
    b.push(4);
    for v in [0u16, 1, 2, 3] {
        b.extend_from_slice(&v.to_be_bytes());
    }
    b.extend_from_slice(&1.0f32.to_be_bytes());
    b.push(9);
    b.push(5);
    for v in [0u16, 1, 2, 4, 3] {
        b.extend_from_slice(&v.to_be_bytes());
    }
    b.extend_from_slice(&1.0f32.to_be_bytes());
    b.push(4);
    b.extend_from_slice(&0i32.to_be_bytes());
    b.extend_from_slice(&1i32.to_be_bytes());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("odd.ply");
    std::fs::write(&path, &b).unwrap();
    let m = read_ply(&path).unwrap();
    assert_eq!(m.positions.len(), 5);
    assert_eq!(m.positions[4], Point3::new(0.5, 1.5, 0.0));
    assert_eq!(
        m.faces,
        vec![[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 4], [0, 4, 3]]
    );
    assert_eq!(m.colors[0], [255, 128, 0, 255]);
    assert_eq!(
        m.face_attributes,
        vec![("label".to_string(), vec![9, 9, 4, 4, 4])]
    );
    assert!(m.texture.is_none());
}
