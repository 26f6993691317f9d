//! PLY (ASCII, binary little and big endian): meshes and point clouds.
//!
//! Reading keeps positions, normals (`nx ny nz`), colours (`red green blue [alpha]` of any type;
//! floats are taken as 0-1), texture coordinates (`s t`, `u v`, `texture_u texture_v`, or a
//! per-face `texcoord` list as OpenMVS writes, in which case vertices are split per UV),
//! faces (`vertex_indices` / `vertex_index` lists of any integer type, polygons fan-triangulated),
//! integer scalar face properties (as `Mesh::face_attributes`) and OpenMVS per-point view lists.
//! Everything else is skipped. A `comment TextureFile NAME` loads the texture beside the file.
//!
//! UVs: PLY (MeshLab, OpenMVS) puts v = 0 at the bottom of the texture, `Mesh` at the top, so
//! v is flipped on read and on write.

mod decode;
mod header;
mod source;
mod write;

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Point3, Vector2, Vector3};

pub use header::PlyFormat;
pub use write::{write_ply, write_point_cloud_ply};

use super::{file_error, read_file};
use crate::{Mesh, RasterError};
use decode::{PlyData, Want};

/// Per-point view lists (OpenMVS `view_indices` / `view_weights`), stored as CSR arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointViews {
    /// `offsets.len() == num_points + 1`; point i sees `indices[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<u32>,
    /// View indices of all points, concatenated (CSR values).
    pub indices: Vec<u32>,
    /// Same length as `indices`, or empty when the file has no weights.
    pub weights: Vec<f32>,
}

impl PointViews {
    /// The views of point `i` (empty if `i` is out of range).
    pub fn views_of(&self, i: usize) -> &[u32] {
        match (self.offsets.get(i), self.offsets.get(i + 1)) {
            (Some(&a), Some(&b)) => self.indices.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }
}

/// A point cloud. Optional attributes are empty or have one entry per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions (model frame).
    pub positions: Vec<Point3<f32>>,
    /// Per-point normals (or empty).
    pub normals: Vec<Vector3<f32>>,
    /// RGBA colours.
    pub colors: Vec<[u8; 4]>,
    /// Per-point view lists, when the file has them.
    pub views: Option<PointViews>,
}

impl PointCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

fn decode_bytes(
    path: &Path,
    data: &[u8],
    want: Want,
) -> Result<(PlyData, Vec<String>), RasterError> {
    let header = header::parse_header(data).map_err(|m| file_error(path, m))?;
    let ply = decode::decode(data, &header, want).map_err(|m| file_error(path, m))?;
    if let Some(i) = ply
        .positions
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(file_error(
            path,
            format!("vertex {i} has a non-finite coordinate"),
        ));
    }
    Ok((ply, header.comments))
}

/// Reads the vertices of a PLY file as a point cloud (faces are skipped).
pub fn read_point_cloud(path: impl AsRef<Path>) -> Result<PointCloud, RasterError> {
    let path = path.as_ref();
    parse_point_cloud(&read_file(path)?, path)
}

/// Decodes the vertices of a PLY file held in memory as a point cloud; `path` names it in
/// errors.
pub fn parse_point_cloud(data: &[u8], path: &Path) -> Result<PointCloud, RasterError> {
    let (ply, _) = decode_bytes(
        path,
        data,
        Want {
            faces: false,
            views: true,
        },
    )?;
    let views = (!ply.view_offsets.is_empty()).then_some(PointViews {
        offsets: ply.view_offsets,
        indices: ply.view_indices,
        weights: ply.view_weights,
    });
    Ok(PointCloud {
        positions: ply.positions,
        normals: ply.normals,
        colors: ply.colors,
        views,
    })
}

/// Reads a PLY mesh (a file without faces gives a mesh with no faces).
pub fn read_ply(path: impl AsRef<Path>) -> Result<Mesh, RasterError> {
    let path = path.as_ref();
    let (mut mesh, comments) = mesh_from_bytes(&read_file(path)?, path)?;
    if let Some(name) = comments
        .iter()
        .find_map(|c| c.strip_prefix("TextureFile").map(str::trim))
        .filter(|name| !name.is_empty())
    {
        let dir = path.parent().unwrap_or(Path::new("."));
        mesh.texture = Some(super::texture::load_texture(&dir.join(name))?);
    }
    Ok(mesh)
}

/// Decodes a PLY mesh held in memory; `path` names it in errors. A `TextureFile` comment is
/// not followed (no file is opened): the mesh has no texture.
pub fn parse_ply(data: &[u8], path: &Path) -> Result<Mesh, RasterError> {
    mesh_from_bytes(data, path).map(|(mesh, _)| mesh)
}

/// The mesh of a PLY file and its header comments.
fn mesh_from_bytes(data: &[u8], path: &Path) -> Result<(Mesh, Vec<String>), RasterError> {
    let (ply, comments) = decode_bytes(
        path,
        data,
        Want {
            faces: true,
            views: false,
        },
    )?;
    let n = ply.positions.len();
    if let Some((fi, f)) = ply
        .triangles
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        return Err(file_error(
            path,
            format!("face {fi} refers to vertex out of range ({f:?}, {n} vertices)"),
        ));
    }
    let mut mesh = Mesh {
        positions: ply.positions,
        faces: ply.triangles,
        normals: ply.normals,
        colors: ply.colors,
        uvs: ply
            .uvs
            .iter()
            .map(|uv| Vector2::new(uv.x, 1.0 - uv.y))
            .collect(),
        texture: None,
        face_attributes: ply.face_attributes,
    };
    if !ply.corner_uvs.is_empty() {
        mesh = split_by_corner_uv(mesh, &ply.corner_uvs);
    }
    Ok((mesh, comments))
}

/// Gives every distinct (vertex, corner UV) pair its own vertex, so that per-corner UVs become
/// per-vertex UVs. Input UVs are in PLY convention (v up).
fn split_by_corner_uv(mesh: Mesh, corner_uvs: &[[Vector2<f32>; 3]]) -> Mesh {
    let mut out = Mesh {
        face_attributes: mesh.face_attributes,
        ..Mesh::default()
    };
    let mut index: HashMap<(u32, u32, u32), u32> = HashMap::with_capacity(mesh.positions.len());
    out.faces.reserve(mesh.faces.len());
    for (face, uvs) in mesh.faces.iter().zip(corner_uvs) {
        let mut new_face = [0u32; 3];
        for k in 0..3 {
            let v = face[k];
            let uv = Vector2::new(uvs[k].x, 1.0 - uvs[k].y);
            let key = (v, uv.x.to_bits(), uv.y.to_bits());
            new_face[k] = *index.entry(key).or_insert_with(|| {
                let vi = v as usize;
                out.positions.push(mesh.positions[vi]);
                if let Some(nrm) = mesh.normals.get(vi) {
                    out.normals.push(*nrm);
                }
                if let Some(c) = mesh.colors.get(vi) {
                    out.colors.push(*c);
                }
                out.uvs.push(uv);
                (out.positions.len() - 1) as u32
            });
        }
        out.faces.push(new_face);
    }
    out
}
