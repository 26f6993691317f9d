//! The artefact mask in the HSI image that clustering works in (stage 09).
//!
//! In order of preference: the user's `hsi/mask.png`; the mesh's silhouette in the HSI camera
//! (ray cast, stage 08's camera), minus the background seen through it (a support in front of
//! the artefact, mixed edge pixels: [`sherd_segment::background::refine_silhouette`]); with no
//! mesh or HSI camera a spectral background model fitted on the frame border
//! ([`sherd_segment::background::auto_mask`]); else every pixel, with a warning. D5.3 step 1
//! gets this mask from BiRefNet on a hand-drawn box; the registered mesh knows it exactly.
//! Memory: one mask and one face-id row buffer of the HSI image (512 x 512 for a Specim IQ).

use anyhow::Context;
use sherd_raster::raycast::{PerspectiveView, RayCaster};
use sherd_raster::{Camera, Mesh, Rigid3};
use sherd_segment::background::{auto_mask, refine_silhouette, BackgroundOptions};
use sherd_segment::mask::{erode_cross, Mask};
use sherd_segment::recipe::CubeData;

/// Where the clustering mask came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskSource {
    /// `hsi/mask.png`.
    Supplied,
    /// The mesh's silhouette in the HSI camera.
    Mesh,
    /// The spectral background model on the frame border.
    Spectral,
    /// Every pixel.
    None,
}

impl MaskSource {
    /// The name in stage notes and the report.
    pub fn label(self) -> &'static str {
        match self {
            MaskSource::Supplied => "supplied hsi/mask.png",
            MaskSource::Mesh => "mesh silhouette in the HSI camera",
            MaskSource::Spectral => "spectral background model",
            MaskSource::None => "none (every pixel)",
        }
    }
}

/// The mask and how it was made.
#[derive(Debug, Clone)]
pub struct HsiMask {
    /// The mask in cube orientation (`None`: every pixel is clustered).
    pub mask: Option<Mask>,
    /// Where the mask came from.
    pub source: MaskSource,
    /// Silhouette pixels removed as background (mesh source).
    pub removed_as_background: usize,
    /// Why a preferred source was not used, or what looks wrong.
    pub warnings: Vec<String>,
}

/// The mesh seen by the HSI camera: the pixels whose centre ray hits it, as a cube-oriented
/// mask (rows = lines, columns = samples). The camera must be of the cube's size.
pub fn mesh_silhouette(
    mesh: &Mesh,
    camera: &Camera,
    cam_from_world: &Rigid3,
    lines: usize,
    samples: usize,
) -> anyhow::Result<Mask> {
    if camera.width as usize != samples || camera.height as usize != lines {
        anyhow::bail!(
            "the HSI camera is {} x {} pixels but the cube is {samples} samples x {lines} lines",
            camera.width,
            camera.height
        );
    }
    let caster = RayCaster::new(mesh).context("cannot ray cast the mesh")?;
    let view = PerspectiveView::new(camera, *cam_from_world).context("HSI camera")?;
    let coverage = caster.mask(&view, 0);
    Ok(Mask {
        rows: lines,
        cols: samples,
        data: coverage.data.iter().map(|&v| v != 0).collect(),
    })
}

/// Smallest share of the frame a silhouette must cover to be used (below it the mesh does not
/// project into the HSI image: wrong camera, a camera facing away, another artefact's mesh).
pub const MIN_SILHOUETTE_FRACTION: f64 = 0.002;

/// The mask for clustering when no `mask.png` is supplied. `mode` is `hsi.mask` ("auto",
/// "mesh", "spectral", "none"); `silhouette` the mesh's, when there is a mesh and an HSI camera.
pub fn derived_mask(
    cube: &CubeData,
    silhouette: Option<anyhow::Result<Mask>>,
    mode: &str,
    erosion_px: usize,
) -> anyhow::Result<HsiMask> {
    let mut warnings = Vec::new();
    let options = BackgroundOptions::default();
    let frame = (cube.lines * cube.samples) as f64;
    let erode = |m: Mask| erode_cross(&m, erosion_px);
    if matches!(mode, "auto" | "mesh") {
        match silhouette {
            Some(Ok(s)) if s.count() as f64 >= MIN_SILHOUETTE_FRACTION * frame => {
                let refined = refine_silhouette(cube, &s, &options);
                let (mask, removed) = match refined {
                    Ok(r) => (r.mask, r.removed),
                    Err(e) => {
                        warnings.push(format!("silhouette used unrefined: {e}"));
                        (s, 0)
                    }
                };
                return Ok(HsiMask {
                    mask: Some(erode(mask)),
                    source: MaskSource::Mesh,
                    removed_as_background: removed,
                    warnings,
                });
            }
            Some(Ok(s)) => warnings.push(format!(
                "the mesh covers {} of the HSI image's {} pixels: it does not project into the \
                 HSI image (HSI camera facing away or misregistered?)",
                s.count(),
                frame
            )),
            Some(Err(e)) => warnings.push(format!("no mesh silhouette: {e:#}")),
            None => warnings.push("no mesh or no HSI camera for a silhouette".into()),
        }
        if mode == "mesh" {
            anyhow::bail!("hsi.mask = \"mesh\": {}", warnings.join("; "));
        }
    }
    if matches!(mode, "auto" | "spectral") {
        match auto_mask(cube, &options) {
            Ok(a) => {
                return Ok(HsiMask {
                    mask: Some(erode(a.mask)),
                    source: MaskSource::Spectral,
                    removed_as_background: 0,
                    warnings,
                })
            }
            Err(e) if mode == "auto" => {
                warnings.push(format!("no spectral mask: {e}; every pixel is clustered"))
            }
            Err(e) => return Err(e).context("hsi.mask = \"spectral\""),
        }
    }
    Ok(HsiMask {
        mask: None,
        source: MaskSource::None,
        removed_as_background: 0,
        warnings,
    })
}

/// The user's `hsi/mask.png` in cube orientation: resized when it is the viewfinder's size (as
/// D5.3's masks are), refused when its shape is another image's or it marks nothing (both checked
/// by [`sherd_segment::mask::load_mask_png`]).
pub fn supplied_mask(
    path: &std::path::Path,
    quarter_turns: usize,
    lines: usize,
    samples: usize,
) -> anyhow::Result<Mask> {
    sherd_segment::mask::load_mask_png(path, quarter_turns, lines, samples)
        .with_context(|| format!("cannot use the HSI mask {}", path.display()))
}
