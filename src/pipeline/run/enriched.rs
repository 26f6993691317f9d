//! Stage 11: `enriched.glb`, the enriched model in one file (RIS3D-style): the textured mesh,
//! the HSI cluster map and pseudo-RGB image as material variants seen through the HSI camera,
//! the per-vertex cluster (`_CLUSTER`), the HSI camera as a glTF camera, and every pXRF and
//! Raman target as a node with its record in `extras`. Layout: [`sherd_raster::io::enriched_glb`]
//! and the README. Memory: the textured mesh, two HSI-sized images and the GLB being built.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::json;
use sherd_raster::io::{
    approach_rotation, read_gltf, write_enriched_glb, EnrichedGlb, GltfCamera, HsiLayer,
    HsiOverlay, LayerSampling, Marker, MarkerGroup,
};
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Mesh, Texture};
use sherd_targets::report::{RamanReport, XrfReport};

use super::hsi_stages::single_camera;
use super::projection::vertex_pixels;
use super::sfm_stages::HSI_IMAGE_NAME;
use super::stage::{Plan, Stage, StageOutput, StageReport};
use super::Ctx;

/// Folder name of the stage.
pub const STAGE: Stage = Stage::Enriched;

fn read_texture(path: &Path) -> anyhow::Result<Texture> {
    let img = image::open(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .into_rgba8();
    Ok(Texture {
        width: img.width(),
        height: img.height(),
        rgba: img.into_raw(),
    })
}

/// The target reports of stage 10, parsed.
struct Targets {
    xrf: Option<XrfReport>,
    raman: Option<RamanReport>,
}

fn read_reports(paths: &[PathBuf]) -> anyhow::Result<Targets> {
    let mut out = Targets {
        xrf: None,
        raman: None,
    };
    for p in paths {
        let name = p.to_string_lossy();
        let text = || std::fs::read_to_string(p).with_context(|| format!("cannot read {name}"));
        if name.ends_with("_xrf_report.json") {
            out.xrf = Some(
                serde_json::from_str(&text()?)
                    .with_context(|| format!("{name}: not an XRF report"))?,
            );
        } else if name.ends_with("_raman_targets.json") {
            out.raman = Some(
                serde_json::from_str(&text()?)
                    .with_context(|| format!("{name}: not a Raman report"))?,
            );
        }
    }
    Ok(out)
}

/// A marker at `point_cm` (model units = cm x `units_per_cm`) facing `approach`.
fn marker(
    name: String,
    point_cm: [f64; 3],
    approach: [f64; 3],
    units_per_cm: f64,
    extras: serde_json::Value,
) -> Marker {
    Marker {
        name,
        translation: point_cm.map(|v| v * units_per_cm),
        rotation: approach_rotation(nalgebra::Vector3::from(approach)),
        extras: Some(extras),
    }
}

fn marker_groups(t: &Targets) -> Vec<MarkerGroup> {
    let units_per_cm = t.xrf.as_ref().map_or(1.0, |r| r.units_per_cm);
    let mut groups = Vec::new();
    if let Some(r) = &t.xrf {
        let half = r.targets.first().map(|t| t.half_size * units_per_cm);
        groups.push(MarkerGroup {
            name: "pXRF targets".into(),
            color: [1.0, 0.55, 0.0],
            size: None,
            footprint_half_width: half,
            extras: Some(json!({"kind": "pxrf", "units": "model", "units_per_cm": units_per_cm})),
            markers: r
                .targets
                .iter()
                .map(|x| {
                    marker(
                        format!("pXRF {}", x.rank),
                        x.point,
                        x.approach.direction,
                        units_per_cm,
                        json!({
                            "kind": "pxrf",
                            "rank": x.rank,
                            "cluster": null,
                            "footprint": {"half_size_cm": x.half_size, "min_normal_dot": x.min_normal_dot},
                            "point_cm": x.point,
                            "normal": x.normal,
                            "approach": x.approach,
                            "robot_pose": x.robot,
                            "rim_dist_cm": x.rim_dist,
                        }),
                    )
                })
                .collect(),
        });
    }
    if let Some(r) = &t.raman {
        let markers = r
            .results
            .iter()
            .filter(|c| !c.skipped)
            .flat_map(|c| {
                c.targets.iter().map(move |x| {
                    marker(
                        format!("Raman {}.{}", c.label_id, x.rank),
                        x.point,
                        x.approach.direction,
                        units_per_cm,
                        json!({
                            "kind": "raman",
                            "rank": x.rank,
                            "cluster": c.label_id,
                            "cluster_color": c.color,
                            "source": x.source,
                            "xrf_rank": x.xrf_rank,
                            "footprint": {"pixel": x.pixel, "n_px": x.n_px, "margin_px": r.margin_px},
                            "point_cm": x.point,
                            "normal": x.normal,
                            "approach": x.approach,
                            "robot_pose": x.robot,
                            "rim_dist_cm": x.rim_dist,
                        }),
                    )
                })
            })
            .collect();
        groups.push(MarkerGroup {
            name: "Raman targets".into(),
            color: [0.0, 0.8, 1.0],
            size: None,
            footprint_half_width: None,
            extras: Some(json!({"kind": "raman", "units": "model", "units_per_cm": units_per_cm})),
            markers,
        });
    }
    groups
}

pub(crate) fn enriched(ctx: &Ctx, target_jsons: &[PathBuf]) -> anyhow::Result<StageReport> {
    let Some(glb) = ctx.output(Stage::Texture, "textured.glb") else {
        return ctx.runner.run(
            STAGE,
            &(),
            BTreeMap::new(),
            Plan::Skip("no textured mesh".into()),
            |_| Ok(StageOutput::default()),
        );
    };
    let mut inputs = BTreeMap::new();
    for stage in [
        Stage::PseudoRgb,
        Stage::Texture,
        Stage::HsiCamera,
        Stage::Clustering,
        Stage::Targets,
    ] {
        if ctx.runner.record(stage).is_some() {
            ctx.runner.upstream(stage, &mut inputs)?;
        }
    }
    let camera_dir = ctx
        .output(Stage::HsiCamera, "colmap/cameras.txt")
        .and_then(|p| p.parent().map(Path::to_path_buf));
    let labels = ctx.output(Stage::Clustering, "labels.png");
    let clusters = ctx.output(Stage::Clustering, "clusters.png");
    let pseudo_rgb = ctx.output(Stage::PseudoRgb, HSI_IMAGE_NAME);
    let name = ctx.artefact.name.clone();
    ctx.runner.run(STAGE, &(), inputs, Plan::Run, |dir| {
        let mesh: Mesh = read_gltf(&glb).with_context(|| format!("reading {}", glb.display()))?;
        let targets = read_reports(target_jsons)?;
        let mut enriched = EnrichedGlb::new(&mesh);
        enriched.texture_encoding = sherd_raster::io::TextureEncoding::Jpeg(90);
        enriched.marker_groups = marker_groups(&targets);
        let mut notes = json!({"targets": enriched.marker_groups.iter().map(|g| g.markers.len()).sum::<usize>()});
        if let Some(camera_dir) = &camera_dir {
            let (camera, cam_from_world) = single_camera(camera_dir)?;
            let (w, h) = (camera.width, camera.height);
            let caster = RayCaster::new(&mesh)?;
            let pixels = vertex_pixels(&mesh, &caster, &camera, &cam_from_world, w as usize, h as usize);
            let mut layers = Vec::new();
            for (layer, path, sampling) in [
                ("HSI clusters", &clusters, LayerSampling::Nearest),
                ("HSI pseudo-RGB", &pseudo_rgb, LayerSampling::Linear),
            ] {
                let Some(path) = path else { continue };
                let image = read_texture(path)?;
                if (image.width, image.height) != (w, h) {
                    anyhow::bail!(
                        "{}: {} x {} pixels, but the HSI camera is {w} x {h}",
                        path.display(),
                        image.width,
                        image.height
                    );
                }
                layers.push(HsiLayer { name: layer.into(), image, sampling });
            }
            let cluster_of_vertex = match &labels {
                Some(p) => {
                    let ids = image::open(p)
                        .with_context(|| format!("cannot read {}", p.display()))?
                        .into_luma16();
                    if ids.dimensions() != (w, h) {
                        anyhow::bail!("{}: not {w} x {h} pixels", p.display());
                    }
                    pixels
                        .iter()
                        .map(|px| {
                            px.map_or(-1, |[x, y]| {
                                ids.get_pixel((x as u32).min(w - 1), (y as u32).min(h - 1))[0] as i32 - 1
                            })
                        })
                        .collect()
                }
                None => Vec::new(),
            };
            let seen = pixels.iter().filter(|p| p.is_some()).count();
            notes["vertices_seen_by_hsi"] = seen.into();
            notes["hsi_layers"] = json!(layers.iter().map(|l| l.name.clone()).collect::<Vec<_>>());
            enriched.hsi = Some(HsiOverlay {
                width: w,
                height: h,
                pixel_of_vertex: pixels,
                layers,
                cluster_of_vertex,
            });
            enriched.camera = Some(GltfCamera {
                name: "HSI camera".into(),
                camera,
                cam_from_world,
                frustum_depth: None,
                extras: Some(json!({"image": HSI_IMAGE_NAME})),
            });
        }
        enriched.extras = Some(json!({"artefact": name, "producer": format!("sherd {}", env!("CARGO_PKG_VERSION"))}));
        write_enriched_glb(dir.join("enriched.glb"), &enriched)?;
        Ok(StageOutput {
            files: vec!["enriched.glb".into()],
            notes,
        })
    })
}
