//! PLY writers (binary little endian or ASCII), written to a temporary file and renamed.

use std::fmt::Write as _;
use std::path::Path;

use super::{PlyFormat, PointCloud};
use crate::io::{file_error, texture::write_texture_png, write_atomic};
use crate::{Mesh, RasterError};

/// One vertex property column to write.
enum Column<'a> {
    F32(&'a str, Box<dyn Fn(usize) -> f32 + 'a>),
    U8(&'a str, Box<dyn Fn(usize) -> u8 + 'a>),
}

fn vertex_columns<'a>(
    positions: &'a [nalgebra::Point3<f32>],
    normals: &'a [nalgebra::Vector3<f32>],
    colors: &'a [[u8; 4]],
    uvs: &'a [nalgebra::Vector2<f32>],
) -> Vec<Column<'a>> {
    let mut cols: Vec<Column<'a>> = Vec::new();
    for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
        cols.push(Column::F32(name, Box::new(move |i| positions[i][k])));
    }
    if !normals.is_empty() {
        for (k, name) in ["nx", "ny", "nz"].into_iter().enumerate() {
            cols.push(Column::F32(name, Box::new(move |i| normals[i][k])));
        }
    }
    if !colors.is_empty() {
        for (k, name) in ["red", "green", "blue", "alpha"].into_iter().enumerate() {
            cols.push(Column::U8(name, Box::new(move |i| colors[i][k])));
        }
    }
    if !uvs.is_empty() {
        cols.push(Column::F32("s", Box::new(move |i| uvs[i].x)));
        // PLY's v points up, Mesh's down.
        cols.push(Column::F32("t", Box::new(move |i| 1.0 - uvs[i].y)));
    }
    cols
}

fn check_lengths(path: &Path, n: usize, lens: &[(&str, usize)]) -> Result<(), RasterError> {
    for (name, len) in lens {
        if *len != 0 && *len != n {
            return Err(file_error(
                path,
                format!("cannot write: {name} has {len} entries for {n} vertices"),
            ));
        }
    }
    Ok(())
}

struct Body {
    format: PlyFormat,
    bytes: Vec<u8>,
    text: String,
}

impl Body {
    fn f32(&mut self, v: f32) {
        match self.format {
            PlyFormat::Ascii => {
                let _ = write!(self.text, "{v} ");
            }
            PlyFormat::BinaryLittleEndian => self.bytes.extend_from_slice(&v.to_le_bytes()),
            PlyFormat::BinaryBigEndian => self.bytes.extend_from_slice(&v.to_be_bytes()),
        }
    }
    fn u8(&mut self, v: u8) {
        match self.format {
            PlyFormat::Ascii => {
                let _ = write!(self.text, "{v} ");
            }
            _ => self.bytes.push(v),
        }
    }
    fn i32(&mut self, v: i32) {
        match self.format {
            PlyFormat::Ascii => {
                let _ = write!(self.text, "{v} ");
            }
            PlyFormat::BinaryLittleEndian => self.bytes.extend_from_slice(&v.to_le_bytes()),
            PlyFormat::BinaryBigEndian => self.bytes.extend_from_slice(&v.to_be_bytes()),
        }
    }
    fn u32(&mut self, v: u32) {
        match self.format {
            PlyFormat::Ascii => {
                let _ = write!(self.text, "{v} ");
            }
            PlyFormat::BinaryLittleEndian => self.bytes.extend_from_slice(&v.to_le_bytes()),
            PlyFormat::BinaryBigEndian => self.bytes.extend_from_slice(&v.to_be_bytes()),
        }
    }
    fn end_record(&mut self) {
        if self.format == PlyFormat::Ascii {
            self.text.pop();
            self.text.push('\n');
        }
    }
}

fn format_name(format: PlyFormat) -> &'static str {
    match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
        PlyFormat::BinaryBigEndian => "binary_big_endian",
    }
}

fn write_vertices(body: &mut Body, cols: &[Column<'_>], n: usize) {
    for i in 0..n {
        for c in cols {
            match c {
                Column::F32(_, f) => body.f32(f(i)),
                Column::U8(_, f) => body.u8(f(i)),
            }
        }
        body.end_record();
    }
}

fn vertex_header(header: &mut String, cols: &[Column<'_>], n: usize) {
    let _ = writeln!(header, "element vertex {n}");
    for c in cols {
        match c {
            Column::F32(name, _) => {
                let _ = writeln!(header, "property float {name}");
            }
            Column::U8(name, _) => {
                let _ = writeln!(header, "property uchar {name}");
            }
        }
    }
}

fn finish(path: &Path, header: String, body: Body) -> Result<(), RasterError> {
    let mut out = header.into_bytes();
    match body.format {
        PlyFormat::Ascii => out.extend_from_slice(body.text.as_bytes()),
        _ => out.extend_from_slice(&body.bytes),
    }
    write_atomic(path, &out)
}

/// Writes a mesh as PLY with normals, colours, UVs (`s t`) and integer face attributes when
/// present. A texture is written as `<stem>_texture.png` beside the file and referenced by a
/// `comment TextureFile` line (the MeshLab / OpenMVS convention).
pub fn write_ply(
    path: impl AsRef<Path>,
    mesh: &Mesh,
    format: PlyFormat,
) -> Result<(), RasterError> {
    let path = path.as_ref();
    let n = mesh.positions.len();
    check_lengths(
        path,
        n,
        &[
            ("normals", mesh.normals.len()),
            ("colors", mesh.colors.len()),
            ("uvs", mesh.uvs.len()),
        ],
    )?;
    if let Some((fi, _)) = mesh
        .faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        return Err(file_error(
            path,
            format!("cannot write: face {fi} refers to a vertex out of range"),
        ));
    }
    for (name, values) in &mesh.face_attributes {
        if values.len() != mesh.faces.len() || name.is_empty() || name.contains(char::is_whitespace)
        {
            return Err(file_error(
                path,
                format!("cannot write: bad face attribute '{name}'"),
            ));
        }
    }
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment written by sherd\n",
        format_name(format)
    );
    if let Some(texture) = &mesh.texture {
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("mesh");
        let name = format!("{stem}_texture.png");
        let tex_path = path.with_file_name(&name);
        write_texture_png(&tex_path, texture)?;
        let _ = writeln!(header, "comment TextureFile {name}");
    }
    let cols = vertex_columns(&mesh.positions, &mesh.normals, &mesh.colors, &mesh.uvs);
    vertex_header(&mut header, &cols, n);
    let _ = writeln!(header, "element face {}", mesh.faces.len());
    header.push_str("property list uchar int vertex_indices\n");
    for (name, _) in &mesh.face_attributes {
        let _ = writeln!(header, "property int {name}");
    }
    header.push_str("end_header\n");

    let mut body = Body {
        format,
        bytes: Vec::new(),
        text: String::new(),
    };
    write_vertices(&mut body, &cols, n);
    for (fi, f) in mesh.faces.iter().enumerate() {
        body.u8(3);
        for &v in f {
            body.i32(v as i32);
        }
        for (_, values) in &mesh.face_attributes {
            body.i32(values[fi]);
        }
        body.end_record();
    }
    finish(path, header, body)
}

/// Writes a point cloud as PLY (positions, normals and colours when present; view lists as
/// OpenMVS does: `list uchar uint view_indices` and `list uchar float view_weights`).
pub fn write_point_cloud_ply(
    path: impl AsRef<Path>,
    cloud: &PointCloud,
    format: PlyFormat,
) -> Result<(), RasterError> {
    let path = path.as_ref();
    let n = cloud.positions.len();
    check_lengths(
        path,
        n,
        &[
            ("normals", cloud.normals.len()),
            ("colors", cloud.colors.len()),
        ],
    )?;
    let views = match &cloud.views {
        Some(v) => {
            let ok = v.offsets.len() == n + 1
                && v.offsets
                    .windows(2)
                    .all(|w| w[0] <= w[1] && w[1] - w[0] <= 255)
                && v.offsets.last().map(|&l| l as usize) == Some(v.indices.len())
                && (v.weights.is_empty() || v.weights.len() == v.indices.len());
            if !ok {
                return Err(file_error(
                    path,
                    "cannot write: inconsistent view lists (or more than 255 views for a point)",
                ));
            }
            Some(v)
        }
        None => None,
    };
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment written by sherd\n",
        format_name(format)
    );
    let cols = vertex_columns(&cloud.positions, &cloud.normals, &cloud.colors, &[]);
    vertex_header(&mut header, &cols, n);
    if let Some(v) = views {
        header.push_str("property list uchar uint view_indices\n");
        if !v.weights.is_empty() {
            header.push_str("property list uchar float view_weights\n");
        }
    }
    header.push_str("end_header\n");
    let mut body = Body {
        format,
        bytes: Vec::new(),
        text: String::new(),
    };
    match views {
        None => write_vertices(&mut body, &cols, n),
        Some(v) => {
            for i in 0..n {
                for c in &cols {
                    match c {
                        Column::F32(_, f) => body.f32(f(i)),
                        Column::U8(_, f) => body.u8(f(i)),
                    }
                }
                let (a, b) = (v.offsets[i] as usize, v.offsets[i + 1] as usize);
                body.u8((b - a) as u8);
                for &idx in &v.indices[a..b] {
                    body.u32(idx);
                }
                if !v.weights.is_empty() {
                    body.u8((b - a) as u8);
                    for &w in &v.weights[a..b] {
                        body.f32(w);
                    }
                }
                body.end_record();
            }
        }
    }
    finish(path, header, body)
}
