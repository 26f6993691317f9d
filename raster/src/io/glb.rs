//! GLB (binary glTF 2.0) writer: positions, normals, colours, UVs, an embedded PNG or JPEG
//! base colour texture, caller `extras`, per-face integer attributes and extra marker nodes.
//!
//! Per-face attributes: glTF has none, so when a mesh carries `face_attributes` the mesh is
//! un-indexed (three vertices of its own per face) and each attribute `name` is stored as a
//! custom FLOAT vertex attribute `_NAME` (upper case), equal on the three corners of a face.
//! FLOAT because glTF vertex attributes have no signed 32-bit type; values are exact up to 2^24.
//! Normals are normalised on write (the validator rejects non-unit normals); zero normals
//! become +z.
//!
//! The `Builder` (binary chunk, buffer views, accessors, images, the GLB container) and the
//! mesh attribute encoding are shared with the enriched GLB writer (`enriched_glb`).

use std::path::Path;

use nalgebra::Vector3;
use serde_json::{json, Map, Value};

use super::texture::{encode_jpeg, encode_png};
use super::{file_error, write_atomic};
use crate::{Mesh, RasterError, Texture};

/// How the texture is embedded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TextureEncoding {
    /// Lossless PNG (the default).
    #[default]
    Png,
    /// JPEG with the given quality (1-100); alpha is dropped.
    Jpeg(u8),
}

/// A named node without geometry (for example a target marker), placed at `translation` in the
/// model frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraNode {
    /// The node's glTF `name`.
    pub name: String,
    /// The node's glTF `translation` (model frame); must be finite.
    pub translation: [f64; 3],
    /// JSON stored as the node's glTF `extras`.
    pub extras: Option<Value>,
}

/// Options for `write_glb`. Defaults: no extras, no extra nodes, PNG texture.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GlbOptions {
    /// JSON attached as `extras` of the mesh node (node 0).
    pub extras: Option<Value>,
    /// Nodes without geometry added after the mesh node (node 1 onwards).
    pub extra_nodes: Vec<ExtraNode>,
    /// How the mesh texture, if any, is embedded.
    pub texture_encoding: TextureEncoding,
}

pub(super) const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
pub(super) const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_INT: u32 = 5125;

/// Texture filtering of an embedded image (no mipmaps, clamped to the edge).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Filter {
    Linear,
    /// For label images, whose colours must not blend.
    Nearest,
}

/// Accumulates the binary chunk and the bufferView / accessor / image JSON of one GLB.
#[derive(Default)]
pub(super) struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    images: Vec<Value>,
    samplers: Vec<Filter>,
    textures: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(
        &mut self,
        view: usize,
        component: u32,
        count: usize,
        ty: &str,
        extra: Value,
    ) -> usize {
        let mut a =
            json!({"bufferView": view, "componentType": component, "count": count, "type": ty});
        if let (Some(obj), Value::Object(more)) = (a.as_object_mut(), extra) {
            obj.extend(more);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// A FLOAT vertex accessor of `components`-vectors; `with_bounds` adds min/max (required
    /// for POSITION).
    pub(super) fn floats(
        &mut self,
        values: &[f32],
        ty: &str,
        components: usize,
        with_bounds: bool,
    ) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let extra = if with_bounds {
            let mut lo = vec![f32::INFINITY; components];
            let mut hi = vec![f32::NEG_INFINITY; components];
            for chunk in values.chunks_exact(components) {
                for k in 0..components {
                    lo[k] = lo[k].min(chunk[k]);
                    hi[k] = hi[k].max(chunk[k]);
                }
            }
            json!({"min": lo, "max": hi})
        } else {
            json!({})
        };
        self.accessor(view, FLOAT, values.len() / components, ty, extra)
    }

    /// An UNSIGNED_INT index accessor.
    pub(super) fn indices(&mut self, indices: &[u32]) -> usize {
        let bytes: Vec<u8> = indices.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        let max_index = indices.iter().max().copied().unwrap_or(0);
        self.accessor(
            view,
            UNSIGNED_INT,
            indices.len(),
            "SCALAR",
            json!({"min": [0], "max": [max_index]}),
        )
    }

    /// Embeds `texture` as an image with its own glTF texture; returns the texture index.
    pub(super) fn texture(
        &mut self,
        texture: &Texture,
        encoding: TextureEncoding,
        filter: Filter,
    ) -> Result<usize, String> {
        let (data, mime) = match encoding {
            TextureEncoding::Png => (encode_png(texture)?, "image/png"),
            TextureEncoding::Jpeg(q) => (encode_jpeg(texture, q)?, "image/jpeg"),
        };
        let view = self.view(&data, None);
        self.images
            .push(json!({"bufferView": view, "mimeType": mime}));
        let sampler = match self.samplers.iter().position(|&f| f == filter) {
            Some(s) => s,
            None => {
                self.samplers.push(filter);
                self.samplers.len() - 1
            }
        };
        self.textures
            .push(json!({"source": self.images.len() - 1, "sampler": sampler}));
        Ok(self.textures.len() - 1)
    }

    /// Adds the buffer, views, accessors and images to `doc` and packs the GLB container.
    pub(super) fn finish(mut self, mut doc: Value) -> Result<Vec<u8>, String> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        doc["buffers"] = json!([{"byteLength": self.bin.len()}]);
        doc["bufferViews"] = Value::Array(self.views);
        doc["accessors"] = Value::Array(self.accessors);
        if !self.images.is_empty() {
            doc["images"] = Value::Array(self.images);
            doc["textures"] = Value::Array(self.textures);
            let samplers = self.samplers.iter().map(|f| {
                let gl = match f {
                    Filter::Linear => 9729,
                    Filter::Nearest => 9728,
                };
                json!({"magFilter": gl, "minFilter": gl, "wrapS": 33071, "wrapT": 33071})
            });
            doc["samplers"] = Value::Array(samplers.collect());
        }
        let mut json_bytes = serde_json::to_vec(&doc).map_err(|e| e.to_string())?;
        while !json_bytes.len().is_multiple_of(4) {
            json_bytes.push(b' ');
        }
        let total = 12 + 8 + json_bytes.len() + 8 + self.bin.len();
        let total32 = u32::try_from(total).map_err(|_| "GLB larger than 4 GiB".to_string())?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json_bytes);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        Ok(out)
    }
}

/// The mesh as the GLB will hold it: corner `i` of face `f` maps to vertex `order[indices[3 f +
/// i]]`. Un-indexed (one vertex per corner) when the mesh has face attributes.
pub(super) fn vertex_order(mesh: &Mesh) -> (Vec<u32>, Vec<u32>) {
    if mesh.face_attributes.is_empty() {
        let order = (0..mesh.positions.len() as u32).collect();
        let indices = mesh.faces.iter().flatten().copied().collect();
        (order, indices)
    } else {
        let order = mesh.faces.iter().flatten().copied().collect();
        let indices = (0..3 * mesh.faces.len() as u32).collect();
        (order, indices)
    }
}

/// The glTF semantic `_NAME` of a custom attribute `name`, or an error for a name glTF refuses.
pub(super) fn custom_semantic(name: &str) -> Result<String, String> {
    let semantic = format!("_{}", name.to_uppercase());
    if semantic.len() < 2
        || !semantic[1..]
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(format!(
            "attribute name '{name}' is not a valid glTF attribute name"
        ));
    }
    Ok(semantic)
}

/// Encodes the mesh's vertex attributes in `order` (see [`vertex_order`]): POSITION, NORMAL,
/// TEXCOORD_0, COLOR_0 and the face attributes as `_NAME`.
pub(super) fn mesh_attributes(
    b: &mut Builder,
    mesh: &Mesh,
    order: &[u32],
) -> Result<Map<String, Value>, String> {
    let mut attributes = Map::new();
    let pos: Vec<f32> = order
        .iter()
        .flat_map(|&v| mesh.positions[v as usize].coords.data.0[0])
        .collect();
    attributes.insert("POSITION".into(), json!(b.floats(&pos, "VEC3", 3, true)));
    if !mesh.normals.is_empty() {
        let nrm: Vec<f32> = order
            .iter()
            .flat_map(|&v| {
                let n = mesh.normals[v as usize];
                let len = n.norm();
                let unit = if len.is_finite() && len > 1e-12 {
                    n / len
                } else {
                    Vector3::z()
                };
                [unit.x, unit.y, unit.z]
            })
            .collect();
        attributes.insert("NORMAL".into(), json!(b.floats(&nrm, "VEC3", 3, false)));
    }
    if !mesh.uvs.is_empty() {
        let uv: Vec<f32> = order
            .iter()
            .flat_map(|&v| mesh.uvs[v as usize].data.0[0])
            .collect();
        attributes.insert("TEXCOORD_0".into(), json!(b.floats(&uv, "VEC2", 2, false)));
    }
    if !mesh.colors.is_empty() {
        let col: Vec<u8> = order
            .iter()
            .flat_map(|&v| mesh.colors[v as usize])
            .collect();
        let view = b.view(&col, Some(ARRAY_BUFFER));
        let acc = b.accessor(
            view,
            UNSIGNED_BYTE,
            order.len(),
            "VEC4",
            json!({"normalized": true}),
        );
        attributes.insert("COLOR_0".into(), json!(acc));
    }
    for (name, values) in &mesh.face_attributes {
        let semantic = custom_semantic(name)?;
        let per_corner: Vec<f32> = values.iter().flat_map(|&v| [v as f32; 3]).collect();
        attributes.insert(semantic, json!(b.floats(&per_corner, "SCALAR", 1, false)));
    }
    Ok(attributes)
}

/// Writes `mesh` as a GLB file that the Khronos glTF validator accepts.
pub fn write_glb(
    path: impl AsRef<Path>,
    mesh: &Mesh,
    options: &GlbOptions,
) -> Result<(), RasterError> {
    let path = path.as_ref();
    let bytes = encode_glb(mesh, options)
        .map_err(|m| file_error(path, format!("cannot write GLB: {m}")))?;
    write_atomic(path, &bytes)
}

/// Encodes `mesh` as GLB bytes.
pub fn encode_glb(mesh: &Mesh, options: &GlbOptions) -> Result<Vec<u8>, String> {
    mesh.validate().map_err(|e| e.to_string())?;
    if mesh.texture.is_some() && mesh.uvs.is_empty() {
        return Err("mesh has a texture but no UVs".into());
    }
    let (order, indices) = vertex_order(mesh);
    let mut b = Builder::default();
    let attributes = mesh_attributes(&mut b, mesh, &order)?;
    let idx_acc = b.indices(&indices);

    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "sherd"},
        "scene": 0,
        "materials": [{
            "name": "material0",
            "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
            "doubleSided": true
        }],
        "meshes": [{
            "name": "mesh",
            "primitives": [{"attributes": attributes, "indices": idx_acc, "material": 0, "mode": 4}]
        }],
    });
    if let Some(texture) = &mesh.texture {
        let index = b.texture(texture, options.texture_encoding, Filter::Linear)?;
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": index});
    }
    let mut mesh_node = json!({"name": "mesh", "mesh": 0});
    if let Some(extras) = &options.extras {
        mesh_node["extras"] = extras.clone();
    }
    let mut nodes = vec![mesh_node];
    for extra in &options.extra_nodes {
        if !extra.translation.iter().all(|t| t.is_finite()) {
            return Err(format!(
                "extra node '{}' has a non-finite translation",
                extra.name
            ));
        }
        let mut node = json!({"name": extra.name, "translation": extra.translation});
        if let Some(e) = &extra.extras {
            node["extras"] = e.clone();
        }
        nodes.push(node);
    }
    doc["scenes"] = json!([{"nodes": (0..nodes.len()).collect::<Vec<_>>()}]);
    doc["nodes"] = Value::Array(nodes);
    b.finish(doc)
}
