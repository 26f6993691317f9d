//! Texturing on real photos (Sceaux castle, OpenMVS's mesh, the undistorted COLMAP model): the
//! part of the mesh that photo 100_7105 sees in a window on the facade is textured from all
//! eleven photos, re-rendered into 100_7105 (albedo only) and compared with the photo over the
//! pixels the mesh covers. Side photos see trees in front of the facade (not in the mesh) and
//! are closer, so they win faces by projected area alone: without photo-consistency and the
//! frontal preference the error is much larger.

use nalgebra::{Rotation3, UnitQuaternion};
use sherd_mvs::texture::{load_texture_images, texture_mesh, DataTerm, TextureOptions};
use sherd_mvs::{Scene, View, ViewImage};
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};
use sherd_synth::{RenderOptions, Renderer, SynthView};

const JUDGED: &str = "100_7105.JPG";
/// Pixel window `[x0, y0, x1, y1]` of the judged photo: facade, windows, roof.
const WINDOW: [f64; 4] = [550.0, 350.0, 950.0, 800.0];

fn synth_view(v: &View) -> SynthView {
    let c = &v.camera;
    let camera = Camera::new(
        CameraModelId::Pinhole,
        c.width,
        c.height,
        vec![c.fx, c.fy, c.cx, c.cy],
    )
    .unwrap();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        v.rotation_cam_from_world,
    ));
    SynthView {
        name: v.name.clone(),
        camera,
        cam_from_world: Rigid3 {
            rotation,
            translation: v.translation_cam_from_world,
        },
    }
}

/// The faces whose corners all project into the window of `view`, in front of it.
fn crop(mesh: &Mesh, view: &View) -> Mesh {
    let inside = |v: u32| {
        view.project(&mesh.positions[v as usize].coords.cast::<f64>())
            .is_some_and(|(u, w, _)| {
                (WINDOW[0]..WINDOW[2]).contains(&u) && (WINDOW[1]..WINDOW[3]).contains(&w)
            })
    };
    Mesh {
        positions: mesh.positions.clone(),
        faces: mesh
            .faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&v| inside(v)))
            .collect(),
        ..Mesh::default()
    }
}

/// Mean absolute colour error of an albedo render against the photo, over covered pixels.
fn render_error(mesh: &Mesh, view: &SynthView, photo: &ViewImage) -> (f64, usize) {
    let caster = RayCaster::new(mesh).unwrap();
    let options = RenderOptions {
        ambient: 1.0,
        diffuse: 0.0,
        ..RenderOptions::default()
    };
    let r = Renderer::new(&caster, mesh, None)
        .unwrap()
        .render(view, &options, 0)
        .unwrap();
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (k, p) in r.image.pixels().enumerate() {
        if r.faces[k] == u32::MAX {
            continue;
        }
        let q = photo.rgb[k];
        sum += (0..3)
            .map(|c| (p.0[c] as f64 - q[c] as f64).abs())
            .sum::<f64>()
            / 3.0;
        n += 1;
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn sceaux_facade_rerenders_close_to_the_photo() {
    let Some(shared) =
        sherd_testkit::shared("oracles/sceaux_castle/openmvs-2.3.0/scene_dense_mesh.ply")
    else {
        return;
    };
    let base = shared.join("oracles/sceaux_castle");
    let mesh_path = base.join("openmvs-2.3.0/scene_dense_mesh.ply");
    let mesh = sherd_raster::io::read_mesh(&mesh_path).unwrap();
    let scene: Scene = sherd_mvs::read_scene(&base.join("colmap-3.8-undistorted/sparse")).unwrap();
    let images = load_texture_images(
        &scene,
        &base.join("colmap-3.8-undistorted/images"),
        &TextureOptions::default(),
    )
    .unwrap();
    let judged = scene.views.iter().position(|v| v.name == JUDGED).unwrap();
    let part = crop(&mesh, &scene.views[judged]);
    assert!(part.faces.len() > 5_000, "{} faces", part.faces.len());
    let view = synth_view(&scene.views[judged]);
    let photo = &images[judged];

    let error = |options: &TextureOptions| {
        let textured = texture_mesh(&part, &scene, &images, options).unwrap();
        render_error(&textured, &view, photo)
    };
    let (ours, n) = error(&TextureOptions::default());
    // Without the judged photo: what a new viewpoint would see.
    let mut others = scene.clone();
    others.views.remove(judged);
    let mut other_images = images.clone();
    other_images.remove(judged);
    let held = render_error(
        &texture_mesh(&part, &others, &other_images, &TextureOptions::default()).unwrap(),
        &view,
        photo,
    )
    .0;
    // The previous view selection: projected area alone, every view that passes the
    // geometric tests.
    let (area_only, _) = error(&TextureOptions {
        data_term: DataTerm::Area,
        cosine_exponent: 0.0,
        outlier_threshold: 0.0,
        ..TextureOptions::default()
    });
    eprintln!(
        "{} faces, {n} px: colour MAE {ours:.2}, without {JUDGED} {held:.2}, area-only selection {area_only:.2}",
        part.faces.len()
    );
    assert!(n > 50_000, "{n} pixels covered");
    assert!(ours < 0.6 * area_only, "{ours} vs area only {area_only}");
    assert!(ours < 18.0, "colour MAE {ours}");
    assert!(held < 20.0, "colour MAE without the judged view {held}");
}
