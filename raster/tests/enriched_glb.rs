//! The enriched GLB: a synthetic textured sheet seen by an HSI camera, two HSI layers, targets;
//! checked with the Khronos validator and read back with the `gltf` crate.

mod support;
use support::validate;

use nalgebra::{Point2, Point3, UnitQuaternion, Vector2, Vector3};
use serde_json::{json, Value};
use sherd_raster::io::{
    approach_rotation, encode_enriched_glb, read_gltf, write_enriched_glb, EnrichedGlb, GltfCamera,
    HsiLayer, HsiOverlay, LayerSampling, Marker, MarkerGroup, TextureEncoding,
};
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3, Texture};

const HSI_W: u32 = 40;
const HSI_H: u32 = 30;

/// A gently curved 12 x 9 sheet in z ~ 0 with normals, UVs and a photo texture.
fn sheet() -> Mesh {
    let (nx, ny) = (12usize, 9usize);
    let mut m = Mesh::default();
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (
                i as f32 / (nx - 1) as f32 - 0.5,
                j as f32 / (ny - 1) as f32 - 0.5,
            );
            m.positions.push(Point3::new(x, y, 0.2 * x * x));
            m.normals.push(Vector3::new(-0.4 * x, 0.0, 1.0).normalize());
            m.uvs.push(Vector2::new(x + 0.5, 0.5 - y));
        }
    }
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = (j * nx + i) as u32;
            let n = nx as u32;
            m.faces.push([a, a + 1, a + n + 1]);
            m.faces.push([a, a + n + 1, a + n]);
        }
    }
    let (w, h) = (32u32, 32u32);
    let rgba = (0..w * h)
        .flat_map(|p| [(p % w * 8) as u8, (p / w * 8) as u8, 90, 255])
        .collect();
    m.texture = Some(Texture {
        width: w,
        height: h,
        rgba,
    });
    m
}

/// The HSI camera: 1.5 units in front of the sheet (+z side), slightly rotated, looking at it.
fn hsi_camera() -> (Camera, Rigid3) {
    let camera = Camera::new(
        CameraModelId::Pinhole,
        HSI_W,
        HSI_H,
        vec![45.0, 47.0, 20.5, 14.5],
    )
    .unwrap();
    // COLMAP: the camera looks down its +z; turn it to look down the model's -z, plus a tilt.
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI + 0.1);
    let centre = Vector3::new(0.05, -0.1, 1.5);
    let cam_from_world = Rigid3::new(rotation, -(rotation * centre));
    (camera, cam_from_world)
}

/// Pixels of the sheet's vertices in the HSI camera; vertices with x > 0.3 count as hidden.
fn overlay(mesh: &Mesh, camera: &Camera, cam_from_world: &Rigid3) -> HsiOverlay {
    let pixel_of_vertex: Vec<Option<[f32; 2]>> = mesh
        .positions
        .iter()
        .map(|p| {
            if p.x > 0.3 {
                return None;
            }
            let in_cam = cam_from_world.transform_point(&p.cast::<f64>());
            let px = camera.project(&in_cam.coords)?;
            let inside =
                (0.0..=HSI_W as f64).contains(&px.x) && (0.0..=HSI_H as f64).contains(&px.y);
            inside.then_some([px.x as f32, px.y as f32])
        })
        .collect();
    let seen = pixel_of_vertex.iter().filter(|p| p.is_some()).count();
    assert!(seen > 20 && seen + 20 < mesh.positions.len(), "{seen} seen");
    let cluster = |x: f32| if x < HSI_W as f32 / 2.0 { 0 } else { 1 };
    let cluster_of_vertex = pixel_of_vertex
        .iter()
        .map(|p| p.map_or(-1, |[x, _]| cluster(x)))
        .collect();
    let palette = [[230u8, 60, 40, 255], [40, 120, 230, 255]];
    let clusters = (0..HSI_W * HSI_H)
        .flat_map(|p| palette[cluster((p % HSI_W) as f32 + 0.5) as usize])
        .collect();
    let pseudo = (0..HSI_W * HSI_H)
        .flat_map(|p| [(p % HSI_W * 6) as u8, (p / HSI_W * 8) as u8, 200, 255])
        .collect();
    HsiOverlay {
        width: HSI_W,
        height: HSI_H,
        pixel_of_vertex,
        layers: vec![
            HsiLayer {
                name: "HSI clusters".into(),
                image: Texture {
                    width: HSI_W,
                    height: HSI_H,
                    rgba: clusters,
                },
                sampling: LayerSampling::Nearest,
            },
            HsiLayer {
                name: "HSI pseudo-RGB".into(),
                image: Texture {
                    width: HSI_W,
                    height: HSI_H,
                    rgba: pseudo,
                },
                sampling: LayerSampling::Linear,
            },
        ],
        cluster_of_vertex,
    }
}

fn targets() -> Vec<MarkerGroup> {
    let approach = Vector3::new(0.1, 0.0, -1.0);
    let pxrf = (0..3)
        .map(|k| Marker {
            name: format!("pXRF {}", k + 1),
            translation: [-0.3 + 0.2 * k as f64, 0.1, 0.02],
            rotation: approach_rotation(approach),
            extras: Some(json!({
                "kind": "pXRF", "rank": k + 1, "cluster": k % 2,
                "footprint_mm": [8.0, 8.0],
                "approach": {"direction": [0.1, 0.0, -1.0], "standoff_mm": 5.0},
                "robot_pose": null
            })),
        })
        .collect();
    let raman = vec![Marker {
        name: "Raman 1".into(),
        translation: [0.0, -0.2, 0.0],
        rotation: None,
        extras: Some(json!({"kind": "Raman", "rank": 1, "cluster": 0})),
    }];
    vec![
        MarkerGroup {
            name: "pXRF targets".into(),
            color: [0.85, 0.1, 0.1],
            size: None,
            footprint_half_width: Some(0.04),
            extras: Some(json!({"kind": "pXRF", "count": 3})),
            markers: pxrf,
        },
        MarkerGroup {
            name: "Raman targets".into(),
            color: [0.1, 0.2, 0.9],
            size: Some(0.05),
            footprint_half_width: None,
            extras: Some(json!({"kind": "Raman", "count": 1})),
            markers: raman,
        },
        MarkerGroup {
            name: "empty group".into(),
            color: [0.0, 1.0, 0.0],
            size: None,
            footprint_half_width: None,
            extras: None,
            markers: vec![],
        },
    ]
}

fn enriched(mesh: &Mesh) -> EnrichedGlb<'_> {
    let (camera, cam_from_world) = hsi_camera();
    EnrichedGlb {
        mesh,
        hsi: Some(overlay(mesh, &camera, &cam_from_world)),
        camera: Some(GltfCamera {
            name: "HSI camera".into(),
            camera,
            cam_from_world,
            frustum_depth: None,
            extras: Some(json!({"image": "hsi_rgb.png"})),
        }),
        marker_groups: targets(),
        extras: Some(json!({"artefact": "sheet", "units": "model"})),
        texture_encoding: TextureEncoding::Png,
    }
}

/// The JSON chunk of a GLB.
fn glb_json(bytes: &[u8]) -> Value {
    assert_eq!(&bytes[0..4], b"glTF");
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(&bytes[16..20], b"JSON");
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

#[test]
fn khronos_validator_accepts_every_variant_of_the_layout() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sheet();
    let (camera, pose) = hsi_camera();
    // No UVs and no photo texture: the HSI coordinate becomes TEXCOORD_0.
    let bare = Mesh {
        uvs: vec![],
        texture: None,
        ..mesh.clone()
    };
    // Face attributes make the mesh un-indexed; per-vertex HSI data must follow.
    let with_faces = Mesh {
        face_attributes: vec![("face_id".into(), (0..mesh.faces.len() as i32).collect())],
        ..mesh.clone()
    };
    let full = enriched(&mesh);
    let jpeg = EnrichedGlb {
        texture_encoding: TextureEncoding::Jpeg(85),
        camera: None,
        ..enriched(&mesh)
    };
    let bare_hsi = EnrichedGlb {
        hsi: Some(overlay(&bare, &camera, &pose)),
        marker_groups: vec![],
        ..enriched(&bare)
    };
    let unindexed = enriched(&with_faces);
    let mesh_only = EnrichedGlb::new(&mesh);
    let cases = [
        ("full", full),
        ("jpeg_no_camera", jpeg),
        ("no_uvs", bare_hsi),
        ("unindexed", unindexed),
        ("mesh_only", mesh_only),
    ];
    for (name, e) in cases {
        let path = dir.path().join(format!("{name}.glb"));
        write_enriched_glb(&path, &e).unwrap();
        assert!(!dir.path().join(format!("{name}.glb.tmp")).exists());
        let Some(report) = validate(&path) else {
            return;
        };
        let issues = &report["issues"];
        eprintln!(
            "{name}: {} errors, {} warnings, {} infos, {} hints: {}",
            issues["numErrors"],
            issues["numWarnings"],
            issues["numInfos"],
            issues["numHints"],
            issues["messages"]
        );
        assert_eq!(
            issues["numErrors"].as_i64(),
            Some(0),
            "{name}: {}",
            issues["messages"]
        );
        assert_eq!(
            issues["numWarnings"].as_i64(),
            Some(0),
            "{name}: {}",
            issues["messages"]
        );
    }
}

#[test]
fn layout_reads_back_variants_camera_cluster_and_targets() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sheet();
    let e = enriched(&mesh);
    let path = dir.path().join("enriched.glb");
    write_enriched_glb(&path, &e).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let raw = glb_json(&bytes);

    // Variants: photo first, then the layers, each mapped to its own material.
    let variants = &raw["extensions"]["KHR_materials_variants"]["variants"];
    assert_eq!(
        variants,
        &json!([{"name": "photo"}, {"name": "HSI clusters"}, {"name": "HSI pseudo-RGB"}])
    );
    let prim = &raw["meshes"][0]["primitives"][0];
    assert_eq!(
        prim["extensions"]["KHR_materials_variants"]["mappings"],
        json!([
            {"material": 0, "variants": [0]},
            {"material": 1, "variants": [1]},
            {"material": 2, "variants": [2]}
        ])
    );
    assert_eq!(prim["material"], json!(0));
    assert_eq!(raw["materials"][1]["name"], json!("HSI: HSI clusters"));
    assert_eq!(
        raw["materials"][2]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"],
        json!(1)
    );
    assert_eq!(raw["asset"]["extras"]["hsi_texcoord"], json!(1));
    let used = raw["extensionsUsed"].as_array().unwrap();
    assert!(used.contains(&json!("KHR_materials_variants")));
    assert!(used.contains(&json!("KHR_materials_unlit")));

    let (doc, buffers, images) = gltf::import(&path).unwrap();
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let scene = doc.default_scene().unwrap();
    let top: Vec<Option<&str>> = scene.nodes().map(|n| n.name()).collect();
    assert_eq!(
        top,
        [
            Some("model"),
            Some("HSI camera"),
            Some("pXRF targets"),
            Some("Raman targets")
        ],
        "the empty group is left out"
    );
    let model = &nodes[0];
    let extras: Value = serde_json::from_str(model.extras().as_ref().unwrap().get()).unwrap();
    assert_eq!(extras["artefact"], json!("sheet"));

    // The mesh: _CLUSTER per vertex and TEXCOORD_1 = HSI pixel / padded size.
    let overlay = e.hsi.as_ref().unwrap();
    let prim = model.mesh().unwrap().primitives().next().unwrap();
    let get = |b: gltf::Buffer<'_>| Some(&buffers[b.index()].0[..]);
    let cluster_acc = prim
        .attributes()
        .find(|(s, _)| *s == gltf::Semantic::Extras("CLUSTER".into()))
        .map(|(_, a)| a)
        .expect("_CLUSTER attribute");
    let clusters: Vec<f32> = gltf::accessor::Iter::<f32>::new(cluster_acc, get)
        .unwrap()
        .collect();
    let expected: Vec<f32> = overlay
        .cluster_of_vertex
        .iter()
        .map(|&c| c as f32)
        .collect();
    assert_eq!(clusters, expected);
    assert!(clusters.contains(&-1.0) && clusters.contains(&0.0) && clusters.contains(&1.0));
    let reader = prim.reader(get);
    let hsi_uv: Vec<[f32; 2]> = reader.read_tex_coords(1).unwrap().into_f32().collect();
    let rows = (HSI_H + 2) as f32;
    for (uv, px) in hsi_uv.iter().zip(&overlay.pixel_of_vertex) {
        match px {
            Some([x, y]) => {
                assert!((uv[0] * HSI_W as f32 - x).abs() < 1e-4);
                assert!((uv[1] * rows - y).abs() < 1e-4);
            }
            None => assert_eq!(*uv, [0.5, (HSI_H as f32 + 1.0) / rows]),
        }
    }
    // Layer images are padded with grey rows below the HSI image; the photo texture is not.
    assert_eq!(images.len(), 3);
    assert_eq!((images[0].width, images[0].height), (32, 32));
    let clusters_img = &images[1];
    assert_eq!(
        (clusters_img.width, clusters_img.height),
        (HSI_W, HSI_H + 2)
    );
    let last_row = &clusters_img.pixels[(HSI_W * (HSI_H + 1) * 3) as usize..];
    assert!(last_row.iter().all(|&v| v == 128), "grey padding (RGB)");
    let sampler = doc.textures().nth(1).unwrap().sampler();
    assert_eq!(
        sampler.mag_filter(),
        Some(gltf::texture::MagFilter::Nearest)
    );

    // The camera node: perspective from the intrinsics, at the centre, looking where COLMAP's
    // camera looks, with the image's up (-y in COLMAP) as +Y.
    let (camera, pose) = hsi_camera();
    let cam_node = &nodes[1];
    let gltf_camera = cam_node.camera().unwrap();
    let gltf::camera::Projection::Perspective(p) = gltf_camera.projection() else {
        panic!("not a perspective camera");
    };
    let yfov = 2.0 * (HSI_H as f64 / (2.0 * 47.0)).atan();
    assert!((p.yfov() as f64 - yfov).abs() < 1e-6);
    assert!((p.aspect_ratio().unwrap() as f64 - HSI_W as f64 / HSI_H as f64).abs() < 1e-6);
    let (t, r, _) = cam_node.transform().decomposed();
    let centre = pose.centre();
    for k in 0..3 {
        assert!((t[k] as f64 - centre[k]).abs() < 1e-6);
    }
    let node_rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r[3] as f64,
        r[0] as f64,
        r[1] as f64,
        r[2] as f64,
    ));
    let world_from_cam = pose.rotation.inverse();
    let look = node_rot * -Vector3::z();
    assert!((look - world_from_cam * Vector3::z()).norm() < 1e-6);
    let up = node_rot * Vector3::y();
    assert!((up - world_from_cam * -Vector3::y()).norm() < 1e-6);
    let cam_extras: Value =
        serde_json::from_str(cam_node.extras().as_ref().unwrap().get()).unwrap();
    assert_eq!(cam_extras["model"], json!("PINHOLE"));
    assert_eq!(cam_extras["fy"], json!(47.0));
    assert_eq!(cam_extras["cx"], json!(20.5));
    assert_eq!(cam_extras["image"], json!("hsi_rgb.png"));
    assert_eq!(cam_extras["width"], json!(HSI_W));
    // Its frustum child: corner rays through the image corners.
    let frustum = cam_node.children().next().unwrap();
    assert_eq!(frustum.name(), Some("HSI camera frustum"));
    let fprim = frustum.mesh().unwrap().primitives().next().unwrap();
    assert_eq!(fprim.mode(), gltf::mesh::Mode::Lines);
    let fpos: Vec<[f32; 3]> = fprim.reader(get).read_positions().unwrap().collect();
    let corner = fpos[1];
    let ray = camera.cam_from_img(Point2::new(0.0, 0.0));
    assert!((corner[0] / -corner[2] - ray.x as f32).abs() < 1e-5);
    assert!((corner[1] / corner[2] - ray.y as f32).abs() < 1e-5);

    // Targets: children of their group, with extras and the approach along local -Z.
    let groups: Vec<gltf::Node> = scene.nodes().skip(2).collect();
    let pxrf: Vec<gltf::Node> = groups[0].children().collect();
    assert_eq!(pxrf.len(), 3);
    let group_extras: Value =
        serde_json::from_str(groups[0].extras().as_ref().unwrap().get()).unwrap();
    assert_eq!(group_extras["count"], json!(3));
    for (k, node) in pxrf.iter().enumerate() {
        assert_eq!(node.name(), Some(format!("pXRF {}", k + 1).as_str()));
        let x: Value = serde_json::from_str(node.extras().as_ref().unwrap().get()).unwrap();
        assert_eq!(x["kind"], json!("pXRF"));
        assert_eq!(x["rank"], json!(k + 1));
        assert_eq!(x["approach"]["standoff_mm"], json!(5.0));
        let (t, r, _) = node.transform().decomposed();
        assert!((t[0] as f64 - (-0.3 + 0.2 * k as f64)).abs() < 1e-6);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            r[3] as f64,
            r[0] as f64,
            r[1] as f64,
            r[2] as f64,
        ));
        let approach = Vector3::new(0.1, 0.0, -1.0).normalize();
        assert!((q * -Vector3::z() - approach).norm() < 1e-6);
        let mprim = node.mesh().unwrap().primitives().next().unwrap();
        assert_eq!(mprim.mode(), gltf::mesh::Mode::Lines);
        let colour = mprim
            .material()
            .pbr_metallic_roughness()
            .base_color_factor();
        assert_eq!(colour, [0.85, 0.1, 0.1, 1.0]);
    }
    let raman: Vec<gltf::Node> = groups[1].children().collect();
    assert_eq!(raman.len(), 1);
    assert_eq!(raman[0].transform().decomposed().1, [0.0, 0.0, 0.0, 1.0]);

    // The mesh reader sees only the surface (lines are skipped) and the clusters per face.
    let back = read_gltf(&path).unwrap();
    assert_eq!(back.faces.len(), mesh.faces.len());
    assert_eq!(back.positions.len(), mesh.positions.len());
    assert_eq!(back.texture, mesh.texture);
    let (name, per_face) = &back.face_attributes[0];
    assert_eq!(name, "cluster");
    for (f, &label) in back.faces.iter().zip(per_face) {
        assert_eq!(label, overlay.cluster_of_vertex[f[0] as usize]);
    }
}

#[test]
fn unindexed_mesh_carries_per_vertex_hsi_data_per_corner() {
    let mesh = Mesh {
        face_attributes: vec![("face_id".into(), (0..sheet().faces.len() as i32).collect())],
        ..sheet()
    };
    let e = enriched(&mesh);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.glb");
    write_enriched_glb(&path, &e).unwrap();
    let back = read_gltf(&path).unwrap();
    assert_eq!(back.positions.len(), 3 * mesh.faces.len());
    let clusters = &back
        .face_attributes
        .iter()
        .find(|(n, _)| n == "cluster")
        .unwrap()
        .1;
    let overlay = e.hsi.as_ref().unwrap();
    for (f, &label) in mesh.faces.iter().zip(clusters) {
        assert_eq!(label, overlay.cluster_of_vertex[f[0] as usize]);
    }
}

#[test]
fn bad_input_gives_errors_naming_the_file_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sheet();
    let path = dir.path().join("bad.glb");

    let mut e = enriched(&mesh);
    e.hsi.as_mut().unwrap().layers[1].image.width = 7;
    let err = write_enriched_glb(&path, &e).unwrap_err().to_string();
    assert!(
        err.contains("bad.glb") && err.contains("HSI pseudo-RGB"),
        "{err}"
    );
    assert!(!path.exists());

    let mut e = enriched(&mesh);
    e.hsi.as_mut().unwrap().pixel_of_vertex.pop();
    let err = encode_enriched_glb(&e).unwrap_err();
    assert!(err.contains("HSI pixels"), "{err}");

    let mut e = enriched(&mesh);
    e.hsi.as_mut().unwrap().layers[1].name = "HSI clusters".into();
    assert!(encode_enriched_glb(&e).unwrap_err().contains("twice"));

    let with_cluster = Mesh {
        face_attributes: vec![("cluster".into(), vec![0; mesh.faces.len()])],
        ..mesh.clone()
    };
    let err = encode_enriched_glb(&enriched(&with_cluster)).unwrap_err();
    assert!(err.contains("cluster"), "{err}");

    let mut e = enriched(&mesh);
    e.marker_groups[0].markers[0].translation[1] = f64::NAN;
    assert!(encode_enriched_glb(&e)
        .unwrap_err()
        .contains("non-finite translation"));

    let mut e = enriched(&mesh);
    e.camera.as_mut().unwrap().frustum_depth = Some(-1.0);
    assert!(encode_enriched_glb(&e)
        .unwrap_err()
        .contains("frustum depth"));
}

#[test]
fn approach_rotation_points_local_minus_z_along_the_approach() {
    for dir in [
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, -3.0, 0.0),
        Vector3::new(1.0, 2.0, -0.5),
    ] {
        let q = approach_rotation(dir).unwrap();
        assert!(
            (q * -Vector3::z() - dir.normalize()).norm() < 1e-12,
            "{dir:?}"
        );
    }
    assert!(approach_rotation(Vector3::zeros()).is_none());
    assert!(approach_rotation(Vector3::new(f64::NAN, 0.0, 1.0)).is_none());
}
