//! PLY files as the reference (spec §8.1: flatness grey, pXRF square crosshairs, Raman regions
//! and plus markers; binary little-endian, float32 xyz in cm, uchar RGBA) and two diagnostic
//! PNGs: the flatness map with the pXRF squares, the cluster regions with the Raman crosshairs.

use std::path::Path;

use nalgebra::{Point3, Vector3};

use crate::camera::HsiCamera;
use crate::report::write_atomic;
use crate::xrf::tangent_frame;
use crate::{Selection, TargetsError};

/// RGB colours of the pXRF squares by rank: red, orange, yellow (rank 3 and after).
pub const XRF_COLOURS: [[u8; 3]; 3] = [[255, 0, 0], [255, 165, 0], [255, 255, 0]];

/// Binary little-endian PLY with per-vertex RGBA.
pub fn write_ply(
    path: &Path,
    positions: &[Point3<f64>],
    faces: &[[u32; 3]],
    colours: &[[u8; 4]],
) -> Result<(), TargetsError> {
    let mut out = Vec::with_capacity(positions.len() * 16 + faces.len() * 13 + 256);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment sherd targets (cm)\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        positions.len(),
        faces.len()
    );
    out.extend_from_slice(header.as_bytes());
    for (p, c) in positions.iter().zip(colours) {
        for v in [p.x, p.y, p.z] {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        out.extend_from_slice(c);
    }
    for f in faces {
        out.push(3);
        for &v in f {
            out.extend_from_slice(&(v as i32).to_le_bytes());
        }
    }
    write_atomic(path, &out)
}

fn base_colours(sel: &Selection) -> Vec<[u8; 4]> {
    sel.descriptors
        .flatness
        .iter()
        .map(|f| {
            let g = (f * 170.0 + 50.0) as u8;
            [g, g, g, 255]
        })
        .collect()
}

/// The square-and-cross marker of a pXRF target (reference `draw_crosshair`).
fn paint_square(
    sel: &Selection,
    colours: &mut [[u8; 4]],
    p: &Point3<f64>,
    n: &Vector3<f64>,
    half: f64,
    rgb: [u8; 3],
) {
    let d = &sel.descriptors;
    let t = 0.04 * (half / 0.5);
    let (tx, ty) = tangent_frame(n);
    for (j, q) in d.positions_cm.iter().enumerate() {
        let dv = q - p;
        if dv.norm_squared() > (2.5 * half).powi(2)
            || d.normals[j].dot(n) <= 0.85
            || dv.dot(n).abs() >= 0.5 * half
        {
            continue;
        }
        let (a, b) = (dv.dot(&tx).abs(), dv.dot(&ty).abs());
        let outline =
            ((a - half).abs() < t && b <= half + t) || ((b - half).abs() < t && a <= half + t);
        let arms = (b < t && a < 2.0 * half) || (a < t && b < 2.0 * half);
        if outline || arms {
            colours[j] = [rgb[0], rgb[1], rgb[2], 255];
        }
    }
}

/// The plus marker of a Raman target (reference `draw_plus`): outline first, then the fill.
fn paint_plus(
    sel: &Selection,
    colours: &mut [[u8; 4]],
    p: &Point3<f64>,
    n: &Vector3<f64>,
    fill: [u8; 3],
    outline: u8,
) {
    let d = &sel.descriptors;
    let half: f64 = 0.35;
    let t = 0.04 * (half / 0.35);
    let (tx, ty) = tangent_frame(n);
    for (width, rgb) in [(2.5 * t, [outline; 3]), (t, fill)] {
        for (j, q) in d.positions_cm.iter().enumerate() {
            let dv = q - p;
            if dv.norm_squared() > (2.0 * half).powi(2) || dv.dot(n).abs() >= 0.5 * half {
                continue;
            }
            let (a, b) = (dv.dot(&tx).abs(), dv.dot(&ty).abs());
            if (b < width && a < half) || (a < width && b < half) {
                colours[j] = [rgb[0], rgb[1], rgb[2], 255];
            }
        }
    }
}

fn paint_regions(sel: &Selection, colours: &mut [[u8; 4]], only_kept: bool) {
    for c in &sel.raman {
        if only_kept && c.skipped {
            continue;
        }
        for &f in &c.faces {
            for &v in &sel.descriptors.faces[f as usize] {
                colours[v as usize] = [c.color[0], c.color[1], c.color[2], 255];
            }
        }
    }
}

/// Writes `<stem>_xrf.ply`, and with clusters `<stem>_raman.ply` and
/// `<stem>_hsi_clusters_regions.ply`, into `dir`. Returns the paths written.
pub fn write_plys(
    sel: &Selection,
    dir: &Path,
    stem: &str,
) -> Result<Vec<std::path::PathBuf>, TargetsError> {
    let d = &sel.descriptors;
    let mut written = Vec::new();
    let mut c = base_colours(sel);
    for t in &sel.xrf {
        paint_square(
            sel,
            &mut c,
            &t.point_cm,
            &t.normal,
            t.half_size,
            XRF_COLOURS[(t.rank - 1).min(2)],
        );
    }
    let p = dir.join(format!("{stem}_xrf.ply"));
    write_ply(&p, &d.positions_cm, &d.faces, &c)?;
    written.push(p);
    if sel.raman.is_empty() {
        return Ok(written);
    }
    let mut c = base_colours(sel);
    paint_regions(sel, &mut c, true);
    for cl in sel.raman.iter().filter(|c| !c.skipped) {
        let n = cl.targets.len().max(1);
        for (i, t) in cl.targets.iter().enumerate() {
            let s = if n == 1 {
                1.0
            } else {
                1.0 - 0.56 * i as f64 / (n - 1) as f64
            };
            let fill = cl.color.map(|v| (v as f64 * s) as u8);
            paint_plus(
                sel,
                &mut c,
                &t.point_cm,
                &t.normal,
                fill,
                [255u8, 170, 85][i.min(2)],
            );
        }
    }
    let p = dir.join(format!("{stem}_raman.ply"));
    write_ply(&p, &d.positions_cm, &d.faces, &c)?;
    written.push(p);
    let mut c = base_colours(sel);
    paint_regions(sel, &mut c, false);
    let p = dir.join(format!("{stem}_hsi_clusters_regions.ply"));
    write_ply(&p, &d.positions_cm, &d.faces, &c)?;
    written.push(p);
    Ok(written)
}

struct Canvas {
    w: u32,
    h: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            let i = 3 * (y as usize * self.w as usize + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }
    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: i64) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 100_000);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            for dy in -(width / 2)..=(width / 2) {
                for dx in -(width / 2)..=(width / 2) {
                    self.put(x.floor() as i64 + dx, y.floor() as i64 + dy, c);
                }
            }
        }
    }
    fn save(self, path: &Path) -> Result<(), TargetsError> {
        let mut bytes = Vec::new();
        image::codecs::png::PngEncoder::new(&mut bytes)
            .write_image(&self.rgb, self.w, self.h, image::ExtendedColorType::Rgb8)
            .map_err(|e| TargetsError::file(path, format!("cannot encode PNG: {e}")))?;
        write_atomic(path, &bytes)
    }
}

use image::ImageEncoder;

/// `<stem>_xrf_flatness.png`: flatness per pixel (grey) with the pXRF squares, and
/// `<stem>_clusters_debug.png`: cluster colours with Raman crosshairs (with clusters only).
pub fn write_pngs(
    sel: &Selection,
    camera: &HsiCamera,
    dir: &Path,
    stem: &str,
) -> Result<Vec<std::path::PathBuf>, TargetsError> {
    let d = &sel.descriptors;
    let (w, h) = (sel.buffer.width, sel.buffer.height);
    let mut canvas = Canvas {
        w,
        h,
        rgb: vec![0; (w * h * 3) as usize],
    };
    for (i, &f) in sel.buffer.face.iter().enumerate() {
        if f >= 0 {
            let fl = d.faces[f as usize]
                .iter()
                .map(|&v| d.flatness[v as usize])
                .sum::<f64>()
                / 3.0;
            let g = (fl * 170.0 + 50.0) as u8;
            canvas.rgb[3 * i..3 * i + 3].copy_from_slice(&[g, g, g]);
        }
    }
    let width = (w.max(h) / 256).max(1) as i64;
    for t in &sel.xrf {
        let c = XRF_COLOURS[(t.rank - 1).min(2)];
        let corner = |sx: f64, sy: f64| {
            camera.project(&(t.point_cm + t.half_size * (sx * t.tangent_x + sy * t.tangent_y)))
        };
        let pts = [
            corner(-1.0, -1.0),
            corner(1.0, -1.0),
            corner(1.0, 1.0),
            corner(-1.0, 1.0),
        ];
        if let [Some(a), Some(b), Some(cc), Some(dd)] = pts {
            for (p, q) in [(a, b), (b, cc), (cc, dd), (dd, a)] {
                canvas.line(p, q, c, width);
            }
            for (sx, sy) in [(2.0, 0.0), (0.0, 2.0)] {
                if let (Some(p), Some(q)) = (corner(-sx, -sy), corner(sx, sy)) {
                    canvas.line(p, q, c, width);
                }
            }
        }
    }
    let mut written = Vec::new();
    let p = dir.join(format!("{stem}_xrf_flatness.png"));
    canvas.save(&p)?;
    written.push(p);
    if sel.raman.is_empty() {
        return Ok(written);
    }
    let mut canvas = Canvas {
        w,
        h,
        rgb: vec![0; (w * h * 3) as usize],
    };
    for cl in &sel.raman {
        for (i, _) in cl.mask.data.iter().enumerate().filter(|(_, m)| **m) {
            canvas.rgb[3 * i..3 * i + 3].copy_from_slice(&cl.color);
        }
    }
    let arm = 10.0 * (w.max(h) as f64 / 512.0).max(0.5);
    for cl in sel.raman.iter().filter(|c| !c.skipped) {
        for t in &cl.targets {
            if let Some((u, v)) = camera.project(&t.point_cm) {
                for (c, wd) in [([0, 0, 0], width + 2), ([255, 255, 255], width)] {
                    canvas.line((u - arm, v), (u + arm, v), c, wd);
                    canvas.line((u, v - arm), (u, v + arm), c, wd);
                }
            }
        }
    }
    let p = dir.join(format!("{stem}_clusters_debug.png"));
    canvas.save(&p)?;
    written.push(p);
    Ok(written)
}
