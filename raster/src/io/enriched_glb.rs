//! The enriched GLB (RIS3D-style): one glTF 2.0 binary that links the textured mesh, the HSI
//! image layers projected through the HSI camera, the HSI camera itself and the measurement
//! targets (pXRF, Raman) in the model frame.
//!
//! Layout (every name below is what the writer emits; see also the README):
//!
//! - scene 0, top-level nodes in this order: `model` (the mesh), the camera node (when given),
//!   then one node per non-empty [`MarkerGroup`] (for example `pXRF targets`, `Raman targets`)
//!   whose children are the markers.
//! - mesh `model`, one triangle primitive: `POSITION`, `NORMAL`, `TEXCOORD_0` (photo texture),
//!   `COLOR_0`, the mesh's face attributes as `_NAME`, and with an [`HsiOverlay`]: the HSI
//!   texture coordinate (`TEXCOORD_1`, or `TEXCOORD_0` when the mesh has no UVs, since glTF
//!   texture coordinate sets must be contiguous) and the per-vertex cluster label `_CLUSTER`
//!   (FLOAT, -1 where unseen).
//! - materials: 0 `photo` (the photo texture; the primitive's default), then one `HSI: NAME`
//!   per [`HsiLayer`], sampled through the HSI texture coordinate; they are the variants of
//!   `KHR_materials_variants`, variant 0 `photo` and variant `k` the layer `k - 1`.
//! - HSI texture coordinate: `(x / width, y / (height + 2))` for the HSI pixel `(x, y)` (COLMAP
//!   convention, top-left pixel centre at (0.5, 0.5)); every layer image is padded with two
//!   neutral grey rows at the bottom, and vertices the HSI camera does not see map to the grey
//!   between them (`(0.5, (height + 1) / (height + 2))`). A triangle with seen and unseen
//!   corners interpolates across the image: a one-triangle seam at the visibility border.
//! - camera: a perspective glTF camera on a node placed at the camera centre. glTF cameras look
//!   down -Z with +Y up, COLMAP's down +Z with +Y down, so the node's rotation is
//!   `world_from_cam * Rx(180 deg)`; `yfov = 2 atan(h / (2 fy))`, `aspectRatio = w / h`. The full
//!   COLMAP intrinsics and pose are in the node's `extras`. A child node `NAME frustum` holds
//!   the frustum as LINES (apex, image corners at the frustum depth, a tick above the top edge).
//! - markers: one node per [`Marker`] at its translation with its rotation; its local -Z axis is
//!   the approach direction (the way the instrument moves towards the surface, like a glTF
//!   camera looking at the target), +Z the outward side. Each group has one LINES mesh shared
//!   by its markers (a stick along +Z and the footprint square, or a cross, in the local XY
//!   plane), with an unlit material of the group colour (`KHR_materials_unlit`).
//!
//! Memory: the GLB is built in memory (the binary chunk, plus one PNG per layer), then written
//! atomically.

use std::path::Path;

use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
use serde_json::{json, Value};

use super::glb::{custom_semantic, mesh_attributes, vertex_order, Builder, Filter};
use super::{file_error, write_atomic, TextureEncoding};
use crate::{Camera, Mesh, RasterError, Rigid3, Texture};

/// Grey of the texels that vertices unseen by the HSI camera sample.
const UNSEEN_GREY: [u8; 4] = [128, 128, 128, 255];
/// Rows of grey padding added below every HSI layer image.
const PAD_ROWS: u32 = 2;

/// How a layer image is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LayerSampling {
    /// Bilinear (images such as the pseudo-RGB projection).
    #[default]
    Linear,
    /// Nearest texel: for label maps (cluster colours), whose colours must not blend.
    Nearest,
}

/// One image in HSI pixel space, shown on the mesh through the HSI camera as a material variant.
#[derive(Debug, Clone, PartialEq)]
pub struct HsiLayer {
    /// The variant name (for example `HSI clusters`, `HSI pseudo-RGB`); unique, not `photo`.
    pub name: String,
    /// The image, exactly the HSI image size (`HsiOverlay::width` x `HsiOverlay::height`).
    pub image: Texture,
    /// Nearest for label maps, linear for images.
    pub sampling: LayerSampling,
}

/// What the HSI camera sees of the mesh, per vertex, and the layers to show through it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HsiOverlay {
    /// HSI image width in pixels.
    pub width: u32,
    /// HSI image height in pixels.
    pub height: u32,
    /// Per mesh vertex: its pixel in the HSI image (COLMAP convention), `None` where the HSI
    /// camera does not see it. Coordinates outside the image or not finite count as unseen.
    pub pixel_of_vertex: Vec<Option<[f32; 2]>>,
    /// The layers, in variant order (variant `k` is layer `k - 1`).
    pub layers: Vec<HsiLayer>,
    /// Per mesh vertex cluster label (-1 unseen or noise), written as `_CLUSTER`; empty for
    /// none.
    pub cluster_of_vertex: Vec<i32>,
}

/// A camera written as a glTF perspective camera node (COLMAP conventions in, glTF out).
#[derive(Debug, Clone, PartialEq)]
pub struct GltfCamera {
    /// Node name, for example `HSI camera`.
    pub name: String,
    /// Intrinsics (any COLMAP model; distortion is removed for the frustum).
    pub camera: Camera,
    /// COLMAP pose: `x_cam = R x_world + t`.
    pub cam_from_world: Rigid3,
    /// Depth of the frustum lines in model units; `None`: the depth of the mesh's bounding box
    /// centre in the camera (or its distance when that is behind the camera).
    pub frustum_depth: Option<f64>,
    /// Merged into the node's `extras` after the intrinsics (caller keys win).
    pub extras: Option<Value>,
}

/// A marker node (a measurement target) in the model frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Node name, for example `pXRF 1`.
    pub name: String,
    /// The target point in the model frame.
    pub translation: [f64; 3],
    /// Orientation; local -Z is the approach direction (see [`approach_rotation`]). `None`:
    /// identity (the stick then points along +Z of the model).
    pub rotation: Option<UnitQuaternion<f64>>,
    /// `extras` of the node (kind, rank, cluster, footprint, approach and robot poses...).
    pub extras: Option<Value>,
}

/// A group of markers under one parent node (for example `pXRF targets`).
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerGroup {
    /// Name of the parent node, for example `pXRF targets`.
    pub name: String,
    /// Linear RGB in 0..1 of the group's line material.
    pub color: [f32; 3],
    /// Length of the marker stick in model units; `None`: 2 % of the mesh's bounding box
    /// diagonal.
    pub size: Option<f64>,
    /// Half side of the footprint square drawn in the local XY plane; `None`: a cross of half
    /// length `size / 4` instead.
    pub footprint_half_width: Option<f64>,
    /// `extras` of the group node.
    pub extras: Option<Value>,
    /// The children; a group without markers is left out of the file.
    pub markers: Vec<Marker>,
}

/// Everything in one enriched GLB: start from [`EnrichedGlb::new`] and struct update syntax.
#[derive(Debug, Clone, PartialEq)]
pub struct EnrichedGlb<'a> {
    /// The textured mesh (UVs in `TEXCOORD_0`, `texture` the photo texture).
    pub mesh: &'a Mesh,
    /// The HSI texture coordinate, layers and clusters.
    pub hsi: Option<HsiOverlay>,
    /// The HSI camera.
    pub camera: Option<GltfCamera>,
    /// Target groups, in node order.
    pub marker_groups: Vec<MarkerGroup>,
    /// `extras` of the `model` node.
    pub extras: Option<Value>,
    /// Encoding of the photo texture (HSI layers are always PNG: lossless labels).
    pub texture_encoding: TextureEncoding,
}

impl<'a> EnrichedGlb<'a> {
    /// Just the mesh: no HSI overlay, camera, markers or extras; PNG texture.
    pub fn new(mesh: &'a Mesh) -> Self {
        Self {
            mesh,
            hsi: None,
            camera: None,
            marker_groups: Vec::new(),
            extras: None,
            texture_encoding: TextureEncoding::Png,
        }
    }
}

/// The rotation of a marker whose local -Z axis points along `approach` (the direction the
/// instrument moves towards the surface, i.e. minus the outward normal), with local +Y as close
/// to the model's +Y as possible (+X when `approach` is along Y). `None` for a zero or
/// non-finite direction.
pub fn approach_rotation(approach: Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let norm = approach.norm();
    if !norm.is_finite() || norm < 1e-300 {
        return None;
    }
    let outward = -approach / norm;
    let up = if outward.y.abs() > 0.99 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    // face_towards maps local +Z onto `outward`, so local -Z goes along the approach.
    Some(UnitQuaternion::face_towards(&outward, &up))
}

/// Writes the enriched GLB atomically (see the module docs for its layout).
pub fn write_enriched_glb(
    path: impl AsRef<Path>,
    enriched: &EnrichedGlb<'_>,
) -> Result<(), RasterError> {
    let path = path.as_ref();
    let bytes = encode_enriched_glb(enriched)
        .map_err(|m| file_error(path, format!("cannot write enriched GLB: {m}")))?;
    write_atomic(path, &bytes)
}

/// Encodes the enriched GLB as bytes.
pub fn encode_enriched_glb(e: &EnrichedGlb<'_>) -> Result<Vec<u8>, String> {
    let mesh = e.mesh;
    mesh.validate().map_err(|err| err.to_string())?;
    if mesh.texture.is_some() && mesh.uvs.is_empty() {
        return Err("mesh has a texture but no UVs".into());
    }
    let (lo, hi) = mesh.bounds().ok_or("mesh is empty")?;
    let diagonal = f64::from((hi - lo).norm()).max(1e-9);
    let bbox_centre = Point3::from((lo.coords + hi.coords).cast::<f64>() / 2.0);

    let (order, indices) = vertex_order(mesh);
    let mut b = Builder::default();
    let mut attributes = mesh_attributes(&mut b, mesh, &order)?;
    let mut extensions_used: Vec<&str> = Vec::new();
    let mut materials = vec![json!({
        "name": "photo",
        "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
        "doubleSided": true
    })];
    if let Some(texture) = &mesh.texture {
        let index = b.texture(texture, e.texture_encoding, Filter::Linear)?;
        materials[0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": index});
    }
    let mut variants = vec![json!({"name": "photo"})];
    let mut mappings = vec![json!({"material": 0, "variants": [0]})];
    let mut hsi_texcoord = None;
    if let Some(hsi) = &e.hsi {
        let set = if mesh.uvs.is_empty() { 0 } else { 1 };
        hsi_texcoord = Some(set);
        let n = mesh.positions.len();
        check_overlay(hsi, n)?;
        let uv = hsi_texcoords(hsi, &order);
        attributes.insert(
            format!("TEXCOORD_{set}"),
            json!(b.floats(&uv, "VEC2", 2, false)),
        );
        if !hsi.cluster_of_vertex.is_empty() {
            let semantic = custom_semantic("cluster")?;
            if attributes.contains_key(&semantic) {
                return Err(
                    "the mesh has a face attribute 'cluster' and the HSI overlay per-vertex clusters: give one"
                        .into(),
                );
            }
            let labels: Vec<f32> = order
                .iter()
                .map(|&v| hsi.cluster_of_vertex[v as usize] as f32)
                .collect();
            attributes.insert(semantic, json!(b.floats(&labels, "SCALAR", 1, false)));
        }
        for layer in &hsi.layers {
            let filter = match layer.sampling {
                LayerSampling::Linear => Filter::Linear,
                LayerSampling::Nearest => Filter::Nearest,
            };
            let padded = pad_with_grey(&layer.image);
            let index = b.texture(&padded, TextureEncoding::Png, filter)?;
            mappings.push(json!({"material": materials.len(), "variants": [variants.len()]}));
            variants.push(json!({"name": layer.name}));
            materials.push(json!({
                "name": format!("HSI: {}", layer.name),
                "pbrMetallicRoughness": {
                    "metallicFactor": 0.0,
                    "roughnessFactor": 1.0,
                    "baseColorTexture": {"index": index, "texCoord": set}
                },
                "doubleSided": true
            }));
        }
    }
    let idx_acc = b.indices(&indices);
    let mut primitive =
        json!({"attributes": attributes, "indices": idx_acc, "material": 0, "mode": 4});
    let mut meshes = vec![json!({"name": "model", "primitives": []})];
    let mut model_node = json!({"name": "model", "mesh": 0});
    if let Some(extras) = &e.extras {
        model_node["extras"] = extras.clone();
    }
    let mut nodes = vec![model_node];
    let mut top = vec![0usize];

    if let Some(cam) = &e.camera {
        let (mut node, frustum) = camera_nodes(cam, &bbox_centre)?;
        let frustum_name = format!("{} frustum", cam.name);
        let line = line_mesh(
            &mut b,
            &mut materials,
            &mut meshes,
            &frustum_name,
            [1.0, 0.8, 0.1],
            &frustum,
        );
        top.push(nodes.len());
        node["camera"] = json!(0);
        node["children"] = json!([nodes.len() + 1]);
        nodes.push(node);
        nodes.push(json!({"name": frustum_name, "mesh": line}));
    }
    for group in e.marker_groups.iter().filter(|g| !g.markers.is_empty()) {
        let size = group.size.unwrap_or(0.02 * diagonal);
        if !(size.is_finite() && size > 0.0) {
            return Err(format!(
                "marker group '{}': size {size} is not positive",
                group.name
            ));
        }
        let segments = marker_segments(size, group.footprint_half_width)
            .ok_or_else(|| format!("marker group '{}': bad footprint", group.name))?;
        let mesh_index = line_mesh(
            &mut b,
            &mut materials,
            &mut meshes,
            &format!("{} marker", group.name),
            group.color,
            &segments,
        );
        let first_child = nodes.len() + 1;
        let mut group_node = json!({
            "name": group.name,
            "children": (first_child..first_child + group.markers.len()).collect::<Vec<_>>()
        });
        if let Some(x) = &group.extras {
            group_node["extras"] = x.clone();
        }
        top.push(nodes.len());
        nodes.push(group_node);
        for m in &group.markers {
            nodes.push(marker_node(m, mesh_index)?);
        }
    }

    if variants.len() > 1 {
        primitive["extensions"] = json!({"KHR_materials_variants": {"mappings": mappings}});
        extensions_used.push("KHR_materials_variants");
    }
    meshes[0]["primitives"] = json!([primitive]);
    if materials.iter().any(|m| m.get("extensions").is_some()) {
        extensions_used.push("KHR_materials_unlit");
    }
    let mut doc = json!({
        "asset": {
            "version": "2.0",
            "generator": "sherd",
            "extras": {
                "sherd_layout": "enriched/1",
                "hsi_texcoord": hsi_texcoord,
                "variants": variants.iter().map(|v| v["name"].clone()).collect::<Vec<_>>()
            }
        },
        "scene": 0,
        "scenes": [{"name": "enriched model", "nodes": top}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
    });
    if let Some(cam) = &e.camera {
        doc["cameras"] = json!([perspective(cam, &bbox_centre)?]);
    }
    if variants.len() > 1 {
        doc["extensions"] = json!({"KHR_materials_variants": {"variants": variants}});
    }
    if !extensions_used.is_empty() {
        doc["extensionsUsed"] = json!(extensions_used);
    }
    b.finish(doc)
}

fn check_overlay(hsi: &HsiOverlay, num_vertices: usize) -> Result<(), String> {
    if hsi.width == 0 || hsi.height == 0 {
        return Err(format!(
            "HSI image size {}x{} is empty",
            hsi.width, hsi.height
        ));
    }
    if hsi.pixel_of_vertex.len() != num_vertices {
        return Err(format!(
            "HSI pixels given for {} vertices, the mesh has {num_vertices}",
            hsi.pixel_of_vertex.len()
        ));
    }
    if !hsi.cluster_of_vertex.is_empty() && hsi.cluster_of_vertex.len() != num_vertices {
        return Err(format!(
            "HSI clusters given for {} vertices, the mesh has {num_vertices}",
            hsi.cluster_of_vertex.len()
        ));
    }
    for (i, layer) in hsi.layers.iter().enumerate() {
        if layer.name.is_empty() || layer.name == "photo" {
            return Err(format!(
                "HSI layer {i}: name '{}' is reserved or empty",
                layer.name
            ));
        }
        if hsi.layers[..i].iter().any(|l| l.name == layer.name) {
            return Err(format!("HSI layer name '{}' is used twice", layer.name));
        }
        let img = &layer.image;
        if (img.width, img.height) != (hsi.width, hsi.height)
            || img.rgba.len() != img.width as usize * img.height as usize * 4
        {
            return Err(format!(
                "HSI layer '{}' is {}x{} ({} bytes), the HSI image {}x{}",
                layer.name,
                img.width,
                img.height,
                img.rgba.len(),
                hsi.width,
                hsi.height
            ));
        }
    }
    Ok(())
}

/// The HSI texture coordinate of every GLB vertex (see the module docs).
fn hsi_texcoords(hsi: &HsiOverlay, order: &[u32]) -> Vec<f32> {
    let (w, h) = (hsi.width as f32, hsi.height as f32);
    let rows = h + PAD_ROWS as f32;
    let unseen = [0.5, (h + 1.0) / rows];
    order
        .iter()
        .flat_map(|&v| match hsi.pixel_of_vertex[v as usize] {
            Some([x, y])
                if x.is_finite()
                    && y.is_finite()
                    && (0.0..=w).contains(&x)
                    && (0.0..=h).contains(&y) =>
            {
                [x / w, y / rows]
            }
            _ => unseen,
        })
        .collect()
}

/// `image` with `PAD_ROWS` grey rows appended at the bottom.
fn pad_with_grey(image: &Texture) -> Texture {
    let mut rgba = image.rgba.clone();
    rgba.extend(std::iter::repeat_n(UNSEEN_GREY, (image.width * PAD_ROWS) as usize).flatten());
    Texture {
        width: image.width,
        height: image.height + PAD_ROWS,
        rgba,
    }
}

/// The glTF camera of `cam` (the frustum depth sets near and far planes).
fn perspective(cam: &GltfCamera, bbox_centre: &Point3<f64>) -> Result<Value, String> {
    let (_, fy) = cam.camera.focal_lengths();
    let depth = frustum_depth(cam, bbox_centre)?;
    let (w, h) = (f64::from(cam.camera.width), f64::from(cam.camera.height));
    Ok(json!({
        "name": cam.name,
        "type": "perspective",
        "perspective": {
            "yfov": 2.0 * (h / (2.0 * fy.abs())).atan(),
            "aspectRatio": w / h,
            "znear": 1e-3 * depth,
            "zfar": 1e3 * depth
        }
    }))
}

fn frustum_depth(cam: &GltfCamera, bbox_centre: &Point3<f64>) -> Result<f64, String> {
    let depth = match cam.frustum_depth {
        Some(d) => d,
        None => {
            let in_cam = cam.cam_from_world.transform_point(bbox_centre);
            if in_cam.z > 0.0 {
                in_cam.z
            } else {
                in_cam.coords.norm()
            }
        }
    };
    if depth.is_finite() && depth > 0.0 {
        Ok(depth)
    } else {
        Err(format!(
            "camera '{}': frustum depth {depth} is not positive",
            cam.name
        ))
    }
}

/// The camera node (without its `camera` and `children`) and the frustum segments in the
/// node's (glTF camera) frame.
fn camera_nodes(
    cam: &GltfCamera,
    bbox_centre: &Point3<f64>,
) -> Result<(Value, Vec<[f32; 3]>), String> {
    cam.camera
        .validate()
        .map_err(|err| format!("camera '{}': {err}", cam.name))?;
    if cam.camera.width == 0 || cam.camera.height == 0 {
        return Err(format!("camera '{}' has an empty image", cam.name));
    }
    let pose = &cam.cam_from_world;
    let q = pose.rotation.quaternion();
    if !(q.coords.iter().all(|c| c.is_finite()) && pose.translation.iter().all(|c| c.is_finite())) {
        return Err(format!("camera '{}': pose is not finite", cam.name));
    }
    let depth = frustum_depth(cam, bbox_centre)?;
    // COLMAP camera -> glTF camera: 180 deg about X (y and z flip).
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let world_from_node = pose.rotation.inverse() * flip;
    let centre = pose.centre();
    let (fx, fy) = cam.camera.focal_lengths();
    let c = cam.camera.principal_point();
    let (w, h) = (f64::from(cam.camera.width), f64::from(cam.camera.height));
    let mut extras = json!({
        "model": cam.camera.model.name(),
        "width": cam.camera.width,
        "height": cam.camera.height,
        "params": cam.camera.params,
        "fx": fx, "fy": fy, "cx": c.x, "cy": c.y,
        "cam_from_world": {
            "qvec_wxyz": [q.w, q.i, q.j, q.k],
            "tvec": [pose.translation.x, pose.translation.y, pose.translation.z]
        },
        "convention": "COLMAP intrinsics and cam_from_world (x_cam = R x_world + t, camera looks down +Z, +Y down, pixel centre of the top-left pixel at (0.5, 0.5)); the node is world_from_cam rotated 180 deg about X (glTF looks down -Z, +Y up)"
    });
    if let (Some(obj), Some(Value::Object(more))) = (extras.as_object_mut(), cam.extras.clone()) {
        obj.extend(more);
    }
    let wq = world_from_node.quaternion();
    let node = json!({
        "name": cam.name,
        "translation": [centre.x, centre.y, centre.z],
        "rotation": [wq.i, wq.j, wq.k, wq.w],
        "extras": extras
    });
    // Corner rays with distortion removed, at `depth`, in the glTF camera frame.
    let corner = |u: f64, v: f64| {
        let n = cam.camera.cam_from_img(Point2::new(u, v));
        [(n.x * depth) as f32, (-n.y * depth) as f32, -depth as f32]
    };
    let corners = [
        corner(0.0, 0.0),
        corner(w, 0.0),
        corner(w, h),
        corner(0.0, h),
    ];
    let mut segments = Vec::with_capacity(20);
    for k in 0..4 {
        segments.extend([[0.0; 3], corners[k], corners[k], corners[(k + 1) % 4]]);
    }
    // A tick above the top edge (image row 0) shows which way is up.
    let top_mid = corner(w / 2.0, -0.15 * h);
    segments.extend([corners[0], top_mid, top_mid, corners[1]]);
    Ok((node, segments))
}

/// A marker's segments in its local frame: a stick along +Z and a footprint square (or a
/// cross) in the XY plane.
fn marker_segments(size: f64, footprint: Option<f64>) -> Option<Vec<[f32; 3]>> {
    let s = size as f32;
    let mut seg = vec![[0.0, 0.0, 0.0], [0.0, 0.0, s]];
    match footprint {
        Some(half) if half.is_finite() && half > 0.0 => {
            let a = half as f32;
            let c = [[-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0], [-a, a, 0.0]];
            for k in 0..4 {
                seg.extend([c[k], c[(k + 1) % 4]]);
            }
        }
        Some(_) => return None,
        None => {
            let a = s / 4.0;
            seg.extend([[-a, 0.0, 0.0], [a, 0.0, 0.0], [0.0, -a, 0.0], [0.0, a, 0.0]]);
        }
    }
    Some(seg)
}

/// Adds a LINES mesh (pairs of points) with an unlit material of `color`; returns its index.
fn line_mesh(
    b: &mut Builder,
    materials: &mut Vec<Value>,
    meshes: &mut Vec<Value>,
    name: &str,
    color: [f32; 3],
    segments: &[[f32; 3]],
) -> usize {
    let flat: Vec<f32> = segments.iter().flatten().copied().collect();
    let pos = b.floats(&flat, "VEC3", 3, true);
    let [r, g, bl] = color.map(|c| {
        if c.is_finite() {
            c.clamp(0.0, 1.0)
        } else {
            0.5
        }
    });
    materials.push(json!({
        "name": name,
        "pbrMetallicRoughness": {"baseColorFactor": [r, g, bl, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
        "extensions": {"KHR_materials_unlit": {}}
    }));
    meshes.push(json!({
        "name": name,
        "primitives": [{"attributes": {"POSITION": pos}, "material": materials.len() - 1, "mode": 1}]
    }));
    meshes.len() - 1
}

fn marker_node(m: &Marker, mesh: usize) -> Result<Value, String> {
    if !m.translation.iter().all(|t| t.is_finite()) {
        return Err(format!("marker '{}' has a non-finite translation", m.name));
    }
    let mut node = json!({"name": m.name, "mesh": mesh, "translation": m.translation});
    if let Some(r) = &m.rotation {
        let q = r.quaternion();
        if !q.coords.iter().all(|c| c.is_finite()) {
            return Err(format!("marker '{}' has a non-finite rotation", m.name));
        }
        // Renormalised: the validator wants unit quaternions to 6 digits.
        let q = UnitQuaternion::new_normalize(*q);
        node["rotation"] = json!([q.i, q.j, q.k, q.w]);
    }
    if let Some(x) = &m.extras {
        node["extras"] = x.clone();
    }
    Ok(node)
}
