//! Screened Poisson meshing of analytic closed shapes: a sphere and a torus sampled with exact
//! normals (and with noise). Bars are in grid cells `h` (the padded bounding box over 2^depth).

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use sherd_mvs::mesh::{estimate_normals, reconstruct_surface, MeshOptions, Trim};
use sherd_mvs::PointCloud;

/// Deterministic uniform numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Fibonacci sphere of radius `r`: points and outward normals.
fn sphere(n: usize, r: f64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let rho = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            let dir = Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
            (dir * r, dir)
        })
        .collect()
}

/// Torus around z: major radius `big`, minor `small`, sampled uniformly by area.
fn torus(n: usize, big: f64, small: f64, rng: &mut Lcg) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let (u, v) = (
            rng.next() * std::f64::consts::TAU,
            rng.next() * std::f64::consts::TAU,
        );
        // Area element is proportional to (big + small cos v): rejection sampling.
        if rng.next() * (big + small) > big + small * v.cos() {
            continue;
        }
        let ring = Vector3::new(u.cos(), u.sin(), 0.0);
        let normal = ring * v.cos() + Vector3::z() * v.sin();
        out.push((ring * big + normal * small, normal));
    }
    out
}

fn torus_distance(p: &Vector3<f32>, big: f64, small: f64) -> f64 {
    let p = p.cast::<f64>();
    let q = (p.x.hypot(p.y) - big).hypot(p.z);
    (q - small).abs()
}

fn cloud_of(samples: &[(Vector3<f64>, Vector3<f64>)]) -> PointCloud {
    PointCloud {
        positions: samples
            .iter()
            .map(|(p, _)| Point3::from(p.cast::<f32>()))
            .collect(),
        normals: samples.iter().map(|(_, n)| n.cast::<f32>()).collect(),
        ..PointCloud::default()
    }
}

/// Cell size of the grid the mesher builds for these samples (longest padded side / 2^depth).
fn cell_size(cloud: &PointCloud, options: &MeshOptions) -> f64 {
    let (lo, hi) = cloud.positions.iter().fold(
        (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN)),
        |(lo, hi), p| (lo.inf(&p.coords.cast()), hi.sup(&p.coords.cast())),
    );
    (hi - lo).max() * (1.0 + 2.0 * options.padding) / (1u64 << options.depth) as f64
}

/// Every undirected edge in exactly two faces, used once in each direction (closed, oriented).
fn assert_watertight(faces: &[[u32; 3]]) -> usize {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for f in faces {
        for e in 0..3 {
            *directed.entry((f[e], f[(e + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &n) in &directed {
        assert_eq!(n, 1, "directed edge {a}->{b} used {n} times");
        assert_eq!(
            directed.get(&(b, a)),
            Some(&1),
            "edge {a}-{b} has no opposite half-edge (a hole)"
        );
    }
    directed.len() / 2
}

fn signed_volume(positions: &[Point3<f32>], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| positions[v as usize].coords.cast::<f64>());
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// Points spread over the faces (centroid and corners pulled towards it) for surface distances.
fn surface_samples(positions: &[Point3<f32>], faces: &[[u32; 3]]) -> Vec<Vector3<f32>> {
    let mut out = Vec::new();
    for f in faces {
        let [a, b, c] = f.map(|v| positions[v as usize].coords);
        let g = (a + b + c) / 3.0;
        out.push(g);
        for q in [a, b, c] {
            out.push(g + (q - g) * 0.7);
        }
    }
    out
}

#[test]
fn sphere_is_watertight_and_close_to_the_truth() {
    let radius = 1.0;
    let cloud = cloud_of(&sphere(20_000, radius));
    let options = MeshOptions {
        depth: 6,
        trim: Trim::None,
        ..MeshOptions::default()
    };
    let h = cell_size(&cloud, &options);
    let mesh = reconstruct_surface(&cloud, &options).unwrap();
    mesh.validate().unwrap();
    let edges = assert_watertight(&mesh.faces);
    // A sphere: Euler characteristic 2 (one closed component of genus 0).
    let euler = mesh.num_vertices() as i64 - edges as i64 + mesh.num_faces() as i64;
    assert_eq!(euler, 2);
    // Faces point outwards: positive volume, close to the ball's.
    let volume = signed_volume(&mesh.positions, &mesh.faces);
    let truth = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    assert!(
        (volume - truth).abs() < 0.03 * truth,
        "volume {volume} vs {truth}"
    );
    // Mesh -> truth: every surface sample within h / 10 of the sphere (measured 0.04 h).
    let d: Vec<f64> = surface_samples(&mesh.positions, &mesh.faces)
        .iter()
        .map(|p| (p.cast::<f64>().norm() - radius).abs())
        .collect();
    let max = d.iter().cloned().fold(0.0, f64::max);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    eprintln!(
        "sphere: h {h:.4}, max {:.3} h, mean {:.3} h",
        max / h,
        mean / h
    );
    assert!(
        max < 0.1 * h && mean < 0.02 * h,
        "max {max} mean {mean} h {h}"
    );
    // Truth -> mesh: every truth sample has a mesh vertex within one cell (no missing parts).
    let vertices: Vec<Point3<f32>> = mesh.positions.clone();
    let truth_points: Vec<Point3<f32>> = sphere(2_000, radius)
        .iter()
        .map(|(p, _)| Point3::from(p.cast::<f32>()))
        .collect();
    let back = sherd_mvs::nearest_distances(&truth_points, &vertices).unwrap();
    let worst = back.iter().cloned().fold(0.0, f64::max);
    assert!(worst < h, "truth point {worst} from the mesh (h {h})");
}

#[test]
fn noisy_torus_keeps_its_genus_and_shape() {
    let (big, small) = (1.0, 0.35);
    let mut rng = Lcg(7);
    let options = MeshOptions {
        depth: 6,
        trim: Trim::None,
        ..MeshOptions::default()
    };
    let clean = torus(30_000, big, small, &mut rng);
    let h = 2.0 * (big + small) * (1.0 + 2.0 * options.padding) / 64.0;
    // Position noise of 0.3 cells along any direction, normals tilted by about 10 degrees.
    let noisy: Vec<(Vector3<f64>, Vector3<f64>)> = clean
        .iter()
        .map(|(p, n)| {
            let dp = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * 0.3 * h;
            let dn = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * 0.1;
            (p + dp, (n + dn).normalize())
        })
        .collect();
    for (name, samples, bar_max, bar_mean) in [
        // Measured: clean 0.05 / 0.01 h, noisy 0.26 / 0.04 h (max / mean).
        ("clean", &clean, 0.15, 0.03),
        ("noisy", &noisy, 0.5, 0.1),
    ] {
        let cloud = cloud_of(samples);
        let mesh = reconstruct_surface(&cloud, &options).unwrap();
        let edges = assert_watertight(&mesh.faces);
        let euler = mesh.num_vertices() as i64 - edges as i64 + mesh.num_faces() as i64;
        assert_eq!(euler, 0, "{name}: a torus has Euler characteristic 0");
        let d: Vec<f64> = surface_samples(&mesh.positions, &mesh.faces)
            .iter()
            .map(|p| torus_distance(p, big, small))
            .collect();
        let max = d.iter().cloned().fold(0.0, f64::max);
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        eprintln!("torus {name}: max {:.3} h, mean {:.3} h", max / h, mean / h);
        assert!(
            max < bar_max * h && mean < bar_mean * h,
            "{name}: max {:.3} h, mean {:.3} h",
            max / h,
            mean / h
        );
    }
}

#[test]
fn trimming_removes_the_closure_of_an_open_surface() {
    // A hemisphere (z > 0): Poisson closes it; trimming by distance removes the closing cap.
    let samples: Vec<_> = sphere(20_000, 1.0)
        .into_iter()
        .filter(|(p, _)| p.z > 0.0)
        .collect();
    let cloud = cloud_of(&samples);
    let options = MeshOptions {
        depth: 6,
        trim: Trim::Distance { max_cells: 1.5 },
        ..MeshOptions::default()
    };
    let h = cell_size(&cloud, &options);
    let mesh = reconstruct_surface(&cloud, &options).unwrap();
    assert!(mesh.num_faces() > 0);
    let lowest = mesh.positions.iter().map(|p| p.z).fold(f32::MAX, f32::min) as f64;
    assert!(
        lowest > -2.0 * h,
        "the cap below the rim survived (z {lowest})"
    );
    // The kept part is the hemisphere.
    let worst = surface_samples(&mesh.positions, &mesh.faces)
        .iter()
        .filter(|p| p.z as f64 > 2.0 * h)
        .map(|p| (p.cast::<f64>().norm() - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.3 * h, "{worst} vs h {h}");
    // Untrimmed, the same input gives a surface reaching well below the rim (it may end on the
    // grid's boundary: open input has no closed level set).
    let closed = reconstruct_surface(
        &cloud,
        &MeshOptions {
            trim: Trim::None,
            ..options.clone()
        },
    )
    .unwrap();
    let lowest = closed
        .positions
        .iter()
        .map(|p| p.z)
        .fold(f32::MAX, f32::min) as f64;
    assert!(lowest < -2.0 * h);
}

#[test]
fn estimated_normals_mesh_like_exact_ones() {
    let mut cloud = cloud_of(&sphere(8_000, 1.0));
    let exact = cloud.normals.clone();
    cloud.normals.clear();
    // Cameras on a larger sphere around the object: normals face them (outwards).
    let cameras: Vec<Vector3<f64>> = sphere(12, 4.0).into_iter().map(|(p, _)| p).collect();
    estimate_normals(&mut cloud, 12, &cameras).unwrap();
    let worst = cloud
        .normals
        .iter()
        .zip(&exact)
        .map(|(a, b)| a.dot(b))
        .fold(1.0f32, f32::min);
    assert!(worst > 0.99, "worst cosine {worst}");
    let mesh = reconstruct_surface(
        &cloud,
        &MeshOptions {
            depth: 5,
            trim: Trim::None,
            ..MeshOptions::default()
        },
    )
    .unwrap();
    assert!(signed_volume(&mesh.positions, &mesh.faces) > 3.5);
}

#[test]
fn colours_come_from_the_nearest_sample() {
    let samples = sphere(5_000, 1.0);
    let mut cloud = cloud_of(&samples);
    // Red above the equator, blue below.
    cloud.colors = samples
        .iter()
        .map(|(p, _)| {
            if p.z > 0.0 {
                [255, 0, 0, 255]
            } else {
                [0, 0, 255, 255]
            }
        })
        .collect();
    let mesh = reconstruct_surface(
        &cloud,
        &MeshOptions {
            depth: 5,
            ..MeshOptions::default()
        },
    )
    .unwrap();
    assert_eq!(mesh.colors.len(), mesh.num_vertices());
    for (p, c) in mesh.positions.iter().zip(&mesh.colors) {
        if p.z.abs() > 0.1 {
            assert_eq!(c[0] == 255, p.z > 0.0, "vertex {p:?} colour {c:?}");
        }
    }
}

#[test]
fn bad_clouds_are_clear_errors() {
    let options = MeshOptions::default();
    let empty = PointCloud::default();
    assert!(reconstruct_surface(&empty, &options).is_err());
    let mut no_normals = cloud_of(&sphere(100, 1.0));
    no_normals.normals.clear();
    let err = reconstruct_surface(&no_normals, &options)
        .unwrap_err()
        .to_string();
    assert!(err.contains("normals"), "{err}");
    let mut nan = cloud_of(&sphere(100, 1.0));
    nan.positions[3].x = f32::NAN;
    let err = reconstruct_surface(&nan, &options).unwrap_err().to_string();
    assert!(err.contains("point 3"), "{err}");
    let bad_depth = MeshOptions {
        depth: 30,
        ..MeshOptions::default()
    };
    assert!(reconstruct_surface(&cloud_of(&sphere(100, 1.0)), &bad_depth).is_err());
    let mut cloud = cloud_of(&sphere(100, 1.0));
    assert!(estimate_normals(&mut cloud, 2, &[]).is_err());
}

#[test]
fn estimated_normals_face_the_cameras_that_see_them() {
    // A flat grid of points at z = 0; the first half is seen by a camera above, the second half
    // by a camera below, and a nearest-camera fallback for points without views.
    let positions: Vec<Point3<f32>> = (0..400)
        .map(|i| Point3::new((i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 0.0))
        .collect();
    let n = positions.len();
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for i in 0..n {
        indices.push(if i < n / 2 { 0 } else { 1 });
        offsets.push(indices.len() as u32);
    }
    let mut cloud = PointCloud {
        positions,
        views: Some(sherd_mvs::PointViews {
            offsets,
            indices,
            weights: Vec::new(),
        }),
        ..PointCloud::default()
    };
    let cameras = [Vector3::new(0.5, 0.5, 5.0), Vector3::new(0.5, 0.5, -5.0)];
    estimate_normals(&mut cloud, 8, &cameras).unwrap();
    for (i, normal) in cloud.normals.iter().enumerate() {
        let expected = if i < n / 2 { 1.0 } else { -1.0 };
        assert!((normal.z - expected).abs() < 1e-4, "point {i}: {normal:?}");
    }
    // A view index beyond the camera list is an error, not a panic.
    let mut bad = cloud.clone();
    assert!(estimate_normals(&mut bad, 8, &cameras[..1]).is_err());
    // Without view lists: the nearest camera (the one above for every point).
    cloud.views = None;
    estimate_normals(&mut cloud, 8, &cameras[..1]).unwrap();
    assert!(cloud.normals.iter().all(|n| n.z > 0.999));
}

/// Uniform random points on the unit sphere with outward normals, kept where `keep` says.
fn random_sphere(
    n: usize,
    rng: &mut Lcg,
    keep: impl Fn(&Vector3<f64>) -> bool,
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let v = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss());
        let dir = v / v.norm().max(1e-300);
        if keep(&dir) {
            out.push((dir, dir));
        }
    }
    out
}

#[test]
fn adaptive_trim_keeps_a_sparsely_sampled_part() {
    // A unit sphere sampled densely above the equator (about 0.5 cells apart) and sparsely
    // below (about 4 cells apart, as the less textured parts of a fused cloud): a trim distance
    // fixed in cells cuts holes between the sparse samples, one relative to the local spacing
    // does not, and still removes nothing but what no sample supports.
    let mut rng = Lcg(11);
    let mut samples = random_sphere(17_000, &mut rng, |d| d.z > 0.0);
    samples.extend(random_sphere(350, &mut rng, |d| d.z <= 0.0));
    let cloud = cloud_of(&samples);
    let adaptive = MeshOptions {
        depth: 6,
        ..MeshOptions::default()
    };
    assert!(adaptive.trim_spacings > 0.0, "the default trim is adaptive");
    let fixed = MeshOptions {
        trim_spacings: 0.0,
        ..adaptive.clone()
    };
    let h = cell_size(&cloud, &adaptive);
    // Truth points on each half; a truth point is covered when a mesh surface sample lies
    // within one cell of it.
    let truth = |upper: bool, rng: &mut Lcg| -> Vec<Point3<f32>> {
        random_sphere(3_000, rng, |d| (d.z > 0.05) == upper && d.z.abs() > 0.05)
            .iter()
            .map(|(p, _)| Point3::from(p.cast::<f32>()))
            .collect()
    };
    let (upper, lower) = (truth(true, &mut rng), truth(false, &mut rng));
    let coverage = |options: &MeshOptions| -> (f64, f64, f64) {
        let mesh = reconstruct_surface(&cloud, options).unwrap();
        mesh.validate().unwrap();
        let on_mesh: Vec<Point3<f32>> = surface_samples(&mesh.positions, &mesh.faces)
            .into_iter()
            .map(Point3::from)
            .collect();
        let share = |truth: &[Point3<f32>]| {
            let d = sherd_mvs::nearest_distances(truth, &on_mesh).unwrap();
            d.iter().filter(|&&d| d < h).count() as f64 / d.len() as f64
        };
        // Mesh -> truth: the farthest surface sample from the sphere, in cells.
        let worst = on_mesh
            .iter()
            .map(|p| (p.coords.cast::<f64>().norm() - 1.0).abs())
            .fold(0.0, f64::max);
        (share(&upper), share(&lower), worst / h)
    };
    let (fixed_upper, fixed_lower, fixed_worst) = coverage(&fixed);
    let (upper_share, lower_share, worst) = coverage(&adaptive);
    eprintln!(
        "h {h:.4}; fixed 2-cell trim: dense half {:.1} %, sparse half {:.1} %, worst {fixed_worst:.2} h; \
         adaptive: dense {:.1} %, sparse {:.1} %, worst {worst:.2} h",
        100.0 * fixed_upper,
        100.0 * fixed_lower,
        100.0 * upper_share,
        100.0 * lower_share
    );
    // Measured: fixed 100 % / 68.0 % (78.8 % keeping the small components it cuts loose),
    // adaptive 100 % / 98.4 % (dense / sparse half), both 0.42 h off the sphere at worst.
    assert!(fixed_upper > 0.99 && upper_share > 0.99);
    assert!(
        fixed_lower < 0.9,
        "the fixed trim was expected to cut holes"
    );
    assert!(lower_share > 0.97, "sparse half covered {lower_share}");
    assert!(worst < 1.0, "a surface sample {worst} cells off the sphere");
}

/// Meshing stopped through its control in the solve or before the extraction returns
/// `Cancelled` and no mesh; uncancelled, the controlled call gives the plain call's mesh.
#[test]
fn meshing_stops_when_cancelled() {
    use sherd_io::Control;
    use sherd_mvs::mesh::reconstruct_surface_controlled;
    use sherd_mvs::MvsError;

    let cloud = cloud_of(&sphere(5_000, 1.0));
    let options = MeshOptions {
        depth: 5,
        trim: Trim::None,
        ..MeshOptions::default()
    };
    for (step, after) in [("solve", 2), ("extract", 0)] {
        let (control, at) = Control::cancel_when(move |p| p.step == step && p.done >= after);
        let result = reconstruct_surface_controlled(&cloud, &options, &control);
        assert!(
            matches!(result, Err(MvsError::Cancelled(_))),
            "{step}: not cancelled"
        );
        assert!(at.get().is_some(), "{step}: never reached");
    }
    let plain = reconstruct_surface(&cloud, &options).unwrap();
    let (controlled, _) =
        reconstruct_surface_controlled(&cloud, &options, &Control::default()).unwrap();
    assert_eq!(plain.faces, controlled.faces);
    assert_eq!(plain.positions, controlled.positions);
}
