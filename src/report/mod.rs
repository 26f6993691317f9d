//! `report.html`: the stage table, pictures rendered with our ray caster (the model from
//! several views, the cluster map, the targets), the target list and sherd's own WebGL viewer
//! ([`viewer`], inline, no network or npm) of `enriched.glb` with layer toggles (photo texture,
//! HSI clusters, HSI pseudo-RGB, pXRF and Raman targets, HSI camera).
//!
//! The pictures are plain `<img>` files, so the report shows them from `file://` with no
//! script. Browsers refuse to fetch a GLB from `file://`, so a GLB up to [`MAX_INLINE_GLB`]
//! bytes is embedded as a data URI; a larger one is copied beside the report and needs the
//! folder served over HTTP (`python3 -m http.server -d OUT/12_report`).
//!
//! This module renders from files and plain values ([`ReportInput`]); it knows nothing of the
//! runner, which gathers the paths (`pipeline::run::report_stage`).

pub mod html;
pub mod model_json;
pub mod render;
pub mod viewer;

use std::path::{Path, PathBuf};

use anyhow::Context;
use nalgebra::{Point3, Vector3};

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

/// Where the pictures' subject comes from, best first: the textured mesh, the mesh, the dense
/// cloud, the sparse points.
#[derive(Debug, Clone)]
pub enum SubjectSource {
    /// A mesh file (PLY, OBJ or GLB) and what to call it in the captions.
    Mesh(PathBuf, &'static str),
    /// A dense cloud (PLY).
    Cloud(PathBuf),
    /// The sparse points of a COLMAP model folder.
    SparseModel(PathBuf),
}

/// Everything report.html shows, as the runner found it.
#[derive(Debug, Clone)]
pub struct ReportInput {
    /// The artefact's name (the page title).
    pub artefact: String,
    /// The stage table.
    pub stages: Vec<html::StageRow>,
    /// Wall time of the whole run, seconds.
    pub total_seconds: f64,
    /// What the rendered pictures show, if anything exists yet.
    pub subject: Option<SubjectSource>,
    /// The sparse model, whose first photo sets the first picture's viewpoint.
    pub model_dir: Option<PathBuf>,
    /// Files shown as they are, copied beside the page.
    pub pictures: Vec<Picture>,
    /// Targets for the list and the viewer.
    pub hotspots: Vec<Hotspot>,
    /// The GLB the viewer loads (the enriched model, else the textured one).
    pub glb: Option<PathBuf>,
    /// Pictures rendered around the model.
    pub views: usize,
    /// Larger side of each rendered picture, pixels.
    pub picture_size: u32,
}

/// A file shown on the page as it is.
#[derive(Debug, Clone)]
pub struct Picture {
    /// The file.
    pub source: PathBuf,
    /// Its name in the report's `pictures/` folder (unique within the report).
    pub name: String,
    /// Its caption.
    pub caption: String,
}

/// What [`write_report`] wrote: files relative to its folder, and a summary for the stage notes.
#[derive(Debug, Clone)]
pub struct ReportOutput {
    /// Files written, relative to the report's folder.
    pub files: Vec<String>,
    /// Pictures on the page.
    pub pictures: usize,
    /// Targets on the page.
    pub hotspots: usize,
    /// Whether the page has the 3D viewer.
    pub viewer: bool,
}

enum Subject {
    Mesh(sherd_raster::Mesh, &'static str),
    Points(Vec<Point3<f32>>, Vec<[u8; 4]>, &'static str),
}

fn load_subject(source: &SubjectSource) -> anyhow::Result<Subject> {
    Ok(match source {
        SubjectSource::Mesh(p, what) => Subject::Mesh(
            sherd_raster::io::read_mesh(p).with_context(|| format!("reading {}", p.display()))?,
            what,
        ),
        SubjectSource::Cloud(p) => {
            let cloud = sherd_raster::io::ply::read_point_cloud(p)?;
            Subject::Points(cloud.positions, cloud.colors, "dense cloud")
        }
        SubjectSource::SparseModel(dir) => {
            let rec = sherd_sfm::model::read_model(dir)?;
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
            Subject::Points(pts, cols, "sparse points")
        }
    })
}

/// The first photo's viewing direction (centre to eye) and its up vector, so the first picture
/// looks like the first photo; else a default.
fn first_view(model_dir: Option<&Path>, centre: &Point3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let fallback = (Vector3::new(0.0, -1.0, 0.5).normalize(), Vector3::z());
    let Some(dir) = model_dir else {
        return fallback;
    };
    let Ok(rec) = sherd_sfm::model::read_model(dir) else {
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

/// Targets from the target reports `files` (`*_xrf_report.json`, `*_raman_targets.json`;
/// others are ignored, as are files that cannot be read): their points are in cm, the model
/// is in model units, `units_per_cm` of them.
pub fn hotspots_from_reports<'a>(
    files: impl IntoIterator<Item = &'a Path>,
    units_per_cm: f64,
) -> Vec<Hotspot> {
    let mut out = Vec::new();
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
                position_in_model: p.map(|x| x * units_per_cm),
                normal: n,
            });
        }
    };
    for path in files {
        let name = path.to_string_lossy();
        let Ok(text) = std::fs::read_to_string(path) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            continue;
        };
        if name.ends_with("_xrf_report.json") {
            for t in v["targets"].as_array().into_iter().flatten() {
                push(t, "pXRF");
            }
        } else if name.ends_with("_raman_targets.json") {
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

/// Renders the pictures of `input` into `dir/pictures`, copies its files there, and writes
/// `dir/report.html` (every file through the atomic writer).
pub fn write_report(dir: &Path, input: &ReportInput) -> anyhow::Result<ReportOutput> {
    let pictures = dir.join("pictures");
    std::fs::create_dir_all(&pictures)
        .with_context(|| format!("cannot create {}", pictures.display()))?;
    let mut files = Vec::new();
    let mut figures = Vec::new();
    if let Some(source) = &input.subject {
        let subject = load_subject(source)?;
        let (positions, what) = match &subject {
            Subject::Mesh(m, what) => (&m.positions, *what),
            Subject::Points(p, _, what) => (p, *what),
        };
        if let Some((centre, radius)) = render::extent(positions) {
            let (first, up) = first_view(input.model_dir.as_deref(), &centre);
            let views =
                render::orbit_views(centre, radius, first, up, input.views, input.picture_size);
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
    for picture in &input.pictures {
        let name = format!("pictures/{}", picture.name);
        sherd_io::copy_atomic(&picture.source, &dir.join(&name))?;
        figures.push(html::Figure {
            src: name.clone(),
            caption: picture.caption.clone(),
        });
        files.push(name);
    }
    let viewer = match &input.glb {
        Some(g) => {
            let size = std::fs::metadata(g).map(|m| m.len()).unwrap_or(u64::MAX);
            let src = if size <= MAX_INLINE_GLB {
                let bytes =
                    std::fs::read(g).with_context(|| format!("cannot read {}", g.display()))?;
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
        artefact: &input.artefact,
        stages: &input.stages,
        total_seconds: input.total_seconds,
        figures: &figures,
        hotspots: &input.hotspots,
        viewer: &viewer,
    });
    sherd_io::write_atomic(&dir.join("report.html"), page.as_bytes())?;
    files.push("report.html".into());
    Ok(ReportOutput {
        files,
        pictures: figures.len(),
        hotspots: input.hotspots.len(),
        viewer: matches!(viewer, html::Viewer::Sherd { .. }),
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
