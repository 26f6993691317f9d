//! `report.html`: the stage table, pictures rendered with our ray caster (the model from
//! several views, the cluster map, the targets), the target list and sherd's own WebGL viewer
//! ([`viewer`], inline, no network or npm) of `enriched.glb` with layer toggles (photo texture,
//! HSI clusters, HSI pseudo-RGB, pXRF and Raman targets, HSI camera).
//!
//! The pictures are plain `<img>` files, so the report shows them from `file://` with no
//! script. Browsers refuse to fetch a GLB from `file://`, so a GLB up to [`MAX_INLINE_GLB`]
//! bytes is embedded as a data URI; a larger one is copied beside the report and needs the
//! folder served over HTTP (`python3 -m http.server -d OUT/12_report`).

pub mod html;
pub mod model_json;
pub mod render;
pub mod viewer;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use nalgebra::{Point3, Vector3};

use crate::pipeline::run::stage::{Plan, Stage, StageOutput, StageReport};
use crate::pipeline::run::{Ctx, RunSummary};

/// GLBs up to this size are embedded in report.html (base64) so the viewer works from a file.
pub const MAX_INLINE_GLB: u64 = 16 << 20;

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// What the pictures show, best first: the textured mesh, the mesh, the dense cloud, the
/// sparse points.
enum Subject {
    Mesh(sherd_raster::Mesh, &'static str),
    Points(Vec<Point3<f32>>, Vec<[u8; 4]>, &'static str),
}

fn subject(ctx: &Ctx) -> anyhow::Result<Option<Subject>> {
    for (stage, rel, what) in [
        (Stage::Texture, "textured.glb", "textured mesh"),
        (Stage::Mesh, "mesh.ply", "mesh"),
    ] {
        if let Some(p) = ctx.output(stage, rel) {
            let mesh = sherd_raster::io::read_mesh(&p)
                .with_context(|| format!("reading {}", p.display()))?;
            return Ok(Some(Subject::Mesh(mesh, what)));
        }
    }
    if let Some(p) = ctx.output(Stage::Densify, "fused.ply") {
        let cloud = sherd_raster::io::ply::read_point_cloud(&p)?;
        return Ok(Some(Subject::Points(
            cloud.positions,
            cloud.colors,
            "dense cloud",
        )));
    }
    if let Some(dir) = ctx.model_dir() {
        let rec = sherd_sfm::model::read_model(&dir)?;
        let (pts, cols) = rec
            .points3d
            .values()
            .map(|p| {
                (
                    p.xyz.cast::<f32>(),
                    [p.color[0], p.color[1], p.color[2], 255],
                )
            })
            .unzip();
        return Ok(Some(Subject::Points(pts, cols, "sparse points")));
    }
    Ok(None)
}

/// The first photo's viewing direction (centre to eye) and its up vector, so the first picture
/// looks like the first photo; else a default.
fn first_view(ctx: &Ctx, centre: &Point3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let fallback = (Vector3::new(0.0, -1.0, 0.5).normalize(), Vector3::z());
    let Some(dir) = ctx.model_dir() else {
        return fallback;
    };
    let Ok(rec) = sherd_sfm::model::read_model(&dir) else {
        return fallback;
    };
    let Some(image) = rec.registered_images().next() else {
        return fallback;
    };
    let world_from_cam = image.cam_from_world.inverse();
    let eye = Point3::from(world_from_cam.translation);
    // Average up of all photos: the turntable axis, or the sky for a facade.
    let up: Vector3<f64> = rec
        .registered_images()
        .map(|i| i.cam_from_world.inverse().rotation * -Vector3::y())
        .sum();
    let d = (eye - centre).try_normalize(1e-12).unwrap_or(fallback.0);
    (d, up.try_normalize(1e-12).unwrap_or(fallback.1))
}

/// A target for the viewer and the report's list.
#[derive(Debug, Clone)]
pub struct Hotspot {
    /// The target's label from its report.
    pub label: String,
    /// The kind of target, as shown in the report (pXRF or Raman).
    pub kind: &'static str,
    /// The target point in the model frame, model units.
    pub position_in_model: [f64; 3],
    /// The surface normal at the target (model frame), as its report gives it.
    pub normal: [f64; 3],
}

/// Targets from the reports of stage 10 (points are in cm there; the model is in model units).
fn hotspots(ctx: &Ctx) -> Vec<Hotspot> {
    let mut out = Vec::new();
    let Some(record) = ctx.runner.record(Stage::Targets) else {
        return out;
    };
    let units = ctx.config().targets.units_per_cm;
    let folder = ctx.runner.folder(Stage::Targets);
    let arr3 = |v: &serde_json::Value| -> Option<[f64; 3]> {
        let a = v.as_array()?;
        Some([
            a.first()?.as_f64()?,
            a.get(1)?.as_f64()?,
            a.get(2)?.as_f64()?,
        ])
    };
    let mut push = |t: &serde_json::Value, kind: &'static str| {
        if let (Some(p), Some(n)) = (arr3(&t["point"]), arr3(&t["normal"])) {
            out.push(Hotspot {
                label: t["label"].as_str().unwrap_or("").to_string(),
                kind,
                position_in_model: p.map(|x| x * units),
                normal: n,
            });
        }
    };
    for rel in record.outputs.keys().filter(|k| k.ends_with(".json")) {
        let Ok(text) = std::fs::read_to_string(folder.join(rel)) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            continue;
        };
        if rel.ends_with("_xrf_report.json") {
            for t in v["targets"].as_array().into_iter().flatten() {
                push(t, "pXRF");
            }
        } else if rel.ends_with("_raman_targets.json") {
            for c in v["results"].as_array().into_iter().flatten() {
                for t in c["targets"].as_array().into_iter().flatten() {
                    push(t, "Raman");
                }
            }
        }
    }
    out
}

fn save_png(img: &image::RgbImage, path: &Path) -> anyhow::Result<()> {
    Ok(sherd_io::write_image(
        path,
        &image::DynamicImage::ImageRgb8(img.clone()),
    )?)
}

/// Stage 11: writes `report.html` and its pictures. It reruns whenever the run's stage table
/// changes (it is the report of this run) and is cheap.
pub(crate) fn report_stage(ctx: &Ctx, summary: &RunSummary) -> anyhow::Result<StageReport> {
    let cfg = ctx.config().report.clone();
    let table: Vec<html::StageRow> = summary
        .stages
        .iter()
        .map(|s| html::StageRow {
            name: s.name.clone(),
            status: s.status.label(),
            seconds: s.seconds,
            work_seconds: s.work_seconds,
            notes: s.notes.clone(),
        })
        .collect();
    let mut inputs = BTreeMap::new();
    for s in &summary.stages {
        if ctx.runner.record(s.stage).is_some() {
            ctx.runner.upstream(s.stage, &mut inputs)?;
        }
    }
    let options = serde_json::json!({"report": cfg, "table": table.iter().map(|r| (&r.name, &r.status)).collect::<Vec<_>>()});
    ctx.runner
        .run(Stage::Report, &options, inputs, Plan::Run, |dir| {
            let pictures = dir.join("pictures");
            std::fs::create_dir_all(&pictures)
                .with_context(|| format!("cannot create {}", pictures.display()))?;
            let mut files = Vec::new();
            let mut figures = Vec::new();
            if let Some(subject) = subject(ctx)? {
                let (positions, what) = match &subject {
                    Subject::Mesh(m, what) => (&m.positions, *what),
                    Subject::Points(p, _, what) => (p, *what),
                };
                if let Some((centre, radius)) = render::extent(positions) {
                    let (first, up) = first_view(ctx, &centre);
                    let views =
                        render::orbit_views(centre, radius, first, up, cfg.views, cfg.picture_size);
                    let caster = match &subject {
                        Subject::Mesh(m, _) => Some(sherd_raster::raycast::RayCaster::new(m)?),
                        Subject::Points(..) => None,
                    };
                    for (i, view) in views.iter().enumerate() {
                        let img = match (&subject, &caster) {
                            (Subject::Mesh(m, _), Some(c)) => render::render_mesh(m, c, view),
                            (Subject::Points(p, col, _), _) => render::render_points(p, col, view),
                            _ => continue,
                        };
                        let rel = format!("pictures/model_{i}.png");
                        save_png(&img, &dir.join(&rel))?;
                        figures.push(html::Figure {
                            src: rel.clone(),
                            caption: format!(
                                "{what}, view {} of {} (ray cast by sherd)",
                                i + 1,
                                views.len()
                            ),
                        });
                        files.push(rel);
                    }
                }
            }
            let mut copy = |stage: Stage, rel: &str, caption: String| -> anyhow::Result<()> {
                if let Some(src) = ctx.output(stage, rel) {
                    let name = format!("pictures/{}", rel.replace('/', "_"));
                    sherd_io::copy_atomic(&src, &dir.join(&name))?;
                    figures.push(html::Figure {
                        src: name.clone(),
                        caption,
                    });
                    files.push(name);
                }
                Ok(())
            };
            copy(Stage::PseudoRgb, "hsi_rgb.png", "HSI pseudo-RGB".into())?;
            let mask = ctx
                .runner
                .record(Stage::Clustering)
                .and_then(|r| r.notes["mask"].as_str().map(str::to_string))
                .unwrap_or_else(|| "unknown".into());
            copy(
                Stage::Clustering,
                "clusters.png",
                format!("HSI cluster map (mask: {mask})"),
            )?;
            copy(
                Stage::Clustering,
                "mask.png",
                format!("HSI artefact mask ({mask})"),
            )?;
            if let Some(record) = ctx.runner.record(Stage::Targets) {
                for rel in record.outputs.keys().filter(|k| k.ends_with(".png")) {
                    copy(Stage::Targets, rel, format!("targets: {rel}"))?;
                }
            }
            let spots = hotspots(ctx);
            let glb = ctx
                .output(Stage::Enriched, "enriched.glb")
                .or_else(|| ctx.output(Stage::Texture, "textured.glb"));
            let viewer = match &glb {
                Some(g) => {
                    let size = std::fs::metadata(g).map(|m| m.len()).unwrap_or(u64::MAX);
                    let src = if size <= MAX_INLINE_GLB {
                        let bytes = std::fs::read(g)
                            .with_context(|| format!("cannot read {}", g.display()))?;
                        viewer::glb_data_uri(&bytes)
                    } else {
                        sherd_io::copy_atomic(g, &dir.join("model.glb"))?;
                        files.push("model.glb".into());
                        "model.glb".into()
                    };
                    html::Viewer::Sherd { glb: src }
                }
                None => html::Viewer::Missing("no textured GLB in this run".into()),
            };
            let page = html::page(&html::Page {
                artefact: &summary.artefact,
                stages: &table,
                total_seconds: summary.seconds,
                figures: &figures,
                hotspots: &spots,
                viewer: &viewer,
            });
            sherd_io::write_atomic(&dir.join("report.html"), page.as_bytes())?;
            files.push("report.html".into());
            Ok(StageOutput {
                files,
                notes: serde_json::json!({"pictures": figures.len(), "hotspots": spots.len(),
                    "viewer": matches!(viewer, html::Viewer::Sherd { .. })}),
            })
        })
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (plain, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(super::base64(plain.as_bytes()), encoded);
        }
    }
}
