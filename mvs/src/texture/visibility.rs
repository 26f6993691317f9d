//! Which views see each face, and how well: the projected area in pixels (it falls with the
//! distance squared and with the viewing angle), or the gradient magnitude integrated over it
//! (see `quality`); views that disagree with the others on the face's colour are dropped (see
//! `consistency`).

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use sherd_raster::raycast::RayCaster;
use sherd_raster::Mesh;

use super::consistency::{face_colour, inliers};
use super::quality::{face_quality, gradient_image};
use super::{TextureOptions, ViewImages};
use crate::{MvsError, View, ViewImage};

/// Candidate views of every face, in CSR layout: face `f` has
/// `entries[offsets[f]..offsets[f + 1]]`, each `(view, quality)`.
pub(crate) struct FaceViews {
    pub offsets: Vec<usize>,
    pub entries: Vec<(u32, f32)>,
    /// Views per face dropped by the photo-consistency test.
    pub rejected: Vec<u8>,
}

impl FaceViews {
    pub fn of(&self, face: usize) -> &[(u32, f32)] {
        &self.entries[self.offsets[face]..self.offsets[face + 1]]
    }
}

/// Faces this far inside the image border (pixels) at least, so bilinear samples and the gutter
/// stay inside the image.
const BORDER_PX: f64 = 1.0;

/// One view's candidate faces: `(face, quality, colour)`.
type ViewCandidates = Vec<(u32, f32, [f32; 3])>;

/// The faces one view sees, with their quality and colour in it.
fn view_candidates(
    mesh: &Mesh,
    caster: &RayCaster,
    view: &View,
    image: &ViewImage,
    options: &TextureOptions,
) -> ViewCandidates {
    let centre = view.centre_in_world();
    let gradient = gradient_image(image, options);
    let mut out = Vec::new();
    for (fi, f) in mesh.faces.iter().enumerate() {
        let p = f.map(|v| mesh.positions[v as usize].coords.cast::<f64>());
        let normal = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let Some(normal) = normal.try_normalize(0.0) else {
            continue;
        };
        let centroid = (p[0] + p[1] + p[2]) / 3.0;
        let to_camera = centre - centroid;
        let distance = to_camera.norm();
        if distance <= 0.0 {
            continue;
        }
        // Either side may face outwards (meshes of thin or open objects).
        let cosine = (normal.dot(&to_camera) / distance).abs();
        if cosine < options.min_view_cosine {
            continue;
        }
        let Some((area, q)) = projected_area(view, &p) else {
            continue;
        };
        if area <= 0.0 {
            continue;
        }
        if occluded(caster, &centre, &p, &centroid, options.occlusion_tolerance) {
            continue;
        }
        let g = gradient
            .as_ref()
            .map(|g| (g.as_slice(), image.width, image.height));
        let quality = face_quality(options, g, area, &q)
            * (cosine as f32).powf(options.cosine_exponent as f32);
        out.push((fi as u32, quality, face_colour(image, &q)));
    }
    out
}

/// Candidate views of every face. Views are visited one at a time per thread (each view's
/// image is loaded, used and dropped); each face's candidates are in view order.
pub(crate) fn face_views(
    mesh: &Mesh,
    caster: &RayCaster,
    views: &[View],
    images: &ViewImages,
    options: &TextureOptions,
) -> Result<FaceViews, MvsError> {
    let per_view: Vec<ViewCandidates> = images.map_views(None, |vi, image| {
        view_candidates(mesh, caster, &views[vi], image, options)
    })?;
    let nf = mesh.faces.len();
    let mut offsets = vec![0usize; nf + 1];
    for list in &per_view {
        for &(f, _, _) in list {
            offsets[f as usize + 1] += 1;
        }
    }
    for f in 0..nf {
        offsets[f + 1] += offsets[f];
    }
    let total = offsets[nf];
    let mut filled = offsets.clone();
    let mut candidates = vec![(0u32, 0f32, [0f32; 3]); total];
    for (vi, list) in per_view.into_iter().enumerate() {
        for (f, quality, colour) in list {
            let slot = &mut filled[f as usize];
            candidates[*slot] = (vi as u32, quality, colour);
            *slot += 1;
        }
    }
    let per_face: Vec<(Vec<(u32, f32)>, u8)> = (0..nf)
        .into_par_iter()
        .map(|f| {
            let list = &candidates[offsets[f]..offsets[f + 1]];
            let colours: Vec<[f32; 3]> = list.iter().map(|c| c.2).collect();
            let keep = inliers(&colours, options.outlier_threshold);
            let rejected = keep.iter().filter(|k| !**k).count();
            let out = list
                .iter()
                .zip(keep)
                .filter(|x| x.1)
                .map(|(c, _)| (c.0, c.1))
                .collect();
            (out, rejected.min(255) as u8)
        })
        .collect();
    let mut offsets = Vec::with_capacity(per_face.len() + 1);
    offsets.push(0);
    let mut entries = Vec::with_capacity(per_face.iter().map(|x| x.0.len()).sum());
    let mut rejected = Vec::with_capacity(per_face.len());
    for (list, r) in per_face {
        entries.extend(list);
        offsets.push(entries.len());
        rejected.push(r);
    }
    Ok(FaceViews {
        offsets,
        entries,
        rejected,
    })
}

/// Area in pixels of the face's projection and its corners in pixels; `None` if a corner is
/// behind the camera or outside the image (less its border).
fn projected_area(view: &View, p: &[Vector3<f64>; 3]) -> Option<(f64, [(f64, f64); 3])> {
    let (w, h) = (view.camera.width as f64, view.camera.height as f64);
    let mut q = [(0.0, 0.0); 3];
    for (qi, pi) in q.iter_mut().zip(p) {
        let (u, v, _) = view.project(pi)?;
        if !(u >= BORDER_PX && v >= BORDER_PX && u <= w - BORDER_PX && v <= h - BORDER_PX) {
            return None;
        }
        *qi = (u, v);
    }
    let (a, b, c) = (q[0], q[1], q[2]);
    let area = 0.5 * ((b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1)).abs();
    Some((area, q))
}

/// Whether something lies between the camera and the centroid or a corner (pulled a little
/// towards the centroid, so the ray does not graze the neighbours) of the face.
fn occluded(
    caster: &RayCaster,
    centre: &Vector3<f64>,
    p: &[Vector3<f64>; 3],
    centroid: &Vector3<f64>,
    tolerance: f64,
) -> bool {
    let origin = Point3::from(*centre);
    let targets = [
        *centroid,
        p[0] * 0.8 + centroid * 0.2,
        p[1] * 0.8 + centroid * 0.2,
        p[2] * 0.8 + centroid * 0.2,
    ];
    targets.iter().any(|target| {
        // The target sits at t = 1 along `dir`.
        let dir = target - centre;
        caster.any_hit(&origin, &dir, 0.0, 1.0 - tolerance)
    })
}
