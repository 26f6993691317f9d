//! sherd-targets: pXRF and Raman target selection on a mesh seen by the HSI camera (the
//! reference is the automata_crosshair step 3, spec `reference_targets.md` §3-8).
//!
//! Flow: [`MeshDescriptors::compute`] (cm) → HSI camera (given, or [`registration`] from
//! silhouettes) → [`facebuffer::face_buffer`] (shared BVH ray caster) → [`RimMap`] → [`xrf::select_xrf`] →
//! [`raman::RamanContext::select`] → [`report`] / [`export`]. [`select_targets`] runs it all.
//!
//! A flat 10 x 10 cm plate seen from 30 cm above gets pXRF squares on its top, away from
//! its rim:
//!
//! ```
//! use nalgebra::{Point3, UnitQuaternion, Vector3};
//! use sherd_geometry::Rigid3;
//! use sherd_raster::Mesh;
//! use sherd_targets::{select_targets, HsiCamera, MeshDescriptors, TargetOptions};
//!
//! // Top: a 21 x 21 grid over [-5, 5]² cm at z = 0; below it a 1 cm deep base.
//! let n = 21;
//! let mut mesh = Mesh::default();
//! for i in 0..n {
//!     for j in 0..n {
//!         let (x, y) = (-5.0 + 0.5 * j as f32, -5.0 + 0.5 * i as f32);
//!         mesh.positions.push(Point3::new(x, y, 0.0));
//!     }
//! }
//! for i in 0..n - 1 {
//!     for j in 0..n - 1 {
//!         let a = (i * n + j) as u32;
//!         let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
//!         mesh.faces.extend([[a, b, d], [a, d, c]]);
//!     }
//! }
//! let base = mesh.positions.len() as u32;
//! for (x, y) in [(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)] {
//!     mesh.positions.push(Point3::new(x, y, -1.0));
//! }
//! mesh.faces.extend([[base, base + 2, base + 1], [base, base + 3, base + 2]]);
//!
//! let descriptors = MeshDescriptors::compute(&mesh, 1.0)?; // model units are cm
//! // Camera 30 cm above the plate looking down (+z of the camera is -z of the mesh).
//! let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
//! let cam_from_world = Rigid3::new(rotation, Vector3::new(0.0, 0.0, 30.0));
//! let camera = HsiCamera::pinhole(64, 64, [120.0, 120.0], [32.0, 32.0], cam_from_world);
//!
//! let selection = select_targets(descriptors, &camera, None, None, &TargetOptions::default())?;
//! assert!(selection.num_visible_faces > 0);
//! assert!(!selection.xrf.is_empty());
//! for target in &selection.xrf {
//!     assert!(target.normal.z > 0.99); // on the top, facing the camera
//!     assert!(target.point_cm.z.abs() < 1e-6);
//! }
//! assert!(selection.raman.is_empty()); // no label image given
//! # Ok::<(), sherd_targets::TargetsError>(())
//! ```

#![warn(missing_docs)]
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
