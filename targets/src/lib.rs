//! sherd-targets: pXRF and Raman target selection on a mesh seen by the HSI camera (the
//! reference is the automata_crosshair step 3, spec `reference_targets.md` §3-8).
//!
//! Flow: [`MeshDescriptors::compute`] (cm) → HSI camera (given, or [`registration`] from
//! silhouettes) → [`facebuffer::face_buffer`] (shared BVH ray caster) → [`RimMap`] → [`xrf::select_xrf`] →
//! [`raman::RamanContext::select`] → [`report`] / [`export`]. [`select_targets`] runs it all.

#![forbid(unsafe_code)]

pub mod camera;
pub mod descriptors;
mod error;
pub mod export;
pub mod facebuffer;
pub mod labels;
mod pipeline;
pub mod raman;
pub mod registration;
pub mod report;
pub mod rim;
mod silhouette;
pub mod xrf;

pub use camera::HsiCamera;
pub use descriptors::MeshDescriptors;
pub use error::TargetsError;
pub use facebuffer::FaceBuffer;
pub use labels::LabelImage;
pub use pipeline::{select_targets, Selection, TargetOptions};
pub use rim::RimMap;
