//! Stage 12 (`12_report`): gathers what the run produced (the best subject for the pictures,
//! the files to show, the targets, the GLB) from the stage records and hands it to
//! [`crate::report::write_report`], which renders without knowing the runner.

use std::collections::BTreeMap;

use crate::report::{
    hotspots_from_reports, html, write_report, Picture, ReportInput, SubjectSource,
};

use super::stage::{Plan, Stage, StageOutput, StageReport};
use super::{Ctx, RunSummary};

/// The pictures' subject, best first: the textured mesh, the mesh, the dense cloud, the
/// sparse points.
fn subject(ctx: &Ctx) -> Option<SubjectSource> {
    if let Some(p) = ctx.output(Stage::Texture, "textured.glb") {
        return Some(SubjectSource::Mesh(p, "textured mesh"));
    }
    if let Some(p) = ctx.output(Stage::Mesh, "mesh.ply") {
        return Some(SubjectSource::Mesh(p, "mesh"));
    }
    if let Some(p) = ctx.output(Stage::Densify, "fused.ply") {
        return Some(SubjectSource::Cloud(p));
    }
    ctx.model_dir().map(SubjectSource::SparseModel)
}

/// Files of earlier stages shown as they are: the HSI pseudo-RGB, the cluster map and mask,
/// the targets' pictures.
fn pictures(ctx: &Ctx) -> Vec<Picture> {
    let mut out = Vec::new();
    let mut add = |stage: Stage, rel: &str, caption: String| {
        if let Some(source) = ctx.output(stage, rel) {
            out.push(Picture {
                source,
                name: rel.replace('/', "_"),
                caption,
            });
        }
    };
    add(Stage::PseudoRgb, "hsi_rgb.png", "HSI pseudo-RGB".into());
    let mask = ctx
        .runner
        .record(Stage::Clustering)
        .and_then(|r| r.notes["mask"].as_str().map(str::to_string))
        .unwrap_or_else(|| "unknown".into());
    add(
        Stage::Clustering,
        "clusters.png",
        format!("HSI cluster map (mask: {mask})"),
    );
    add(
        Stage::Clustering,
        "mask.png",
        format!("HSI artefact mask ({mask})"),
    );
    if let Some(record) = ctx.runner.record(Stage::Targets) {
        for rel in record.outputs.keys().filter(|k| k.ends_with(".png")) {
            add(Stage::Targets, rel, format!("targets: {rel}"));
        }
    }
    out
}

/// Stage 12: writes `report.html` and its pictures. It reruns whenever the run's stage table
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
    let hotspots = match ctx.runner.record(Stage::Targets) {
        Some(record) => {
            let folder = ctx.runner.folder(Stage::Targets);
            let files: Vec<_> = record.outputs.keys().map(|rel| folder.join(rel)).collect();
            hotspots_from_reports(
                files.iter().map(|p| p.as_path()),
                ctx.config().targets.units_per_cm,
            )
        }
        None => Vec::new(),
    };
    let input = ReportInput {
        artefact: summary.artefact.clone(),
        stages: table,
        total_seconds: summary.seconds,
        subject: subject(ctx),
        model_dir: ctx.model_dir(),
        pictures: pictures(ctx),
        hotspots,
        glb: ctx
            .output(Stage::Enriched, "enriched.glb")
            .or_else(|| ctx.output(Stage::Texture, "textured.glb")),
        views: cfg.views,
        picture_size: cfg.picture_size,
    };
    ctx.runner
        .run(Stage::Report, &options, inputs, Plan::Run, |dir| {
            let written = write_report(dir, &input)?;
            Ok(StageOutput {
                files: written.files,
                notes: serde_json::json!({"pictures": written.pictures,
                    "hotspots": written.hotspots, "viewer": written.viewer}),
            })
        })
}
