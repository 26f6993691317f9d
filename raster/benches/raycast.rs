//! Ray casting throughput: a 1920x1080 face buffer of the Stanford bunny and of a ~2M-triangle
//! procedural sphere, on 2 threads (the target machine), plus BVH build times.
//! Throughput is reported in elements (rays) per second.

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{Point3, Vector3};
use sherd_raster::raycast::{PerspectiveView, RayCaster};
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};

fn look_at(centre: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Rigid3 {
    Rigid3::look_at(&centre, &target, &up).expect("a view that is not along up")
}

/// A bumpy UV sphere with `2 * rings * segments` triangles.
fn sphere(rings: u32, segments: u32) -> Mesh {
    let mut mesh = Mesh::default();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let bump = 1.0 + 0.05 * (7.0 * theta).sin() * (11.0 * phi).cos();
            mesh.positions.push(Point3::new(
                bump * theta.sin() * phi.cos(),
                bump * theta.cos(),
                bump * theta.sin() * phi.sin(),
            ));
        }
    }
    for r in 0..rings {
        for s in 0..segments {
            let a = r * segments + s;
            let b = r * segments + (s + 1) % segments;
            mesh.faces.push([a, a + segments, b]);
            mesh.faces.push([b, a + segments, b + segments]);
        }
    }
    mesh
}

fn bench_mesh(c: &mut Criterion, pool: &rayon::ThreadPool, label: &str, mesh: &Mesh, eye: f64) {
    let start = Instant::now();
    let caster = pool.install(|| RayCaster::new(mesh)).expect("valid mesh");
    eprintln!(
        "{label}: {} faces, BVH build {:.3} s (2 threads)",
        mesh.num_faces(),
        start.elapsed().as_secs_f64()
    );
    let (lo, hi) = mesh.bounds().expect("non-empty");
    let centre = Point3::from((lo.coords + hi.coords).cast::<f64>() / 2.0);
    let size = (hi - lo).norm() as f64;
    let camera = Camera::new(
        CameraModelId::Pinhole,
        1920,
        1080,
        vec![1600.0, 1600.0, 960.0, 540.0],
    )
    .expect("valid camera");
    let pose = look_at(
        centre + Vector3::new(0.3, 0.2, 1.0).normalize() * size * eye,
        centre,
        Vector3::new(0.0, 1.0, 0.0),
    );
    let view = PerspectiveView::new(&camera, pose).expect("valid view");
    let covered = pool.install(|| caster.mask(&view, 0)).count();
    eprintln!(
        "{label}: {:.1}% of 1920x1080 pixels hit",
        100.0 * covered as f64 / (1920.0 * 1080.0)
    );

    let mut group = c.benchmark_group(format!("raycast/{label}"));
    group.sample_size(10);
    group.throughput(Throughput::Elements(1920 * 1080));
    group.bench_function("facebuffer_1920x1080_2threads", |b| {
        b.iter(|| pool.install(|| caster.face_buffer(&view)))
    });
    group.finish();

    let mut group = c.benchmark_group(format!("bvh_build/{label}"));
    group.sample_size(10);
    group.bench_function("build_2threads", |b| {
        b.iter(|| pool.install(|| RayCaster::new(mesh)).expect("valid mesh"))
    });
    group.finish();
}

fn raycast(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    let bunny_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/mesh/bunny/bun_zipper.ply"
    );
    match sherd_raster::io::read_mesh(bunny_path) {
        Ok(bunny) => bench_mesh(c, &pool, "bunny", &bunny, 1.0),
        Err(e) => eprintln!("skipping the bunny: {e}"),
    }
    // 2 * 1000 * 1000 = 2M triangles.
    let big = sphere(1000, 1000);
    bench_mesh(c, &pool, "sphere_2m", &big, 1.6);
}

criterion_group!(benches, raycast);
criterion_main!(benches);
