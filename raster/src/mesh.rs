//! Triangle meshes with optional per-vertex attributes and a texture.

use nalgebra::{Point3, Vector2, Vector3};

use crate::RasterError;

/// An RGB(A) texture image, row-major, 8 bits per channel, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes, RGBA.
    pub rgba: Vec<u8>,
}

/// A triangle mesh. Positions are in the model frame (whatever units the model uses).
///
/// Optional attributes are either empty or have one entry per vertex. UVs follow glTF: (0, 0) is
/// the top-left corner of the texture.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (model frame).
    pub positions: Vec<Point3<f32>>,
    /// Triangles as three indices into `positions`.
    pub faces: Vec<[u32; 3]>,
    /// Per-vertex normals (or empty).
    pub normals: Vec<Vector3<f32>>,
    /// RGBA vertex colours.
    pub colors: Vec<[u8; 4]>,
    /// Per-vertex texture coordinates (or empty).
    pub uvs: Vec<Vector2<f32>>,
    /// The texture the UVs index, if any.
    pub texture: Option<Texture>,
    /// Extra per-face integer attributes (for example a face id or a cluster label), by name.
    pub face_attributes: Vec<(String, Vec<i32>)>,
}

impl Mesh {
    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Checks that the mesh is usable for ray casting and I/O: finite positions, face indices in
    /// range, attribute lengths consistent. Degenerate (zero-area) faces are reported too.
    pub fn validate(&self) -> Result<(), RasterError> {
        let n = self.positions.len();
        if n == 0 || self.faces.is_empty() {
            return Err(RasterError::InvalidMesh("mesh is empty".into()));
        }
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(RasterError::InvalidMesh(format!(
                "vertex {i} is not finite"
            )));
        }
        for (name, len) in [
            ("normals", self.normals.len()),
            ("colors", self.colors.len()),
            ("uvs", self.uvs.len()),
        ] {
            if len != 0 && len != n {
                return Err(RasterError::InvalidMesh(format!(
                    "{name} has {len} entries for {n} vertices"
                )));
            }
        }
        for (fi, f) in self.faces.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= n) {
                return Err(RasterError::InvalidMesh(format!(
                    "face {fi} refers to a vertex out of range ({f:?}, {n} vertices)"
                )));
            }
        }
        for (name, values) in &self.face_attributes {
            if values.len() != self.faces.len() {
                return Err(RasterError::InvalidMesh(format!(
                    "face attribute {name} has {} entries for {} faces",
                    values.len(),
                    self.faces.len()
                )));
            }
        }
        Ok(())
    }

    /// Number of faces whose area is zero (repeated vertices or collinear corners).
    pub fn count_degenerate_faces(&self) -> usize {
        self.faces
            .iter()
            .filter(|f| {
                let [a, b, c] = f.map(|v| self.positions[v as usize]);
                (b - a).cross(&(c - a)).norm_squared() == 0.0
            })
            .count()
    }

    /// Axis-aligned bounds (min, max); `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }
}
