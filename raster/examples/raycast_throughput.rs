//! Face-buffer throughput on a shared machine: renders the bunny at 1920x1080 on a 2-thread
//! pool and reports rays per wall-clock second and per CPU second of the process (Linux
//! /proc/self/stat), so that contention from other processes can be told apart.
//!
//! `cargo run --release -p sherd-raster --example raycast_throughput [MESH] [FRAMES]`

use std::time::Instant;

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use sherd_raster::raycast::{PerspectiveView, RayCaster};
use sherd_raster::{Camera, CameraModelId, Rigid3};

/// User + system CPU seconds of this process (Linux; 100 ticks per second).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).cloned().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../shared/data/mesh/bunny/bun_zipper.ply"
        )
        .into()
    });
    let frames: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
    let mesh = sherd_raster::io::read_mesh(&path)?;
    let caster = pool.install(|| RayCaster::new(&mesh))?;
    println!(
        "{} faces, BVH build {:.3} s",
        mesh.num_faces(),
        caster.build_time().as_secs_f64()
    );
    let (lo, hi) = mesh.bounds().ok_or("empty mesh")?;
    let centre = Point3::from((lo.coords + hi.coords).cast::<f64>() / 2.0);
    let size = (hi - lo).norm() as f64;
    let eye = centre + Vector3::new(0.3, 0.2, 1.0).normalize() * size;
    let z = (centre - eye).normalize();
    let x = Vector3::new(0.0, -1.0, 0.0).cross(&z).normalize();
    let y = z.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let pose = Rigid3 {
        rotation,
        translation: -(rotation * eye.coords),
    };
    let camera = Camera::new(
        CameraModelId::Pinhole,
        1920,
        1080,
        vec![1600.0, 1600.0, 960.0, 540.0],
    )?;
    let view = PerspectiveView::new(&camera, pose)?;
    let _ = pool.install(|| caster.face_buffer(&view)); // warm-up
    let cpu0 = cpu_seconds();
    let start = Instant::now();
    let mut hits = 0;
    for _ in 0..frames {
        hits += pool
            .install(|| caster.face_buffer(&view))
            .face
            .iter()
            .filter(|&&f| f >= 0)
            .count();
    }
    let wall = start.elapsed().as_secs_f64();
    let rays = (frames * 1920 * 1080) as f64;
    println!(
        "{frames} frames, {:.1}% hit: {:.2} Mrays/s wall-clock (2 threads)",
        100.0 * hits as f64 / rays,
        rays / wall / 1e6
    );
    if let (Some(a), Some(b)) = (cpu0, cpu_seconds()) {
        let cpu = b - a;
        println!(
            "CPU {:.2} s over {:.2} s wall ({:.0}% of 2 cores): {:.2} Mrays/s if both cores were ours",
            cpu,
            wall,
            50.0 * cpu / wall,
            rays / (cpu / 2.0) / 1e6
        );
    }
    Ok(())
}
