//! Which views see each vertex: in front of the camera, inside the image and its mask, seen at
//! a cosine of at least the option's, and not hidden by the mesh (a ray cast from the camera).
//! The views are ranked by how finely they see the vertex (pixels per unit length, times the
//! cosine): the first is the reference of its photo-consistency score.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use sherd_io::Control;
use sherd_raster::raycast::RayCaster;

use super::pyramid::ViewPyramid;
use crate::{MvsError, View};

/// The views of every vertex, best first, in CSR layout.
pub(crate) struct VertexViews {
    offsets: Vec<usize>,
    items: Vec<u32>,
}

impl VertexViews {
    pub fn of(&self, v: usize) -> &[u32] {
        &self.items[self.offsets[v]..self.offsets[v + 1]]
    }
}

/// Vertices handled between two checks of the control.
const CHUNK: usize = 2048;

/// Ranks the views that see each vertex; keeps `max_views` at most. `edges` (mean edge length
/// per vertex) sets the occlusion tolerance: a hit closer to the vertex than half an edge is
/// the vertex's own neighbourhood.
#[allow(clippy::too_many_arguments)]
pub(crate) fn vertex_views(
    positions: &[Vector3<f64>],
    normals: &[Vector3<f64>],
    edges: &[f64],
    views: &[View],
    pyramids: &[ViewPyramid],
    caster: &RayCaster,
    min_cosine: f64,
    max_views: usize,
    control: &Control,
) -> Result<VertexViews, MvsError> {
    let centres: Vec<Vector3<f64>> = views.iter().map(View::centre_in_world).collect();
    let chunks: Vec<Vec<Vec<u32>>> = (0..positions.len().div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            control.check()?;
            let range = c * CHUNK..((c + 1) * CHUNK).min(positions.len());
            let mut ranked: Vec<(f64, u32)> = Vec::with_capacity(views.len());
            Ok(range
                .map(|v| {
                    ranked.clear();
                    let (p, n) = (positions[v], normals[v]);
                    if n == Vector3::zeros() {
                        return Vec::new();
                    }
                    for (vi, view) in views.iter().enumerate() {
                        let Some((u, w, depth)) = view.project(&p) else {
                            continue;
                        };
                        if !pyramids[vi].in_mask(u, w) {
                            continue;
                        }
                        let to_camera = centres[vi] - p;
                        let distance = to_camera.norm();
                        // Either side may face outwards: the ray cast below rejects the far
                        // side of a closed or thick surface.
                        let cosine = (n.dot(&to_camera) / distance).abs();
                        if cosine < min_cosine {
                            continue;
                        }
                        let tolerance = (0.5 * edges[v] / distance).min(0.5);
                        let origin = Point3::from(centres[vi]);
                        if caster.any_hit(&origin, &(p - centres[vi]), 0.0, 1.0 - tolerance) {
                            continue;
                        }
                        ranked.push((cosine * view.camera.fx / depth, vi as u32));
                    }
                    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                    ranked.iter().take(max_views).map(|r| r.1).collect()
                })
                .collect())
        })
        .collect::<Result<_, MvsError>>()?;
    let mut offsets = Vec::with_capacity(positions.len() + 1);
    offsets.push(0);
    let mut items = Vec::new();
    for list in chunks.into_iter().flatten() {
        items.extend(list);
        offsets.push(items.len());
    }
    Ok(VertexViews { offsets, items })
}
