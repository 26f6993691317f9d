//! The demo's stages: each runs one part of sherd on the synthetic scene and measures it against
//! the scene's ground truth.
//!
//! Memory: the stages that need pixels read the written photos back (`sift`: a bounded subset,
//! decoded at SIFT's size, a few at a time; `sfm`: the sparse chain reads the files as it needs
//! them); the others use the mesh, the cameras and the per-view silhouettes.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;
use sherd_raster::raycast::{FaceBuffer, PerspectiveView, RayCaster};
use sherd_raster::Mesh;
use sherd_sfm::model::{
    compare, read_model, write_model, CompareOptions, Image, ImageId, ModelFormat, Reconstruction,
};
use sherd_sift::{Features, SiftExtractionOptions, SiftMatchingOptions};
use sherd_synth::{SynthView, SyntheticArtefact, WrittenArtefact};

use super::Check;

/// The views' cameras and poses as a COLMAP reconstruction (no points). Views that share
/// intrinsics share a camera.
pub fn ground_truth_model(views: &[SynthView]) -> Reconstruction {
    let mut rec = Reconstruction::new();
    for (i, view) in views.iter().enumerate() {
        let existing = rec
            .cameras
            .values()
            .find(|c| c.camera == view.camera)
            .map(|c| c.id);
        let camera_id = existing.unwrap_or_else(|| rec.add_camera(view.camera.clone()));
        let id = ImageId(i as u32 + 1);
        rec.images.insert(
            id,
            Image {
                id,
                name: image_file_name(&view.name),
                camera_id,
                cam_from_world: view.cam_from_world,
                registered: true,
                points2d: Vec::new(),
            },
        );
    }
    rec
}

/// Writes the true model (binary and text) and the mesh; checks the model reads back
/// identically.
pub fn write_truth(
    artefact: &SyntheticArtefact,
    out: &Path,
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    let truth = ground_truth_model(&artefact.views);
    let bin_dir = out.join("truth").join("sparse");
    let txt_dir = out.join("truth").join("sparse_txt");
    for (dir, format) in [
        (&bin_dir, ModelFormat::Binary),
        (&txt_dir, ModelFormat::Text),
    ] {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        write_model(&truth, dir, format)?;
    }
    sherd_raster::io::write_mesh(out.join("truth").join("mesh.ply"), &artefact.mesh)?;
    for (dir, label) in [(&bin_dir, "binary"), (&txt_dir, "text")] {
        let back = read_model(dir)?;
        let cmp = compare(&truth, &back, &CompareOptions::default())?;
        checks.push(Check::at_least(
            "model",
            format!("{label} model read back: images registered"),
            cmp.common as f64,
            truth.images.len() as f64,
        ));
        checks.push(Check::at_most(
            "model",
            format!("{label} model read back: max rotation error (deg)"),
            cmp.rotation_error_deg.max,
            1e-9,
        ));
    }
    Ok(())
}

/// Back-projects every hit pixel of the ray-cast face buffers and checks that the point lies on
/// the triangle the buffer names, at the barycentric position it gives.
pub fn raster(artefact: &SyntheticArtefact, checks: &mut Vec<Check>) -> anyhow::Result<()> {
    let caster = RayCaster::new(&artefact.mesh)?;
    let size = object_size(&artefact.mesh);
    let mut max_off_plane = 0f64;
    let mut max_bary = 0f64;
    let mut hits = 0usize;
    for view in artefact.views.iter().take(4) {
        let pv = PerspectiveView::new(&view.camera, view.cam_from_world)?;
        let fb = caster.face_buffer(&pv);
        let world_from_cam = view.cam_from_world.inverse();
        for row in 0..fb.height {
            for col in 0..fb.width {
                let i = (row * fb.width + col) as usize;
                if fb.face[i] < 0 {
                    continue;
                }
                hits += 1;
                let p = point_at_pixel(&fb, view, &world_from_cam, col, row);
                let [a, b, c] = caster.face_vertices(fb.face[i] as u32);
                let n = (b - a).cross(&(c - a)).normalize();
                max_off_plane = max_off_plane.max((p - a).dot(&n).abs() / size);
                let [u, v] = fb.barycentric[i];
                let q = a.coords * (1.0 - u as f64 - v as f64)
                    + b.coords * u as f64
                    + c.coords * v as f64;
                max_bary = max_bary.max((p.coords - q).norm() / size);
            }
        }
    }
    checks.push(Check::at_least(
        "raster",
        "pixels hit in 4 views",
        hits as f64,
        1000.0,
    ));
    checks.push(Check::at_most(
        "raster",
        "max distance of depth point to its face (of object size)",
        max_off_plane,
        1e-5,
    ));
    checks.push(Check::at_most(
        "raster",
        "max depth point vs barycentric point (of object size)",
        max_bary,
        1e-4,
    ));
    Ok(())
}

/// Most photos the sift stage reads, and most pixels in all (it reads photos back from disk).
const SIFT_MAX_VIEWS: usize = 24;
const SIFT_MAX_PIXELS: f64 = 200e6;

/// SIFT on neighbouring views of the lowest ring (at most [`SIFT_MAX_VIEWS`] views and
/// [`SIFT_MAX_PIXELS`] in all), read back from the written photos at SIFT's size; matching of
/// neighbouring views; each match is checked against the geometry: the 3D surface point under
/// the first keypoint must project onto the second. (A ring is enough for the check; SfM
/// extracts every view again.)
pub fn sift(
    artefact: &SyntheticArtefact,
    written: &WrittenArtefact,
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    let opts = SiftExtractionOptions::default();
    let views = &artefact.views;
    let pixels = views
        .first()
        .map_or(1.0, |v| v.camera.width as f64 * v.camera.height as f64);
    let max_views = ((SIFT_MAX_PIXELS / pixels) as usize).clamp(2, SIFT_MAX_VIEWS);
    let pairs: Vec<(usize, usize)> = neighbour_pairs(views, 1)
        .into_iter()
        .take(max_views - 1)
        .collect();
    let mut used: Vec<usize> = pairs.iter().flat_map(|&(i, j)| [i, j]).collect();
    used.sort_unstable();
    used.dedup();
    let extracted: Vec<Features> = used
        .par_iter()
        .map(|&i| {
            let path = &written.photos[i];
            sherd_sift::extract_file_sized(path, None, &opts)
                .map(|(f, _, _)| f)
                .with_context(|| format!("SIFT on {}", path.display()))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut features: Vec<Option<Features>> = vec![None; views.len()];
    for (&i, f) in used.iter().zip(extracted) {
        features[i] = Some(f);
    }
    let features: Vec<Features> = features
        .into_iter()
        .map(Option::unwrap_or_default)
        .collect();
    let mean_kp = used
        .iter()
        .map(|&i| features[i].keypoints.len())
        .sum::<usize>() as f64
        / used.len().max(1) as f64;
    checks.push(Check::at_least(
        "sift",
        format!("mean keypoints per view ({} views)", used.len()),
        mean_kp,
        200.0,
    ));

    let caster = RayCaster::new(&artefact.mesh)?;
    // Face buffers of the first view of each pair only.
    let mut buffers: Vec<Option<FaceBuffer>> = vec![None; views.len()];
    for &(i, _) in &pairs {
        let v = &views[i];
        buffers[i] = Some(caster.face_buffer(&PerspectiveView::new(&v.camera, v.cam_from_world)?));
    }
    let match_opts = SiftMatchingOptions::default();
    let mut total = 0usize;
    let mut correct = 0usize;
    for &(i, j) in &pairs {
        let matches = sherd_sift::match_descriptors(
            &features[i].descriptors,
            &features[j].descriptors,
            &match_opts,
        )?;
        let (vi, vj) = (&views[i], &views[j]);
        let world_from_i = vi.cam_from_world.inverse();
        for m in matches {
            let k1 = features[i].keypoints[m.idx1 as usize];
            let k2 = features[j].keypoints[m.idx2 as usize];
            let (col, row) = (k1.x.floor() as u32, k1.y.floor() as u32);
            let Some(fb) = &buffers[i] else {
                continue;
            };
            if col >= fb.width || row >= fb.height || fb.face[(row * fb.width + col) as usize] < 0 {
                total += 1;
                continue;
            }
            // The surface point under the keypoint's pixel centre, then at the keypoint itself
            // by moving along the local ray at the same depth.
            let depth = fb.depth[(row * fb.width + col) as usize] as f64;
            let xy = vi
                .camera
                .cam_from_img(Point2::new(k1.x as f64, k1.y as f64));
            let p_world =
                world_from_i.transform_point(&Point3::new(xy.x * depth, xy.y * depth, depth));
            let p_cam_j = vj.cam_from_world.transform_point(&p_world);
            total += 1;
            if let Some(px) = vj.camera.project(&p_cam_j.coords) {
                if (px - Point2::new(k2.x as f64, k2.y as f64)).norm() <= 3.0 {
                    correct += 1;
                }
            }
        }
    }
    let per_pair = total as f64 / pairs.len().max(1) as f64;
    checks.push(Check::at_least(
        "sift",
        "matches per neighbouring pair",
        per_pair,
        50.0,
    ));
    checks.push(Check::at_least(
        "sift",
        "match precision vs true geometry (3 px)",
        correct as f64 / total.max(1) as f64,
        0.9,
    ));
    Ok(())
}

/// Pairs of views next to each other on the same ring, for the lowest `max_rings` rings.
fn neighbour_pairs(views: &[SynthView], max_rings: usize) -> Vec<(usize, usize)> {
    let mut rings: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
    for (i, v) in views.iter().enumerate() {
        let c = v.centre_in_world();
        rings
            .entry((c.z * 1000.0).round() as i64)
            .or_default()
            .push(i);
    }
    let mut pairs = Vec::new();
    for ring in rings.values().take(max_rings) {
        for w in ring.windows(2) {
            pairs.push((w[0], w[1]));
        }
    }
    pairs
}

/// Largest extent of the mesh's bounding box.
fn object_size(mesh: &Mesh) -> f64 {
    mesh.bounds()
        .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
        .unwrap_or(1.0)
}

/// The world point seen at the centre of pixel (col, row), from the buffer's depth.
fn point_at_pixel(
    fb: &FaceBuffer,
    view: &SynthView,
    world_from_cam: &sherd_raster::Rigid3,
    col: u32,
    row: u32,
) -> Point3<f64> {
    let depth = fb.depth[(row * fb.width + col) as usize] as f64;
    let xy = view
        .camera
        .cam_from_img(Point2::new(col as f64 + 0.5, row as f64 + 0.5));
    let p_cam = Vector3::new(xy.x * depth, xy.y * depth, depth);
    world_from_cam.transform_point(&Point3::from(p_cam))
}

/// The file name of a view's image: its name, with `.png` unless it already has an extension.
pub(super) fn image_file_name(view_name: &str) -> String {
    if Path::new(view_name).extension().is_some() {
        view_name.to_string()
    } else {
        format!("{view_name}.png")
    }
}

/// The sparse chain (SIFT, matching, verification, mapping) on the rendered views, compared with
/// the true cameras after a similarity alignment.
pub fn sfm(
    artefact: &SyntheticArtefact,
    written: &WrittenArtefact,
    known_intrinsics: bool,
    checks: &mut Vec<Check>,
) -> anyhow::Result<Reconstruction> {
    use crate::pipeline::sparse::{default_camera, run_sparse, SparseImage, SparseOptions};
    let views = &artefact.views;
    // The written photos, read by the sparse chain as it needs them (named by file name, as
    // the views are).
    let images: Vec<SparseImage> = written.photos.iter().map(SparseImage::from_path).collect();
    let Some(first) = views.first() else {
        anyhow::bail!("the scene has no views");
    };
    let (camera, opts) = if known_intrinsics {
        // The true intrinsics as a known, fixed camera (as a calibrated camera would give).
        let opts = SparseOptions {
            calibrated: true,
            mapper: sherd_sfm::mapper::MapperOptions {
                ba_refine_focal_length: false,
                ba_refine_extra_params: false,
                ..Default::default()
            },
            ..SparseOptions::default()
        };
        (first.camera.clone(), opts)
    } else {
        // As with an EXIF focal length: the initial focal is the true one, distortion unknown.
        let mut camera = default_camera(first.camera.width, first.camera.height);
        camera.params[0] = first.camera.focal_lengths().0;
        let opts = SparseOptions {
            calibrated: true,
            ..SparseOptions::default()
        };
        (camera, opts)
    };
    let result = run_sparse(&images, &camera, &opts)?;
    tracing::info!(
        "sparse: extraction {:.2} s, matching {:.2} s, verification {:.2} s, mapping {:.2} s, {} verified pairs",
        result.timings.extraction,
        result.timings.matching,
        result.timings.verification,
        result.timings.mapping,
        result.num_verified_pairs
    );
    let ours = result.reconstruction;
    let truth = ground_truth_model(views);
    checks.push(Check::at_least(
        "sfm",
        "registered views",
        ours.num_registered_images() as f64,
        truth.images.len() as f64,
    ));
    let cmp = compare(&truth, &ours, &CompareOptions::default())?;
    checks.push(Check::at_most(
        "sfm",
        "max rotation error vs truth (deg)",
        cmp.rotation_error_deg.max,
        0.1,
    ));
    checks.push(Check::at_most(
        "sfm",
        "max centre error vs truth (of extent)",
        cmp.centre_error_rel_extent.max,
        1e-2,
    ));
    let mut worst: Vec<_> = cmp.per_image.iter().collect();
    worst.sort_by(|a, b| b.rotation_error_deg.total_cmp(&a.rotation_error_deg));
    for e in worst.iter().take(3) {
        tracing::info!(
            "sfm: {} rotation error {:.3} deg, centre error {:.4} of extent",
            e.name,
            e.rotation_error_deg,
            e.centre_error_rel_extent
        );
    }
    checks.push(Check::at_most(
        "sfm",
        "mean rotation error vs truth (deg)",
        cmp.rotation_error_deg.mean,
        0.1,
    ));
    let true_tracks = super::truth_tracks::true_track_stats(views, &written.silhouettes, &ours);
    tracing::info!("sfm: tracks re-triangulated with the true cameras: {true_tracks:?}");
    checks.push(Check::at_most(
        "sfm",
        "keypoint error vs true cameras, mean (px)",
        true_tracks.mean_px,
        0.5,
    ));
    checks.push(Check::at_most(
        "sfm",
        "keypoint bias vs true cameras, |mean signed| (px)",
        true_tracks.mean_signed_px.norm(),
        0.05,
    ));
    // Where bundle adjustment of the same tracks goes when it starts from the truth: the
    // pose error that the keypoint noise alone implies (a lower bound for the mapper).
    let mut from_truth = super::truth_tracks::with_true_cameras(views, &ours);
    let ba = sherd_sfm::ba::BundleOptions {
        refine_focal_length: !known_intrinsics,
        refine_extra_params: !known_intrinsics,
        ..Default::default()
    };
    sherd_sfm::ba::adjust_reconstruction(&mut from_truth, &ba)?;
    let cmp_truth = compare(&truth, &from_truth, &CompareOptions::default())?;
    tracing::info!(
        "sfm: BA started from the true cameras: rotation error max {:.3} mean {:.3} deg, reprojection rms {:.3} px (ours {:.3} px)",
        cmp_truth.rotation_error_deg.max,
        cmp_truth.rotation_error_deg.mean,
        from_truth.reprojection_stats().rms,
        ours.reprojection_stats().rms
    );
    let reproj = ours.reprojection_stats();
    checks.push(Check::at_most(
        "sfm",
        "mean reprojection error (px)",
        reproj.mean,
        0.5,
    ));
    Ok(ours)
}

/// HSI clustering (default recipe) of the artefact's reflectance cube in the true mask; ARI of
/// the clusters against the painted regions seen by the HSI camera, over the artefact's pixels.
/// Returns the label image (the ids `labels.png` holds) for the run's own mask to be compared.
pub fn hsi(artefact: &SyntheticArtefact, checks: &mut Vec<Check>) -> anyhow::Result<Vec<u16>> {
    use sherd_segment::metrics::adjusted_rand_index;
    use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
    let cap = &artefact.hsi;
    let (lines, samples) = (cap.lines() as usize, cap.samples() as usize);
    let cube = CubeData {
        bip: &cap.reflectance,
        lines,
        samples,
        bands: cap.bands(),
        bbl: None,
        ignore_value: None,
    };
    // The true artefact mask (the run's own, from the mesh, is checked against this one).
    let mask = sherd_segment::mask::mask_from_array(&cap.artefact_pixels(), lines, samples)?;
    let out = cluster_cube(
        &cube,
        Some(&mask),
        &ClusterOptions::for_recipe(Recipe::Default),
    )?;
    let (ours, truth): (Vec<i32>, Vec<i32>) = out
        .post
        .labels
        .iter()
        .zip(cap.labels.as_raw())
        .zip(&out.mask.data)
        .filter(|(_, inside)| **inside)
        .map(|((label, t), _)| (label.map_or(-1, |v| v.max(-1)), *t as i32))
        .unzip();
    checks.push(Check::at_least(
        "hsi",
        format!(
            "cluster ARI vs painted regions ({} clusters)",
            out.post.n_clusters
        ),
        adjusted_rand_index(&ours, &truth),
        0.9,
    ));
    Ok(sherd_segment::output::label_ids(&out.post))
}
