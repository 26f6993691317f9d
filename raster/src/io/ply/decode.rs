//! Decodes a PLY body into flat arrays: vertex attributes, triangles (fan-triangulated
//! polygons), per-corner texture coordinates, integer face properties and per-point view lists.

use nalgebra::{Point3, Vector2, Vector3};

use super::header::{Element, Header, PlyFormat, PropKind, ScalarType};
use super::source::{AsciiSource, BinarySource, Source};

/// What a vertex property means to us.
#[derive(Debug, Clone, Copy, PartialEq)]
enum VertexRole {
    /// Index into the per-record scratch array (x y z nx ny nz r g b a u v).
    Slot(usize),
    ViewIndices,
    ViewWeights,
    Skip,
}

const X: usize = 0;
const NX: usize = 3;
const R: usize = 6;
const A: usize = 9;
const U: usize = 10;
const V: usize = 11;

fn vertex_role(name: &str, kind: PropKind) -> VertexRole {
    let slot = match name {
        "x" => X,
        "y" => X + 1,
        "z" => X + 2,
        "nx" | "normal_x" => NX,
        "ny" | "normal_y" => NX + 1,
        "nz" | "normal_z" => NX + 2,
        "red" | "r" | "diffuse_red" => R,
        "green" | "g" | "diffuse_green" => R + 1,
        "blue" | "b" | "diffuse_blue" => R + 2,
        "alpha" | "a" | "diffuse_alpha" => A,
        "s" | "u" | "texture_u" | "texture_s" => U,
        "t" | "v" | "texture_v" | "texture_t" => V,
        "view_indices" if matches!(kind, PropKind::List { .. }) => return VertexRole::ViewIndices,
        "view_weights" if matches!(kind, PropKind::List { .. }) => return VertexRole::ViewWeights,
        _ => return VertexRole::Skip,
    };
    match kind {
        PropKind::Scalar(_) => VertexRole::Slot(slot),
        PropKind::List { .. } => VertexRole::Skip,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum FaceRole {
    Indices,
    TexCoords,
    /// Integer scalar property, index into `face_attributes`.
    Attribute(usize),
    Skip,
}

/// Everything we keep from a PLY body.
#[derive(Debug, Default)]
pub(crate) struct PlyData {
    pub positions: Vec<Point3<f32>>,
    pub normals: Vec<Vector3<f32>>,
    pub colors: Vec<[u8; 4]>,
    pub uvs: Vec<Vector2<f32>>,
    /// CSR view lists: point i sees views `view_indices[view_offsets[i]..view_offsets[i + 1]]`.
    pub view_offsets: Vec<u32>,
    pub view_indices: Vec<u32>,
    pub view_weights: Vec<f32>,
    pub triangles: Vec<[u32; 3]>,
    /// Per-corner UVs of each triangle (PLY convention, v up), when faces carry `texcoord`.
    pub corner_uvs: Vec<[Vector2<f32>; 3]>,
    pub face_attributes: Vec<(String, Vec<i32>)>,
}

/// Which parts of the body to decode; skipped parts cost only a scan.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Want {
    pub faces: bool,
    pub views: bool,
}

pub(crate) fn decode(data: &[u8], header: &Header, want: Want) -> Result<PlyData, String> {
    let body = data
        .get(header.body_offset..)
        .ok_or("header runs past the end of the file")?;
    match header.format {
        PlyFormat::Ascii => {
            let text =
                std::str::from_utf8(body).map_err(|_| "ASCII body is not text".to_string())?;
            decode_with(&mut AsciiSource::new(text), header, want, text.len())
        }
        PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
            let mut needed: usize = 0;
            for e in &header.elements {
                needed = e
                    .count
                    .checked_mul(e.min_record_bytes())
                    .and_then(|b| b.checked_add(needed))
                    .ok_or_else(|| format!("element {} count {} is absurd", e.name, e.count))?;
            }
            if needed > body.len() {
                return Err(format!(
                    "header declares at least {needed} bytes of data but the body has {} (truncated file or lying header)",
                    body.len()
                ));
            }
            let big = header.format == PlyFormat::BinaryBigEndian;
            decode_with(&mut BinarySource::new(body, big), header, want, body.len())
        }
    }
}

fn decode_with<S: Source>(
    src: &mut S,
    header: &Header,
    want: Want,
    body_len: usize,
) -> Result<PlyData, String> {
    let mut out = PlyData::default();
    if header
        .elements
        .iter()
        .filter(|e| e.name == "vertex")
        .count()
        > 1
    {
        // A second vertex element would leave positions and attributes of different lengths.
        return Err("more than one vertex element".into());
    }
    for element in &header.elements {
        let result = match element.name.as_str() {
            "vertex" => decode_vertices(src, element, want, body_len, &mut out),
            "face" if want.faces => decode_faces(src, element, body_len, &mut out),
            _ => skip_element(src, element),
        };
        result.map_err(|e| format!("element {}: {e}", element.name))?;
    }
    Ok(out)
}

fn skip_element<S: Source>(src: &mut S, element: &Element) -> Result<(), String> {
    // A record without properties takes no bytes: looping over a huge count of them would
    // hang on a lying header while reading nothing.
    if element.props.is_empty() {
        return Ok(());
    }
    for i in 0..element.count {
        for p in &element.props {
            skip_property(src, p.kind).map_err(|e| format!("record {i}: {e}"))?;
        }
    }
    Ok(())
}

#[inline]
fn skip_property<S: Source>(src: &mut S, kind: PropKind) -> Result<(), String> {
    match kind {
        PropKind::Scalar(t) => src.skip(t),
        PropKind::List { count, item } => {
            let n = src.count(count)?;
            src.skip_n(item, n)
        }
    }
}

/// Caps a preallocation by what the body could possibly hold, so a lying count cannot
/// make us allocate gigabytes.
fn capacity(count: usize, body_len: usize) -> usize {
    count.min(body_len)
}

fn decode_vertices<S: Source>(
    src: &mut S,
    element: &Element,
    want: Want,
    body_len: usize,
    out: &mut PlyData,
) -> Result<(), String> {
    let roles: Vec<VertexRole> = element
        .props
        .iter()
        .map(|p| vertex_role(&p.name, p.kind))
        .collect();
    let has = |slot: usize| roles.contains(&VertexRole::Slot(slot));
    if !(has(X) && has(X + 1) && has(X + 2)) {
        return Err("vertex element lacks x, y or z".into());
    }
    let has_normals = has(NX) && has(NX + 1) && has(NX + 2);
    let has_colors = has(R) && has(R + 1) && has(R + 2);
    let has_uvs = has(U) && has(V);
    let has_views = want.views && roles.contains(&VertexRole::ViewIndices);
    let has_weights = want.views && roles.contains(&VertexRole::ViewWeights);
    // Colours are stored as uchar (0-255), ushort or float (0-1): scale to 0-255.
    let mut color_scale = [1.0f64; 4];
    for (p, role) in element.props.iter().zip(&roles) {
        if let (VertexRole::Slot(s), PropKind::Scalar(t)) = (role, p.kind) {
            if (R..=A).contains(s) {
                color_scale[s - R] = match t {
                    ScalarType::F32 | ScalarType::F64 => 255.0,
                    ScalarType::U16 | ScalarType::I16 => 1.0 / 257.0,
                    _ => 1.0,
                };
            }
        }
    }

    let n = element.count;
    let cap = capacity(n, body_len);
    out.positions.reserve(cap);
    if has_normals {
        out.normals.reserve(cap);
    }
    if has_colors {
        out.colors.reserve(cap);
    }
    if has_uvs {
        out.uvs.reserve(cap);
    }
    if has_views {
        out.view_offsets.reserve(cap + 1);
        out.view_offsets.push(0);
    }
    let mut slots = [0.0f64; 12];
    for i in 0..n {
        slots[A] = 255.0 / color_scale[3];
        for (p, role) in element.props.iter().zip(&roles) {
            let r: Result<(), String> = match (*role, p.kind) {
                (VertexRole::Slot(s), PropKind::Scalar(t)) => src.value(t).map(|v| slots[s] = v),
                (VertexRole::ViewIndices, PropKind::List { count, item }) if has_views => {
                    let k = src.count(count)?;
                    for _ in 0..k {
                        let v = src.value(item)?;
                        if v < 0.0 || v > u32::MAX as f64 {
                            return Err(format!("record {i}: view index {v} out of range"));
                        }
                        out.view_indices.push(v as u32);
                    }
                    Ok(())
                }
                (VertexRole::ViewWeights, PropKind::List { count, item }) if has_weights => {
                    let k = src.count(count)?;
                    for _ in 0..k {
                        out.view_weights.push(src.value(item)? as f32);
                    }
                    Ok(())
                }
                (_, kind) => skip_property(src, kind),
            };
            r.map_err(|e| format!("record {i}: {e}"))?;
        }
        out.positions.push(Point3::new(
            slots[X] as f32,
            slots[X + 1] as f32,
            slots[X + 2] as f32,
        ));
        if has_normals {
            out.normals.push(Vector3::new(
                slots[NX] as f32,
                slots[NX + 1] as f32,
                slots[NX + 2] as f32,
            ));
        }
        if has_colors {
            let c = |k: usize| (slots[R + k] * color_scale[k]).round().clamp(0.0, 255.0) as u8;
            out.colors.push([c(0), c(1), c(2), c(3)]);
        }
        if has_uvs {
            out.uvs.push(Vector2::new(slots[U] as f32, slots[V] as f32));
        }
        if has_views {
            let len = u32::try_from(out.view_indices.len())
                .map_err(|_| "more than 2^32 view entries".to_string())?;
            out.view_offsets.push(len);
        }
    }
    if has_weights && has_views && out.view_weights.len() != out.view_indices.len() {
        return Err(format!(
            "{} view weights for {} view indices",
            out.view_weights.len(),
            out.view_indices.len()
        ));
    }
    Ok(())
}

fn decode_faces<S: Source>(
    src: &mut S,
    element: &Element,
    body_len: usize,
    out: &mut PlyData,
) -> Result<(), String> {
    let mut attr_names = Vec::new();
    let roles: Vec<FaceRole> = element
        .props
        .iter()
        .map(|p| match (p.name.as_str(), p.kind) {
            ("vertex_indices" | "vertex_index", PropKind::List { item, .. })
                if !item.is_float() =>
            {
                FaceRole::Indices
            }
            ("texcoord" | "texcoords", PropKind::List { .. }) => FaceRole::TexCoords,
            (name, PropKind::Scalar(t)) if !t.is_float() => {
                attr_names.push(name.to_string());
                FaceRole::Attribute(attr_names.len() - 1)
            }
            _ => FaceRole::Skip,
        })
        .collect();
    if !roles.contains(&FaceRole::Indices) {
        return Err("face element has no integer vertex_indices list".into());
    }
    let has_tex = roles.contains(&FaceRole::TexCoords);
    let first_face = out.triangles.len();
    let cap = capacity(element.count, body_len);
    out.triangles.reserve(cap);
    let mut attrs: Vec<Vec<i32>> = attr_names.iter().map(|_| Vec::with_capacity(cap)).collect();
    let mut attr_values = vec![0i32; attr_names.len()];
    let mut polygon: Vec<u32> = Vec::new();
    let mut poly_uvs: Vec<Vector2<f32>> = Vec::new();
    for i in 0..element.count {
        polygon.clear();
        poly_uvs.clear();
        for (p, role) in element.props.iter().zip(&roles) {
            let r: Result<(), String> = match (*role, p.kind) {
                (FaceRole::Indices, PropKind::List { count, item }) => {
                    let k = src.count(count)?;
                    for _ in 0..k {
                        let v = src.value(item)?;
                        if v < 0.0 || v > u32::MAX as f64 {
                            return Err(format!("face {i}: vertex index {v} out of range"));
                        }
                        polygon.push(v as u32);
                    }
                    Ok(())
                }
                (FaceRole::TexCoords, PropKind::List { count, item }) => {
                    let k = src.count(count)?;
                    if k % 2 != 0 {
                        return Err(format!("face {i}: texcoord list has odd length {k}"));
                    }
                    for _ in 0..k / 2 {
                        let u = src.value(item)? as f32;
                        let v = src.value(item)? as f32;
                        poly_uvs.push(Vector2::new(u, v));
                    }
                    Ok(())
                }
                (FaceRole::Attribute(a), PropKind::Scalar(t)) => src.value(t).and_then(|v| {
                    attr_values[a] = i32::try_from(v as i64).map_err(|_| {
                        format!("face {i}: {} = {v} does not fit i32", attr_names[a])
                    })?;
                    Ok(())
                }),
                (_, kind) => skip_property(src, kind),
            };
            r.map_err(|e| format!("record {i}: {e}"))?;
        }
        if polygon.len() < 3 {
            return Err(format!(
                "face {i} has {} vertices (need at least 3)",
                polygon.len()
            ));
        }
        if has_tex && poly_uvs.len() != polygon.len() {
            return Err(format!(
                "face {i} has {} texcoords for {} corners",
                poly_uvs.len(),
                polygon.len()
            ));
        }
        // Fan triangulation: (0, k, k+1).
        for k in 1..polygon.len() - 1 {
            out.triangles.push([polygon[0], polygon[k], polygon[k + 1]]);
            if has_tex {
                out.corner_uvs
                    .push([poly_uvs[0], poly_uvs[k], poly_uvs[k + 1]]);
            }
            for (col, &v) in attrs.iter_mut().zip(&attr_values) {
                col.push(v);
            }
        }
    }
    if first_face != 0 {
        return Err("more than one face element".into());
    }
    out.face_attributes = attr_names.into_iter().zip(attrs).collect();
    Ok(())
}
