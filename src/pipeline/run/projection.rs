//! HSI projection onto the mesh: the mean of a band range at the pixel each visible vertex
//! projects to, as a vertex attribute (grey vertex colours in a PLY, and the raw values).

use nalgebra::Point3;
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, Mesh, Rigid3};

/// Per-vertex band-range values (NaN where the vertex is not seen by the HSI camera).
pub struct Projection {
    /// The cube band indices averaged.
    pub bands: Vec<usize>,
    /// One value per mesh vertex: the mean of the finite band values at its pixel, NaN where unseen.
    pub values: Vec<f32>,
    /// Vertices with a value (seen by the HSI camera, with a finite band value).
    pub seen: usize,
}

/// The bands whose wavelength lies in `[lo, hi]` nm; the nearest one to the middle when none
/// does; the middle band when the cube has no wavelengths.
pub fn bands_in_range(wavelengths: Option<&[f64]>, bands: usize, lo: f64, hi: f64) -> Vec<usize> {
    let Some(w) = wavelengths else {
        return vec![bands / 2];
    };
    let inside: Vec<usize> = (0..w.len().min(bands))
        .filter(|&b| w[b] >= lo && w[b] <= hi)
        .collect();
    if !inside.is_empty() {
        return inside;
    }
    let mid = (lo + hi) / 2.0;
    (0..w.len().min(bands))
        .min_by(|&a, &b| (w[a] - mid).abs().total_cmp(&(w[b] - mid).abs()))
        .into_iter()
        .collect()
}

/// Every vertex's pixel in the HSI camera (cube orientation: x = sample, y = line, COLMAP
/// convention), `None` where it falls outside the image or the ray from the camera centre is
/// blocked before reaching it.
pub fn vertex_pixels(
    mesh: &Mesh,
    caster: &RayCaster,
    camera: &Camera,
    cam_from_world: &Rigid3,
    samples: usize,
    lines: usize,
) -> Vec<Option<[f32; 2]>> {
    use rayon::prelude::*;
    let centre = Point3::from(cam_from_world.inverse().translation);
    mesh.positions
        .par_iter()
        .map(|p| {
            let p = p.cast::<f64>();
            let in_cam = cam_from_world.transform_point(&p);
            if in_cam.z <= 0.0 {
                return None;
            }
            let px = camera.img_from_cam(nalgebra::Point2::new(
                in_cam.x / in_cam.z,
                in_cam.y / in_cam.z,
            ));
            let inside = px.x >= 0.0 && px.y >= 0.0 && px.x < samples as f64 && px.y < lines as f64;
            let dir = p - centre;
            let dist = dir.norm();
            if !inside || dist <= 0.0 {
                return None;
            }
            // Occluded when something is hit clearly before the vertex.
            let occluded = caster
                .closest_hit(&centre, &(dir / dist), 1e-6, dist)
                .is_some_and(|h| h.t < dist * (1.0 - 1e-3));
            (!occluded).then_some([px.x as f32, px.y as f32])
        })
        .collect()
}

/// Projects every vertex into the HSI camera ([`vertex_pixels`]) and averages `bands` of the
/// cube at its pixel.
#[allow(clippy::too_many_arguments)]
pub fn project_bands(
    mesh: &Mesh,
    caster: &RayCaster,
    camera: &Camera,
    cam_from_world: &Rigid3,
    bip: &[f32],
    samples: usize,
    lines: usize,
    num_bands: usize,
    bands: &[usize],
) -> Projection {
    let pixels = vertex_pixels(mesh, caster, camera, cam_from_world, samples, lines);
    let mut values = vec![f32::NAN; mesh.positions.len()];
    let mut seen = 0;
    for (value, px) in values.iter_mut().zip(&pixels) {
        let Some([x, y]) = px else { continue };
        let base = (*y as usize * samples + *x as usize) * num_bands;
        let mut sum = 0.0;
        let mut n = 0;
        for &b in bands {
            if let Some(v) = bip.get(base + b).filter(|v| v.is_finite()) {
                sum += *v as f64;
                n += 1;
            }
        }
        if n > 0 {
            *value = (sum / n as f64) as f32;
            seen += 1;
        }
    }
    Projection {
        bands: bands.to_vec(),
        values,
        seen,
    }
}

/// The mesh with grey vertex colours from the values (2nd..98th percentile stretched; unseen
/// vertices magenta).
pub fn coloured(mesh: &Mesh, values: &[f32]) -> Mesh {
    let mut finite: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    finite.sort_unstable_by(f32::total_cmp);
    let pick = |q: f64| {
        finite
            .get(((finite.len().saturating_sub(1)) as f64 * q) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (lo, hi) = (pick(0.02), pick(0.98));
    let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
    let mut out = mesh.clone();
    out.texture = None;
    out.uvs.clear();
    out.colors = values
        .iter()
        .map(|&v| {
            if v.is_finite() {
                let g = ((v - lo) * scale).clamp(0.0, 255.0) as u8;
                [g, g, g, 255]
            } else {
                [255, 0, 255, 255]
            }
        })
        .collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_range_picks_the_bands_inside_or_the_nearest() {
        let w = [500.0, 540.0, 550.0, 560.0, 600.0];
        assert_eq!(bands_in_range(Some(&w), 5, 540.0, 560.0), [1, 2, 3]);
        assert_eq!(bands_in_range(Some(&w), 5, 570.0, 575.0), [3]);
        assert_eq!(bands_in_range(None, 5, 0.0, 1.0), [2]);
    }

    #[test]
    fn a_square_facing_the_camera_takes_the_cube_value_under_each_vertex() {
        // A 4x4 px, 2-band cube; band 1 holds row * 10 + col.
        let (samples, lines, nb) = (4usize, 4usize, 2usize);
        let mut bip = vec![0f32; samples * lines * nb];
        for r in 0..lines {
            for c in 0..samples {
                bip[(r * samples + c) * nb + 1] = (r * 10 + c) as f32;
            }
        }
        let camera = Camera {
            model: sherd_raster::CameraModelId::Pinhole,
            width: 4,
            height: 4,
            params: vec![2.0, 2.0, 2.0, 2.0],
        };
        let pose = Rigid3::identity();
        // Vertices at z = 2 projecting to pixel centres (0.5, 0.5) and (3.5, 2.5).
        let z = 2.0f32;
        let mesh = Mesh {
            positions: vec![
                Point3::new((0.5 - 2.0) / 2.0 * z, (0.5 - 2.0) / 2.0 * z, z),
                Point3::new((3.5 - 2.0) / 2.0 * z, (0.5 - 2.0) / 2.0 * z, z),
                Point3::new((3.5 - 2.0) / 2.0 * z, (2.5 - 2.0) / 2.0 * z, z),
                Point3::new(0.0, 0.0, -1.0),
            ],
            faces: vec![[0, 1, 2]],
            ..Default::default()
        };
        let caster = RayCaster::new(&mesh).unwrap();
        let p = project_bands(
            &mesh,
            &caster,
            &camera,
            &pose,
            &bip,
            samples,
            lines,
            nb,
            &[1],
        );
        assert_eq!(p.values[0], 0.0);
        assert_eq!(p.values[1], 3.0);
        assert_eq!(p.values[2], 23.0);
        assert!(p.values[3].is_nan(), "behind the camera");
        assert_eq!(p.seen, 3);
    }
}
