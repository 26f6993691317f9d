//! A textured, tilted plane rendered by exact pinhole projection from five known cameras:
//! PatchMatch depths and the fused cloud must match the true plane.

use nalgebra::{Matrix3, Vector3};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use sherd_mvs::{
    densify_from, densify_images, DensifyOptions, MemoryImages, MvsError, Pinhole, Progress, Scene,
    SparsePoint, View, ViewImage,
};
use sherd_raster::io::ply::{read_point_cloud, write_point_cloud_ply, PlyFormat};

const W: u32 = 160;
const H: u32 = 120;

fn hash(i: i64, j: i64) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Value noise: bilinear interpolation of a hashed lattice, two octaves.
fn texture(x: f64, y: f64) -> f64 {
    let octave = |s: f64, seed: i64| {
        let (gx, gy) = (x / s, y / s);
        let (i, j) = (gx.floor(), gy.floor());
        let (fx, fy) = (gx - i, gy - j);
        let (i, j) = (i as i64 + seed, j as i64);
        let a = hash(i, j) * (1.0 - fx) + hash(i + 1, j) * fx;
        let b = hash(i, j + 1) * (1.0 - fx) + hash(i + 1, j + 1) * fx;
        a * (1.0 - fy) + b * fy
    };
    0.65 * octave(0.09, 0) + 0.35 * octave(0.25, 1000)
}

struct Plane {
    normal: Vector3<f64>,
    offset: f64,
}

fn plane() -> Plane {
    let normal = Vector3::new(0.25, -0.15, -1.0).normalize();
    Plane {
        offset: normal.dot(&Vector3::new(0.0, 0.0, 5.0)),
        normal,
    }
}

fn views() -> Vec<View> {
    let camera = Pinhole {
        fx: 150.0,
        fy: 150.0,
        cx: 80.0,
        cy: 60.0,
        width: W,
        height: H,
    };
    let centres = [
        (0.0, 0.0),
        (-0.5, 0.1),
        (0.5, -0.1),
        (-0.25, -0.3),
        (0.3, 0.35),
    ];
    centres
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| {
            let centre = Vector3::new(x, y, 0.0);
            // A slight rotation about y, so views are not all parallel.
            let a = 0.02 * (i as f64 - 2.0);
            let r = Matrix3::new(a.cos(), 0.0, a.sin(), 0.0, 1.0, 0.0, -a.sin(), 0.0, a.cos());
            View {
                name: format!("v{i}.png"),
                camera,
                rotation_cam_from_world: r,
                translation_cam_from_world: -(r * centre),
            }
        })
        .collect()
}

/// Depth (camera z) of the plane at pixel coordinates (u, v).
fn true_depth(view: &View, plane: &Plane, u: f64, v: f64) -> f64 {
    let c = &view.camera;
    let ray_in_cam = Vector3::new((u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.0);
    let ray_in_world = view.rotation_cam_from_world.transpose() * ray_in_cam;
    let centre = view.centre_in_world();
    (plane.offset - plane.normal.dot(&centre)) / plane.normal.dot(&ray_in_world)
}

fn render(view: &View, plane: &Plane) -> ViewImage {
    let mut rgb = Vec::with_capacity((W * H) as usize);
    for y in 0..H {
        for x in 0..W {
            // 3x3 supersampling: a box-filtered pixel, as a real sensor integrates.
            let mut sum = 0.0;
            for sy in 0..3 {
                for sx in 0..3 {
                    let u = x as f64 + (sx as f64 + 0.5) / 3.0;
                    let v = y as f64 + (sy as f64 + 0.5) / 3.0;
                    let p = view.unproject(u, v, true_depth(view, plane, u, v));
                    sum += texture(p.x, p.y);
                }
            }
            let g = (sum / 9.0 * 255.0).round().clamp(0.0, 255.0) as u8;
            rgb.push([g, g, g]);
        }
    }
    ViewImage::from_rgb(W, H, rgb)
}

/// The five views, their rendered images and sparse plane points seen by every view (as SfM
/// would give).
fn scene_and_images() -> (Scene, Vec<ViewImage>) {
    let plane = plane();
    let views = views();
    let images: Vec<ViewImage> = views.iter().map(|v| render(v, &plane)).collect();
    // Sparse points: plane points seen by every view (as SfM would give).
    let mut points = Vec::new();
    for i in 0..15 {
        for j in 0..10 {
            let (u, v) = (20.0 + 8.0 * i as f64, 15.0 + 9.0 * j as f64);
            let p = views[0].unproject(u, v, true_depth(&views[0], &plane, u, v));
            points.push(SparsePoint {
                position_in_world: p,
                views: (0..views.len() as u32).collect(),
            });
        }
    }
    let scene = Scene {
        views: views.clone(),
        points,
    };
    (scene, images)
}

/// Stops once the depth maps have begun and `should_stop` was asked `after` more times; counts
/// the depth maps finished.
struct StopMidway {
    after: usize,
    began: AtomicBool,
    asked: AtomicUsize,
    maps_done: AtomicUsize,
}

impl Progress for StopMidway {
    fn begin(&self, step: &str, _total: usize) {
        if step == "depth maps" {
            self.began.store(true, Ordering::SeqCst);
        }
    }
    fn tick(&self, step: &str) {
        if step == "depth maps" {
            self.maps_done.fetch_add(1, Ordering::SeqCst);
        }
    }
    fn should_stop(&self) -> bool {
        self.began.load(Ordering::SeqCst) && self.asked.fetch_add(1, Ordering::SeqCst) >= self.after
    }
}

/// Densification stopped during the depth maps returns `Cancelled` from inside the views'
/// PatchMatch runs (no view runs on to its end) and leaves nothing in its scratch folder's place.
#[test]
fn densify_stops_when_cancelled() {
    let (scene, images) = scene_and_images();
    let scratch = tempfile::tempdir().unwrap();
    let options = DensifyOptions {
        resolution_level: 0,
        ..Default::default()
    };
    // A few checks past the per-view ones, so the stop lands between rows of a sweep: each
    // view's run asks once per row of each sweep, far more than this.
    let progress = StopMidway {
        after: scene.views.len() + 8,
        began: AtomicBool::new(false),
        asked: AtomicUsize::new(0),
        maps_done: AtomicUsize::new(0),
    };
    let result = densify_from(
        &scene,
        &MemoryImages(&images),
        &options,
        &scratch.path().join("work"),
        &progress,
    );
    assert!(
        matches!(result, Err(MvsError::Cancelled(_))),
        "not cancelled: {:?}",
        result.err()
    );
    assert_eq!(progress.maps_done.load(Ordering::SeqCst), 0);
    assert!(!scratch.path().join("work").exists());
}

#[test]
fn plane_depths_and_fused_points_match_truth() {
    let plane = plane();
    let (scene, images) = scene_and_images();
    let views = scene.views.clone();
    let mut options = DensifyOptions {
        resolution_level: 0,
        coarse_iterations: 3,
        ..Default::default()
    };
    options.view_selection.num_sources = 4;
    let dense = densify_images(&scene, &images, &options).unwrap();

    // Depth maps: most pixels estimated, and those within 1 % of the truth.
    let map = &dense.depth_maps.get(0).unwrap();
    let mut estimated = 0;
    let mut accurate = 0;
    for y in 0..H as usize {
        for x in 0..W as usize {
            let d = map.depth[y * W as usize + x] as f64;
            if d <= 0.0 || map.cost[y * W as usize + x] > options.fusion.max_cost {
                continue;
            }
            estimated += 1;
            let truth = true_depth(&views[0], &plane, x as f64 + 0.5, y as f64 + 0.5);
            if ((d - truth) / truth).abs() < 0.01 {
                accurate += 1;
            }
        }
    }
    let total = (W * H) as f64;
    assert!(
        estimated as f64 > 0.7 * total,
        "only {estimated} of {total} pixels estimated"
    );
    assert!(
        accurate as f64 > 0.95 * estimated as f64,
        "{accurate} of {estimated} within 1 %"
    );

    // Fused cloud: close to the plane, with normals along it and at least 3 views each.
    let cloud = &dense.cloud;
    assert!(
        cloud.len() as f64 > 0.5 * total,
        "{} fused points",
        cloud.len()
    );
    let mut near = 0;
    let mut aligned = 0;
    for (p, n) in cloud.positions.iter().zip(&cloud.normals) {
        let p = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        // 0.5 % of the depth (about 0.75 pixel of footprint).
        if (plane.normal.dot(&p) - plane.offset).abs() < 0.025 {
            near += 1;
        }
        let n = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        // Within about 15 degrees of the true normal.
        if n.dot(&plane.normal).abs() > 0.966 {
            aligned += 1;
        }
    }
    let len = cloud.len() as f64;
    eprintln!(
        "{} points: {near} near the plane, {aligned} with aligned normals",
        cloud.len()
    );
    assert!(
        near as f64 > 0.98 * len,
        "{near} of {len} points near the plane"
    );
    assert!(
        aligned as f64 > 0.9 * len,
        "{aligned} of {len} normals within 15 degrees"
    );
    let views = cloud.views.as_ref().expect("fusion records view lists");
    assert!((0..cloud.len()).all(|i| views.views_of(i).len() >= 3));

    // Memory bounds change nothing: with no cache at all (every image and map read back from
    // the scratch folder at each use) the maps and the cloud are the same.
    let uncached = densify_images(
        &scene,
        &images,
        &DensifyOptions {
            cache_mb: 0,
            ..options.clone()
        },
    )
    .unwrap();
    assert_eq!(&uncached.cloud, cloud);
    for v in 0..scene.views.len() {
        assert_eq!(
            uncached.depth_maps.get(v).unwrap(),
            dense.depth_maps.get(v).unwrap()
        );
    }
    // The streaming fusion is the in-memory one.
    let maps: Vec<_> = (0..scene.views.len())
        .map(|v| dense.depth_maps.get(v).unwrap())
        .collect();
    let in_memory = sherd_mvs::fuse(&dense.views, &images, &maps, &options.fusion).unwrap();
    assert_eq!(&in_memory, cloud);

    // The written PLY (OpenMVS layout: xyz, normals, colours, view_indices) reads back whole.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dense.ply");
    write_point_cloud_ply(&path, cloud, PlyFormat::BinaryLittleEndian).unwrap();
    assert_eq!(&read_point_cloud(&path).unwrap(), cloud);
}

#[test]
fn masked_pixels_are_skipped_and_sources_are_selected_by_baseline() {
    let plane = plane();
    let views = views();
    let mut images: Vec<ViewImage> = views.iter().map(|v| render(v, &plane)).collect();
    // Reference mask: only the left half takes part.
    images[0].mask = Some(
        (0..(W * H) as usize)
            .map(|i| (i % W as usize) < (W as usize) / 2)
            .collect(),
    );
    let mut points = Vec::new();
    for i in 0..10 {
        let (u, v) = (20.0 + 12.0 * i as f64, 60.0);
        let p = views[0].unproject(u, v, true_depth(&views[0], &plane, u, v));
        points.push(SparsePoint {
            position_in_world: p,
            views: (0..views.len() as u32).collect(),
        });
    }
    // A sixth view at the reference's centre: no baseline, it must not be chosen.
    let mut twin = views[0].clone();
    twin.name = "twin.png".into();
    let mut scene = Scene {
        views: views.clone(),
        points,
    };
    scene.views.push(twin);
    for p in &mut scene.points {
        p.views.push(5);
    }
    let selection = sherd_mvs::ViewSelectionOptions {
        num_sources: 3,
        min_shared_points: 5,
        ..Default::default()
    };
    let sources = sherd_mvs::select_sources(&scene, 0, &selection);
    assert_eq!(sources.len(), 3);
    assert!(
        !sources.contains(&5) && !sources.contains(&0),
        "{sources:?}"
    );
    let range = sherd_mvs::depth_range_from_points(&scene, 0).unwrap();
    let depths: Vec<f64> = scene
        .points
        .iter()
        .map(|p| views[0].point_in_cam(&p.position_in_world).z)
        .collect();
    assert!(
        depths.iter().all(|d| *d > range.0 && *d < range.1),
        "{range:?}"
    );

    let input = sherd_mvs::StereoInput {
        reference: &views[0],
        reference_image: &images[0],
        sources: sources
            .iter()
            .map(|&s| (&views[s], &images[s], None))
            .collect(),
        depth_range: range,
        init: None,
    };
    let map = sherd_mvs::patch_match(
        &input,
        &sherd_mvs::PatchMatchOptions::default(),
        4,
        false,
        0,
    );
    let mut inside_good = 0;
    for y in 0..H as usize {
        for x in 0..W as usize {
            let d = map.depth[y * W as usize + x] as f64;
            if x >= W as usize / 2 {
                assert_eq!(d, 0.0, "masked pixel ({x}, {y}) has a depth");
            } else if (d - true_depth(&views[0], &plane, x as f64 + 0.5, y as f64 + 0.5)).abs()
                < 0.05
            {
                inside_good += 1;
            }
        }
    }
    assert!(
        inside_good as f64 > 0.8 * (W * H / 2) as f64,
        "{inside_good} good pixels"
    );
}
