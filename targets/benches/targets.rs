//! Whole selection (descriptors, face buffer, rim map, pXRF, Raman, reports, PLY/PNG) on a
//! ~500k-face curved sherd with a 512x512 label image. Run on 2 threads:
//! `RAYON_NUM_THREADS=2 cargo bench -p sherd-targets --bench targets`.

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use sherd_targets::export::{write_plys, write_pngs};
use sherd_targets::facebuffer::{face_buffer, ray_caster};
use sherd_targets::report::{raman_report, write_json, xrf_report, ReportContext};
use sherd_targets::{select_targets, MeshDescriptors, TargetOptions};

fn scene() -> support::Scene {
    let mut s = support::curved_sherd();
    s.mesh = support::thick_sheet(s.surface, 354, s.thickness, s.units_per_cm);
    s.camera = support::camera_above(50.0, 18.0, 512, -5.0);
    s
}

fn run_all(
    scene: &support::Scene,
    labels: &sherd_targets::LabelImage,
    dir: &std::path::Path,
) -> usize {
    let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
    let opts = TargetOptions::default();
    let sel = select_targets(desc, &scene.camera, Some(labels), None, &opts).unwrap();
    let ctx = ReportContext {
        artifact: "bench".into(),
        mesh: "bench.ply".into(),
        silhouette_iou: None,
        camera_source: "json".into(),
        camera: scene.camera.to_json(scene.units_per_cm),
        units_per_cm: scene.units_per_cm,
        standoff_cm: 2.0,
        robot_from_model: None,
    };
    write_json(
        &dir.join("b_xrf_report.json"),
        &xrf_report(&sel, &opts, &ctx),
    )
    .unwrap();
    write_json(
        &dir.join("b_raman_targets.json"),
        &raman_report(&sel, &opts, &ctx),
    )
    .unwrap();
    write_plys(&sel, dir, "b").unwrap();
    write_pngs(&sel, &scene.camera, dir, "b").unwrap();
    sel.xrf.len()
}

fn bench(c: &mut Criterion) {
    let scene = scene();
    let labels = scene.labels();
    let dir = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let n = run_all(&scene, &labels, dir.path());
    eprintln!(
        "one run: {} faces, {} pXRF targets, {:.2} s on {} threads",
        scene.mesh.faces.len(),
        n,
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let desc = MeshDescriptors::compute(&scene.mesh, scene.units_per_cm).unwrap();
    let t = Instant::now();
    let caster = ray_caster(&desc.positions_cm, &desc.faces).unwrap();
    let built = t.elapsed().as_secs_f64();
    let buffer = face_buffer(&caster, &scene.camera).unwrap();
    eprintln!(
        "face buffer: BVH {built:.3} s (of which obvhs build {:.3} s), {}x{} rays {:.3} s",
        caster.build_time().as_secs_f64(),
        buffer.width,
        buffer.height,
        t.elapsed().as_secs_f64() - built
    );
    let mut g = c.benchmark_group("targets");
    g.sample_size(10);
    g.bench_function("whole_500k_faces_512px", |b| {
        b.iter(|| run_all(&scene, &labels, dir.path()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
