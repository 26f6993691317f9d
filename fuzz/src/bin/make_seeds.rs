//! Writes the seed corpora under `fuzz/seeds/<target>/` from small synthetic files made with
//! sherd's own writers (nothing is copied from real data). Run from `fuzz/`:
//! `cargo run --bin make_seeds` (stable is enough; no sanitizer flags needed).

use std::path::{Path, PathBuf};

use nalgebra::{Point2, Point3, UnitQuaternion, Vector2, Vector3};
use sherd_fuzz::join;
use sherd_raster::io::glb::encode_glb;
use sherd_raster::io::{
    write_obj, write_ply, write_point_cloud_ply, GlbOptions, PlyFormat, PointCloud, PointViews,
};
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3, Texture};
use sherd_segment::envi::{write_envi, DataType, EnviHeader, Interleave};
use sherd_sfm::model::{
    write_binary, write_text, CameraId, CameraRecord, Image, ImageId, Point2d, Point3d, Point3dId,
    Reconstruction, TrackElement,
};

type Res = Result<(), Box<dyn std::error::Error>>;

fn seeds_dir(target: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("seeds")
        .join(target);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create seed folder");
    dir
}

/// A unit cube with every attribute the readers keep.
fn cube(with_texture: bool) -> Mesh {
    let positions: Vec<Point3<f32>> = (0..8)
        .map(|i| Point3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
        .collect();
    let faces = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    let normals = positions
        .iter()
        .map(|p| (p.coords - Vector3::repeat(0.5)).normalize())
        .collect();
    let colors = (0..8u8).map(|i| [i * 30, 255 - i * 30, 7, 255]).collect();
    let uvs = positions.iter().map(|p| Vector2::new(p.x, p.y)).collect();
    Mesh {
        positions,
        faces,
        normals,
        colors,
        uvs,
        texture: with_texture.then(|| Texture {
            width: 2,
            height: 2,
            rgba: vec![200; 16],
        }),
        face_attributes: vec![("label".into(), (0..12).map(|i| i % 3).collect())],
    }
}

fn ply(tmp: &Path) -> Res {
    let out = seeds_dir("ply");
    let mesh = cube(false);
    let bare = Mesh {
        normals: vec![],
        colors: vec![],
        uvs: vec![],
        face_attributes: vec![],
        ..mesh.clone()
    };
    for (name, format) in [
        ("ascii", PlyFormat::Ascii),
        ("le", PlyFormat::BinaryLittleEndian),
        ("be", PlyFormat::BinaryBigEndian),
    ] {
        for (kind, m) in [("full", &mesh), ("bare", &bare)] {
            let p = tmp.join(format!("{kind}_{name}.ply"));
            write_ply(&p, m, format)?;
            std::fs::copy(&p, out.join(format!("mesh_{kind}_{name}.ply")))?;
        }
        let cloud = PointCloud {
            positions: mesh.positions.clone(),
            normals: mesh.normals.clone(),
            colors: mesh.colors.clone(),
            views: Some(PointViews {
                offsets: (0..=8).map(|i| i * 2).collect(),
                indices: (0..16).map(|i| i % 5).collect(),
                weights: (0..16).map(|i| i as f32 * 0.1).collect(),
            }),
        };
        let p = tmp.join(format!("cloud_{name}.ply"));
        write_point_cloud_ply(&p, &cloud, format)?;
        std::fs::copy(&p, out.join(format!("cloud_{name}.ply")))?;
    }
    // OpenMVS-style per-face texcoords and a quad, which the writer does not produce.
    std::fs::write(
        out.join("texcoord_quad_ascii.ply"),
        "ply\nformat ascii 1.0\ncomment TextureFile none.png\nelement vertex 4\n\
         property float x\nproperty float y\nproperty float z\nelement face 1\n\
         property list uchar int vertex_indices\nproperty list uchar float texcoord\n\
         property int material\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
         4 0 1 2 3 8 0 0 1 0 1 1 0 1 7\n",
    )?;
    Ok(())
}

fn obj(tmp: &Path) -> Res {
    let out = seeds_dir("obj");
    let p = tmp.join("cube.obj");
    write_obj(&p, &cube(false))?;
    std::fs::copy(&p, out.join("cube.obj"))?;
    std::fs::write(
        out.join("polygons.obj"),
        "mtllib none.mtl\nv 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\nusemtl a\nf 1/1/1 2/2/1 3/3/1 4/1/1\n\
         usemtl b\nf -4//1 -3//1 -2//1\ng group\ns off\nf 1 2 3 # comment\n",
    )?;
    Ok(())
}

fn glb() -> Res {
    let out = seeds_dir("glb");
    let opts = GlbOptions::default();
    std::fs::write(
        out.join("cube_textured.glb"),
        encode_glb(&cube(true), &opts)?,
    )?;
    let bare = Mesh {
        colors: vec![],
        uvs: vec![],
        texture: None,
        ..cube(false)
    };
    std::fs::write(out.join("cube_bare.glb"), encode_glb(&bare, &opts)?)?;
    // A glTF JSON with a data-URI buffer, a node hierarchy and a triangle strip.
    let bytes: Vec<u8> = [0f32, 0., 0., 1., 0., 0., 0., 1., 0., 1., 1., 0.]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .chain([0u16, 1, 2, 3].iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    let b64 = base64(&bytes);
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":[1],"translation":[1,0,0]}},{{"mesh":0,"scale":[2,2,2]}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"mode":5}}]}}],
"buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{b64}"}}],
"bufferViews":[{{"buffer":0,"byteLength":48}},{{"buffer":0,"byteOffset":48,"byteLength":8}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
{{"bufferView":1,"componentType":5123,"count":4,"type":"SCALAR"}}]}}"#,
        bytes.len()
    );
    std::fs::write(out.join("strip.gltf"), json)?;
    Ok(())
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn envi(tmp: &Path) -> Res {
    let out = seeds_dir("envi_header");
    let cases = [
        ("u16_bil", DataType::U16, Interleave::Bil),
        ("f32_bsq", DataType::F32, Interleave::Bsq),
        ("u8_bip", DataType::U8, Interleave::Bip),
        ("f64_bil", DataType::F64, Interleave::Bil),
    ];
    for (name, dt, il) in cases {
        let mut h = EnviHeader::new(3, 2, 4, dt);
        h.interleave = il;
        h.wavelength = Some(vec![400.0, 500.5, 600.0, 700.25]);
        h.fwhm = Some(vec![5.0; 4]);
        h.bbl = Some(vec![1.0, 1.0, 0.0, 1.0]);
        h.default_bands = Some(vec![3, 2, 1]);
        h.wavelength_units = Some("Nanometers".into());
        h.description = Some("synthetic seed".into());
        h.fields.push(("sensor type".into(), "Specim IQ".into()));
        let values: Vec<f64> = (0..24).map(|i| f64::from(i) * 3.0).collect();
        let hdr = tmp.join(format!("{name}.hdr"));
        let raw = tmp.join(format!("{name}.raw"));
        write_envi(&hdr, &raw, &h, &values)?;
        let seed = join(&[&std::fs::read(&hdr)?, &std::fs::read(&raw)?]);
        std::fs::write(out.join(format!("{name}.bin")), seed)?;
    }
    // A Specim-style header: multi-line list, comments, upper case keys, no byte order.
    let text = "ENVI\n; Specim IQ\nSamples = 2\nLines = 1\nBands = 2\nheader offset = 4\n\
                Data Type = 12\ninterleave = BIL\nwavelength = {\n 397.32,\n 400.20 }\n";
    let seed = join(&[text.as_bytes(), &[0u8; 12]]);
    std::fs::write(out.join("specim_style.bin"), seed)?;
    Ok(())
}

fn reconstruction() -> Reconstruction {
    let mut rec = Reconstruction::new();
    let cams = [
        (
            1,
            CameraModelId::SimpleRadial,
            vec![100.0, 32.0, 24.0, 0.01],
        ),
        (2, CameraModelId::Pinhole, vec![90.0, 91.0, 32.0, 24.0]),
    ];
    for (id, model, params) in cams {
        let camera = Camera {
            model,
            width: 64,
            height: 48,
            params,
        };
        rec.cameras.insert(
            CameraId(id),
            CameraRecord {
                id: CameraId(id),
                camera,
            },
        );
    }
    for i in 1..=3u32 {
        let rotation = UnitQuaternion::from_euler_angles(0.1 * f64::from(i), 0.2, 0.0);
        let points2d = (0..4)
            .map(|k: u32| Point2d {
                xy: Point2::new(f64::from(k) * 10.5, f64::from(i) * 3.25),
                point3d_id: (k < 2).then_some(Point3dId(u64::from(k) + 1)),
            })
            .collect();
        rec.images.insert(
            ImageId(i),
            Image {
                id: ImageId(i),
                name: format!("img {i}.jpg"),
                camera_id: CameraId(1 + i % 2),
                cam_from_world: Rigid3::new(rotation, Vector3::new(0.5, -1.0, f64::from(i))),
                registered: true,
                points2d,
            },
        );
    }
    for k in 0..2u32 {
        rec.points3d.insert(
            Point3dId(u64::from(k) + 1),
            Point3d {
                xyz: Point3::new(1.0, f64::from(k), 3.5),
                color: [10, 20, 30],
                error: 0.75,
                track: (1..=3)
                    .map(|i| TrackElement {
                        image_id: ImageId(i),
                        point2d_idx: k,
                    })
                    .collect(),
            },
        );
    }
    rec
}

fn colmap(tmp: &Path) -> Res {
    let rec = reconstruction();
    let bin = tmp.join("bin");
    write_binary(&rec, &bin)?;
    let read = |d: &Path, n: &str| std::fs::read(d.join(n));
    let out = seeds_dir("colmap_binary");
    let parts = [
        read(&bin, "cameras.bin")?,
        read(&bin, "images.bin")?,
        read(&bin, "points3D.bin")?,
    ];
    std::fs::write(
        out.join("model.bin"),
        join(&[&parts[0], &parts[1], &parts[2]]),
    )?;
    std::fs::write(out.join("empty.bin"), join(&[&[0; 8], &[0; 8], &[0; 8]]))?;

    let txt = tmp.join("txt");
    write_text(&rec, &txt)?;
    let out = seeds_dir("colmap_text");
    let parts = [
        read(&txt, "cameras.txt")?,
        read(&txt, "images.txt")?,
        read(&txt, "points3D.txt")?,
    ];
    std::fs::write(
        out.join("model3.txt"),
        join(&[&parts[0], &parts[1], &parts[2], b"", b""]),
    )?;
    // COLMAP 4.x rigs and frames (an unregistered image gets its pose from its frame).
    let rigs = b"# Rig list\n1 2 CAMERA 1 CAMERA 2 1 1 0 0 0 0.1 0 0\n";
    let frames = b"# Frame list\n1 1 1 0 0 0 0 0 1 2 CAMERA 1 1 CAMERA 2 2\n";
    std::fs::write(
        out.join("model4.txt"),
        join(&[&parts[0], &parts[1], &parts[2], rigs, frames]),
    )?;
    Ok(())
}

fn database() -> Res {
    let out = seeds_dir("database_blobs");
    let row = |kind: u8, rows: i64, cols: i64, blob: &[u8]| {
        let mut v = vec![kind];
        v.extend_from_slice(&rows.to_le_bytes());
        v.extend_from_slice(&cols.to_le_bytes());
        v.extend_from_slice(blob);
        v
    };
    let f32s = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let f64s = |v: &[f64]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let u32s = |v: &[u32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let kp6: Vec<f32> = (0..12).map(|i| i as f32 * 1.5).collect();
    std::fs::write(out.join("keypoints6"), row(0, 2, 6, &f32s(&kp6)))?;
    std::fs::write(out.join("keypoints4"), row(0, 3, 4, &f32s(&kp6)))?;
    std::fs::write(out.join("keypoints2"), row(0, 6, 2, &f32s(&kp6)))?;
    let desc: Vec<u8> = (0..256).map(|i| (i % 251) as u8).collect();
    std::fs::write(out.join("descriptors"), row(1, 2, 128, &desc))?;
    std::fs::write(
        out.join("matches"),
        row(2, 3, 2, &u32s(&[0, 1, 2, 3, 4, 5])),
    )?;
    let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let geometry = |config: i64, q: &[f64]| {
        let blob = join(&[
            &u32s(&[0, 1, 2, 3]),
            &f64s(&eye),
            &f64s(&eye),
            &f64s(&eye),
            &f64s(q),
            &f64s(&[0.1, 0.2, 0.3]),
            b"",
        ]);
        // `rows` carries pair id and config; `cols` carries inlier rows and columns.
        row(3, (2_147_483_649i64 << 4) | config, 2 | (2 << 16), &blob)
    };
    std::fs::write(
        out.join("two_view_calibrated"),
        geometry(2, &[1.0, 0.0, 0.0, 0.0]),
    )?;
    std::fs::write(out.join("two_view_no_pose"), geometry(3, &[0.0; 4]))?;
    std::fs::write(
        out.join("camera_params"),
        row(4, 2, 0, &f64s(&[100.0, 32.0, 24.0, 0.01])),
    )?;
    Ok(())
}

fn main() -> Res {
    let tmp = tempfile::tempdir()?;
    ply(tmp.path())?;
    obj(tmp.path())?;
    glb()?;
    envi(tmp.path())?;
    colmap(tmp.path())?;
    database()?;
    Ok(())
}
