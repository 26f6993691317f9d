//! Mesh file formats: PLY, OBJ (+MTL), glTF/GLB, and the enriched GLB (mesh, HSI layers, HSI
//! camera and targets in one file). `read_mesh` / `write_mesh` pick the format from the file
//! extension.
//!
//! All writers build the file in memory, write it to `<path>.tmp` and rename, so a failed write
//! never leaves a half-written output.

pub mod enriched_glb;
pub mod glb;
pub mod gltf_read;
pub mod obj;
pub mod ply;
mod texture;

use std::path::Path;

pub use enriched_glb::{
    approach_rotation, encode_enriched_glb, write_enriched_glb, EnrichedGlb, GltfCamera, HsiLayer,
    HsiOverlay, LayerSampling, Marker, MarkerGroup,
};
pub use glb::{write_glb, ExtraNode, GlbOptions, TextureEncoding};
pub use gltf_read::{parse_gltf, read_gltf};
pub use obj::{parse_obj, read_obj, write_obj};
pub use ply::{
    parse_ply, parse_point_cloud, read_ply, read_point_cloud, write_ply, write_point_cloud_ply,
    PlyFormat, PointCloud, PointViews,
};
pub use texture::load_texture;

use crate::{Mesh, RasterError};

pub(crate) fn file_error(path: &Path, message: impl Into<String>) -> RasterError {
    RasterError::File {
        path: path.display().to_string(),
        message: message.into(),
    }
}

pub(crate) fn io_error(path: &Path, source: std::io::Error) -> RasterError {
    RasterError::Io {
        path: path.display().to_string(),
        source,
    }
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, RasterError> {
    // Regular files only, bounded: names inside meshes (textures, material libraries, glTF
    // buffers) may point anywhere.
    sherd_io::read_input(path).map_err(|e| io_error(path, e))
}

/// Writes `bytes` to `path` through the one atomic writer (`sherd_io`).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RasterError> {
    Ok(sherd_io::write_atomic(path, bytes)?)
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a mesh from `.ply`, `.obj`, `.gltf` or `.glb`.
pub fn read_mesh(path: impl AsRef<Path>) -> Result<Mesh, RasterError> {
    let path = path.as_ref();
    match extension(path).as_str() {
        "ply" => read_ply(path),
        "obj" => read_obj(path),
        "gltf" | "glb" => read_gltf(path),
        other => Err(file_error(path, format!("unknown mesh format '.{other}'"))),
    }
}

/// Writes a mesh to `.ply` (binary little endian), `.obj` or `.glb` (default options).
pub fn write_mesh(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), RasterError> {
    let path = path.as_ref();
    match extension(path).as_str() {
        "ply" => write_ply(path, mesh, PlyFormat::BinaryLittleEndian),
        "obj" => write_obj(path, mesh),
        "glb" => write_glb(path, mesh, &GlbOptions::default()),
        other => Err(file_error(
            path,
            format!("cannot write mesh format '.{other}'"),
        )),
    }
}
