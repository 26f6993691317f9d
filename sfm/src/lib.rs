//! sherd-sfm: reconstruction models and COLMAP I/O, two-view geometry, minimal solvers, RANSAC,
//! triangulation, bundle adjustment and the incremental mapper.
//!
//! Bundle adjustment ([`ba::solve_bundle`]) moves perturbed points back onto the rays of three
//! fixed cameras:
//!
//! ```
//! use nalgebra::{Point3, UnitQuaternion, Vector3};
//! use sherd_geometry::{Camera, CameraModelId, Rigid3};
//! use sherd_sfm::ba::{solve_bundle, BundleObservation, BundleOptions, BundleProblem};
//!
//! // SIMPLE_PINHOLE: f, cx, cy in pixels.
//! let camera = Camera::new(CameraModelId::SimplePinhole, 640, 480, vec![500.0, 320.0, 240.0])?;
//! // Three cameras 1 unit apart along x, looking along +z: their `cam_from_world` poses.
//! let poses: Vec<Rigid3> = [-1.0, 0.0, 1.0]
//!     .iter()
//!     .map(|&x| Rigid3::new(UnitQuaternion::identity(), Vector3::new(-x, 0.0, 0.0)))
//!     .collect();
//! let truth: Vec<Vector3<f64>> = (0..20)
//!     .map(|i| {
//!         let (u, v) = ((i % 5) as f64, (i / 5) as f64);
//!         Vector3::new(0.4 * u - 0.8, 0.4 * v - 0.6, 5.0 + 0.1 * u * v)
//!     })
//!     .collect();
//! let mut observations = Vec::new();
//! for (pose, cam_from_world) in poses.iter().enumerate() {
//!     for (point, x) in truth.iter().enumerate() {
//!         let point_in_cam = cam_from_world.transform_point(&Point3::from(*x));
//!         let pixel = camera.project(&point_in_cam.coords).unwrap().coords;
//!         observations.push(BundleObservation { camera: 0, pose, point, pixel });
//!     }
//! }
//! let points = truth.iter().map(|x| x + Vector3::new(0.05, -0.03, 0.2)).collect();
//! let mut problem = BundleProblem { cameras: vec![camera], poses, points, observations };
//! assert!(problem.mean_reprojection_error() > 1.0); // pixels
//!
//! // Cameras and poses held fixed: only the points move.
//! let options = BundleOptions {
//!     refine_focal_length: false,
//!     refine_extra_params: false,
//!     constant_poses: vec![0, 1, 2],
//!     ..BundleOptions::default()
//! };
//! let summary = solve_bundle(&mut problem, &options)?;
//! assert!(summary.final_cost < summary.initial_cost);
//! assert!(problem.mean_reprojection_error() < 1e-3);
//! for (adjusted, x) in problem.points.iter().zip(&truth) {
//!     assert!((adjusted - x).norm() < 1e-4);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod ba;
pub mod database;
pub mod estimators;
pub mod geometry;
pub mod mapper;
pub mod model;
