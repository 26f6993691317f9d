//! BVH ray casting (obvhs): closest/any hit, per-pixel buffers for a camera.
//!
//! ```no_run
//! # fn demo(mesh: &sherd_raster::Mesh, camera: &sherd_raster::Camera,
//! #         cam_from_world: sherd_raster::Rigid3) -> Result<(), sherd_raster::RasterError> {
//! use sherd_raster::raycast::{PerspectiveView, RayCaster};
//! let caster = RayCaster::new(mesh)?;
//! let view = PerspectiveView::new(camera, cam_from_world)?;
//! let faces = caster.face_buffer(&view);
//! caster.mask(&view, 3).write_png(std::path::Path::new("mask.png"))?;
//! # Ok(()) }
//! ```

mod buffers;
mod caster;
mod dilate;
mod view;
mod write;

pub use buffers::{DepthBuffer, FaceBuffer, MaskBuffer, NormalBuffer, NormalFrame, NormalKind};
pub use caster::{BvhQuality, Hit, RayCaster};
pub use view::{PerspectiveView, View};
pub use write::{npy_bytes, write_atomic};
