//! sherd-synth: deterministic synthetic scenes (textured meshes, turntable cameras, rendered images, ground truth).
pub mod correspondences;
