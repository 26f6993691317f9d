//! Tiny valid inputs for every reader, written once per run of the suite; each hostile case
//! copies what it breaks into its own folder.
// Each test file uses what it needs of this module.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// Paths of the valid fixtures.
pub struct Fixtures {
    pub dir: PathBuf,
    /// Four 40x30 noise PNGs: a.png ... d.png.
    pub images: PathBuf,
    /// A PINHOLE 40x30 model, text: three images (a.png, b.png, c.png) observing four points.
    pub model_txt: PathBuf,
    /// The same model, binary.
    pub model_bin: PathBuf,
    /// The same model with a SIMPLE_RADIAL camera (not densifiable as is).
    pub model_radial: PathBuf,
    /// A tetrahedron in front of the model's cameras, ASCII PLY.
    pub mesh: PathBuf,
    /// An oriented point cloud (a sphere of 200 points), binary PLY.
    pub cloud: PathBuf,
    /// An 8x8x6 float32 ENVI cube (`cube.hdr` + `cube.raw`).
    pub cube_hdr: PathBuf,
    /// A Specim IQ capture folder holding the cube as `results/REFLECTANCE_cap`.
    pub specim: PathBuf,
    /// An 8x8 label PNG (0, 1, 2).
    pub labels: PathBuf,
    /// One camera as JSON for `sherd raster --camera-json` and `sherd targets --camera-json`.
    pub camera_json: PathBuf,
    /// A COLMAP database with one camera and two images (no features).
    pub database: PathBuf,
    /// An artefact folder: `images/` with the four PNGs.
    pub artefact: PathBuf,
}

pub const CAMERAS_TXT: &str = "1 PINHOLE 40 30 40 40 20 15\n";
pub const IMAGES_TXT: &str = "1 1 0 0 0 0 0 0 1 a.png\n20 15 1 24 15 2 20 19 3 23.333 18.333 4\n\
                              2 1 0 0 0 -0.5 0 0 1 b.png\n16 15 1 20 15 2 16 19 3 20 18.333 4\n\
                              3 1 0 0 0 0 0.5 0 1 c.png\n20 19 1 24 19 2 20 23 3 23.333 21.667 4\n";
pub const POINTS_TXT: &str = "1 0 0 5 128 128 128 0.1 1 0 2 0 3 0\n\
                              2 0.5 0 5 128 128 128 0.1 1 1 2 1 3 1\n\
                              3 0 0.5 5 128 128 128 0.1 1 2 2 2 3 2\n\
                              4 0.5 0.5 6 128 128 128 0.1 1 3 2 3 3 3\n";

/// Writes a COLMAP text model.
pub fn write_model_txt(dir: &Path, cameras: &str, images: &str, points: &str) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("cameras.txt"), cameras).unwrap();
    std::fs::write(dir.join("images.txt"), images).unwrap();
    std::fs::write(dir.join("points3D.txt"), points).unwrap();
}

/// A noise image (deterministic) of the given size.
pub fn noise_png(path: &Path, w: u32, h: u32, seed: u32) {
    let mut state = seed.wrapping_mul(2654435761).wrapping_add(1);
    let img = image::RgbImage::from_fn(w, h, |_, _| {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        let v = (state & 0xff) as u8;
        image::Rgb([v, v.wrapping_mul(3), v.wrapping_add(90)])
    });
    img.save(path).unwrap();
}

pub const CUBE_HEADER: &str = "ENVI\nsamples = 8\nlines = 8\nbands = 6\nheader offset = 0\n\
    file type = ENVI Standard\ndata type = 4\ninterleave = bsq\nbyte order = 0\n\
    wavelength = {450, 500, 550, 600, 650, 700}\n";

/// The cube's data: 8x8x6 little-endian f32 in (0, 1).
pub fn cube_data() -> Vec<u8> {
    (0..8 * 8 * 6)
        .flat_map(|i| (0.1 + 0.8 * ((i * 37 % 101) as f32 / 101.0)).to_le_bytes())
        .collect()
}

pub const MESH_PLY: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n\
    property float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\n\
    end_header\n-0.5 -0.5 4\n0.5 -0.5 4\n0 0.5 4\n0 0 5\n3 0 1 2\n3 0 1 3\n3 1 2 3\n3 2 0 3\n";

pub const CAMERA_JSON: &str = r#"{"name": "hsi", "model": "PINHOLE", "width": 40, "height": 30,
 "params": [40, 40, 20, 15],
 "cam_from_world": {"rotation_wxyz": [1, 0, 0, 0], "translation": [0, 0, 0]}}"#;

impl Fixtures {
    pub fn write(dir: &Path) -> Self {
        std::fs::create_dir_all(dir).unwrap();
        let images = dir.join("images");
        std::fs::create_dir_all(&images).unwrap();
        for (i, n) in ["a.png", "b.png", "c.png", "d.png"].iter().enumerate() {
            noise_png(&images.join(n), 40, 30, i as u32 + 1);
        }
        let model_txt = dir.join("model_txt");
        write_model_txt(&model_txt, CAMERAS_TXT, IMAGES_TXT, POINTS_TXT);
        let model_bin = dir.join("model_bin");
        let rec = sherd_sfm::model::read_model(&model_txt).unwrap();
        std::fs::create_dir_all(&model_bin).unwrap();
        sherd_sfm::model::write_model(&rec, &model_bin, sherd_sfm::model::ModelFormat::Binary)
            .unwrap();
        let model_radial = dir.join("model_radial");
        write_model_txt(
            &model_radial,
            "1 SIMPLE_RADIAL 40 30 40 20 15 0.01\n",
            IMAGES_TXT,
            POINTS_TXT,
        );
        let mesh = dir.join("mesh.ply");
        std::fs::write(&mesh, MESH_PLY).unwrap();
        let cloud = dir.join("cloud.ply");
        let mut pc = sherd_raster::io::ply::PointCloud::default();
        for i in 0..200 {
            let t = i as f32 * 0.7;
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 200.0;
            let r = (1.0 - z * z).sqrt();
            let n = nalgebra::Vector3::new(r * t.cos(), r * t.sin(), z);
            pc.positions.push(nalgebra::Point3::from(n * 0.5));
            pc.normals.push(n);
        }
        sherd_raster::io::ply::write_point_cloud_ply(
            &cloud,
            &pc,
            sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
        )
        .unwrap();
        let cube_hdr = dir.join("cube.hdr");
        std::fs::write(&cube_hdr, CUBE_HEADER).unwrap();
        std::fs::write(dir.join("cube.raw"), cube_data()).unwrap();
        let specim = dir.join("specim");
        std::fs::create_dir_all(specim.join("results")).unwrap();
        std::fs::write(specim.join("results/REFLECTANCE_cap.hdr"), CUBE_HEADER).unwrap();
        std::fs::write(specim.join("results/REFLECTANCE_cap.dat"), cube_data()).unwrap();
        let labels = dir.join("labels.png");
        image::GrayImage::from_fn(8, 8, |x, _| image::Luma([(x / 3) as u8]))
            .save(&labels)
            .unwrap();
        let camera_json = dir.join("camera.json");
        std::fs::write(&camera_json, CAMERA_JSON).unwrap();
        let database = dir.join("database.db");
        {
            let db = sherd_sfm::database::Database::create(&database).unwrap();
            let cam = sherd_raster::Camera::new(
                sherd_raster::CameraModelId::Pinhole,
                40,
                30,
                vec![40.0, 40.0, 20.0, 15.0],
            )
            .unwrap();
            let id = db.add_camera(&cam, false).unwrap();
            db.add_image("a.png", id).unwrap();
            db.add_image("b.png", id).unwrap();
        }
        let artefact = dir.join("artefact");
        std::fs::create_dir_all(artefact.join("images")).unwrap();
        for n in ["a.png", "b.png", "c.png", "d.png"] {
            std::fs::copy(images.join(n), artefact.join("images").join(n)).unwrap();
        }
        Self {
            dir: dir.to_path_buf(),
            images,
            model_txt,
            model_bin,
            model_radial,
            mesh,
            cloud,
            cube_hdr,
            specim,
            labels,
            camera_json,
            database,
            artefact,
        }
    }
}

/// Copies a file or folder tree.
pub fn copy_tree(from: &Path, to: &Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &to.join(e.file_name()));
        }
    } else {
        if let Some(p) = to.parent() {
            std::fs::create_dir_all(p).unwrap();
        }
        std::fs::copy(from, to).unwrap();
    }
}

/// Keeps the first `n` bytes of a file.
pub fn truncate(path: &Path, n: usize) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..n.min(bytes.len())]).unwrap();
}

/// Overwrites bytes at an offset.
pub fn patch(path: &Path, offset: usize, with: &[u8]) {
    let mut bytes = std::fs::read(path).unwrap();
    bytes[offset..offset + with.len()].copy_from_slice(with);
    std::fs::write(path, bytes).unwrap();
}

/// Replaces the first occurrence of `from` in a text file.
pub fn edit(path: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains(from), "{}: no {from:?}", path.display());
    std::fs::write(path, text.replacen(from, to, 1)).unwrap();
}
