//! Wavefront OBJ (+ MTL): `v` (optionally with `r g b` vertex colours), `vt`, `vn`, `f` with
//! `v`, `v/vt`, `v//vn`, `v/vt/vn` corners and negative (relative) indices; polygons are
//! fan-triangulated. OBJ attributes are per corner, so each distinct (v, vt, vn) triple becomes
//! one mesh vertex.
//!
//! Materials: `mtllib` files are parsed for `newmtl` / `map_Kd`. `Mesh` holds one texture: the
//! first `map_Kd` of a material that faces use. When faces use several materials, a face
//! attribute `material` gives each face's material number (order of first `usemtl`).
//! UVs: OBJ's v points up, `Mesh`'s down, so v is flipped on read and on write.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector2, Vector3};

use super::texture::{load_texture, write_texture_png};
use super::{file_error, read_file, write_atomic};
use crate::{Mesh, RasterError};

fn parse_floats<'a>(
    words: impl Iterator<Item = &'a str>,
    path: &Path,
    line_no: usize,
) -> Result<Vec<f32>, RasterError> {
    words
        .map(|w| {
            w.parse::<f32>()
                .map_err(|_| file_error(path, format!("line {line_no}: '{w}' is not a number")))
        })
        .collect()
}

/// Resolves a 1-based (or negative, relative) OBJ index against `len` items read so far.
fn resolve(
    token: &str,
    len: usize,
    what: &str,
    path: &Path,
    line_no: usize,
) -> Result<usize, RasterError> {
    let i: i64 = token
        .parse()
        .map_err(|_| file_error(path, format!("line {line_no}: bad {what} index '{token}'")))?;
    let resolved = if i < 0 { len as i64 + i } else { i - 1 };
    if i == 0 || resolved < 0 || resolved >= len as i64 {
        return Err(file_error(
            path,
            format!("line {line_no}: {what} index {i} out of range ({len} defined)"),
        ));
    }
    Ok(resolved as usize)
}

/// `newmtl` name -> `map_Kd` path, from one MTL file.
fn parse_mtl(path: &Path) -> Result<HashMap<String, PathBuf>, RasterError> {
    let bytes = read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut maps = HashMap::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix("newmtl") {
            current = Some(name.trim().to_string());
        } else if let Some(rest) = line.strip_prefix("map_Kd") {
            // Options (-s, -o, ...) may precede the file name, which comes last.
            if let (Some(mat), Some(file)) = (&current, rest.split_ascii_whitespace().last()) {
                maps.insert(mat.clone(), dir.join(file));
            }
        }
    }
    Ok(maps)
}

/// Reads an OBJ mesh with its first diffuse texture.
pub fn read_obj(path: impl AsRef<Path>) -> Result<Mesh, RasterError> {
    let path = path.as_ref();
    decode_obj(&read_file(path)?, path, true)
}

/// Decodes an OBJ held in memory; `path` names it in errors. Material libraries are not
/// opened (no file is read), so the mesh has no texture; `usemtl` still numbers the faces'
/// materials.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<Mesh, RasterError> {
    decode_obj(bytes, path, false)
}

/// `load_materials`: whether `mtllib` files (and the texture they name) are read.
fn decode_obj(bytes: &[u8], path: &Path, load_materials: bool) -> Result<Mesh, RasterError> {
    let text = String::from_utf8_lossy(bytes);
    let dir = path.parent().unwrap_or(Path::new("."));

    let mut positions: Vec<Point3<f32>> = Vec::new();
    let mut colors: Vec<[u8; 4]> = Vec::new();
    let mut tex: Vec<Vector2<f32>> = Vec::new();
    let mut normals: Vec<Vector3<f32>> = Vec::new();
    let mut materials: HashMap<String, PathBuf> = HashMap::new();
    let mut used_materials: Vec<String> = Vec::new();
    let mut current_material: Option<usize> = None;

    let mut mesh = Mesh::default();
    let mut face_material: Vec<i32> = Vec::new();
    let mut corner_index: HashMap<(usize, Option<usize>, Option<usize>), u32> = HashMap::new();
    let mut corners: Vec<(usize, Option<usize>, Option<usize>)> = Vec::new();
    let mut polygon: Vec<u32> = Vec::new();

    for (line_idx, raw) in text.lines().enumerate() {
        let line_no = line_idx + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_ascii_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword {
            "v" => {
                let vals = parse_floats(words, path, line_no)?;
                if vals.len() < 3 {
                    return Err(file_error(
                        path,
                        format!("line {line_no}: vertex with {} coordinates", vals.len()),
                    ));
                }
                if !vals.iter().all(|v| v.is_finite()) {
                    return Err(file_error(
                        path,
                        format!("line {line_no}: non-finite vertex coordinate"),
                    ));
                }
                positions.push(Point3::new(vals[0], vals[1], vals[2]));
                if vals.len() >= 6 {
                    let c = |v: f32| (v * 255.0).round().clamp(0.0, 255.0) as u8;
                    colors.push([c(vals[3]), c(vals[4]), c(vals[5]), 255]);
                }
            }
            "vt" => {
                let vals = parse_floats(words, path, line_no)?;
                let u = vals.first().copied().unwrap_or(0.0);
                let v = vals.get(1).copied().unwrap_or(0.0);
                tex.push(Vector2::new(u, 1.0 - v));
            }
            "vn" => {
                let vals = parse_floats(words, path, line_no)?;
                if vals.len() < 3 {
                    return Err(file_error(
                        path,
                        format!("line {line_no}: normal with {} components", vals.len()),
                    ));
                }
                normals.push(Vector3::new(vals[0], vals[1], vals[2]));
            }
            "f" => {
                polygon.clear();
                for corner in words {
                    let mut parts = corner.split('/');
                    let v = resolve(
                        parts.next().unwrap_or(""),
                        positions.len(),
                        "vertex",
                        path,
                        line_no,
                    )?;
                    let vt = match parts.next() {
                        Some(t) if !t.is_empty() => {
                            Some(resolve(t, tex.len(), "texture", path, line_no)?)
                        }
                        _ => None,
                    };
                    let vn = match parts.next() {
                        Some(t) if !t.is_empty() => {
                            Some(resolve(t, normals.len(), "normal", path, line_no)?)
                        }
                        _ => None,
                    };
                    let key = (v, vt, vn);
                    let idx = *corner_index.entry(key).or_insert_with(|| {
                        corners.push(key);
                        (corners.len() - 1) as u32
                    });
                    polygon.push(idx);
                }
                if polygon.len() < 3 {
                    return Err(file_error(
                        path,
                        format!("line {line_no}: face with {} corners", polygon.len()),
                    ));
                }
                for k in 1..polygon.len() - 1 {
                    mesh.faces.push([polygon[0], polygon[k], polygon[k + 1]]);
                    face_material.push(current_material.map_or(-1, |m| m as i32));
                }
            }
            "mtllib" if load_materials => {
                for name in words {
                    materials.extend(parse_mtl(&dir.join(name)).map_err(|e| {
                        file_error(path, format!("line {line_no}: material library: {e}"))
                    })?);
                }
            }
            "usemtl" => {
                let name = words.collect::<Vec<_>>().join(" ");
                let idx = match used_materials.iter().position(|m| *m == name) {
                    Some(i) => i,
                    None => {
                        used_materials.push(name);
                        used_materials.len() - 1
                    }
                };
                current_material = Some(idx);
            }
            // Groups, smoothing groups, lines and the rest carry nothing we keep.
            _ => {}
        }
    }

    if !colors.is_empty() && colors.len() != positions.len() {
        // Colours on some vertices only: not meaningful per vertex, drop them.
        colors.clear();
    }
    let any_vt = corners.iter().any(|c| c.1.is_some());
    let any_vn = corners.iter().any(|c| c.2.is_some());
    for &(v, vt, vn) in &corners {
        mesh.positions.push(positions[v]);
        if !colors.is_empty() {
            mesh.colors.push(colors[v]);
        }
        if any_vt {
            mesh.uvs.push(vt.map_or(Vector2::zeros(), |t| tex[t]));
        }
        if any_vn {
            mesh.normals
                .push(vn.map_or(Vector3::zeros(), |n| normals[n]));
        }
    }
    if mesh.faces.is_empty() && mesh.positions.is_empty() {
        // A point-only OBJ: keep the points.
        mesh.positions = positions;
        mesh.colors = colors;
    }
    if used_materials.len() > 1 {
        mesh.face_attributes
            .push(("material".to_string(), face_material));
    }
    if let Some(tex_path) = used_materials.iter().find_map(|m| materials.get(m)) {
        mesh.texture =
            Some(load_texture(tex_path).map_err(|e| file_error(path, format!("texture: {e}")))?);
    }
    Ok(mesh)
}

/// Writes an OBJ (vertex colours as `v x y z r g b` when present). A texture is written as
/// `<stem>_texture.png` with a `<stem>.mtl` material. Face attributes are not stored (OBJ has
/// no place for them).
pub fn write_obj(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), RasterError> {
    let path = path.as_ref();
    let n = mesh.positions.len();
    if let Err(e) = mesh.validate() {
        if !(mesh.faces.is_empty() && n > 0) {
            return Err(file_error(path, format!("cannot write: {e}")));
        }
    }
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("mesh")
        .to_string();
    let mut out = String::from("# written by sherd\n");
    if let Some(texture) = &mesh.texture {
        let tex_name = format!("{stem}_texture.png");
        let mtl_name = format!("{stem}.mtl");
        write_texture_png(&path.with_file_name(&tex_name), texture)?;
        let mtl = format!("newmtl material0\nKd 1 1 1\nmap_Kd {tex_name}\n");
        write_atomic(&path.with_file_name(&mtl_name), mtl.as_bytes())?;
        let _ = writeln!(out, "mtllib {mtl_name}\nusemtl material0");
    }
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(out, "v {} {} {}", p.x, p.y, p.z);
        if let Some(c) = mesh.colors.get(i) {
            let f = |v: u8| v as f32 / 255.0;
            let _ = write!(out, " {} {} {}", f(c[0]), f(c[1]), f(c[2]));
        }
        out.push('\n');
    }
    for uv in &mesh.uvs {
        let _ = writeln!(out, "vt {} {}", uv.x, 1.0 - uv.y);
    }
    for nrm in &mesh.normals {
        let _ = writeln!(out, "vn {} {} {}", nrm.x, nrm.y, nrm.z);
    }
    let (has_t, has_n) = (!mesh.uvs.is_empty(), !mesh.normals.is_empty());
    for f in &mesh.faces {
        out.push('f');
        for &v in f {
            let i = v + 1;
            let _ = match (has_t, has_n) {
                (false, false) => write!(out, " {i}"),
                (true, false) => write!(out, " {i}/{i}"),
                (false, true) => write!(out, " {i}//{i}"),
                (true, true) => write!(out, " {i}/{i}/{i}"),
            };
        }
        out.push('\n');
    }
    write_atomic(path, out.as_bytes())
}
