//! Pictures for the report: a mesh ray cast with our BVH caster, or a point cloud splatted,
//! from views on an orbit around the object.

use image::RgbImage;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};

/// Horizontal field of view of the report pictures.
const FOV_DEG: f64 = 40.0;

/// A pinhole camera of `size x size` pixels and its pose.
pub struct OrbitView {
    /// A pinhole camera of `size x size` pixels.
    pub camera: Camera,
    /// The view's pose: `cam_from_world` maps model (world) points into the camera frame.
    pub cam_from_world: Rigid3,
}

/// `n` views around `centre` at a distance that frames a sphere of `radius`: the first looks
/// from `first_dir` (unit, centre to eye), the others turn about `up`.
pub fn orbit_views(
    centre: Point3<f64>,
    radius: f64,
    first_dir: Vector3<f64>,
    up: Vector3<f64>,
    n: usize,
    size: u32,
) -> Vec<OrbitView> {
    let half = (FOV_DEG / 2.0).to_radians();
    let distance = radius.max(1e-9) / half.sin() * 1.05;
    let f = size as f64 / 2.0 / half.tan();
    let camera = Camera {
        model: CameraModelId::Pinhole,
        width: size,
        height: size,
        params: vec![f, f, size as f64 / 2.0, size as f64 / 2.0],
    };
    let up = up.try_normalize(1e-12).unwrap_or_else(Vector3::y);
    (0..n.max(1))
        .map(|i| {
            let angle = i as f64 / n.max(1) as f64 * std::f64::consts::TAU;
            let turn = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(up), angle);
            let eye = centre + turn * first_dir * distance;
            OrbitView {
                camera: camera.clone(),
                cam_from_world: look_at(&eye, &centre, &up),
            }
        })
        .collect()
}

/// cam_from_world of a camera at `eye` looking at `target`; a view along `up` takes the world x
/// axis as its up instead, and a degenerate one (`eye` on `target`) the identity.
fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Rigid3 {
    Rigid3::look_at(eye, target, up)
        .or_else(|| Rigid3::look_at(eye, target, &Vector3::x()))
        .unwrap_or_default()
}

/// Centre (median per axis) and radius (90th percentile distance) of points: robust to the
/// stray points of a dense cloud.
pub fn extent(points: &[Point3<f32>]) -> Option<(Point3<f64>, f64)> {
    if points.is_empty() {
        return None;
    }
    let median = |axis: usize| {
        let mut v: Vec<f32> = points.iter().map(|p| p[axis]).collect();
        let mid = v.len() / 2;
        v.select_nth_unstable_by(mid, f32::total_cmp);
        v[mid] as f64
    };
    let centre = Point3::new(median(0), median(1), median(2));
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| (p.cast::<f64>() - centre).norm())
        .collect();
    let k = (d.len() * 9 / 10).min(d.len() - 1);
    d.select_nth_unstable_by(k, f64::total_cmp);
    Some((centre, d[k].max(1e-9)))
}

/// Ray casts the mesh: its colour (texture, vertex colours or grey) shaded by the angle to the
/// view ray; background white.
pub fn render_mesh(mesh: &Mesh, caster: &RayCaster, view: &OrbitView) -> RgbImage {
    let (w, h) = (view.camera.width, view.camera.height);
    let p = &view.camera.params;
    let world_from_cam = view.cam_from_world.inverse();
    let origin = Point3::from(world_from_cam.translation);
    let mut pixels = vec![255u8; (w * h * 3) as usize];
    pixels
        .par_chunks_mut((w * 3) as usize)
        .enumerate()
        .for_each(|(row, line)| {
            for col in 0..w as usize {
                let ray_in_cam = Vector3::new(
                    (col as f64 + 0.5 - p[2]) / p[0],
                    (row as f64 + 0.5 - p[3]) / p[1],
                    1.0,
                );
                let dir = world_from_cam.rotation * ray_in_cam;
                let Some(hit) = caster.closest_hit(&origin, &dir, 1e-6, f64::INFINITY) else {
                    continue;
                };
                let n = caster.shading_normal(&hit);
                let shade = 0.25 + 0.75 * (n.dot(&dir.normalize())).abs();
                let base = base_colour(mesh, &hit);
                for c in 0..3 {
                    line[col * 3 + c] = (base[c] as f64 * shade).round().clamp(0.0, 255.0) as u8;
                }
            }
        });
    RgbImage::from_raw(w, h, pixels).unwrap_or_else(|| RgbImage::new(w, h))
}

fn base_colour(mesh: &Mesh, hit: &sherd_raster::raycast::Hit) -> [u8; 3] {
    let Some(face) = mesh.faces.get(hit.face as usize) else {
        return [200; 3];
    };
    let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
    if let (Some(tex), true) = (&mesh.texture, mesh.uvs.len() == mesh.positions.len()) {
        let mut uv = [0f64; 2];
        for (k, &vi) in face.iter().enumerate() {
            let t = mesh.uvs[vi as usize];
            uv[0] += w[k] * t.x as f64;
            uv[1] += w[k] * t.y as f64;
        }
        // glTF convention: v = 0 is the top row of the image.
        let x = ((uv[0].fract() + 1.0).fract() * tex.width as f64) as u32;
        let y = ((uv[1].fract() + 1.0).fract() * tex.height as f64) as u32;
        let i = ((y.min(tex.height - 1) * tex.width + x.min(tex.width - 1)) * 4) as usize;
        if let Some(px) = tex.rgba.get(i..i + 3) {
            return [px[0], px[1], px[2]];
        }
    }
    if mesh.colors.len() == mesh.positions.len() {
        let mut c = [0f64; 3];
        for (k, &vi) in face.iter().enumerate() {
            let col = mesh.colors[vi as usize];
            for ch in 0..3 {
                c[ch] += w[k] * col[ch] as f64;
            }
        }
        return c.map(|v| v.round().clamp(0.0, 255.0) as u8);
    }
    [200; 3]
}

/// Splats coloured points (2x2 pixels, nearest wins); background white.
pub fn render_points(points: &[Point3<f32>], colours: &[[u8; 4]], view: &OrbitView) -> RgbImage {
    let (w, h) = (view.camera.width as usize, view.camera.height as usize);
    let p = &view.camera.params;
    let mut depth = vec![f64::INFINITY; w * h];
    let mut img = RgbImage::from_pixel(w as u32, h as u32, image::Rgb([255, 255, 255]));
    for (i, pt) in points.iter().enumerate() {
        let pc = view.cam_from_world.transform_point(&pt.cast::<f64>());
        if pc.z <= 1e-9 {
            continue;
        }
        let u = p[0] * pc.x / pc.z + p[2];
        let v = p[1] * pc.y / pc.z + p[3];
        let colour = colours.get(i).map_or([90, 90, 90], |c| [c[0], c[1], c[2]]);
        for dy in 0..2 {
            for dx in 0..2 {
                let (x, y) = (u.floor() as i64 + dx, v.floor() as i64 + dy);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let k = y as usize * w + x as usize;
                if pc.z < depth[k] {
                    depth[k] = pc.z;
                    img.put_pixel(x as u32, y as u32, image::Rgb(colour));
                }
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_views_look_at_the_centre_and_frame_the_sphere() {
        let centre = Point3::new(1.0, 2.0, 3.0);
        let views = orbit_views(centre, 0.5, Vector3::x(), Vector3::z(), 4, 100);
        assert_eq!(views.len(), 4);
        for v in &views {
            let c = v.cam_from_world.transform_point(&centre);
            assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9 && c.z > 0.0, "{c:?}");
            // A point on the sphere's edge, perpendicular to the axis, projects inside.
            let world_from_cam = v.cam_from_world.inverse();
            let side = world_from_cam.rotation * Vector3::x() * 0.5;
            let e = v.cam_from_world.transform_point(&(centre + side));
            let u = v.camera.params[0] * e.x / e.z + 50.0;
            assert!(u > 50.0 && u < 100.0, "{u}");
            // World up projects upwards (negative image y).
            let up = v.cam_from_world.transform_vector(&Vector3::z());
            assert!(up.y < 0.0);
        }
    }

    #[test]
    fn a_mesh_square_renders_where_it_projects() {
        let mesh = Mesh {
            positions: vec![
                Point3::new(-1.0, -1.0, 0.0),
                Point3::new(1.0, -1.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
                Point3::new(-1.0, 1.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        };
        let caster = RayCaster::new(&mesh).unwrap();
        let view = &orbit_views(Point3::origin(), 3.0, Vector3::z(), Vector3::y(), 1, 64)[0];
        let img = render_mesh(&mesh, &caster, view);
        // Looking straight at it: the centre is lit grey, the corners are background.
        assert_eq!(img.get_pixel(32, 32).0, [200, 200, 200]);
        assert_eq!(img.get_pixel(0, 0).0, [255, 255, 255]);
        let dots = render_points(&mesh.positions, &[], view);
        let dark = dots.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert_eq!(dark, 16, "4 points x 2x2 pixels");
    }
}
