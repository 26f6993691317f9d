//! Ground-truth camera readers: Middlebury `*_par.txt` and Strecha `.camera` folders.
//!
//! Both give a [`Reconstruction`] with one PINHOLE camera per image, registered images with
//! their true `cam_from_world`, and no points.

use std::path::Path;

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use sherd_geometry::pose::rotation_from_matrix;
use sherd_geometry::{CameraModelId, Rigid3};

use super::io::read_to_string;
use super::text::make_camera;
use super::{CameraId, CameraRecord, Image, ImageId, ModelError, Reconstruction};

/// Reads a Middlebury `*_par.txt`: a count line, then per image
/// `name k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3`
/// with `P = K [R | t]` (so `R, t` is `cam_from_world`). Image sizes come from the PNG header
/// of each image beside the file; when an image is absent the size is taken as twice the
/// principal point, rounded.
pub fn read_middlebury(path: &Path) -> Result<Reconstruction, ModelError> {
    let text = read_to_string(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let (line, count_text) = lines
        .next()
        .ok_or_else(|| ModelError::format(path, "empty file"))?;
    let count: usize = count_text
        .parse()
        .map_err(|_| ModelError::parse(path, line, "first line must be the number of images"))?;
    let mut rec = Reconstruction::new();
    for (line, l) in lines {
        let items: Vec<&str> = l.split_ascii_whitespace().collect();
        if items.len() != 22 {
            return Err(ModelError::parse(
                path,
                line,
                format!("expected a name and 21 numbers, got {} fields", items.len()),
            ));
        }
        let mut v = [0.0f64; 21];
        for (slot, s) in v.iter_mut().zip(&items[1..]) {
            *slot = s
                .parse()
                .map_err(|_| ModelError::parse(path, line, format!("invalid number '{s}'")))?;
        }
        let k = Matrix3::from_row_slice(&v[0..9]);
        let r = Matrix3::from_row_slice(&v[9..18]);
        let t = Vector3::new(v[18], v[19], v[20]);
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        let cam_from_world = Rigid3::from_matrix3x4(&m)
            .ok_or_else(|| ModelError::parse(path, line, "R is not a rotation"))?;
        let name = items[0].to_string();
        let (width, height) = png_size(&dir.join(&name)).unwrap_or((
            (2.0 * k[(0, 2)]).round() as u32,
            (2.0 * k[(1, 2)]).round() as u32,
        ));
        add_pinhole_image(&mut rec, name, &k, width, height, cam_from_world)
            .map_err(|m| ModelError::parse(path, line, m))?;
    }
    if rec.images.len() != count {
        return Err(ModelError::format(
            path,
            format!("header says {count} images, file has {}", rec.images.len()),
        ));
    }
    Ok(rec)
}

/// Reads a folder of Strecha `.camera` files (`0000.jpg.camera` describes `0000.jpg`): K (3
/// lines), a distortion line, R camera-to-world (3 lines), the centre C, and `width height`;
/// a world point projects as `x = K R^T (X - C)`.
pub fn read_strecha(dir: &Path) -> Result<Reconstruction, ModelError> {
    let entries = std::fs::read_dir(dir).map_err(|e| ModelError::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| ModelError::io(dir, e))?;
        let p = entry.path();
        if p.extension().is_some_and(|e| e == "camera") {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(ModelError::format(dir, "no .camera files"));
    }
    files.sort();
    let mut rec = Reconstruction::new();
    for file in files {
        let text = read_to_string(&file)?;
        let v: Vec<f64> = text
            .split_ascii_whitespace()
            .map(|s| s.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| ModelError::format(&file, "contains a field that is not a number"))?;
        if v.len() != 26 {
            return Err(ModelError::format(
                &file,
                format!(
                    "expected 26 numbers (K, distortion, R, C, size), got {}",
                    v.len()
                ),
            ));
        }
        let k = Matrix3::from_row_slice(&v[0..9]);
        let world_from_cam_r = Matrix3::from_row_slice(&v[12..21]);
        let centre = Vector3::new(v[21], v[22], v[23]);
        let (width, height) = (v[24], v[25]);
        if !(width >= 1.0 && height >= 1.0 && width < 1e6 && height < 1e6) {
            return Err(ModelError::format(
                &file,
                format!("invalid image size {width} x {height}"),
            ));
        }
        // The translation is built from the orthonormalised rotation so that the camera
        // centre stays exactly the C of the file.
        let rotation = rotation_from_matrix(&world_from_cam_r.transpose())
            .ok_or_else(|| ModelError::format(&file, "R is not a rotation"))?;
        let cam_from_world = Rigid3::new(rotation, -(rotation * centre));
        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        add_pinhole_image(
            &mut rec,
            name,
            &k,
            width as u32,
            height as u32,
            cam_from_world,
        )
        .map_err(|m| ModelError::format(&file, m))?;
    }
    Ok(rec)
}

/// Reads any supported model: a COLMAP folder (text or binary), a Middlebury `*_par.txt`
/// file, or a folder of Strecha `.camera` files.
pub fn read_any(path: &Path) -> Result<Reconstruction, ModelError> {
    if path.is_file() {
        if path.extension().is_some_and(|e| e == "txt") {
            return read_middlebury(path);
        }
        return Err(ModelError::format(
            path,
            "not a model: expected a COLMAP folder, a Middlebury *_par.txt or a folder of .camera files",
        ));
    }
    if super::detect_format(path).is_ok() {
        return super::read_model(path);
    }
    // A folder with .camera files is a Strecha model: its reader's error (which file, what is
    // wrong) is the one to report, not "not a model".
    let has_camera_files = std::fs::read_dir(path).is_ok_and(|entries| {
        entries
            .filter_map(Result::ok)
            .any(|e| e.path().extension().is_some_and(|x| x == "camera"))
    });
    if has_camera_files {
        return read_strecha(path);
    }
    Err(ModelError::format(
        path,
        "not a model: no COLMAP cameras/images/points3D (.txt or .bin) and no .camera files",
    ))
}

fn add_pinhole_image(
    rec: &mut Reconstruction,
    name: String,
    k: &Matrix3<f64>,
    width: u32,
    height: u32,
    cam_from_world: Rigid3,
) -> Result<(), String> {
    let n = rec.images.len() as u32 + 1;
    let camera = make_camera(
        CameraModelId::Pinhole,
        width,
        height,
        vec![k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]],
    )?;
    let camera_id = CameraId(n);
    rec.cameras.insert(
        camera_id,
        CameraRecord {
            id: camera_id,
            camera,
        },
    );
    let id = ImageId(n);
    rec.images.insert(
        id,
        Image {
            id,
            name,
            camera_id,
            cam_from_world,
            registered: true,
            points2d: Vec::new(),
        },
    );
    Ok(())
}

/// Width and height from a PNG's IHDR chunk, if the file is a readable PNG.
fn png_size(path: &Path) -> Option<(u32, u32)> {
    use std::io::Read as _;
    let mut header = [0u8; 24];
    std::fs::File::open(path)
        .ok()?
        .read_exact(&mut header)
        .ok()?;
    if &header[..8] != b"\x89PNG\r\n\x1a\n" || &header[12..16] != b"IHDR" {
        return None;
    }
    let w = u32::from_be_bytes([header[16], header[17], header[18], header[19]]);
    let h = u32::from_be_bytes([header[20], header[21], header[22], header[23]]);
    Some((w, h))
}
