//! glTF 2.0 / GLB reading through the `gltf` crate: every triangle primitive of the default
//! scene (or the first scene), with node transforms applied, merged into one `Mesh`.
//!
//! Kept: POSITION, NORMAL, COLOR_0, TEXCOORD_0, the base colour texture of the first textured
//! primitive (embedded or external), and custom vertex attributes `_NAME` as face attributes
//! `name` (lower case; the value at a face's first corner), which is how `write_glb` stores
//! per-face integers.
//!
//! The `gltf` crate trusts accessors once the JSON validates: a wrong component type reaches an
//! `unreachable!()`, a zero count or a huge stride overflows, a buffer view past its buffer
//! overflows, and an undecodable percent-escape in a URI unwraps. So every buffer view, every
//! URI and each accessor we read is checked here first (`check_views`, `check_uris`,
//! `check_accessor`), and sparse accessors are refused.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Point3, Vector2, Vector3};

use super::file_error;
use crate::{Mesh, RasterError, Texture};

#[derive(Default)]
struct Part {
    positions: Vec<Point3<f32>>,
    normals: Vec<Vector3<f32>>,
    colors: Vec<[u8; 4]>,
    uvs: Vec<Vector2<f32>>,
    faces: Vec<[u32; 3]>,
    face_attributes: Vec<(String, Vec<i32>)>,
}

fn image_to_texture(img: &gltf::image::Data) -> Result<Texture, String> {
    use gltf::image::Format;
    let px = &img.pixels;
    let rgba: Vec<u8> = match img.format {
        Format::R8G8B8A8 => px.clone(),
        Format::R8G8B8 => px
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        Format::R8G8 => px
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0], p[1]])
            .collect(),
        Format::R8 => px.iter().flat_map(|&p| [p, p, p, 255]).collect(),
        other => return Err(format!("unsupported texture pixel format {other:?}")),
    };
    if rgba.len() != img.width as usize * img.height as usize * 4 {
        return Err("texture pixel data does not match its size".into());
    }
    Ok(Texture {
        width: img.width,
        height: img.height,
        rgba,
    })
}

fn triangles(mode: gltf::mesh::Mode, idx: &[u32]) -> Option<Vec<[u32; 3]>> {
    use gltf::mesh::Mode;
    Some(match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        Mode::TriangleStrip => (2..idx.len())
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i - 2], idx[i - 1], idx[i]]
                } else {
                    [idx[i - 1], idx[i - 2], idx[i]]
                }
            })
            .collect(),
        Mode::TriangleFan => (2..idx.len())
            .map(|i| [idx[0], idx[i - 1], idx[i]])
            .collect(),
        _ => return None,
    })
}

struct Reader<'d> {
    buffers: &'d [gltf::buffer::Data],
    images: &'d [gltf::image::Data],
    parts: Vec<Part>,
    texture: Option<Texture>,
    /// Nodes already visited: glTF nodes form trees, and a node reached twice (a shared child,
    /// a cycle) would otherwise multiply the work exponentially with the depth.
    visited: Vec<bool>,
}

use gltf::accessor::{DataType, Dimensions};

/// Checks that every buffer view lies inside its buffer's data, so no slice bound overflows.
fn check_views(doc: &gltf::Document, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    for view in doc.views() {
        let len = buffers.get(view.buffer().index()).map_or(0, |d| d.len());
        let end = view.offset().checked_add(view.length());
        if end.is_none_or(|e| e > len) {
            return Err(format!(
                "buffer view {} (offset {}, length {}) runs past its buffer ({len} bytes)",
                view.index(),
                view.offset(),
                view.length()
            ));
        }
    }
    Ok(())
}

/// Whether `uri` percent-decodes to UTF-8 (the `gltf` crate unwraps that decoding for
/// relative URIs).
fn percent_decodes_to_utf8(uri: &str) -> bool {
    percent_decoded(uri).is_some()
}

/// `uri` percent-decoded, when that gives UTF-8.
fn percent_decoded(uri: &str) -> Option<String> {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8(out).ok()
}

/// The files that external URIs name must be regular files within the size guard's limit: the
/// `gltf` crate reads them whole (a URI may name `/dev/zero`).
fn check_external_files(doc: &gltf::Document, base: Option<&Path>) -> Result<(), String> {
    // Without a base folder external URIs are refused by the import itself.
    let Some(base) = base else {
        return Ok(());
    };
    let json = doc.as_json();
    let buffer_uris = json.buffers.iter().filter_map(|b| b.uri.as_deref());
    let image_uris = json.images.iter().filter_map(|i| i.uri.as_deref());
    for uri in buffer_uris.chain(image_uris) {
        if uri.starts_with("data:") {
            continue;
        }
        let Some(rel) = percent_decoded(uri.strip_prefix("file://").unwrap_or(uri)) else {
            continue;
        };
        let file = base.join(&rel);
        if let Ok(meta) = std::fs::metadata(&file) {
            if !meta.is_file() {
                return Err(format!("URI '{uri}' does not name a regular file"));
            }
            if meta.len() > sherd_io::max_alloc_bytes() {
                return Err(format!(
                    "URI '{uri}' names a file of {} bytes, over the buffer limit",
                    meta.len()
                ));
            }
        }
    }
    Ok(())
}

/// Rejects buffer and image URIs that the `gltf` crate would panic on.
fn check_uris(doc: &gltf::Document) -> Result<(), String> {
    let json = doc.as_json();
    let buffer_uris = json.buffers.iter().filter_map(|b| b.uri.as_deref());
    let image_uris = json.images.iter().filter_map(|i| i.uri.as_deref());
    for uri in buffer_uris.chain(image_uris) {
        if !uri.contains(':') && !percent_decodes_to_utf8(uri) {
            return Err(format!("URI '{uri}' does not percent-decode to UTF-8"));
        }
    }
    Ok(())
}

/// Checks an accessor before the `gltf` crate reads it: a type glTF allows for `what`, not
/// sparse, a buffer view, at least one element, and every element inside the view.
fn check_accessor(
    acc: &gltf::Accessor<'_>,
    what: &str,
    allowed: &[(DataType, Dimensions)],
) -> Result<(), String> {
    let i = acc.index();
    let kind = (acc.data_type(), acc.dimensions());
    if !allowed.contains(&kind) {
        return Err(format!(
            "{what} accessor {i} is {:?} {:?}, which glTF does not allow there",
            kind.0, kind.1
        ));
    }
    if acc.sparse().is_some() {
        return Err(format!("{what} accessor {i} is sparse (not supported)"));
    }
    let view = acc
        .view()
        .ok_or_else(|| format!("{what} accessor {i} has no buffer view (not supported)"))?;
    let count = acc.count();
    if count == 0 {
        return Err(format!("{what} accessor {i} has count 0"));
    }
    let elem = acc.size();
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(format!(
            "{what} accessor {i}: stride {stride} is smaller than its {elem}-byte elements"
        ));
    }
    let end = stride
        .checked_mul(count - 1)
        .and_then(|b| b.checked_add(elem))
        .and_then(|b| b.checked_add(acc.offset()));
    if end.is_none_or(|e| e > view.length()) {
        return Err(format!(
            "{what} accessor {i} ({count} elements, offset {}, stride {stride}) runs past its {}-byte buffer view",
            acc.offset(),
            view.length()
        ));
    }
    Ok(())
}

impl Reader<'_> {
    fn visit(
        &mut self,
        node: gltf::Node<'_>,
        parent: &Matrix4<f32>,
        depth: usize,
    ) -> Result<(), String> {
        if depth > 64 {
            return Err("node hierarchy deeper than 64 (cycle?)".into());
        }
        match self.visited.get_mut(node.index()) {
            Some(seen) if !*seen => *seen = true,
            _ => {
                return Err(format!(
                    "node {} is reached twice (glTF nodes must form trees)",
                    node.index()
                ))
            }
        }
        let local = node.transform().matrix();
        let world = parent * Matrix4::from_fn(|r, c| local[c][r]);
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                self.primitive(&prim, &world)?;
            }
        }
        for child in node.children() {
            self.visit(child, &world, depth + 1)?;
        }
        Ok(())
    }

    fn primitive(
        &mut self,
        prim: &gltf::Primitive<'_>,
        world: &Matrix4<f32>,
    ) -> Result<(), String> {
        use gltf::Semantic;
        use DataType::{F32, U16, U32, U8};
        use Dimensions::{Scalar, Vec2, Vec3, Vec4};
        let buffers = self.buffers;
        let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(|d| &d.0[..]);
        if let Some(acc) = prim.indices() {
            check_accessor(&acc, "index", &[(U8, Scalar), (U16, Scalar), (U32, Scalar)])?;
        }
        for (semantic, acc) in prim.attributes() {
            match semantic {
                Semantic::Positions => check_accessor(&acc, "POSITION", &[(F32, Vec3)])?,
                Semantic::Normals => check_accessor(&acc, "NORMAL", &[(F32, Vec3)])?,
                Semantic::Colors(0) => {
                    let ok = [U8, U16, F32].map(|t| [(t, Vec3), (t, Vec4)]).concat();
                    check_accessor(&acc, "COLOR_0", &ok)?
                }
                Semantic::TexCoords(0) => {
                    check_accessor(&acc, "TEXCOORD_0", &[(F32, Vec2), (U8, Vec2), (U16, Vec2)])?
                }
                // Read as floats below; `write_glb` stores them as FLOAT SCALAR.
                Semantic::Extras(_) => check_accessor(&acc, "custom", &[(F32, Scalar)])?,
                _ => {}
            }
        }
        let reader = prim.reader(get);
        let Some(pos) = reader.read_positions() else {
            return Ok(());
        };
        let positions: Vec<Point3<f32>> = pos
            .map(|p| world.transform_point(&Point3::new(p[0], p[1], p[2])))
            .collect();
        let n = positions.len();
        let idx: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n as u32).collect(),
        };
        let Some(faces) = triangles(prim.mode(), &idx) else {
            return Ok(()); // points and lines are not surfaces
        };
        if let Some(f) = faces.iter().find(|f| f.iter().any(|&v| v as usize >= n)) {
            return Err(format!("primitive index {f:?} out of range ({n} vertices)"));
        }
        let normal_from_model: Matrix3<f32> = world
            .fixed_view::<3, 3>(0, 0)
            .into_owned()
            .try_inverse()
            .map(|m| m.transpose())
            .unwrap_or_else(Matrix3::identity);
        let normals: Vec<Vector3<f32>> = reader
            .read_normals()
            .map(|it| {
                it.map(|v| (normal_from_model * Vector3::new(v[0], v[1], v[2])).normalize())
                    .collect()
            })
            .unwrap_or_default();
        let colors: Vec<[u8; 4]> = reader
            .read_colors(0)
            .map(|c| c.into_rgba_u8().collect())
            .unwrap_or_default();
        let uvs: Vec<Vector2<f32>> = reader
            .read_tex_coords(0)
            .map(|t| t.into_f32().map(|uv| Vector2::new(uv[0], uv[1])).collect())
            .unwrap_or_default();
        for (what, len) in [
            ("NORMAL", normals.len()),
            ("COLOR_0", colors.len()),
            ("TEXCOORD_0", uvs.len()),
        ] {
            if len != 0 && len != n {
                return Err(format!("{what} has {len} entries for {n} positions"));
            }
        }
        let mut face_attributes = Vec::new();
        for (semantic, accessor) in prim.attributes() {
            if let gltf::Semantic::Extras(name) = semantic {
                let values: Vec<f32> = gltf::accessor::Iter::<f32>::new(accessor, get)
                    .ok_or_else(|| format!("cannot read attribute _{name} as floats"))?
                    .collect();
                if values.len() != n {
                    return Err(format!(
                        "attribute _{name} has {} entries for {n} positions",
                        values.len()
                    ));
                }
                let per_face = faces
                    .iter()
                    .map(|f| values[f[0] as usize].round() as i32)
                    .collect();
                face_attributes.push((name.to_lowercase(), per_face));
            }
        }
        if self.texture.is_none() {
            if let Some(info) = prim
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
            {
                let source = info.texture().source().index();
                let img = self
                    .images
                    .get(source)
                    .ok_or_else(|| format!("texture image {source} missing"))?;
                self.texture = Some(image_to_texture(img)?);
            }
        }
        self.parts.push(Part {
            positions,
            normals,
            colors,
            uvs,
            faces,
            face_attributes,
        });
        Ok(())
    }
}

fn merge(parts: Vec<Part>) -> Mesh {
    let any_normals = parts.iter().any(|p| !p.normals.is_empty());
    let any_colors = parts.iter().any(|p| !p.colors.is_empty());
    let any_uvs = parts.iter().any(|p| !p.uvs.is_empty());
    let num_faces: usize = parts.iter().map(|p| p.faces.len()).sum();
    let mut attr_names: Vec<String> = Vec::new();
    for p in &parts {
        for (name, _) in &p.face_attributes {
            if !attr_names.contains(name) {
                attr_names.push(name.clone());
            }
        }
    }
    let mut mesh = Mesh::default();
    let mut attrs: Vec<Vec<i32>> = attr_names
        .iter()
        .map(|_| Vec::with_capacity(num_faces))
        .collect();
    for p in parts {
        let offset = mesh.positions.len() as u32;
        let n = p.positions.len();
        mesh.positions.extend(p.positions);
        if any_normals {
            if p.normals.is_empty() {
                mesh.normals
                    .extend(std::iter::repeat_n(Vector3::zeros(), n));
            }
            mesh.normals.extend(p.normals);
        }
        if any_colors {
            if p.colors.is_empty() {
                mesh.colors.extend(std::iter::repeat_n([255u8; 4], n));
            }
            mesh.colors.extend(p.colors);
        }
        if any_uvs {
            if p.uvs.is_empty() {
                mesh.uvs.extend(std::iter::repeat_n(Vector2::zeros(), n));
            }
            mesh.uvs.extend(p.uvs);
        }
        for (a, name) in attr_names.iter().enumerate() {
            match p.face_attributes.iter().find(|(nm, _)| nm == name) {
                Some((_, v)) => attrs[a].extend_from_slice(v),
                None => attrs[a].extend(std::iter::repeat_n(-1, p.faces.len())),
            }
        }
        mesh.faces
            .extend(p.faces.iter().map(|f| f.map(|v| v + offset)));
    }
    mesh.face_attributes = attr_names.into_iter().zip(attrs).collect();
    mesh
}

/// Reads a `.gltf` (with external or data-URI buffers and images) or `.glb` file.
pub fn read_gltf(path: impl AsRef<Path>) -> Result<Mesh, RasterError> {
    let path = path.as_ref();
    let bytes = super::read_file(path)?;
    decode_gltf(&bytes, path, path.parent())
}

/// Decodes a `.gltf` or `.glb` held in memory; `path` names it in errors. Only embedded
/// (GLB chunk or data-URI) buffers and images are read: external files are refused.
pub fn parse_gltf(bytes: &[u8], path: &Path) -> Result<Mesh, RasterError> {
    decode_gltf(bytes, path, None)
}

/// `base`: the folder external URIs are resolved against (`None` refuses them).
fn decode_gltf(bytes: &[u8], path: &Path, base: Option<&Path>) -> Result<Mesh, RasterError> {
    let invalid = |e: gltf::Error| file_error(path, format!("invalid glTF: {e}"));
    // gltf 1.4 subtracts the 12-byte GLB header from the declared length unchecked (an
    // overflow panic in debug builds).
    if bytes.starts_with(b"glTF") {
        let declared = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if declared.is_none_or(|n| n < 12) {
            return Err(file_error(
                path,
                "GLB header is truncated or declares a length under its own 12 bytes",
            ));
        }
    }
    // gltf-json's validation indexes the POSITION accessor before checking the index, so
    // parse unvalidated, check those indices, then validate.
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(invalid)?;
    let json = document.into_json();
    let num_accessors = json.accessors.len();
    for (mi, mesh) in json.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            let position = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
            if let Some(index) = prim.attributes.get(&position) {
                if index.value() >= num_accessors {
                    return Err(file_error(
                        path,
                        format!(
                            "mesh {mi} primitive {pi}: POSITION accessor {} does not exist ({num_accessors} accessors)",
                            index.value()
                        ),
                    ));
                }
            }
        }
    }
    let doc = gltf::Document::from_json(json).map_err(invalid)?;
    // gltf 1.4 panics on images that lack both a URI and a typed buffer view: reject them first.
    for (i, img) in doc.as_json().images.iter().enumerate() {
        let ok = match img.buffer_view {
            Some(_) => img.mime_type.is_some(),
            None => img.uri.is_some(),
        };
        if !ok {
            return Err(file_error(
                path,
                format!("image {i} has neither a URI nor a buffer view with a MIME type"),
            ));
        }
    }
    check_uris(&doc).map_err(|m| file_error(path, m))?;
    check_external_files(&doc, base).map_err(|m| file_error(path, m))?;
    let buffers = gltf::import_buffers(&doc, base, blob).map_err(invalid)?;
    check_views(&doc, &buffers).map_err(|m| file_error(path, m))?;
    let images = gltf::import_images(&doc, base, &buffers).map_err(invalid)?;
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| file_error(path, "glTF has no scene"))?;
    let mut reader = Reader {
        buffers: &buffers,
        images: &images,
        parts: Vec::new(),
        texture: None,
        visited: vec![false; doc.nodes().len()],
    };
    for node in scene.nodes() {
        reader
            .visit(node, &Matrix4::identity(), 0)
            .map_err(|m| file_error(path, m))?;
    }
    let texture = reader.texture.take();
    let mut mesh = merge(reader.parts);
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(file_error(path, format!("vertex {i} is not finite")));
    }
    mesh.texture = texture;
    Ok(mesh)
}
