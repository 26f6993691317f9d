//! The full pipeline (`sherd run`) on the synthetic artefact, and its result against the truth:
//! camera poses after a similarity alignment, the HSI camera, the mesh surface, the targets.

use std::path::Path;

use anyhow::Context;
use nalgebra::Point3;
use sherd_raster::raycast::RayCaster;
use sherd_raster::Sim3;
use sherd_sfm::model::{compare, read_model, CompareOptions, Reconstruction};
use sherd_synth::surface::{sample_surface, SurfaceDistance};
use sherd_synth::SyntheticArtefact;

use super::Check;
use crate::pipeline::run::{run_artefact_with, Progress, RunConfig, RunSummary};

/// The run options the demo uses: the true intrinsics as a known, fixed PINHOLE camera (as a
/// calibrated camera gives), two threads.
pub fn demo_run_config(artefact: &SyntheticArtefact, threads: usize) -> RunConfig {
    let mut config = RunConfig::default();
    if let Some(v) = artefact.views.first() {
        config.camera.model = v.camera.model.name().to_string();
        config.camera.params = v.camera.params.clone();
        config.camera.fix_intrinsics = true;
    }
    config.run.threads = threads;
    // The sherd is an open shell whose underside no photo sees: Poisson extrapolates a flare
    // past the rim, and the default 2-cell trim keeps up to 2 cells (about 1.1 % of the
    // object) of it (mesh 88 % within 1 % of the true surface). The fused cloud is dense
    // (hundreds of points per cell face), so half a cell keeps every supported face: 98.6 %,
    // completeness unchanged (measured on the same fused cloud). The density-adaptive part
    // of the trim (2 local spacings, the default, for clouds of uneven density) keeps the flare
    // along the rim, where the samples thin out: 87.4 % with it.
    config.mesh.trim_cells = 0.5;
    config.mesh.trim_spacings = 0.0;
    // The HSI camera's fixed optics are known to its user (as the Specim IQ's).
    config.targets.hsi_focal_px = artefact.hsi.view.camera.params[0];
    config
}

/// Runs the pipeline on `artefact_dir` into `out_dir`.
pub fn run_pipeline(
    artefact_dir: &Path,
    out_dir: &Path,
    config: &RunConfig,
    progress: &dyn Progress,
) -> anyhow::Result<RunSummary> {
    run_artefact_with(artefact_dir, out_dir, Some(config), progress)
        .context("sherd run on the synthetic artefact")
}

/// The truth's photo cameras as a reconstruction (for `compare`).
fn truth_model(artefact: &SyntheticArtefact) -> Reconstruction {
    super::stages::ground_truth_model(&artefact.views)
}

/// Pose checks; returns the similarity that maps the run's model frame onto the truth's.
pub fn check_poses(
    artefact: &SyntheticArtefact,
    summary: &RunSummary,
    checks: &mut Vec<Check>,
) -> anyhow::Result<Option<Sim3>> {
    let Some(model_dir) = &summary.model_dir else {
        checks.push(Check::at_least("run", "sparse model produced", 0.0, 1.0));
        return Ok(None);
    };
    let ours = read_model(model_dir)?;
    let truth = truth_model(artefact);
    let cmp = compare(&truth, &ours, &CompareOptions::default())?;
    checks.push(Check::at_least(
        "run",
        "photos registered",
        cmp.common as f64,
        truth.images.len() as f64,
    ));
    checks.push(Check::at_most(
        "run",
        "max photo rotation error vs truth (deg)",
        cmp.rotation_error_deg.max,
        0.1,
    ));
    checks.push(Check::at_most(
        "run",
        "mean photo rotation error vs truth (deg)",
        cmp.rotation_error_deg.mean,
        0.1,
    ));
    checks.push(Check::at_most(
        "run",
        "max photo centre error vs truth (of extent)",
        cmp.centre_error_rel_extent.max,
        1e-2,
    ));
    // The HSI camera: the one the pipeline writes (stage 09, refined once the mesh exists),
    // else the model image that is not a photo; aligned with the photos' similarity.
    let hsi_truth = &artefact.hsi.view;
    let hsi_sfm = ours
        .registered_images()
        .find(|i| truth.image_by_name(&i.name).is_none())
        .map(|i| i.cam_from_world);
    let hsi_written = match &summary.hsi_camera_dir {
        Some(dir) => read_model(dir)?
            .registered_images()
            .next()
            .map(|i| i.cam_from_world),
        None => None,
    };
    let rotation_error = |pose: &sherd_raster::Rigid3| {
        let aligned = cmp.alignment.transform_rigid(pose);
        sherd_raster::pose::rotation_angle(&aligned.rotation, &hsi_truth.cam_from_world.rotation)
            .to_degrees()
    };
    if let (Some(sfm), Some(_)) = (&hsi_sfm, &hsi_written) {
        tracing::info!(
            "HSI camera rotation error of the SfM pose: {:.4} deg",
            rotation_error(sfm)
        );
    }
    match hsi_written.or(hsi_sfm) {
        Some(pose) => {
            let aligned = cmp.alignment.transform_rigid(&pose);
            let rot = sherd_raster::pose::rotation_angle(
                &aligned.rotation,
                &hsi_truth.cam_from_world.rotation,
            )
            .to_degrees();
            let centre = (aligned.centre() - hsi_truth.centre_in_world()).norm();
            checks.push(Check::at_most(
                "run",
                "HSI camera rotation error vs truth (deg)",
                rot,
                0.1,
            ));
            checks.push(Check::at_most(
                "run",
                "HSI camera centre error (of object size)",
                centre / artefact.object_size(),
                1e-2,
            ));
        }
        None => checks.push(Check::at_least("run", "HSI image registered", 0.0, 1.0)),
    }
    Ok(Some(cmp.alignment))
}

/// Surface accuracy: samples of the reconstructed mesh (aligned to the truth) within 1 % of the
/// object size of the true surface; completeness the other way round.
pub fn check_mesh(
    artefact: &SyntheticArtefact,
    summary: &RunSummary,
    truth_from_model: &Sim3,
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    let Some(path) = &summary.mesh else {
        checks.push(Check::at_least("run", "mesh produced", 0.0, 1.0));
        return Ok(());
    };
    let mut mesh = sherd_raster::io::read_mesh(path)?;
    for p in &mut mesh.positions {
        *p = truth_from_model
            .transform_point(&p.cast::<f64>())
            .cast::<f32>();
    }
    let accuracy = mesh_accuracy(&mesh, &artefact.mesh, 0.01)?;
    checks.push(Check::at_least(
        "run",
        "mesh samples within 1% of size of the true surface",
        accuracy.within,
        0.95,
    ));
    // Informative: the finer tolerances show what photometric refinement (`mesh.refine`) does.
    for tolerance in [0.001, 0.002, 0.005] {
        let finer = mesh_accuracy(&mesh, &artefact.mesh, tolerance)?;
        checks.push(Check::at_least(
            "run",
            format!(
                "mesh samples within {}% of size of the true surface",
                100.0 * tolerance
            ),
            finer.within,
            0.0,
        ));
    }
    if let Some(completeness) = accuracy.completeness {
        // Informative: the underside and the inside of the rim may not be seen by any photo.
        checks.push(Check::at_least(
            "run",
            "true surface within 1% of size of the mesh (completeness)",
            completeness,
            0.0,
        ));
    }
    Ok(())
}

/// How close a mesh is to a true one (both in the truth's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshAccuracy {
    /// Share of 20,000 samples of the mesh within the tolerance of the true surface.
    pub within: f64,
    /// Share of 20,000 samples of the true surface within the tolerance of the mesh (`None`
    /// for a mesh without extent).
    pub completeness: Option<f64>,
    /// The tolerance, in scene units.
    pub tolerance: f64,
}

/// [`MeshAccuracy`] at `relative_tolerance` times the true mesh's largest bounding-box side.
pub fn mesh_accuracy(
    mesh: &sherd_raster::Mesh,
    truth: &sherd_raster::Mesh,
    relative_tolerance: f64,
) -> anyhow::Result<MeshAccuracy> {
    let size = truth
        .bounds()
        .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
        .unwrap_or(0.0);
    let tolerance = relative_tolerance * size;
    let within = |samples: &[Point3<f64>], surface: &SurfaceDistance| {
        let n = samples
            .iter()
            .filter(|p| surface.distance(p) <= tolerance)
            .count();
        n as f64 / samples.len().max(1) as f64
    };
    let truth_surface =
        SurfaceDistance::new(truth, 2.0 * tolerance).context("true mesh has no extent")?;
    let ours = sample_surface(mesh, 20_000, 1);
    let completeness = SurfaceDistance::new(mesh, 2.0 * tolerance).map(|our_surface| {
        let truth_samples = sample_surface(truth, 20_000, 2);
        within(&truth_samples, &our_surface)
    });
    Ok(MeshAccuracy {
        within: within(&ours, &truth_surface),
        completeness,
        tolerance,
    })
}

/// A target read from the run's JSON reports, in the model frame.
struct Target {
    kind: &'static str,
    point_in_model: Point3<f64>,
    /// The cluster label of a Raman target.
    label_id: Option<u16>,
}

fn read_targets(summary: &RunSummary) -> anyhow::Result<Vec<Target>> {
    use sherd_targets::report::{RamanReport, XrfReport};
    let mut units_per_cm = 1.0;
    let mut out = Vec::new();
    let read = |p: &Path| -> anyhow::Result<String> {
        std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))
    };
    for p in summary
        .target_jsons
        .iter()
        .filter(|p| p.to_string_lossy().ends_with("_xrf_report.json"))
    {
        let r: XrfReport = serde_json::from_str(&read(p)?)
            .with_context(|| format!("{}: not an XRF report", p.display()))?;
        if r.units_per_cm > 0.0 {
            units_per_cm = r.units_per_cm;
        }
        out.extend(r.targets.iter().map(|t| Target {
            kind: "xrf",
            point_in_model: Point3::from(t.point) * units_per_cm,
            label_id: None,
        }));
    }
    for p in summary
        .target_jsons
        .iter()
        .filter(|p| p.to_string_lossy().ends_with("_raman_targets.json"))
    {
        let r: RamanReport = serde_json::from_str(&read(p)?)
            .with_context(|| format!("{}: not a Raman report", p.display()))?;
        for c in r.results.iter().filter(|c| !c.skipped) {
            out.extend(c.targets.iter().map(|t| Target {
                kind: "raman",
                point_in_model: Point3::from(t.point) * units_per_cm,
                label_id: Some(c.label_id),
            }));
        }
    }
    Ok(out)
}

/// The true region that most pixels of each cluster label cover (cluster label image and the
/// true HSI label image have the cube's orientation, datacube_angle 0).
fn cluster_regions(
    artefact: &SyntheticArtefact,
    label_png: &Path,
) -> anyhow::Result<std::collections::HashMap<u16, u8>> {
    let img = image::open(label_png)
        .with_context(|| format!("cannot read {}", label_png.display()))?
        .into_luma16();
    let truth = &artefact.hsi.labels;
    if img.dimensions() != truth.dimensions() {
        anyhow::bail!(
            "{}: {:?} labels for a {:?} HSI image",
            label_png.display(),
            img.dimensions(),
            truth.dimensions()
        );
    }
    let mut votes: std::collections::HashMap<u16, std::collections::HashMap<u8, usize>> =
        Default::default();
    for (c, t) in img.as_raw().iter().zip(truth.as_raw()) {
        *votes.entry(*c).or_default().entry(*t).or_default() += 1;
    }
    Ok(votes
        .into_iter()
        .filter_map(|(c, v)| v.into_iter().max_by_key(|(_, n)| *n).map(|(t, _)| (c, t)))
        .collect())
}

/// Every target must lie on the true surface, be seen by the HSI camera, lie inside the true
/// region of its cluster (Raman) and away from the rim.
pub fn check_targets(
    artefact: &SyntheticArtefact,
    summary: &RunSummary,
    truth_from_model: &Sim3,
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    let targets = read_targets(summary)?;
    checks.push(Check::at_least(
        "run",
        "targets produced",
        targets.len() as f64,
        1.0,
    ));
    if targets.is_empty() {
        return Ok(());
    }
    let size = artefact.object_size();
    let mesh = &artefact.mesh;
    let surface = SurfaceDistance::new(mesh, 0.05 * size).context("true mesh has no extent")?;
    let rim = artefact.parts.as_ref().map(|parts| {
        let mut m = mesh.clone();
        m.faces = m.faces[parts.rim.clone()].to_vec();
        m
    });
    let rim_distance = rim
        .as_ref()
        .and_then(|m| SurfaceDistance::new(m, 0.05 * size));
    let caster = RayCaster::new(mesh)?;
    let hsi = &artefact.hsi.view;
    let centre = hsi.centre_in_world();
    let regions = match &summary.label_image {
        Some(p) => Some(cluster_regions(artefact, p)?),
        None => None,
    };
    let mut counts = [0usize; 4]; // on surface, visible, in region, off rim
    let mut raman = 0usize;
    for t in &targets {
        let p = truth_from_model.transform_point(&t.point_in_model);
        if surface.distance(&p) <= 0.01 * size {
            counts[0] += 1;
        }
        let dir = p - centre;
        let visible = caster
            .closest_hit(&centre, &dir, 0.0, f64::INFINITY)
            .is_some_and(|hit| (hit.t - 1.0).abs() * dir.norm() <= 0.01 * size);
        counts[1] += visible as usize;
        if rim_distance
            .as_ref()
            .is_none_or(|r| r.distance(&p) > 0.01 * size)
        {
            counts[3] += 1;
        }
        if let (Some(label), Some(regions)) = (t.label_id, &regions) {
            raman += 1;
            let in_cam = hsi.cam_from_world.transform_point(&p);
            let truth_label = hsi.camera.project(&in_cam.coords).and_then(|px| {
                let (c, r) = (px.x.floor(), px.y.floor());
                (c >= 0.0
                    && r >= 0.0
                    && (c as u32) < hsi.camera.width
                    && (r as u32) < hsi.camera.height)
                    .then(|| artefact.hsi.labels.get_pixel(c as u32, r as u32)[0])
            });
            if truth_label.is_some() && truth_label == regions.get(&label).copied() {
                counts[2] += 1;
            }
        } else if t.kind == "xrf" {
            counts[2] += 1; // XRF squares are not tied to a region
        }
    }
    let n = targets.len() as f64;
    for (k, what) in [
        "targets on the true surface (within 1% of size)",
        "targets seen by the true HSI camera",
        "targets inside the true region of their cluster",
        "targets off the true rim (more than 1% of size)",
    ]
    .iter()
    .enumerate()
    {
        checks.push(Check::at_least("run", *what, counts[k] as f64 / n, 1.0));
    }
    tracing::info!(
        "targets: {} ({} Raman), valid counts {:?}",
        targets.len(),
        raman,
        counts
    );
    Ok(())
}

/// The clustering mask the run made without `hsi/mask.png` (the mesh's silhouette in its HSI
/// camera) against the true silhouette, and its clustering against the clustering in the true
/// mask (`true_mask_labels`, label ids as `labels.png` holds them): the ARI of each against the
/// painted regions over the same pixels (the true silhouette less the recipe's 5-pixel erosion).
pub fn check_hsi_mask(
    artefact: &SyntheticArtefact,
    summary: &RunSummary,
    true_mask_labels: &[u16],
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    use sherd_segment::mask::{erode_cross, Mask};
    use sherd_segment::metrics::adjusted_rand_index;
    let Some(labels_png) = &summary.label_image else {
        checks.push(Check::at_least("run", "HSI clustering produced", 0.0, 1.0));
        return Ok(());
    };
    let folder = labels_png
        .parent()
        .context("label image without a folder")?;
    let truth = &artefact.hsi.labels;
    let (cols, rows) = truth.dimensions();
    let true_mask = Mask {
        rows: rows as usize,
        cols: cols as usize,
        data: artefact.hsi.artefact_pixels(),
    };
    let mask_png = folder.join("mask.png");
    let iou = match image::open(&mask_png) {
        Ok(img) => {
            let img = img.into_luma8();
            if img.dimensions() != (cols, rows) {
                anyhow::bail!(
                    "{}: {:?}, not {cols} x {rows}",
                    mask_png.display(),
                    img.dimensions()
                );
            }
            let ours = Mask {
                rows: rows as usize,
                cols: cols as usize,
                data: img.as_raw().iter().map(|&v| v > 127).collect(),
            };
            sherd_segment::background::iou(&ours, &true_mask)
        }
        Err(_) => 0.0, // no mask written: the run clustered every pixel
    };
    checks.push(Check::at_least(
        "run",
        "HSI mask from the mesh: IoU with the true silhouette",
        iou,
        0.98,
    ));
    let run_labels = image::open(labels_png)
        .with_context(|| format!("cannot read {}", labels_png.display()))?
        .into_luma16();
    if run_labels.dimensions() != (cols, rows) || true_mask_labels.len() != run_labels.len() {
        anyhow::bail!(
            "{}: not a {cols} x {rows} label image",
            labels_png.display()
        );
    }
    let core = erode_cross(&true_mask, 5);
    let select = |labels: &[u16]| -> (Vec<i32>, Vec<i32>) {
        labels
            .iter()
            .zip(truth.as_raw())
            .zip(&core.data)
            .filter(|(_, inside)| **inside)
            .map(|((l, t), _)| (*l as i32, *t as i32))
            .unzip()
    };
    let (ours, t) = select(run_labels.as_raw());
    let (theirs, _) = select(true_mask_labels);
    let difference = adjusted_rand_index(&ours, &t) - adjusted_rand_index(&theirs, &t);
    tracing::info!("HSI mask IoU {iou:.4}, ARI difference to the true mask {difference:+.4}");
    checks.push(Check::at_most(
        "run",
        "cluster ARI loss, mesh mask vs true mask",
        -difference,
        0.005,
    ));
    Ok(())
}

/// Copies a folder tree (the stage folders a second run resumes from).
fn copy_tree(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
    for entry in
        std::fs::read_dir(from).with_context(|| format!("cannot read {}", from.display()))?
    {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_tree(&entry.path(), &target)?;
        } else {
            sherd_io::copy_atomic(&entry.path(), &target)?;
        }
    }
    Ok(())
}

/// The run's targets (its mask from the mesh) against a second run, resumed from the same
/// stages 01-08, with the true mask supplied as `hsi/mask.png`: the same number of targets of
/// each kind, and each within the Raman footprint (half size) of its counterpart.
pub fn check_supplied_mask_targets(
    artefact_dir: &Path,
    run_dir: &Path,
    summary: &RunSummary,
    config: &RunConfig,
    truth_from_model: &Sim3,
    checks: &mut Vec<Check>,
) -> anyhow::Result<()> {
    let mask_dir = run_dir.with_file_name("run_supplied_mask");
    if mask_dir.exists() {
        std::fs::remove_dir_all(&mask_dir)
            .with_context(|| format!("cannot clear {}", mask_dir.display()))?;
    }
    for stage in crate::pipeline::run::STAGES.iter().take(8) {
        let from = run_dir.join(stage);
        if from.is_dir() {
            copy_tree(&from, &mask_dir.join(stage))?;
        }
    }
    let supplied = artefact_dir.join("hsi/mask.png");
    sherd_io::copy_atomic(&artefact_dir.join("truth/hsi_mask.png"), &supplied)?;
    let with_mask = run_pipeline(artefact_dir, &mask_dir, config, &super::StageLines);
    std::fs::remove_file(&supplied).context("cannot remove the supplied HSI mask")?;
    let with_mask = with_mask?;
    let (ours, theirs) = (read_targets(summary)?, read_targets(&with_mask)?);
    let count = |t: &[Target], kind: &str| t.iter().filter(|t| t.kind == kind).count() as f64;
    let mut count_diff = 0.0f64;
    for kind in ["xrf", "raman"] {
        count_diff = count_diff.max((count(&ours, kind) - count(&theirs, kind)).abs());
    }
    checks.push(Check::at_most(
        "run",
        "targets with hsi/mask.png vs from the mesh: count difference per kind",
        count_diff,
        0.0,
    ));
    // Distances in the truth's frame (metres), as a share of the object size.
    let to_truth = |p: &Point3<f64>| truth_from_model.transform_point(p);
    let mut worst = 0.0f64;
    let mut identical = 0usize;
    for t in &ours {
        let d = theirs
            .iter()
            .filter(|o| o.kind == t.kind)
            .map(|o| (to_truth(&o.point_in_model) - to_truth(&t.point_in_model)).norm())
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
        identical += (d < 1e-9) as usize;
    }
    tracing::info!(
        "targets with the true mask: {identical} of {} identical, worst shift {:.2} mm",
        ours.len(),
        worst * 1000.0
    );
    // Within the Raman spot (the measurement's footprint): the robot measures the same place.
    let footprint_m = sherd_targets::raman::RamanOptions::default().half_size_cm / 100.0;
    checks.push(Check::at_most(
        "run",
        format!(
            "targets with hsi/mask.png vs from the mesh: worst shift (m; {identical}/{} identical)",
            ours.len()
        ),
        worst,
        footprint_m,
    ));
    Ok(())
}
