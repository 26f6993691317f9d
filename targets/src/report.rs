//! The JSON reports `<a>_xrf_report.json` and `<a>_raman_targets.json`: the reference's schemas
//! (spec §8.2, §8.3; field order kept) plus versioned additions (schema_version, 3D normal,
//! approach pose, robot frame, camera, parameters). Schema: `targets/schema/targets.schema.json`.

use std::path::Path;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraJson;
use crate::raman::{RamanCluster, RamanSource};
use crate::xrf::XrfTarget;
use crate::{Selection, TargetOptions, TargetsError};

/// The `schema_version` the reports carry.
pub const SCHEMA_VERSION: &str = "sherd-targets/1";

/// `robot_from_model`: x_robot = scale · R · x_model + t (model units in, robot units out).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobotFromModel {
    /// Scale factor.
    pub scale: f64,
    /// Rotation as a quaternion (w, x, y, z).
    pub rotation_wxyz: [f64; 4],
    /// Translation (robot units).
    pub translation: [f64; 3],
}

impl RobotFromModel {
    /// Reads a `robot_from_model` JSON; refuses a non-positive scale or a zero rotation.
    pub fn read(path: &Path) -> Result<Self, TargetsError> {
        let text = std::fs::read_to_string(path).map_err(|e| TargetsError::io(path, e))?;
        let t: Self = serde_json::from_str(&text)
            .map_err(|e| TargetsError::file(path, format!("not a robot_from_model JSON: {e}")))?;
        let q = t.rotation_wxyz;
        if !(t.scale.is_finite() && t.scale > 0.0)
            || (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) < 1e-12
        {
            return Err(TargetsError::file(
                path,
                "scale must be positive and the rotation non-zero",
            ));
        }
        Ok(t)
    }
    fn rotation(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.rotation_wxyz;
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    }
}

/// Where the report's numbers come from, beyond the selection.
#[derive(Debug, Clone)]
pub struct ReportContext {
    /// Artefact name, as written in the reports.
    pub artifact: String,
    /// Mesh file, as written in the reports.
    pub mesh: String,
    /// Best silhouette IoU when the camera was registered from silhouettes.
    pub silhouette_iou: Option<f64>,
    /// "model", "json" or "registration".
    pub camera_source: String,
    /// The HSI camera (translation in model units).
    pub camera: CameraJson,
    /// Model units per centimetre.
    pub units_per_cm: f64,
    /// Distance of the approach position from the surface along the normal (cm).
    pub standoff_cm: f64,
    /// Transform to the robot frame, when known.
    pub robot_from_model: Option<RobotFromModel>,
}

fn r(x: f64, d: i32) -> f64 {
    let p = 10f64.powi(d);
    let v = (x * p).round() / p;
    if v == 0.0 {
        0.0
    } else {
        v
    }
}
fn r3(p: &[f64; 3], d: i32) -> [f64; 3] {
    [r(p[0], d), r(p[1], d), r(p[2], d)]
}

/// Where a tool approaches a target from.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Approach {
    /// The point `standoff_cm` out from the target along its normal.
    pub position: [f64; 3],
    /// Unit approach direction (the inward normal).
    pub direction: [f64; 3],
}

/// A target in the robot frame (`robot_from_model` applied).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RobotPose {
    /// Target point (robot units).
    pub point: [f64; 3],
    /// Unit normal (robot frame).
    pub normal: [f64; 3],
    /// Approach in the robot frame.
    pub approach: Approach,
}

fn poses(
    ctx: &ReportContext,
    p: &Point3<f64>,
    n: &Vector3<f64>,
) -> ([f64; 3], Approach, Option<RobotPose>) {
    let n = n / (n.norm() + 1e-20);
    let pos = p + ctx.standoff_cm * n;
    let approach = Approach {
        position: r3(&pos.coords.into(), 4),
        direction: r3(&(-n).into(), 6),
    };
    let robot = ctx.robot_from_model.as_ref().map(|t| {
        let q = t.rotation();
        let tr = Vector3::from(t.translation);
        let map = |x: &Point3<f64>| t.scale * (q * (x.coords * ctx.units_per_cm)) + tr;
        let rn = q * n;
        RobotPose {
            point: r3(&map(p).into(), 6),
            normal: r3(&rn.into(), 6),
            approach: Approach {
                position: r3(&map(&pos).into(), 6),
                direction: r3(&(-rn).into(), 6),
            },
        }
    });
    (r3(&n.into(), 6), approach, robot)
}

/// One pXRF square in the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct XrfTargetJson {
    /// `Rank 1 (Best)`, `Rank 2`, ...
    pub label: String,
    /// Centre (cm, mesh axes).
    pub point: [f64; 3],
    /// Half the side of the square (cm).
    pub half_size: f64,
    /// Raw roughness score of the reference (lower is flatter).
    pub h: f64,
    /// Distance to the rim (cm); `None` without a rim.
    pub rim_dist: Option<f64>,
    /// 1-based rank.
    pub rank: usize,
    /// Centre vertex id.
    pub vertex: u32,
    /// Unit normal at the centre.
    pub normal: [f64; 3],
    /// Approach (cm, mesh axes).
    pub approach: Approach,
    /// The target in the robot frame, when `robot_from_model` is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotPose>,
    /// Ranking score (lower is better).
    pub score: f64,
    /// Smallest footprint-normal agreement with the centre normal.
    pub min_normal_dot: f64,
    /// Closer to the rim than the pXRF `min_rim_dist_cm`.
    pub near_rim: bool,
}

/// A report's camera: its source and the camera JSON.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CameraReport {
    /// `model`, `json` or `registration`.
    pub source: String,
    /// The camera (its fields are flattened into this object).
    #[serde(flatten)]
    pub camera: CameraJson,
}

/// The pXRF report, `<a>_xrf_report.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct XrfReport {
    /// Artefact name.
    pub artifact: String,
    /// Mesh file.
    pub mesh: String,
    /// Best silhouette IoU when the camera was registered from silhouettes.
    pub silhouette_iou: Option<f64>,
    /// The squares, by rank.
    pub targets: Vec<XrfTargetJson>,
    /// [`SCHEMA_VERSION`].
    pub schema_version: String,
    /// Unit of the positions: `cm`.
    pub units: String,
    /// Model units per centimetre.
    pub units_per_cm: f64,
    /// Approach standoff (cm).
    pub standoff_cm: f64,
    /// Faces the HSI camera sees.
    pub visible_faces: usize,
    /// Rim vertices.
    pub rim_vertices: usize,
    /// The HSI camera.
    pub camera: CameraReport,
    /// The pXRF and rim options used.
    pub parameters: serde_json::Value,
}

/// One Raman target in the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RamanTargetJson {
    /// `Rank N (XRF)` or `Rank N (auto)`.
    pub label: String,
    /// Surface point (cm, mesh axes).
    pub point: [f64; 3],
    /// Pixels of the blob it came from.
    pub n_px: Option<usize>,
    /// `xrf` (a reused pXRF target) or `auto`.
    pub source: String,
    /// The pXRF target's rank, for a reused one.
    pub xrf_rank: Option<usize>,
    /// 1-based rank in its cluster.
    pub rank: usize,
    /// Pixel (x, y) in the label image.
    pub pixel: Option<[f64; 2]>,
    /// Unit surface normal.
    pub normal: [f64; 3],
    /// Approach (cm, mesh axes).
    pub approach: Approach,
    /// The target in the robot frame, when `robot_from_model` is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotPose>,
    /// Distance to the rim (cm); `None` without a rim.
    pub rim_dist: Option<f64>,
    /// Closer to the rim than the Raman `min_rim_dist_cm`.
    pub near_rim: bool,
}

/// One cluster in the Raman report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RamanClusterJson {
    /// Position in the cluster list (largest first).
    pub cluster: usize,
    /// Colour in the cluster image.
    pub color: [u8; 3],
    /// True when the cluster got no targets.
    pub skipped: bool,
    /// Why it was skipped, short.
    pub reason: Option<String>,
    /// Faces its pixels see.
    pub n_faces: Option<usize>,
    /// Its targets, by rank.
    pub targets: Vec<RamanTargetJson>,
    /// Cluster id in the label image.
    pub label_id: u16,
    /// Pixels of the cluster.
    pub n_px: usize,
    /// Why it was skipped, in a sentence.
    pub detail: Option<String>,
}

/// The Raman report, `<a>_raman_targets.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RamanReport {
    /// Artefact name.
    pub artifact: String,
    /// Mesh file.
    pub mesh: String,
    /// Best silhouette IoU when the camera was registered from silhouettes.
    pub silhouette_iou: Option<f64>,
    /// HSI pixels every target (and pXRF claim) keeps inside its cluster (registration
    /// uncertainty); absent in reports written before it existed.
    #[serde(default)]
    pub margin_px: f64,
    /// One entry per cluster, largest first.
    pub results: Vec<RamanClusterJson>,
    /// [`SCHEMA_VERSION`].
    pub schema_version: String,
    /// Unit of the positions: `cm`.
    pub units: String,
    /// The HSI camera.
    pub camera: CameraReport,
}

fn camera_report(ctx: &ReportContext) -> CameraReport {
    CameraReport {
        source: ctx.camera_source.clone(),
        camera: ctx.camera.clone(),
    }
}

/// The pXRF report of a selection.
pub fn xrf_report(sel: &Selection, options: &TargetOptions, ctx: &ReportContext) -> XrfReport {
    let min_rim = options.xrf.min_rim_dist_cm;
    let targets = sel.xrf.iter().map(|t: &XrfTarget| {
        let (normal, approach, robot) = poses(ctx, &t.point_cm, &t.normal);
        XrfTargetJson {
            label: t.label(),
            point: r3(&t.point_cm.coords.into(), 4),
            half_size: r(t.half_size, 4),
            h: r(t.h, 6),
            rim_dist: t.rim_dist_cm.map(|d| r(d, 3)),
            rank: t.rank,
            vertex: t.vertex,
            normal,
            approach,
            robot,
            score: r(t.score, 6),
            min_normal_dot: r(t.min_normal_dot, 6),
            near_rim: t.rim_dist_cm.is_some_and(|d| d < min_rim),
        }
    });
    let x = &options.xrf;
    let parameters = serde_json::json!({
        "scales": x.scales,
        "min_normal_dot": x.min_normal_dot,
        "rim_angle_deg": options.rim.rim_angle_deg,
        "min_rim_dist_cm": x.min_rim_dist_cm,
        "weights": {"curvature": 1.0, "normal": x.weight_normal, "concavity": x.weight_concavity, "rim": x.weight_rim},
        "max_candidates": x.max_candidates,
        "max_height_factor": x.max_height_factor,
        "rim_policy": format!("{:?}", x.rim_policy),
        "perspective_view": options.rim.perspective_view,
        "boundary_is_rim": options.rim.boundary_is_rim,
        "crease_is_rim": options.rim.crease_is_rim,
    });
    XrfReport {
        artifact: ctx.artifact.clone(),
        mesh: ctx.mesh.clone(),
        silhouette_iou: ctx.silhouette_iou.map(|v| r(v, 4)),
        targets: targets.collect(),
        schema_version: SCHEMA_VERSION.into(),
        units: "cm".into(),
        units_per_cm: ctx.units_per_cm,
        standoff_cm: ctx.standoff_cm,
        visible_faces: sel.num_visible_faces,
        rim_vertices: sel.rim.steep_vertices.len(),
        camera: camera_report(ctx),
        parameters,
    }
}

/// The Raman report of a selection.
pub fn raman_report(sel: &Selection, options: &TargetOptions, ctx: &ReportContext) -> RamanReport {
    let min_rim = options.raman.min_rim_dist_cm;
    let results = sel.raman.iter().map(|c: &RamanCluster| RamanClusterJson {
        cluster: c.cluster,
        color: c.color,
        skipped: c.skipped,
        reason: c.reason.clone(),
        n_faces: c.n_faces,
        targets: c
            .targets
            .iter()
            .map(|t| {
                let (normal, approach, robot) = poses(ctx, &t.point_cm, &t.normal);
                RamanTargetJson {
                    label: t.label(),
                    point: r3(&t.point_cm.coords.into(), 4),
                    n_px: t.n_px,
                    source: match t.source {
                        RamanSource::Xrf => "xrf".into(),
                        RamanSource::Auto => "auto".into(),
                    },
                    xrf_rank: t.xrf_rank,
                    rank: t.rank,
                    pixel: t.pixel.map(|p| [r(p[0], 2), r(p[1], 2)]),
                    normal,
                    approach,
                    robot,
                    rim_dist: t.rim_dist_cm.map(|d| r(d, 3)),
                    near_rim: t.rim_dist_cm.is_some_and(|d| d < min_rim),
                }
            })
            .collect(),
        label_id: c.label_id,
        n_px: c.n_px,
        detail: c.detail.clone(),
    });
    RamanReport {
        artifact: ctx.artifact.clone(),
        mesh: ctx.mesh.clone(),
        silhouette_iou: ctx.silhouette_iou.map(|v| r(v, 4)),
        margin_px: r(options.raman.margin_px, 3),
        results: results.collect(),
        schema_version: SCHEMA_VERSION.into(),
        units: "cm".into(),
        camera: camera_report(ctx),
    }
}

/// Writes `bytes` to `path` through the one atomic writer (`sherd_io`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TargetsError> {
    Ok(sherd_io::write_atomic(path, bytes)?)
}

/// Writes `value` as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TargetsError> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| TargetsError::file(path, e.to_string()))?;
    write_atomic(path, text.as_bytes())
}
