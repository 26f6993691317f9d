//! Photometric mesh refinement on a synthetic sherd: the true mesh pushed off along its normals
//! comes back towards the truth; the true mesh stays where it is; cancellation; bad input.

use nalgebra::{Matrix3, Vector3};
use sherd_io::Control;
use sherd_mvs::refine::{refine_mesh, refine_mesh_controlled, RefineOptions};
use sherd_mvs::{MemoryImages, MvsError, Pinhole, Scene, View, ViewImage};
use sherd_raster::Mesh;
use sherd_synth::surface::SurfaceDistance;
use sherd_synth::{SceneSpec, SynthView, SyntheticScene};

fn spec() -> SceneSpec {
    let mut s = SceneSpec::turntable_default();
    s.turntable.elevations = 3;
    s.turntable.azimuths = 8;
    s.turntable.min_elevation_deg = -40.0;
    s.turntable.max_elevation_deg = 40.0;
    s.turntable.camera.width = 320;
    s.turntable.camera.height = 240;
    s.turntable.camera.focal_px = 160.0 / 25f64.to_radians().tan();
    s.texture.width = 512;
    s.texture.height = 512;
    s.render.noise_sigma = 2.0;
    s
}

fn mvs_view(v: &SynthView) -> View {
    let p = &v.camera.params;
    View {
        name: v.name.clone(),
        camera: Pinhole {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
            width: v.camera.width,
            height: v.camera.height,
        },
        rotation_cam_from_world: Matrix3::from(v.cam_from_world.rotation.to_rotation_matrix()),
        translation_cam_from_world: v.cam_from_world.translation,
    }
}

fn inputs(scene: &SyntheticScene) -> (Scene, Vec<ViewImage>) {
    let views = scene.views.iter().map(mvs_view).collect();
    let images = scene
        .images
        .iter()
        .map(|img| {
            ViewImage::from_rgb(
                img.width(),
                img.height(),
                img.pixels().map(|p| p.0).collect(),
            )
        })
        .collect();
    (
        Scene {
            views,
            points: Vec::new(),
        },
        images,
    )
}

fn normals(mesh: &Mesh) -> Vec<Vector3<f64>> {
    let mut n = vec![Vector3::zeros(); mesh.positions.len()];
    for f in &mesh.faces {
        let [a, b, c] = f.map(|v| mesh.positions[v as usize].coords.cast::<f64>());
        let fnrm = (b - a).cross(&(c - a));
        for &v in f {
            n[v as usize] += fnrm;
        }
    }
    n.iter().map(|v| v.normalize()).collect()
}

/// The truth pushed along its normals: mostly outwards by up to `amplitude`, smoothly varying,
/// with a deterministic per-vertex jitter (smoothing alone cannot undo the outward part).
fn perturbed(truth: &Mesh, amplitude: f64) -> Mesh {
    let mut mesh = truth.clone();
    for (i, (p, n)) in mesh.positions.iter_mut().zip(normals(truth)).enumerate() {
        let q = p.coords.cast::<f64>();
        let smooth = 0.7 + 0.3 * (40.0 * q.x).sin() * (40.0 * q.y).cos();
        let jitter = (((i as u64).wrapping_mul(2654435761) % 1000) as f64 / 1000.0 - 0.5) * 0.4;
        *p += (n * amplitude * (smooth + jitter)).cast::<f32>();
    }
    mesh
}

/// Mean distance of the vertices seen by the cameras' rings (not the underside's) to the truth.
fn mean_distance(mesh: &Mesh, truth: &SurfaceDistance) -> f64 {
    let d: Vec<f64> = mesh
        .positions
        .iter()
        .map(|p| truth.distance(&p.cast::<f64>()))
        .collect();
    d.iter().sum::<f64>() / d.len() as f64
}

fn fast_options() -> RefineOptions {
    // Two scales, more trusting than the defaults (which are tuned to real meshes that are
    // already close): this perturbation is 1.7 px.
    RefineOptions {
        scales: 2,
        iterations: 3,
        patch_radius: 3,
        damping: 0.5,
        min_score: 0.3,
        ..RefineOptions::default()
    }
}

#[test]
fn refinement_brings_a_perturbed_mesh_back_and_leaves_the_truth_alone() {
    let synthetic = SyntheticScene::generate(&spec()).unwrap();
    let truth = &synthetic.mesh;
    let (scene, images) = inputs(&synthetic);
    let surface = SurfaceDistance::new(truth, 0.002).unwrap();
    // One pixel at the object's distance is about 0.3 / 343 = 0.9e-3.
    let amplitude = 1.5e-3;
    let noisy = perturbed(truth, amplitude);
    let before = mean_distance(&noisy, &surface);
    let (refined, report) = refine_mesh(&noisy, &scene, &images, &fast_options()).unwrap();
    let after = mean_distance(&refined, &surface);
    eprintln!(
        "perturbed {before:.3e} -> refined {after:.3e}; {:?}",
        report.iterations
    );
    assert_eq!(refined.faces, noisy.faces);
    assert!(report.note.is_none());
    assert!(
        after < 0.4 * before,
        "mean distance {before:.3e} -> {after:.3e}"
    );
    // Photo-consistency rises from the first iteration to the last.
    let first = report.iterations.first().unwrap().mean_score;
    let last = report.iterations.last().unwrap().mean_score;
    assert!(last > first + 0.05, "mean NCC {first:.3} -> {last:.3}");

    let exact = mean_distance(truth, &surface);
    let (kept, _) = refine_mesh(truth, &scene, &images, &fast_options()).unwrap();
    let kept_distance = mean_distance(&kept, &surface);
    eprintln!("exact {exact:.3e} -> {kept_distance:.3e}");
    // The truth drifts by about 0.15 px on average (1.3e-4 measured; the same floor as the
    // refined mesh's, with or without smoothing: the score's own bias on this curved, shaded
    // surface), far below the perturbation the refinement removes.
    assert!(
        kept_distance < 2e-4 && kept_distance < 0.2 * before,
        "the true mesh moved by {kept_distance:.3e} on average"
    );
}

#[test]
fn refinement_stops_when_cancelled() {
    let mut s = SceneSpec::tiny();
    s.render.noise_sigma = 0.0;
    let synthetic = SyntheticScene::generate(&s).unwrap();
    let (scene, images) = inputs(&synthetic);
    let (control, when) =
        Control::cancel_when(|p| p.stage == "refine" && p.step.starts_with("level"));
    let result = refine_mesh_controlled(
        &synthetic.mesh,
        &scene,
        &MemoryImages(&images),
        &fast_options(),
        &control,
    );
    assert!(matches!(result, Err(MvsError::Cancelled(_))), "{result:?}");
    assert!(when.get().unwrap().elapsed().as_secs_f64() < 5.0);
}

#[test]
fn a_mesh_no_view_sees_comes_back_unchanged_with_a_note_and_bad_meshes_are_errors() {
    let synthetic = SyntheticScene::generate(&SceneSpec::tiny()).unwrap();
    let (scene, images) = inputs(&synthetic);
    // Far behind every camera's back: no vertex projects into two views.
    let mut away = synthetic.mesh.clone();
    for p in &mut away.positions {
        p.z += 100.0;
        p.x += 100.0;
    }
    let (out, report) = refine_mesh(&away, &scene, &images, &fast_options()).unwrap();
    assert_eq!(out.positions, away.positions);
    assert!(report.note.as_deref().unwrap().contains("no vertex"));

    let mut broken = synthetic.mesh.clone();
    broken.positions[0].x = f32::NAN;
    assert!(matches!(
        refine_mesh(&broken, &scene, &images, &fast_options()),
        Err(MvsError::InvalidScene(_))
    ));
    let empty = Mesh::default();
    assert!(refine_mesh(&empty, &scene, &images, &fast_options()).is_err());
    assert!(refine_mesh(&synthetic.mesh, &scene, &images[1..], &fast_options()).is_err());
    let bad = RefineOptions {
        damping: 0.0,
        ..RefineOptions::default()
    };
    assert!(matches!(
        refine_mesh(&synthetic.mesh, &scene, &images, &bad),
        Err(MvsError::InvalidOption(_))
    ));
}
