//! Textures OpenMVS's Sceaux castle mesh (`scene_dense_mesh.ply`) from the undistorted COLMAP
//! 3.8 model and photos, writes a GLB, and measures the colour error of re-renders against the
//! photos: ours with all views, ours with the judged view held out, and OpenMVS TextureMesh's
//! own textured mesh, all rendered the same way (albedo only, sherd_synth's renderer).
//! OpenMVS TextureMesh took 61.6 s (2 threads, stored in the oracle's timings.txt).
//!
//! `cargo run --release -p sherd-mvs --example texture_sceaux [-- THREADS [OUT.glb [VIEW [DIAG_DIR]]]]`
//!
//! DIAG_DIR: PNGs of the photo, both renders, error maps, crops and the per-view label map,
//! plus the error of texturing from the judged view alone (checks projection and baking).
//! Options for parameter studies: `SHERD_TEX_<FIELD>=value` (SMOOTHNESS, OUTLIER_THRESHOLD,
//! MIN_VIEW_COSINE, DATA_TERM=area|gmi, COSINE_EXPONENT, SEAM_LEVELLING=0|1,
//! LEVELLING_SMOOTHNESS); `SHERD_TEX_QUICK=1` prints the main figure only.

use std::path::Path;
use std::time::Instant;

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector2};
use sherd_mvs::texture::{load_texture_images, texture_mesh_with_report, TextureOptions};
use sherd_mvs::{Scene, View, ViewImage};
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};
use sherd_synth::{RenderOptions, Renderer, SynthView};

const OPENMVS_TEXTURE_SECONDS: f64 = 61.58;

fn synth_view(v: &View) -> Result<SynthView, Box<dyn std::error::Error>> {
    let c = &v.camera;
    let camera = Camera::new(
        CameraModelId::Pinhole,
        c.width,
        c.height,
        vec![c.fx, c.fy, c.cx, c.cy],
    )?;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        v.rotation_cam_from_world,
    ));
    Ok(SynthView {
        name: v.name.clone(),
        camera,
        cam_from_world: Rigid3 {
            rotation,
            translation: v.translation_cam_from_world,
        },
    })
}

/// RGB and face per pixel of a render.
type RenderedPixels = (Vec<[u8; 3]>, Vec<u32>);

/// Albedo render of `mesh`.
fn render(mesh: &Mesh, view: &SynthView) -> Result<RenderedPixels, Box<dyn std::error::Error>> {
    let caster = RayCaster::new(mesh)?;
    let options = RenderOptions {
        ambient: 1.0,
        diffuse: 0.0,
        ..RenderOptions::default()
    };
    let r = Renderer::new(&caster, mesh, None)?.render(view, &options, 0)?;
    Ok((r.image.pixels().map(|p| p.0).collect(), r.faces))
}

fn save_png(
    path: &Path,
    w: u32,
    h: u32,
    rgb: &[[u8; 3]],
) -> Result<(), Box<dyn std::error::Error>> {
    let img = image::RgbImage::from_raw(w, h, rgb.iter().flatten().copied().collect())
        .ok_or("bad image size")?;
    img.save(path)?;
    Ok(())
}

/// Mean absolute colour error (grey levels) of an albedo render of `mesh` against the photo,
/// over the pixels the mesh covers, and the number of those pixels.
fn render_error(
    mesh: &Mesh,
    view: &SynthView,
    photo: &ViewImage,
) -> Result<(f64, usize), Box<dyn std::error::Error>> {
    let caster = RayCaster::new(mesh)?;
    let options = RenderOptions {
        ambient: 1.0,
        diffuse: 0.0,
        ..RenderOptions::default()
    };
    let r = Renderer::new(&caster, mesh, None)?.render(view, &options, 0)?;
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
    Ok((sum / n.max(1) as f64, n))
}

/// OpenMVS's textured PLY: per-face `texcoord` lists (6 floats, v up), `comment TextureFile`.
fn read_openmvs_textured(path: &Path) -> Result<(Mesh, Mesh), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(path)?;
    let end = b"end_header\n";
    let header_len = bytes
        .windows(end.len())
        .position(|w| w == end)
        .ok_or("no PLY header")?
        + end.len();
    let header = std::str::from_utf8(&bytes[..header_len])?;
    let count = |element: &str| -> Option<usize> {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {element} ")))
            .and_then(|n| n.trim().parse().ok())
    };
    let (nv, nf) = (
        count("vertex").ok_or("no vertices")?,
        count("face").ok_or("no faces")?,
    );
    let texture_file = header
        .lines()
        .find_map(|l| l.strip_prefix("comment TextureFile "))
        .ok_or("no texture file")?
        .trim();
    let f32_at =
        |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let mut o = header_len;
    let mut vertices = Vec::with_capacity(nv);
    for _ in 0..nv {
        vertices.push(Point3::new(f32_at(o), f32_at(o + 4), f32_at(o + 8)));
        o += 12;
    }
    let mut mesh = Mesh::default();
    let mut geometry = Mesh {
        positions: vertices.clone(),
        ..Mesh::default()
    };
    for fi in 0..nf {
        if bytes[o] != 3 {
            return Err(format!("face {fi} is not a triangle").into());
        }
        let corners = [u32_at(o + 1), u32_at(o + 5), u32_at(o + 9)];
        o += 13;
        geometry.faces.push(corners);
        if bytes[o] != 6 {
            return Err(format!("face {fi} has {} texcoords", bytes[o]).into());
        }
        let base = mesh.positions.len() as u32;
        for (k, &v) in corners.iter().enumerate() {
            mesh.positions
                .push(*vertices.get(v as usize).ok_or("bad index")?);
            let (s, t) = (f32_at(o + 1 + 8 * k), f32_at(o + 5 + 8 * k));
            mesh.uvs.push(Vector2::new(s, 1.0 - t));
        }
        o += 25;
        mesh.faces.push([base, base + 1, base + 2]);
    }
    let dir = path.parent().ok_or("no folder")?;
    mesh.texture = Some(sherd_raster::io::load_texture(&dir.join(texture_file))?);
    Ok((mesh, geometry))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"));
    let base = shared.join("oracles/sceaux_castle");
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let out = args
        .get(2)
        .cloned()
        .unwrap_or_else(|| "/tmp/sceaux_textured.glb".into());
    let judged: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let t0 = Instant::now();
    let mesh = sherd_raster::io::read_mesh(base.join("openmvs-2.3.0/scene_dense_mesh.ply"))?;
    let scene = sherd_mvs::read_scene(&base.join("colmap-3.8-undistorted/sparse"))?;
    // Overrides for parameter studies: SHERD_TEX_<FIELD>=value.
    let env = |name: &str| std::env::var(format!("SHERD_TEX_{name}")).ok();
    let mut options = TextureOptions::default();
    if let Some(v) = env("SMOOTHNESS") {
        options.smoothness = v.parse()?;
    }
    if let Some(v) = env("OUTLIER_THRESHOLD") {
        options.outlier_threshold = v.parse()?;
    }
    if let Some(v) = env("MIN_VIEW_COSINE") {
        options.min_view_cosine = v.parse()?;
    }
    if let Some(v) = env("DATA_TERM") {
        options.data_term = match v.as_str() {
            "area" => sherd_mvs::texture::DataTerm::Area,
            _ => sherd_mvs::texture::DataTerm::GradientMagnitude,
        };
    }
    if let Some(v) = env("COSINE_EXPONENT") {
        options.cosine_exponent = v.parse()?;
    }
    if let Some(v) = env("SEAM_LEVELLING") {
        options.seam_levelling = v != "0";
    }
    if let Some(v) = env("LEVELLING_SMOOTHNESS") {
        options.levelling_smoothness = v.parse()?;
    }
    let images = load_texture_images(
        &scene,
        &base.join("colmap-3.8-undistorted/images"),
        &options,
    )?;
    let t_load = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let (textured, report) = texture_mesh_with_report(&mesh, &scene, &images, &options)?;
    let t_texture = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    sherd_raster::io::write_glb(&out, &textured, &sherd_raster::io::GlbOptions::default())?;
    let t_write = t2.elapsed().as_secs_f64();
    let total = t0.elapsed().as_secs_f64();
    println!(
        "{} faces, {} charts, {} unseen, atlas {}x{} (scale {:.2}), seams {:.1} -> {:.1} rms",
        textured.faces.len(),
        report.num_charts,
        report.unseen_faces,
        report.atlas_width,
        report.atlas_height,
        report.texel_scale,
        report.seam_rms_before,
        report.seam_rms_after
    );
    println!(
        "time ({threads} threads): load {t_load:.2} s, texture {t_texture:.2} s (visibility {:.2}, labels+charts {:.2}, levelling {:.2}, bake {:.2}), GLB {t_write:.2} s; total {total:.2} s vs OpenMVS TextureMesh {OPENMVS_TEXTURE_SECONDS} s: ratio {:.3}",
        report.visibility_time.as_secs_f64(),
        report.labeling_time.as_secs_f64(),
        report.levelling_time.as_secs_f64(),
        report.bake_time.as_secs_f64(),
        total / OPENMVS_TEXTURE_SECONDS
    );

    let view = synth_view(&scene.views[judged])?;
    let photo = &images[judged];
    let (ours, n) = render_error(&textured, &view, photo)?;
    let (openmvs, refined) =
        read_openmvs_textured(&base.join("openmvs-2.3.0/scene_dense_mesh_refine_texture.ply"))?;
    let (theirs, n_theirs) = render_error(&openmvs, &view, photo)?;
    println!(
        "view {} ({}): colour MAE vs photo: ours {ours:.2} ({n} px), OpenMVS TextureMesh {theirs:.2} ({n_theirs} px)",
        judged, scene.views[judged].name
    );
    // SHERD_TEX_QUICK=1: the main figure only (parameter studies).
    if env("QUICK").is_some_and(|v| v != "0") {
        return Ok(());
    }
    // The same geometry OpenMVS textured (its refined mesh), textured by us.
    let t3 = Instant::now();
    let on_refined = texture_mesh_with_report(&refined, &scene, &images, &options)?.0;
    let t_refined = t3.elapsed().as_secs_f64();
    let (refined_err, n_refined) = render_error(&on_refined, &view, photo)?;
    println!(
        "OpenMVS's refined mesh ({} faces) textured by us in {t_refined:.2} s: colour MAE vs photo {refined_err:.2} ({n_refined} px)",
        refined.faces.len()
    );
    if let Some(dir) = args.get(4) {
        let dir = Path::new(dir);
        std::fs::create_dir_all(dir)?;
        let (w, h) = (photo.width, photo.height);
        save_png(&dir.join("photo.png"), w, h, &photo.rgb)?;
        let (ours_rgb, ours_faces) = render(&textured, &view)?;
        save_png(&dir.join("ours.png"), w, h, &ours_rgb)?;
        let (theirs_rgb, _) = render(&openmvs, &view)?;
        save_png(&dir.join("openmvs.png"), w, h, &theirs_rgb)?;
        // Error maps: 4x the mean absolute difference, only where the mesh covers the pixel.
        let error_map = |rgb: &[[u8; 3]]| -> Vec<[u8; 3]> {
            rgb.iter()
                .zip(&photo.rgb)
                .zip(&ours_faces)
                .map(|((p, q), &f)| {
                    if f == u32::MAX {
                        return [0, 0, 64];
                    }
                    let e: f64 = (0..3)
                        .map(|c| (p[c] as f64 - q[c] as f64).abs())
                        .sum::<f64>()
                        / 3.0;
                    let e = (4.0 * e).min(255.0) as u8;
                    [e, e, e]
                })
                .collect()
        };
        // Side-by-side crops (photo | ours | OpenMVS), for looking at details.
        let crop = |name: &str, x0: u32, y0: u32, cw: u32, ch: u32| {
            let layers = [&photo.rgb, &ours_rgb, &theirs_rgb];
            let mut out = Vec::with_capacity((3 * cw * ch) as usize);
            for y in y0..(y0 + ch).min(h) {
                for layer in layers {
                    for x in x0..(x0 + cw).min(w) {
                        out.push(layer[(y * w + x) as usize]);
                    }
                }
            }
            let rows = (y0 + ch).min(h) - y0;
            let cols = (x0 + cw).min(w) - x0;
            save_png(&dir.join(name), 3 * cols, rows, &out)
        };
        crop("crop_centre.png", 600, 480, 400, 400)?;
        crop("crop_sky_left.png", 250, 220, 400, 300)?;
        crop("crop_right.png", 1100, 400, 371, 450)?;
        save_png(&dir.join("error_ours.png"), w, h, &error_map(&ours_rgb))?;
        save_png(
            &dir.join("error_openmvs.png"),
            w,
            h,
            &error_map(&theirs_rgb),
        )?;
        let palette = |v: i32| -> [u8; 3] {
            if v < 0 {
                return [0, 0, 0];
            }
            let x = (v as u32).wrapping_mul(2654435761);
            [(x >> 24) as u8, (x >> 16) as u8 | 64, (x >> 8) as u8 | 32]
        };
        let labels: Vec<[u8; 3]> = ours_faces
            .iter()
            .map(|&f| {
                if f == u32::MAX {
                    [255, 255, 255]
                } else if report.face_view[f as usize] == judged as i32 {
                    [255, 0, 0]
                } else {
                    palette(report.face_view[f as usize])
                }
            })
            .collect();
        save_png(&dir.join("labels.png"), w, h, &labels)?;
        let mut counts = vec![0usize; scene.views.len() + 1];
        for &f in ours_faces.iter().filter(|&&f| f != u32::MAX) {
            let v = report.face_view[f as usize];
            counts[if v < 0 { scene.views.len() } else { v as usize }] += 1;
        }
        println!("pixels of view {judged}'s render per texturing view (last: unseen): {counts:?}");
        // Only the judged view: isolates projection, UV and baking from view selection.
        let alone = Scene {
            views: vec![scene.views[judged].clone()],
            points: Vec::new(),
        };
        let single = texture_mesh_with_report(&mesh, &alone, &images[judged..=judged], &options)?;
        let (single_err, n_single) = render_error(&single.0, &view, photo)?;
        let (single_rgb, _) = render(&single.0, &view)?;
        save_png(&dir.join("single.png"), w, h, &single_rgb)?;
        // Where the error is large: does the judged view see the face at all (by itself)?
        let (mut big, mut big_seen, mut big_err, mut all_err) = (0usize, 0usize, 0.0f64, 0.0f64);
        let mut big_hist = std::collections::BTreeMap::new();
        for (k, &f) in ours_faces.iter().enumerate() {
            if f == u32::MAX {
                continue;
            }
            let e: f64 = (0..3)
                .map(|c| (ours_rgb[k][c] as f64 - photo.rgb[k][c] as f64).abs())
                .sum::<f64>()
                / 3.0;
            all_err += e;
            if e > 50.0 {
                let fu = f as usize;
                let key = (
                    report.face_candidates[fu].min(9),
                    report.face_rejected[fu].min(9),
                );
                *big_hist.entry(key).or_insert(0usize) += 1;
                big += 1;
                big_err += e;
                big_seen += (single.1.face_view[f as usize] == 0) as usize;
            }
        }
        println!(
            "pixels with error > 50: {big} carry {:.1} % of the error; view {judged} alone sees {big_seen} of them",
            100.0 * big_err / all_err
        );
        println!("  their (candidates, rejected) counts: {big_hist:?}");
        println!("textured from view {judged} alone: colour MAE {single_err:.2} ({n_single} px, {} faces unseen)", single.1.unseen_faces);
    }
    // Held out: texture without the judged view, then render it.
    let mut others = Scene {
        views: scene.views.clone(),
        points: Vec::new(),
    };
    others.views.remove(judged);
    let mut other_images = images.clone();
    other_images.remove(judged);
    let held = texture_mesh_with_report(&mesh, &others, &other_images, &options)?.0;
    let (held_err, n_held) = render_error(&held, &view, photo)?;
    println!("ours without view {judged}: colour MAE vs photo {held_err:.2} ({n_held} px)");
    Ok(())
}
