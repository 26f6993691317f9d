//! Mesh validation errors, mask dilation against a brute-force disk, buffer writers.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use sherd_raster::raycast::{
    npy_bytes, MaskBuffer, NormalFrame, NormalKind, PerspectiveView, RayCaster,
};
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};

fn square(z: f32) -> Mesh {
    Mesh {
        positions: vec![
            Point3::new(-1.0, -1.0, z),
            Point3::new(1.0, -1.0, z),
            Point3::new(1.0, 1.0, z),
            Point3::new(-1.0, 1.0, z),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

#[test]
fn raycast_rejects_bad_meshes() {
    let empty = RayCaster::new(&Mesh::default())
        .err()
        .expect("empty must fail");
    assert!(empty.to_string().contains("empty"), "{empty}");

    let mut nan = square(2.0);
    nan.positions[2].y = f32::NAN;
    let err = RayCaster::new(&nan).err().expect("NaN must fail");
    assert!(err.to_string().contains("vertex 2"), "{err}");

    let mut out_of_range = square(2.0);
    out_of_range.faces[1] = [0, 2, 7];
    let err = RayCaster::new(&out_of_range)
        .err()
        .expect("bad index must fail");
    assert!(err.to_string().contains("face 1"), "{err}");

    let mut all_degenerate = square(2.0);
    all_degenerate.faces = vec![[0, 0, 1], [2, 2, 2]];
    let err = RayCaster::new(&all_degenerate)
        .err()
        .expect("degenerate must fail");
    assert!(err.to_string().contains("degenerate"), "{err}");

    let mut no_faces = square(2.0);
    no_faces.faces.clear();
    assert!(RayCaster::new(&no_faces).is_err());
}

#[test]
fn raycast_view_rejects_unsupported_camera() {
    let fov = Camera {
        model: CameraModelId::Fov,
        width: 10,
        height: 10,
        params: vec![10.0, 10.0, 5.0, 5.0, 0.5],
    };
    assert!(PerspectiveView::new(&fov, Rigid3::identity()).is_err());
    let ok = Camera::new(CameraModelId::SimplePinhole, 10, 10, vec![10.0, 5.0, 5.0]).unwrap();
    let bad_pose = Rigid3 {
        rotation: UnitQuaternion::identity(),
        translation: Vector3::new(f64::NAN, 0.0, 0.0),
    };
    assert!(PerspectiveView::new(&ok, bad_pose).is_err());
}

fn brute_dilate(mask: &MaskBuffer, radius: u32) -> Vec<u8> {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let r = radius as i64;
    let mut out = vec![0u8; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            'search: for dy in -r..=r {
                for dx in -r..=r {
                    if dx * dx + dy * dy > r * r {
                        continue;
                    }
                    let (sx, sy) = (x + dx, y + dy);
                    if sx >= 0 && sy >= 0 && sx < w && sy < h && mask.get(sx as u32, sy as u32) {
                        out[(y * w + x) as usize] = 255;
                        break 'search;
                    }
                }
            }
        }
    }
    out
}

#[test]
fn raycast_dilation_matches_brute_force_disk() {
    let (w, h) = (53u32, 41u32);
    // A few isolated pixels, a blob and the image border.
    let mut data = vec![0u8; (w * h) as usize];
    for (x, y) in [
        (0, 0),
        (10, 5),
        (52, 40),
        (30, 20),
        (31, 20),
        (30, 21),
        (5, 39),
    ] {
        data[(y * w + x) as usize] = 255;
    }
    let mask = MaskBuffer {
        width: w,
        height: h,
        data,
    };
    for radius in [0, 1, 2, 3, 5, 8] {
        assert_eq!(
            mask.dilated(radius).data,
            brute_dilate(&mask, radius),
            "radius {radius}"
        );
    }
}

#[test]
fn raycast_mask_outline_and_normals() {
    let mesh = square(4.0);
    let caster = RayCaster::new(&mesh).unwrap();
    let camera = Camera::new(CameraModelId::SimplePinhole, 64, 48, vec![20.0, 32.0, 24.0]).unwrap();
    let view = PerspectiveView::new(&camera, Rigid3::identity()).unwrap();
    let mask = caster.mask(&view, 0);
    // The square spans x, y in [-1, 1] at z = 4: pixels with |col + 0.5 - 32| <= 5.
    for row in 0..48u32 {
        for col in 0..64u32 {
            let inside = ((col as f64 + 0.5 - 32.0) / 20.0).abs() <= 0.25
                && ((row as f64 + 0.5 - 24.0) / 20.0).abs() <= 0.25;
            assert_eq!(mask.get(col, row), inside, "pixel ({col}, {row})");
        }
    }
    let outline = caster.silhouette(&view);
    assert!(outline.count() > 0 && outline.count() < mask.count());
    for (o, m) in outline.data.iter().zip(&mask.data) {
        assert!(*o == 0 || *m != 0, "outline outside the mask");
    }
    // Face normal of the square (winding 0, 1, 2) is +z in world = camera frame here.
    let normals = caster.normal_buffer(&view, NormalFrame::Camera, NormalKind::Face);
    for (n, m) in normals.normals.iter().zip(&mask.data) {
        if *m != 0 {
            assert!((n[2] - 1.0).abs() < 1e-6 && n[0].abs() < 1e-6);
        } else {
            assert_eq!(n, &[0.0; 3]);
        }
    }
    // Interpolated vertex normals are used when present.
    let mut with_normals = mesh.clone();
    with_normals.normals = vec![Vector3::new(0.0, 0.0, -1.0); 4];
    let caster = RayCaster::new(&with_normals).unwrap();
    let normals = caster.normal_buffer(&view, NormalFrame::World, NormalKind::Shading);
    let hit = normals.normals.iter().find(|n| n != &&[0.0; 3]).unwrap();
    assert!((hit[2] + 1.0).abs() < 1e-6);
}

#[test]
fn raycast_npy_header_is_valid() {
    let data = [0u8; 24];
    let bytes = npy_bytes("<f4", &[2, 3], &data);
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + header_len) % 64, 0);
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
    assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
    assert!(header.ends_with('\n'));
    assert_eq!(bytes.len(), 10 + header_len + 24);
}

#[test]
fn raycast_writers_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let caster = RayCaster::new(&square(4.0)).unwrap();
    let camera = Camera::new(CameraModelId::SimplePinhole, 64, 48, vec![20.0, 32.0, 24.0]).unwrap();
    let view = PerspectiveView::new(&camera, Rigid3::identity()).unwrap();
    let faces = caster.face_buffer(&view);

    let mask_path = dir.path().join("mask.png");
    faces.mask().write_png(&mask_path).unwrap();
    let back = image::open(&mask_path).unwrap().to_luma8();
    assert_eq!(back.as_raw(), &faces.mask().data);

    let depth_path = dir.path().join("depth.png");
    faces
        .depth_buffer()
        .write_png16(&depth_path, 1000.0)
        .unwrap();
    let back = image::open(&depth_path).unwrap().to_luma16();
    for (b, d) in back.as_raw().iter().zip(&faces.depth) {
        assert_eq!(
            *b,
            if *d > 0.0 {
                (d * 1000.0).round() as u16
            } else {
                0
            }
        );
    }

    let npy_path = dir.path().join("depth.npy");
    faces.depth_buffer().write_npy(&npy_path).unwrap();
    let bytes = std::fs::read(&npy_path).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let values: Vec<f32> = bytes[10 + header_len..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(values, faces.depth);

    let face_png = dir.path().join("faces.png");
    faces.write_face_png(&face_png).unwrap();
    let back = image::open(&face_png).unwrap().to_rgb8();
    for (px, &f) in back.pixels().zip(&faces.face) {
        let id = ((px[0] as i32) << 16 | (px[1] as i32) << 8 | px[2] as i32) - 1;
        assert_eq!(id, f);
    }
    // No temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 4);
    // A folder that does not exist gives an error naming the path.
    let err = faces
        .mask()
        .write_png(&dir.path().join("missing/mask.png"))
        .unwrap_err();
    assert!(err.to_string().contains("missing"), "{err}");
}
