//! glTF 2.0 / GLB reading through the `gltf` crate: every triangle primitive of the default
//! scene (or the first scene), with node transforms applied, merged into one `Mesh`.
//!
//! Kept: POSITION, NORMAL, COLOR_0, TEXCOORD_0, the base colour texture of the first textured
//! primitive (embedded or external), and custom vertex attributes `_NAME` as face attributes
//! `name` (lower case; the value at a face's first corner), which is how `write_glb` stores
//! per-face integers.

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
        let buffers = self.buffers;
        let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(|d| &d.0[..]);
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
    let invalid = |e: gltf::Error| file_error(path, format!("invalid glTF: {e}"));
    let gltf::Gltf {
        document: doc,
        blob,
    } = gltf::Gltf::from_slice(&bytes).map_err(invalid)?;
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
    let base = path.parent();
    let buffers = gltf::import_buffers(&doc, base, blob).map_err(invalid)?;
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
