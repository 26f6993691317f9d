//! Mesh I/O speed on real files. Bar: the OpenMVS dense cloud of Sceaux castle
//! (scene_dense.ply, 340,670 points, 24 MB, with per-point view lists) reads in under 0.2 s.
//!
//! Run: `cargo bench -p sherd-raster --bench io`. Skips (prints why) when ../shared is absent.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use sherd_raster::io::{read_ply, read_point_cloud, write_ply, PlyFormat};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn bench_io(c: &mut Criterion) {
    let Some(shared) = shared() else {
        eprintln!("skipping io benchmarks: ../shared is absent");
        return;
    };
    let dir = shared.join("oracles/sceaux_castle/openmvs-2.3.0");
    let cloud_path = dir.join("scene_dense.ply");
    let mesh_path = dir.join("scene_dense_mesh.ply");
    let mut group = c.benchmark_group("ply");
    group.sample_size(10);
    group.bench_function("read_point_cloud scene_dense.ply (340k points)", |b| {
        b.iter(|| read_point_cloud(&cloud_path).map(|c| c.len()))
    });
    group.bench_function("read_ply scene_dense_mesh.ply (256k faces)", |b| {
        b.iter(|| read_ply(&mesh_path).map(|m| m.num_faces()))
    });
    if let (Ok(mesh), Ok(tmp)) = (read_ply(&mesh_path), tempfile::tempdir()) {
        let out = tmp.path().join("out.ply");
        group.bench_function("write_ply binary scene_dense_mesh", |b| {
            b.iter(|| write_ply(&out, &mesh, PlyFormat::BinaryLittleEndian))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_io);
criterion_main!(benches);
