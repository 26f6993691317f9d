//! sherd-synth: deterministic synthetic scenes (textured meshes, turntable cameras, rendered images, ground truth).
//!
//! ```no_run
//! let scene = sherd_synth::SyntheticScene::generate(&sherd_synth::SceneSpec::turntable_default())?;
//! assert_eq!(scene.images.len(), scene.views.len());
//! # Ok::<(), sherd_synth::SynthError>(())
//! ```
//!
//! [`SyntheticScene`] keeps every rendered image and its per-pixel truth in memory (8 bytes per
//! pixel and view): for small scenes in tests. Captures at the sizes users have (216 photos of
//! 45 MP) go through [`SyntheticArtefact`], which renders and writes the photos one by one in
//! bounded memory ([`capture`]).

#![forbid(unsafe_code)]

pub mod artefact;
pub mod cameras;
pub mod capture;
pub mod correspondences;
pub mod hsi;
pub mod render;
pub mod scene;
pub mod shapes;
pub mod surface;
pub mod texture;

pub use artefact::{ArtefactSpec, SyntheticArtefact, WrittenArtefact};
pub use cameras::{turntable_views, CameraSpec, SynthView, TurntableSpec};
pub use capture::{PhotoFormat, PhotoOptions};
pub use hsi::{pigment_tints, render_hsi, HsiCapture, HsiSpec};
pub use render::{
    render_view, Light, RenderOptions, RenderedView, Renderer, Silhouette, ViewLayers,
};
pub use scene::{SceneSpec, Shape, SyntheticScene};
pub use texture::{
    paint_regions, paint_regions_in, procedural_texture, RegionArea, RegionMap, TextureSpec,
};

/// Errors of scene generation (bad specs, or a raster error from cameras / ray casting).
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid scene spec: {0}")]
    InvalidSpec(String),
    #[error(transparent)]
    Raster(#[from] sherd_raster::RasterError),
}
