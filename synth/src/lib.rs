//! sherd-synth: deterministic synthetic scenes (textured meshes, turntable cameras, rendered images, ground truth).
//!
//! A small scene: a sherd seen by one ring of 3 cameras at 160 x 120
//! (`SceneSpec::turntable_default()` gives D5.3's 192 views at 640 x 480):
//!
//! ```
//! use sherd_synth::{SceneSpec, SyntheticScene};
//!
//! let mut spec = SceneSpec::tiny();
//! spec.turntable.elevations = 1;
//! spec.turntable.azimuths = 3;
//! let scene = SyntheticScene::generate(&spec)?;
//! assert_eq!(scene.views.len(), 3);
//! assert_eq!(scene.images.len(), scene.views.len());
//! assert_eq!(scene.images[0].dimensions(), (160, 120));
//! // Every view sees the object: some pixels hit a face (u32::MAX is background).
//! assert!(scene.face_buffers.iter().all(|faces| faces.iter().any(|&f| f != u32::MAX)));
//! # Ok::<(), sherd_synth::SynthError>(())
//! ```
//!
//! [`SyntheticScene`] keeps every rendered image and its per-pixel truth in memory (8 bytes per
//! pixel and view): for small scenes in tests. Captures at the sizes users have (216 photos of
//! 45 MP) go through [`SyntheticArtefact`], which renders and writes the photos one by one in
//! bounded memory ([`capture`]).

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod artefact;
pub mod cameras;
pub mod capture;
pub mod correspondences;
pub mod finish;
pub mod hsi;
pub mod render;
pub mod scene;
pub mod shapes;
pub mod surface;
pub mod texture;

pub use artefact::{ArtefactSpec, SyntheticArtefact, WrittenArtefact};
pub use cameras::{turntable_views, CameraSpec, SynthView, TurntableSpec};
pub use capture::{PhotoFormat, PhotoOptions};
pub use finish::Finish;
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
    /// A spec with a value out of range (the message names it).
    #[error("invalid scene spec: {0}")]
    InvalidSpec(String),
    /// A ray casting or mesh error from `sherd_raster`.
    #[error(transparent)]
    Raster(#[from] sherd_raster::RasterError),
    /// A camera refused by `sherd_geometry`.
    #[error(transparent)]
    Geometry(#[from] sherd_raster::GeometryError),
}
