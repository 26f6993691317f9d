//! BVH ray casting against brute-force f64 Möller-Trumbore over all triangles, on procedural
//! meshes (with distorted cameras) and on the Stanford bunny (pinhole cameras).

use nalgebra::{Point3, UnitQuaternion, Vector3};
use sherd_raster::raycast::{PerspectiveView, RayCaster, View};
use sherd_raster::{Camera, CameraModelId, Mesh, OrthoCamera, Rigid3};

fn look_at(centre: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Rigid3 {
    Rigid3::look_at(&centre, &target, &up).expect("a view that is not along up")
}

/// f64 Möller-Trumbore: (t, u, v) of a hit with t > 0.
fn moller_trumbore(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    [p0, p1, p2]: [Point3<f64>; 3],
) -> Option<(f64, f64, f64)> {
    let e1 = p1 - p0;
    let e2 = p2 - p0;
    let pvec = d.cross(&e2);
    let det = e1.dot(&pvec);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let tvec = o - p0;
    let u = tvec.dot(&pvec) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qvec = tvec.cross(&e1);
    let v = d.dot(&qvec) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&qvec) * inv;
    (t > 0.0).then_some((t, u, v))
}

fn corners(mesh: &Mesh, f: usize) -> [Point3<f64>; 3] {
    mesh.faces[f].map(|i| mesh.positions[i as usize].cast::<f64>())
}

/// Closest brute-force hit: (face, t, distance of the hit to the nearest face edge in
/// barycentric units).
type Brute = Option<(usize, f64, f64)>;

fn brute_all(mesh: &Mesh, o: &Point3<f64>, d: &Vector3<f64>) -> Brute {
    let mut best: Brute = None;
    for f in 0..mesh.faces.len() {
        if let Some((t, u, v)) = moller_trumbore(o, d, corners(mesh, f)) {
            if best.is_none_or(|b| t < b.1) {
                best = Some((f, t, u.min(v).min(1.0 - u - v)));
            }
        }
    }
    best
}

#[derive(Default, Debug)]
struct Comparison {
    pixels: usize,
    hits: usize,
    /// Disagreements where the brute-force hit lies on a face edge (shared-edge ties).
    ties: usize,
    /// Disagreements that are not ties.
    wrong: usize,
    worst_depth_rel: f64,
}

/// Compares every pixel of the caster's face buffer with the brute-force answers.
fn compare(caster: &RayCaster, view: &impl View, brute: &[Brute]) -> Comparison {
    let buffer = caster.face_buffer(view);
    let mut c = Comparison::default();
    // Edge band: barycentric distance below which f32 traversal may pick the neighbour.
    const EDGE: f64 = 1e-4;
    for (i, b) in brute.iter().enumerate() {
        c.pixels += 1;
        let ours = buffer.face[i];
        match *b {
            None if ours < 0 => {}
            Some((f, t, edge)) => {
                c.hits += 1;
                if ours == f as i32 {
                    let depth = buffer.depth[i] as f64;
                    // Our depth is z in camera frame = t for directions with z_cam = 1.
                    let rel = (depth - t).abs() / t;
                    c.worst_depth_rel = c.worst_depth_rel.max(rel);
                } else if edge < EDGE {
                    c.ties += 1;
                } else {
                    c.wrong += 1;
                }
            }
            None => c.wrong += 1,
        }
    }
    c
}

fn uv_sphere(centre: Point3<f32>, radius: f32, rings: u32, segments: u32, mesh: &mut Mesh) {
    let base = mesh.positions.len() as u32;
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            mesh.positions.push(
                centre
                    + Vector3::new(
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        theta.sin() * phi.sin(),
                    ) * radius,
            );
        }
    }
    for r in 0..rings {
        for s in 0..segments {
            let a = base + r * segments + s;
            let b = base + r * segments + (s + 1) % segments;
            let c = a + segments;
            let d = b + segments;
            // Pole rows produce zero-area faces: kept on purpose (they must never be hit).
            mesh.faces.push([a, c, b]);
            mesh.faces.push([b, c, d]);
        }
    }
}

fn procedural_scene() -> Mesh {
    let mut mesh = Mesh::default();
    uv_sphere(Point3::new(0.0, 0.0, 0.0), 1.0, 12, 16, &mut mesh);
    uv_sphere(Point3::new(1.2, 0.3, 0.8), 0.5, 8, 12, &mut mesh);
    // A ground plane grid under the spheres.
    let base = mesh.positions.len() as u32;
    let n = 8;
    for j in 0..=n {
        for i in 0..=n {
            mesh.positions.push(Point3::new(
                -3.0 + 6.0 * i as f32 / n as f32,
                1.0,
                -3.0 + 6.0 * j as f32 / n as f32,
            ));
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = base + j * (n + 1) + i;
            mesh.faces.push([a, a + 1, a + n + 1]);
            mesh.faces.push([a + 1, a + n + 2, a + n + 1]);
        }
    }
    mesh
}

fn test_cameras() -> Vec<Camera> {
    vec![
        Camera::new(
            CameraModelId::SimplePinhole,
            160,
            120,
            vec![150.0, 80.0, 60.0],
        )
        .unwrap(),
        Camera::new(
            CameraModelId::OpenCv,
            160,
            120,
            vec![140.0, 145.0, 81.0, 59.0, -0.2, 0.05, 0.002, -0.001],
        )
        .unwrap(),
        Camera::new(
            CameraModelId::OpenCvFisheye,
            160,
            120,
            vec![90.0, 90.0, 80.0, 60.0, 0.05, -0.01, 0.0, 0.0],
        )
        .unwrap(),
    ]
}

#[test]
fn raycast_procedural_matches_brute_force() {
    let mesh = procedural_scene();
    let degenerate = mesh.count_degenerate_faces();
    assert!(degenerate > 0, "the scene should include zero-area faces");
    let caster = RayCaster::new(&mesh).unwrap();
    assert_eq!(caster.num_indexed_faces(), mesh.num_faces() - degenerate);
    let up = Vector3::new(0.0, -1.0, 0.0);
    let poses = [
        look_at(Point3::new(0.0, -1.0, -4.0), Point3::origin(), up),
        look_at(Point3::new(3.0, -2.0, 2.5), Point3::new(0.3, 0.2, 0.2), up),
    ];
    // Every camera model from the first pose, the pinhole also from the second.
    let views = test_cameras()
        .into_iter()
        .enumerate()
        .flat_map(|(i, c)| {
            let n = if i == 0 { 2 } else { 1 };
            poses[..n].iter().map(move |p| (c.clone(), *p))
        })
        .collect::<Vec<_>>();
    for (camera, pose) in views {
        {
            let view = PerspectiveView::new(&camera, pose).unwrap();
            let brute: Vec<Brute> = (0..camera.height)
                .flat_map(|r| (0..camera.width).map(move |c| (c, r)))
                .map(|(c, r)| {
                    let (o, d) = view.ray_in_world(c, r);
                    brute_all(&mesh, &o, &d)
                })
                .collect();
            let cmp = compare(&caster, &view, &brute);
            assert!(cmp.hits > cmp.pixels / 4, "{:?} {cmp:?}", camera.model);
            assert_eq!(cmp.wrong, 0, "{:?} {cmp:?}", camera.model);
            assert!(cmp.ties * 200 <= cmp.pixels, "{:?} {cmp:?}", camera.model);
            assert!(cmp.worst_depth_rel < 1e-5, "{:?} {cmp:?}", camera.model);
            // No hit on a degenerate face, ever.
            let faces = caster.face_buffer(&view);
            for &f in faces.face.iter().filter(|&&f| f >= 0) {
                let [a, b, c] = corners(&mesh, f as usize);
                assert!((b - a).cross(&(c - a)).norm() > 0.0);
            }
        }
    }
}

#[test]
fn raycast_any_hit_agrees_with_closest_hit() {
    let mesh = procedural_scene();
    let caster = RayCaster::new(&mesh).unwrap();
    let origin = Point3::new(0.0, -1.0, -4.0);
    let mut hits = 0;
    for i in 0..200 {
        let a = i as f64 * 0.0314;
        let dir = Vector3::new(a.cos() * 0.5, a.sin() * 0.4 + 0.2, 1.0);
        let closest = caster.closest_hit(&origin, &dir, 0.0, f64::INFINITY);
        assert_eq!(
            caster.any_hit(&origin, &dir, 0.0, f64::INFINITY),
            closest.is_some()
        );
        if let Some(h) = closest {
            hits += 1;
            // tmax just short of the closest hit: nothing closer, so no hit at all.
            assert!(
                !caster.any_hit(&origin, &dir, 0.0, h.t * 0.999) || {
                    // unless another face lies in front (impossible for the closest hit)
                    false
                }
            );
            assert!(caster
                .closest_hit(&origin, &dir, 0.0, h.t * 0.999)
                .is_none());
            // The hit point is on the face.
            let [p0, p1, p2] = caster.face_vertices(h.face);
            let from_bary = p0.coords * (1.0 - h.u - h.v) + p1.coords * h.u + p2.coords * h.v;
            let from_t = origin.coords + dir * h.t;
            assert!((from_bary - from_t).norm() < 1e-9);
        }
    }
    assert!(hits > 50);
}

#[test]
fn raycast_depth_of_plane_is_analytic() {
    // A large plane z = 5 in front of a distorted camera at the origin: every pixel's depth
    // must be exactly 5 (z in camera frame), whatever the ray direction.
    let mesh = Mesh {
        positions: vec![
            Point3::new(-100.0, -100.0, 5.0),
            Point3::new(100.0, -100.0, 5.0),
            Point3::new(100.0, 100.0, 5.0),
            Point3::new(-100.0, 100.0, 5.0),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    };
    let caster = RayCaster::new(&mesh).unwrap();
    for camera in test_cameras() {
        let view = PerspectiveView::new(&camera, Rigid3::identity()).unwrap();
        let depth = caster.depth_buffer(&view);
        for &d in &depth.depth {
            assert!((d - 5.0).abs() < 1e-5, "{:?}: depth {d}", camera.model);
        }
    }
    // Orthographic: 0.05 world units per pixel, camera at z = 1 looking along +z.
    let ortho = OrthoCamera::new(
        40,
        30,
        0.05,
        Rigid3 {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::new(0.0, 0.0, -1.0),
        },
    )
    .unwrap();
    let depth = caster.depth_buffer(&ortho);
    assert!(depth.depth.iter().all(|&d| (d - 4.0).abs() < 1e-6));
}

#[test]
fn raycast_orthographic_matches_brute_force() {
    let mesh = procedural_scene();
    let caster = RayCaster::new(&mesh).unwrap();
    let pose = look_at(
        // Off the grid of the ground plane, so that rays do not run along its edges.
        Point3::new(0.5137, -4.0, 0.3291),
        Point3::new(0.5137, 0.0, 0.3291),
        Vector3::new(0.0, 0.0, 1.0),
    );
    let view = OrthoCamera::new(100, 80, 0.04, pose).unwrap();
    let brute: Vec<Brute> = (0..view.height)
        .flat_map(|r| (0..view.width).map(move |c| (c, r)))
        .map(|(c, r)| {
            let (o, d) = view.ray_in_world(c, r);
            brute_all(&mesh, &o, &d)
        })
        .collect();
    let cmp = compare(&caster, &view, &brute);
    assert!(cmp.hits > cmp.pixels / 2, "{cmp:?}");
    assert_eq!(cmp.wrong, 0, "{cmp:?}");
    assert!(cmp.ties * 200 <= cmp.pixels, "{cmp:?}");
    assert!(cmp.worst_depth_rel < 1e-5, "{cmp:?}");
}

fn shared() -> Option<std::path::PathBuf> {
    sherd_testkit::shared("")
}

/// Brute force for pinhole cameras: each triangle only tests the pixels inside its projected
/// bounding box (exact when all corners are in front: a triangle's projection is the convex
/// hull of its projected corners).
fn brute_pinhole(mesh: &Mesh, camera: &Camera, pose: &Rigid3, view: &impl View) -> Vec<Brute> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut best: Vec<Brute> = vec![None; w * h];
    for f in 0..mesh.faces.len() {
        let tri = corners(mesh, f);
        let projected: Vec<_> = tri
            .iter()
            .map(|p| {
                camera
                    .project(&pose.transform_point(p).coords)
                    .expect("in front")
            })
            .collect();
        let lo_x = projected.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        let hi_x = projected
            .iter()
            .map(|p| p.x)
            .fold(f64::NEG_INFINITY, f64::max);
        let lo_y = projected.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let hi_y = projected
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max);
        let c0 = (lo_x - 1.5).floor().max(0.0) as usize;
        let c1 = ((hi_x + 0.5).ceil().max(0.0) as usize).min(w);
        let r0 = (lo_y - 1.5).floor().max(0.0) as usize;
        let r1 = ((hi_y + 0.5).ceil().max(0.0) as usize).min(h);
        for r in r0..r1 {
            for c in c0..c1 {
                let (o, d) = view.ray_in_world(c as u32, r as u32);
                if let Some((t, u, v)) = moller_trumbore(&o, &d, tri) {
                    let slot = &mut best[r * w + c];
                    if slot.is_none_or(|b| t < b.1) {
                        *slot = Some((f, t, u.min(v).min(1.0 - u - v)));
                    }
                }
            }
        }
    }
    best
}

#[test]
fn raycast_bunny_matches_brute_force() {
    let Some(shared) = shared() else { return };
    let mesh = sherd_raster::io::read_mesh(shared.join("data/mesh/bunny/bun_zipper.ply")).unwrap();
    assert_eq!(mesh.num_faces(), 69451);
    let caster = RayCaster::new(&mesh).unwrap();
    let (lo, hi) = mesh.bounds().unwrap();
    let centre = Point3::from((lo.coords + hi.coords).cast::<f64>() / 2.0);
    let up = Vector3::new(0.0, 1.0, 0.0);
    let camera = Camera::new(
        CameraModelId::Pinhole,
        160,
        120,
        vec![230.0, 232.0, 80.0, 60.0],
    )
    .unwrap();
    let mut total = Comparison::default();
    for k in 0..4 {
        let a = k as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
        let eye = centre + Vector3::new(a.cos() * 0.35, 0.08 * (k as f64 - 1.5), a.sin() * 0.35);
        let pose = look_at(eye, centre, up);
        let view = PerspectiveView::new(&camera, pose).unwrap();
        let brute = brute_pinhole(&mesh, &camera, &pose, &view);
        let cmp = compare(&caster, &view, &brute);
        assert!(cmp.hits > cmp.pixels / 5, "view {k}: {cmp:?}");
        assert_eq!(cmp.wrong, 0, "view {k}: {cmp:?}");
        assert!(cmp.worst_depth_rel < 1e-5, "view {k}: {cmp:?}");
        total.pixels += cmp.pixels;
        total.hits += cmp.hits;
        total.ties += cmp.ties;
        total.worst_depth_rel = total.worst_depth_rel.max(cmp.worst_depth_rel);
    }
    eprintln!("bunny vs brute force: {total:?}");
    assert!(total.ties * 200 <= total.hits, "{total:?}");
}
