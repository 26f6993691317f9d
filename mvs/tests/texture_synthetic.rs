//! Texturing on a synthetic sherd: texture the true mesh from renders with known cameras,
//! re-render the result from held-out views with the same renderer and compare with the true
//! renders; seams must not stand out, with or without exposure differences between the photos.

use nalgebra::Matrix3;
use sherd_mvs::texture::{texture_mesh_with_report, TextureOptions, TextureReport};
use sherd_mvs::{Pinhole, Scene, View, ViewImage};
use sherd_raster::raycast::RayCaster;
use sherd_raster::Mesh;
use sherd_synth::{turntable_views, RenderOptions, Renderer, SceneSpec, SynthView, SyntheticScene};

/// Albedo only (no shading, no noise): a correct texture re-renders to the true image.
fn albedo_render() -> RenderOptions {
    RenderOptions {
        ambient: 1.0,
        diffuse: 0.0,
        ..RenderOptions::default()
    }
}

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
    s.render = albedo_render();
    s
}

/// Views between the ones the texture is made from.
fn held_out(spec: &SceneSpec) -> Vec<SynthView> {
    let mut t = spec.turntable.clone();
    t.elevations = 2;
    t.azimuths = 3;
    t.min_elevation_deg = -20.0;
    t.max_elevation_deg = 20.0;
    t.azimuth_offset_deg = 22.5;
    turntable_views(&t).unwrap()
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

fn inputs(scene: &SyntheticScene, gains: &[f32]) -> (Scene, Vec<ViewImage>) {
    let views = scene.views.iter().map(mvs_view).collect();
    let images = scene
        .images
        .iter()
        .zip(gains)
        .map(|(img, &g)| {
            let rgb = img
                .pixels()
                .map(|p| p.0.map(|c| (c as f32 * g).round().clamp(0.0, 255.0) as u8))
                .collect();
            ViewImage::from_rgb(img.width(), img.height(), rgb)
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

/// A render of `mesh` from `view`: RGB and face per pixel.
fn render(mesh: &Mesh, view: &SynthView) -> (Vec<[f32; 3]>, Vec<u32>) {
    let caster = RayCaster::new(mesh).unwrap();
    let r = Renderer::new(&caster, mesh, None)
        .unwrap()
        .render(view, &albedo_render(), 0)
        .unwrap();
    let rgb = r.image.pixels().map(|p| p.0.map(f32::from)).collect();
    (rgb, r.faces)
}

struct Comparison {
    mae: f64,
    psnr: f64,
    /// Mean |jump of the error| between 4-neighbour pixels on different charts / the same chart.
    seam_jump: f64,
    interior_jump: f64,
    seam_pairs: usize,
    /// Mean absolute error at pixels with a 4-neighbour on another chart / at the others.
    border_mae: f64,
    interior_mae: f64,
}

fn compare(truth: &Mesh, ours: &Mesh, report: &TextureReport, views: &[SynthView]) -> Comparison {
    let (mut abs_sum, mut sq_sum, mut n) = (0.0f64, 0.0f64, 0usize);
    let (mut seam, mut seam_n, mut inner, mut inner_n) = (0.0f64, 0usize, 0.0f64, 0usize);
    let (mut border_sum, mut border_n, mut interior_sum, mut interior_n) =
        (0.0, 0usize, 0.0, 0usize);
    for view in views {
        let (t_rgb, t_face) = render(truth, view);
        let (o_rgb, o_face) = render(ours, view);
        let w = view.camera.width as usize;
        let err: Vec<Option<[f32; 3]>> = (0..t_rgb.len())
            .map(|k| {
                (t_face[k] != u32::MAX && o_face[k] != u32::MAX)
                    .then(|| [0, 1, 2].map(|c| o_rgb[k][c] - t_rgb[k][c]))
            })
            .collect();
        for (k, e) in err.iter().enumerate() {
            let Some(e) = e else { continue };
            for c in e {
                abs_sum += c.abs() as f64;
                sq_sum += (c * c) as f64;
            }
            n += 3;
            let chart = |face: u32| report.face_chart[face as usize];
            let here = chart(o_face[k]);
            let on_border = [k.wrapping_sub(1), k + 1, k.wrapping_sub(w), k + w]
                .iter()
                .any(|&m| m < o_face.len() && o_face[m] != u32::MAX && chart(o_face[m]) != here);
            let abs = e.iter().map(|c| c.abs() as f64).sum::<f64>() / 3.0;
            if on_border {
                border_sum += abs;
                border_n += 1;
            } else {
                interior_sum += abs;
                interior_n += 1;
            }
            for m in [k + 1, k + w] {
                if m >= err.len() || (m == k + 1 && m % w == 0) {
                    continue;
                }
                let Some(f) = err[m] else { continue };
                let jump = (0..3).map(|c| (e[c] - f[c]).abs() as f64).sum::<f64>() / 3.0;
                if chart(o_face[k]) != chart(o_face[m]) {
                    seam += jump;
                    seam_n += 1;
                } else {
                    inner += jump;
                    inner_n += 1;
                }
            }
        }
    }
    assert!(n > 3 * 5000, "held-out views see too little of the sherd");
    let mse = sq_sum / n as f64;
    Comparison {
        mae: abs_sum / n as f64,
        psnr: 10.0 * (255.0f64 * 255.0 / mse).log10(),
        seam_jump: seam / seam_n.max(1) as f64,
        interior_jump: inner / inner_n.max(1) as f64,
        seam_pairs: seam_n,
        border_mae: border_sum / border_n.max(1) as f64,
        interior_mae: interior_sum / interior_n.max(1) as f64,
    }
}

/// A flat texture of the mean colour: the error a texture that carries no detail makes.
fn flat_baseline(truth: &Mesh, views: &[SynthView]) -> f64 {
    let (mut sum, mut sq, mut n) = ([0.0f64; 3], 0.0f64, 0usize);
    let renders: Vec<_> = views.iter().map(|v| render(truth, v)).collect();
    for (rgb, face) in &renders {
        for (c, f) in rgb.iter().zip(face) {
            if *f != u32::MAX {
                for k in 0..3 {
                    sum[k] += c[k] as f64;
                }
                n += 1;
            }
        }
    }
    let mean = sum.map(|s| s / n as f64);
    for (rgb, face) in &renders {
        for (c, f) in rgb.iter().zip(face) {
            if *f != u32::MAX {
                sq += (0..3).map(|k| (c[k] as f64 - mean[k]).abs()).sum::<f64>();
            }
        }
    }
    sq / (3 * n) as f64
}

#[test]
fn textured_sherd_rerenders_like_the_truth_from_held_out_views() {
    let spec = spec();
    let scene = SyntheticScene::generate(&spec).unwrap();
    let gains = vec![1.0f32; scene.views.len()];
    let (mvs_scene, images) = inputs(&scene, &gains);
    let truth = &scene.mesh;
    let untextured = Mesh {
        positions: truth.positions.clone(),
        faces: truth.faces.clone(),
        normals: truth.normals.clone(),
        ..Mesh::default()
    };
    let (ours, report) =
        texture_mesh_with_report(&untextured, &mvs_scene, &images, &TextureOptions::default())
            .unwrap();
    assert_eq!(ours.faces.len(), truth.faces.len());
    assert_eq!(ours.uvs.len(), ours.positions.len());
    // Split vertices sit where the input vertices were.
    for (f_out, f_in) in ours.faces.iter().zip(&truth.faces) {
        for k in 0..3 {
            assert_eq!(
                ours.positions[f_out[k] as usize],
                truth.positions[f_in[k] as usize]
            );
        }
    }
    // The turntable sees the whole sherd (rim included), except perhaps a few slivers.
    assert!(
        report.unseen_faces * 100 <= truth.faces.len(),
        "{} of {} faces unseen",
        report.unseen_faces,
        truth.faces.len()
    );
    let views = held_out(&spec);
    let c = compare(truth, &ours, &report, &views);
    let flat = flat_baseline(truth, &views);
    eprintln!(
        "charts {}, atlas {}x{}, MAE {:.2} (flat texture {:.2}), PSNR {:.1} dB, seam jump {:.2} vs interior {:.2} ({} pairs), border MAE {:.2} vs interior {:.2}",
        report.num_charts, report.atlas_width, report.atlas_height, c.mae, flat, c.psnr,
        c.seam_jump, c.interior_jump, c.seam_pairs, c.border_mae, c.interior_mae
    );
    assert!(c.mae < 0.3 * flat, "MAE {} vs flat {}", c.mae, flat);
    // 7.16 before photo-consistency and the frontal preference (cosine_exponent), 5.5 after.
    assert!(c.mae < 6.5, "MAE {}", c.mae);
    assert!(c.psnr > 24.0, "PSNR {}", c.psnr);
    assert!(
        c.seam_pairs > 50,
        "too few seam pixels to judge: {}",
        c.seam_pairs
    );
    // Pixels next to a chart border are not much worse than the others. (The frontal
    // preference took the interior error from 6.5 to 5.1 and the border error from 7.8 to 7.0:
    // the ratio grew because the interior got better.)
    assert!(c.border_mae < 7.5, "border MAE {}", c.border_mae);
    assert!(
        c.border_mae < 1.45 * c.interior_mae,
        "border MAE {} vs interior {}",
        c.border_mae,
        c.interior_mae
    );
}

#[test]
fn seam_levelling_hides_exposure_differences() {
    let spec = spec();
    let scene = SyntheticScene::generate(&spec).unwrap();
    // Exposure differences of up to +-20 % between photos.
    let gains: Vec<f32> = (0..scene.views.len())
        .map(|i| 1.0 + 0.2 * ((i as f32) * 2.4).sin())
        .collect();
    let (mvs_scene, images) = inputs(&scene, &gains);
    let truth = &scene.mesh;
    let untextured = Mesh {
        positions: truth.positions.clone(),
        faces: truth.faces.clone(),
        ..Mesh::default()
    };
    let views = held_out(&spec);
    let run = |levelling: bool| {
        let options = TextureOptions {
            seam_levelling: levelling,
            ..TextureOptions::default()
        };
        let (ours, report) =
            texture_mesh_with_report(&untextured, &mvs_scene, &images, &options).unwrap();
        let c = compare(truth, &ours, &report, &views);
        (c, report)
    };
    let (off, off_report) = run(false);
    let (on, on_report) = run(true);
    eprintln!(
        "levelling off: seam jump {:.2} vs interior {:.2}, border MAE {:.2} vs {:.2}, seam rms {:.2}; on: {:.2} vs {:.2}, border MAE {:.2} vs {:.2}, seam rms {:.2} -> {:.2}",
        off.seam_jump, off.interior_jump, off.border_mae, off.interior_mae, off_report.seam_rms_before,
        on.seam_jump, on.interior_jump, on.border_mae, on.interior_mae, on_report.seam_rms_before, on_report.seam_rms_after
    );
    // The same labelling either way; levelling changes colours only.
    assert_eq!(off_report.face_chart, on_report.face_chart);
    assert!(on_report.seam_rms_after < 0.5 * on_report.seam_rms_before);
    // Colour jumps across seams shrink, and the colours get closer to the truth overall (the
    // gains average out across the seams).
    assert!(
        on.seam_jump < 0.6 * off.seam_jump,
        "{} vs {}",
        on.seam_jump,
        off.seam_jump
    );
    assert!(on.mae < 0.7 * off.mae, "MAE {} vs {}", on.mae, off.mae);
    assert!(
        on.border_mae < 1.3 * on.interior_mae,
        "border MAE {} vs interior {}",
        on.border_mae,
        on.interior_mae
    );
}

/// Texturing stopped through its control in each phase returns `Cancelled` promptly.
#[test]
fn texturing_stops_when_cancelled_in_each_phase() {
    use sherd_io::Control;
    use sherd_mvs::texture::texture_mesh_controlled;
    use sherd_mvs::{MemoryImages, MvsError};
    use std::time::{Duration, Instant};

    let spec = spec();
    let scene = SyntheticScene::generate(&spec).unwrap();
    let (mvs_scene, images) = inputs(&scene, &vec![1.0; scene.views.len()]);
    for phase in ["visibility", "levelling", "bake"] {
        let (control, at) = Control::cancel_when(move |p| p.step == phase);
        let result = texture_mesh_controlled(
            &scene.mesh,
            &mvs_scene,
            &MemoryImages(&images),
            &TextureOptions::default(),
            &control,
        );
        let returned = Instant::now();
        assert!(
            matches!(result, Err(MvsError::Cancelled(_))),
            "{phase}: not cancelled"
        );
        let at = *at.get().expect("cancelled");
        assert!(
            returned - at < Duration::from_millis(500),
            "{phase}: {:?}",
            returned - at
        );
    }
}
