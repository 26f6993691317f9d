//! `sherd dense` (densify + mesh + texture) from the command line on a model made by `sherd
//! sparse`: the cloud and the mesh against the true surface of the synthetic scene, the texture
//! against the cloud's colours (two independent paths from the photos), no partial files.

use std::path::Path;
use std::process::Command;

use nalgebra::Point3;
use sherd_sfm::model::{compare, read_model, CompareOptions};
use sherd_synth::surface::{sample_surface, SurfaceDistance};

mod support;
use support::{sherd_ok as sherd, tiny_artefact};

/// Share of `points` within `tolerance` of `surface`.
fn within(points: &[Point3<f64>], surface: &SurfaceDistance, tolerance: f64) -> f64 {
    let n = points
        .iter()
        .filter(|p| surface.distance(p) <= tolerance)
        .count();
    n as f64 / points.len().max(1) as f64
}

fn bilinear(img: &image::RgbImage, x: f64, y: f64) -> [f64; 3] {
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let mut out = [0.0; 3];
    for (dx, dy, w) in [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ] {
        let p = img.get_pixel(x0 + dx, y0 + dy).0;
        for k in 0..3 {
            out[k] += w * p[k] as f64;
        }
    }
    out
}

fn no_temporary_files(dir: &Path) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            !name.contains(".tmp") && !name.contains(".partial"),
            "left behind: {name}"
        );
    }
}

#[test]
fn dense_reconstructs_the_true_surface_and_textures_it() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("artefact");
    let (mut config, scene) = tiny_artefact(&root);
    config.mesh.depth = 7;
    let images = root.join("images");
    let sparse = tmp.path().join("sparse");
    let params: Vec<String> = config.camera.params.iter().map(|p| p.to_string()).collect();
    let params = params.join(",");
    sherd(&[
        "--threads".as_ref(),
        "2".as_ref(),
        "sparse".as_ref(),
        "--images".as_ref(),
        images.as_os_str(),
        "-o".as_ref(),
        sparse.as_os_str(),
        "--camera-model".as_ref(),
        config.camera.model.as_ref(),
        "--camera-params".as_ref(),
        params.as_ref(),
        "--fix-intrinsics".as_ref(),
    ]);
    let config_path = tmp.path().join("sherd.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let dense = tmp.path().join("dense");
    let stdout = sherd(&[
        "--threads".as_ref(),
        "2".as_ref(),
        "dense".as_ref(),
        "--model".as_ref(),
        sparse.as_os_str(),
        "--images".as_ref(),
        images.as_os_str(),
        "-o".as_ref(),
        dense.as_os_str(),
        "--config".as_ref(),
        config_path.as_os_str(),
    ])
    .stdout;
    let stdout = String::from_utf8_lossy(&stdout);
    for stage in ["densify:", "mesh:", "texture:", "total"] {
        assert!(stdout.contains(stage), "{stdout}");
    }
    no_temporary_files(&dense);

    // Our model's frame onto the truth's, from the camera poses.
    let ours = read_model(&sparse).unwrap();
    let truth = sherd::demo::ground_truth_model(&scene.views);
    let cmp = compare(&truth, &ours, &CompareOptions::default()).unwrap();
    assert_eq!(cmp.common, 16);
    let truth_from_model = cmp.alignment;
    let to_truth = |p: &Point3<f32>| truth_from_model.transform_point(&p.cast::<f64>());
    let size = {
        let (mut lo, mut hi) = (Point3::from([f64::MAX; 3]), Point3::from([f64::MIN; 3]));
        for p in &scene.mesh.positions {
            let p = p.cast::<f64>();
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        }
        (hi - lo).norm()
    };
    let tolerance = 0.01 * size;
    let true_surface = SurfaceDistance::new(&scene.mesh, 2.0 * tolerance).unwrap();

    // The fused cloud lies on the true surface.
    let cloud = sherd_raster::io::ply::read_point_cloud(dense.join("fused.ply")).unwrap();
    assert!(cloud.len() > 2000, "{} points", cloud.len());
    assert_eq!(cloud.normals.len(), cloud.len());
    let cloud_in_truth: Vec<Point3<f64>> = cloud.positions.iter().map(to_truth).collect();
    let accuracy = within(&cloud_in_truth, &true_surface, tolerance);
    assert!(accuracy >= 0.95, "fused accuracy {accuracy:.3}");

    // The mesh lies on the true surface and covers most of it (the underside is never seen).
    let mesh = sherd_raster::io::read_mesh(dense.join("mesh.ply")).unwrap();
    let mut mesh_in_truth = mesh.clone();
    for p in &mut mesh_in_truth.positions {
        *p = to_truth(p).cast::<f32>();
    }
    // Depth 7: a grid cell is about 1 % of the object, so the mesh is held to 2 %.
    let mesh_accuracy = within(
        &sample_surface(&mesh_in_truth, 20_000, 1),
        &true_surface,
        2.0 * tolerance,
    );
    println!("fused accuracy {accuracy:.3}, mesh accuracy {mesh_accuracy:.3}");
    assert!(mesh_accuracy >= 0.85, "mesh accuracy {mesh_accuracy:.3}");
    let mesh_surface = SurfaceDistance::new(&mesh_in_truth, 4.0 * tolerance).unwrap();
    let completeness = within(
        &sample_surface(&scene.mesh, 20_000, 2),
        &mesh_surface,
        2.0 * tolerance,
    );
    println!("mesh completeness {completeness:.3}");
    assert!(completeness >= 0.5, "mesh completeness {completeness:.3}");

    // The textured GLB: the mesh with UVs into one texture, each face's colour taken from a
    // photo that sees it. The photos differ (the light is fixed while the object turns), so a
    // face's texel is compared with the closest of its colours in the photos facing it.
    let textured = sherd_raster::io::read_mesh(dense.join("textured.glb")).unwrap();
    let texture = textured.texture.as_ref().expect("no texture in the GLB");
    assert_eq!(textured.uvs.len(), textured.positions.len());
    assert!(textured.faces.len() * 10 >= mesh.faces.len() * 9);
    let texel = |u: f32, v: f32| {
        let x = ((u * texture.width as f32) as u32).min(texture.width - 1);
        let y = ((v * texture.height as f32) as u32).min(texture.height - 1);
        let i = 4 * (y * texture.width + x) as usize;
        [texture.rgba[i], texture.rgba[i + 1], texture.rgba[i + 2]]
    };
    let photos: Vec<_> = ours
        .registered_images()
        .map(|im| {
            let photo = image::open(images.join(&im.name)).unwrap().to_rgb8();
            (
                im.cam_from_world,
                ours.camera_of(im).unwrap().clone(),
                photo,
            )
        })
        .collect();
    let colour_error = |uv_of: &dyn Fn(&[u32; 3]) -> nalgebra::Vector2<f32>| {
        let mut errors = Vec::new();
        for f in textured
            .faces
            .iter()
            .step_by(textured.faces.len() / 1500 + 1)
        {
            let corner = |k: usize| textured.positions[f[k] as usize].cast::<f64>();
            let centre =
                Point3::from((corner(0).coords + corner(1).coords + corner(2).coords) / 3.0);
            let normal = (corner(1) - corner(0))
                .cross(&(corner(2) - corner(0)))
                .normalize();
            let uv = uv_of(f);
            assert!((0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y));
            let t = texel(uv.x, uv.y);
            let mut best = f64::INFINITY;
            for (cam_from_world, camera, photo) in &photos {
                let centre_in_cam = cam_from_world.transform_point(&centre);
                let towards = -centre_in_cam.coords.normalize();
                if cam_from_world
                    .rotation
                    .transform_vector(&normal)
                    .dot(&towards)
                    < 0.5
                {
                    continue;
                }
                let Some(px) = camera.project(&centre_in_cam.coords) else {
                    continue;
                };
                // Pixel centres at integer + 0.5 (COLMAP's convention).
                let (x, y) = (px.x - 0.5, px.y - 0.5);
                let (w, h) = (photo.width() as f64, photo.height() as f64);
                if x < 0.0 || y < 0.0 || x >= w - 1.0 || y >= h - 1.0 {
                    continue;
                }
                let c = bilinear(photo, x, y);
                let e = (0..3).map(|k| (c[k] - t[k] as f64).abs()).sum::<f64>() / 3.0;
                best = best.min(e);
            }
            if best.is_finite() {
                errors.push(best);
            }
        }
        assert!(errors.len() > 300, "{} faces compared", errors.len());
        errors.sort_by(f64::total_cmp);
        errors[errors.len() / 2]
    };
    let mean_uv = |f: &[u32; 3]| {
        f.iter()
            .map(|&v| textured.uvs[v as usize])
            .sum::<nalgebra::Vector2<f32>>()
            / 3.0
    };
    let median = colour_error(&mean_uv);
    // Control: the same faces with each other's texels must be far off, or the check says nothing.
    let shifted = |f: &[u32; 3]| {
        let g = &textured.faces[(f[0] as usize * 7919) % textured.faces.len()];
        mean_uv(g)
    };
    let control = colour_error(&shifted);
    println!("median colour difference {median:.1} (other faces' texels: {control:.1})");
    // Seam levelling shifts each chart's colours a little, and the depth-7 mesh is off the
    // surface by up to 2 % of the object, where the texture has detail: about 15 levels here.
    assert!(median < 20.0, "median colour difference {median:.1}");
    assert!(
        control > 1.8 * median,
        "control {control:.1} vs {median:.1}"
    );
}

#[test]
fn dense_with_a_missing_model_fails_without_output() {
    let tmp = tempfile::tempdir().unwrap();
    let dense = tmp.path().join("dense");
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .arg("dense")
        .arg("--model")
        .arg(tmp.path().join("no_model"))
        .arg("--images")
        .arg(tmp.path())
        .arg("-o")
        .arg(&dense)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no_model"), "{stderr}");
    assert!(!dense.join("fused.ply").exists());
}
