//! The clustering mask of stage 09 without `hsi/mask.png`: the registered mesh's silhouette in
//! the HSI camera, refined by the spectral background model, on synthetic artefacts of several
//! shapes, HSI cameras at several tilts, a mesh a little off the truth (as a reconstruction is)
//! and an HSI pose off by 0.02 deg (about the registration error measured), with and without a
//! support post (a box, ray cast with the HSI camera) in front of the artefact. Bars (issue 17): IoU with the true silhouette >= 0.98,
//! and the default recipe's ARI against the painted regions within 0.005 of its ARI in the true
//! mask.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use sherd::pipeline::run::hsi_mask::{derived_mask, mesh_silhouette, MaskSource};
use sherd_raster::Rigid3;
use sherd_segment::background::iou;
use sherd_segment::mask::{erode_cross, Mask};
use sherd_segment::metrics::adjusted_rand_index;
use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
use sherd_synth::scene::Shape;
use sherd_synth::{ArtefactSpec, SyntheticArtefact};

struct Case {
    shape: Shape,
    seed: u64,
    elevation_deg: f64,
    azimuth_deg: f64,
    support: bool,
}

/// A reconstruction-like mesh: every vertex moved radially by up to 0.2 % of the object size,
/// smoothly (as MVS + Poisson errors are).
fn perturbed_mesh(artefact: &SyntheticArtefact) -> sherd_raster::Mesh {
    let mut mesh = artefact.mesh.clone();
    let n = mesh.positions.len() as f32;
    let c = mesh
        .positions
        .iter()
        .fold(Vector3::zeros(), |a: Vector3<f32>, p| a + p.coords)
        / n;
    let size = artefact.object_size() as f32;
    for p in &mut mesh.positions {
        let d = p.coords - c;
        let wave = (40.0 * p.x / size).sin() * (31.0 * p.y / size).cos();
        let r = d.norm().max(1e-9);
        *p = Point3::from(c + d * (1.0 + 0.002 * size * wave / r));
    }
    mesh
}

/// The HSI pose turned by `deg` about an oblique axis through the camera centre.
fn perturbed_pose(pose: &Rigid3, deg: f64) -> Rigid3 {
    let turn = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(1.0, -0.6, 0.3)),
        deg.to_radians(),
    );
    Rigid3 {
        rotation: turn * pose.rotation,
        translation: turn * pose.translation,
    }
}

/// A support post (a box, flat grey 0.35) standing in front of the artefact on the HSI camera's
/// side, from below the artefact to half its height, ray cast with the HSI camera: where it is
/// hit before the artefact (or where the artefact is not), the cube shows the post and the true
/// silhouette loses the pixel. Returns the artefact pixels it hides.
fn add_support_post(artefact: &SyntheticArtefact, cube: &mut [f32], truth: &mut Mask) -> usize {
    use sherd_raster::raycast::{PerspectiveView, RayCaster};
    let size = artefact.object_size();
    let view = &artefact.hsi.view;
    let towards = view.centre_in_world().coords;
    let ground = Vector3::new(towards.x, towards.y, 0.0).normalize();
    let mut post =
        sherd_synth::shapes::box_mesh(Vector3::new(0.12 * size, 0.12 * size, 1.3 * size));
    let centre = ground * 0.6 * size + Vector3::new(0.0, 0.0, -0.15 * size);
    for p in &mut post.positions {
        *p += centre.cast::<f32>();
    }
    let pv = PerspectiveView::new(&view.camera, view.cam_from_world).unwrap();
    let post_depth = RayCaster::new(&post).unwrap().depth_buffer(&pv).depth;
    let object_depth = RayCaster::new(&artefact.mesh)
        .unwrap()
        .depth_buffer(&pv)
        .depth;
    let bands = artefact.hsi.bands();
    let mut hidden = 0;
    let mut k = 0u64;
    for (i, (&dp, &da)) in post_depth.iter().zip(&object_depth).enumerate() {
        if dp <= 0.0 || (da > 0.0 && da <= dp) {
            continue;
        }
        hidden += truth.data[i] as usize;
        truth.data[i] = false;
        for b in 0..bands {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((k >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.01;
            cube[i * bands + b] = 0.35 + noise;
        }
    }
    hidden
}

fn run_case(case: &Case) -> Outcome {
    let mut spec = ArtefactSpec::d53_default(case.seed);
    spec.scene.shape = case.shape.clone();
    spec.hsi.elevation_deg = case.elevation_deg;
    spec.hsi.azimuth_deg = case.azimuth_deg;
    spec.hsi.bands = 60;
    let artefact = SyntheticArtefact::generate(&spec).unwrap();
    let cap = &artefact.hsi;
    let (lines, samples, bands) = (cap.lines() as usize, cap.samples() as usize, cap.bands());
    let mut cube = cap.reflectance.clone();
    let mut truth = Mask {
        rows: lines,
        cols: samples,
        data: cap.artefact_pixels(),
    };
    let hidden = if case.support {
        add_support_post(&artefact, &mut cube, &mut truth)
    } else {
        0
    };
    let mesh = perturbed_mesh(&artefact);
    let pose = perturbed_pose(&cap.view.cam_from_world, 0.02);
    let silhouette = mesh_silhouette(&mesh, &cap.view.camera, &pose, lines, samples);
    let view = CubeData {
        bip: &cube,
        lines,
        samples,
        bands,
        bbl: None,
        ignore_value: None,
    };
    let silhouette_iou = silhouette.as_ref().map_or(0.0, |m| iou(m, &truth));
    let derived = derived_mask(&view, Some(silhouette), "auto", 0).unwrap();
    assert_eq!(derived.source, MaskSource::Mesh, "{:?}", derived.warnings);
    let mask = derived.mask.unwrap();
    let score = iou(&mask, &truth);

    let options = ClusterOptions::for_recipe(Recipe::Default);
    let core = erode_cross(&truth, 5);
    let labels = |m: &Mask| cluster_cube(&view, Some(m), &options).unwrap().post.labels;
    let (ours, theirs) = (labels(&mask), labels(&truth));
    // Over the core pixels both runs cluster: equal clusters mean equal materials. The core
    // pixels the mesh mask leaves out (its boundary a pixel inside the truth, then the recipe's
    // 5-pixel erosion) are reported as coverage.
    let mut both = (Vec::new(), Vec::new(), Vec::new());
    let mut covered = 0usize;
    for i in (0..core.data.len()).filter(|&i| core.data[i]) {
        if let (Some(a), Some(b)) = (ours[i], theirs[i]) {
            both.0.push(a.max(-1));
            both.1.push(b.max(-1));
            both.2.push(cap.labels.as_raw()[i] as i32);
        }
        covered += ours[i].is_some() as usize;
    }
    Outcome {
        iou: score,
        ari_mesh: adjusted_rand_index(&both.0, &both.2),
        ari_true: adjusted_rand_index(&both.1, &both.2),
        coverage: covered as f64 / core.count() as f64,
        removed: derived.removed_as_background,
        hidden,
        silhouette_iou,
    }
}

struct Outcome {
    iou: f64,
    ari_mesh: f64,
    ari_true: f64,
    coverage: f64,
    removed: usize,
    /// Artefact pixels the support post hides.
    hidden: usize,
    /// IoU of the mesh's silhouette alone (before the spectral refinement).
    silhouette_iou: f64,
}

#[test]
fn the_mesh_gives_the_clustering_mask_of_the_true_silhouette() {
    let cases = [
        Case {
            shape: Shape::Sherd,
            seed: 1,
            elevation_deg: 55.0,
            azimuth_deg: 10.0,
            support: false,
        },
        Case {
            shape: Shape::BowlFragment,
            seed: 2,
            elevation_deg: 35.0,
            azimuth_deg: 70.0,
            support: false,
        },
        Case {
            shape: Shape::FlatSlab,
            seed: 3,
            elevation_deg: 75.0,
            azimuth_deg: -40.0,
            support: true,
        },
        Case {
            shape: Shape::Sherd,
            seed: 4,
            elevation_deg: 40.0,
            azimuth_deg: 150.0,
            support: true,
        },
    ];
    let mut failures = Vec::new();
    for (k, case) in cases.iter().enumerate() {
        let o = run_case(case);
        println!(
            "case {k} ({:?}, el {}, support {}): IoU {:.4}, ARI {:.4} (true mask {:.4}), core \
             coverage {:.4}, {} px removed as background ({} hidden by the post; the silhouette \
             alone: IoU {:.4})",
            case.shape,
            case.elevation_deg,
            case.support,
            o.iou,
            o.ari_mesh,
            o.ari_true,
            o.coverage,
            o.removed,
            o.hidden,
            o.silhouette_iou
        );
        if case.support {
            assert!(
                o.hidden > 200,
                "case {k}: the post hides only {} px",
                o.hidden
            );
        }
        if o.iou < 0.98 || o.ari_true - o.ari_mesh > 0.005 || o.coverage < 0.98 {
            failures.push(format!(
                "case {k}: IoU {:.4}, ARI {:.4} vs {:.4}, coverage {:.4}",
                o.iou, o.ari_mesh, o.ari_true, o.coverage
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn an_hsi_camera_facing_away_falls_back_to_the_spectral_mask_with_a_warning() {
    let mut spec = ArtefactSpec::d53_default(5);
    spec.hsi.bands = 30;
    let artefact = SyntheticArtefact::generate(&spec).unwrap();
    let cap = &artefact.hsi;
    let (lines, samples) = (cap.lines() as usize, cap.samples() as usize);
    // Turned half a turn about its own vertical axis: the camera looks away from the mesh.
    let pose = {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
        Rigid3 {
            rotation: turn * cap.view.cam_from_world.rotation,
            translation: turn * cap.view.cam_from_world.translation,
        }
    };
    let view = CubeData {
        bip: &cap.reflectance,
        lines,
        samples,
        bands: cap.bands(),
        bbl: None,
        ignore_value: None,
    };
    let silhouette = || mesh_silhouette(&artefact.mesh, &cap.view.camera, &pose, lines, samples);
    assert_eq!(silhouette().unwrap().count(), 0);
    let auto = derived_mask(&view, Some(silhouette()), "auto", 0).unwrap();
    assert_eq!(auto.source, MaskSource::Spectral);
    assert!(
        auto.warnings.iter().any(|w| w.contains("does not project")),
        "{:?}",
        auto.warnings
    );
    // The spectral mask on the dark cloth finds the artefact on its own.
    let truth = Mask {
        rows: lines,
        cols: samples,
        data: cap.artefact_pixels(),
    };
    let spectral_iou = iou(auto.mask.as_ref().unwrap(), &truth);
    println!("spectral mask IoU {spectral_iou:.4}");
    assert!(spectral_iou > 0.98, "spectral mask IoU {spectral_iou}");
    let err = derived_mask(&view, Some(silhouette()), "mesh", 0).unwrap_err();
    assert!(format!("{err:#}").contains("does not project"), "{err:#}");
    // A camera of another size than the cube is refused.
    let err =
        mesh_silhouette(&artefact.mesh, &cap.view.camera, &pose, lines + 1, samples).unwrap_err();
    assert!(err.to_string().contains("the cube is"), "{err}");
}

#[test]
fn a_supplied_mask_of_another_shape_or_empty_is_refused() {
    use sherd::pipeline::run::hsi_mask::supplied_mask;
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, w: u32, h: u32, value: u8| {
        let p = dir.path().join(name);
        image::GrayImage::from_pixel(w, h, image::Luma([value]))
            .save(&p)
            .unwrap();
        p
    };
    // The viewfinder's size (larger, same shape) is resized to the cube.
    let ok = supplied_mask(&write("big.png", 1024, 1024, 255), 0, 512, 512).unwrap();
    assert_eq!((ok.rows, ok.cols, ok.count()), (512, 512, 512 * 512));
    let err = supplied_mask(&write("wide.png", 640, 480, 255), 0, 512, 512).unwrap_err();
    assert!(format!("{err:#}").contains("aspect ratio"), "{err:#}");
    // A quarter turn swaps the sides before the comparison.
    supplied_mask(&write("tall.png", 256, 512, 255), 1, 256, 512).unwrap();
    let err = supplied_mask(&write("black.png", 512, 512, 0), 0, 512, 512).unwrap_err();
    assert!(format!("{err:#}").contains("marks no pixel"), "{err:#}");
}
