//! sherd-mvs: multi-view stereo on CPU. View selection from sparse points, PatchMatch stereo
//! (bilateral NCC, red-black propagation, random refinement, top-k view aggregation,
//! geometric consistency), fusion of depth maps into a cloud with normals, colours and
//! visibility, and cloud-to-cloud evaluation (accuracy, completeness, F-score).
//!
//! [`densify_images`] on three small views of a textured plane at depth 5 gives a cloud on
//! the plane:
//!
//! ```
//! use nalgebra::{Matrix3, Vector3};
//! use sherd_mvs::{densify_images, DensifyOptions, Pinhole, Scene, SparsePoint, View, ViewImage};
//!
//! let (w, h) = (48, 36);
//! let camera = Pinhole { fx: 50.0, fy: 50.0, cx: 24.0, cy: 18.0, width: w, height: h };
//! // Cameras side by side looking along +z (identity rotation); `cam_from_world` translations.
//! let views: Vec<View> = [-0.3, 0.0, 0.3]
//!     .iter()
//!     .enumerate()
//!     .map(|(i, &x)| View {
//!         name: format!("v{i}.png"),
//!         camera,
//!         rotation_cam_from_world: Matrix3::identity(),
//!         translation_cam_from_world: Vector3::new(-x, 0.0, 0.0),
//!     })
//!     .collect();
//! // The plane z = 5 carries a smooth pattern; render each pixel centre exactly.
//! let pattern = |x: f64, y: f64| {
//!     let a = (9.0 * x + 2.0 * (5.0 * y).sin()).sin();
//!     let b = (11.0 * y + 2.0 * (4.0 * x).sin()).sin();
//!     0.5 + 0.25 * a + 0.25 * b
//! };
//! let images: Vec<ViewImage> = views
//!     .iter()
//!     .map(|view| {
//!         let rgb = (0..w * h)
//!             .map(|i| {
//!                 let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
//!                 let p = view.unproject(u, v, 5.0); // the world point at depth 5
//!                 let g = (255.0 * pattern(p.x, p.y)).round() as u8;
//!                 [g, g, g]
//!             })
//!             .collect();
//!         ViewImage::from_rgb(w, h, rgb)
//!     })
//!     .collect();
//! // Sparse points on the plane, seen by every view (as SfM gives them).
//! let points = (0..25)
//!     .map(|k| {
//!         let (x, y) = (0.3 * (k % 5) as f64 - 0.6, 0.2 * (k / 5) as f64 - 0.4);
//!         SparsePoint { position_in_world: Vector3::new(x, y, 5.0), views: vec![0, 1, 2] }
//!     })
//!     .collect();
//! let scene = Scene { views, points };
//!
//! let options = DensifyOptions { resolution_level: 0, ..DensifyOptions::default() };
//! let dense = densify_images(&scene, &images, &options)?;
//! assert!(!dense.cloud.is_empty());
//! let positions = &dense.cloud.positions;
//! let on_plane = positions.iter().filter(|p| (p.z - 5.0).abs() < 0.05).count();
//! assert!(on_plane as f64 > 0.9 * dense.cloud.len() as f64);
//! # Ok::<(), sherd_mvs::MvsError>(())
//! ```

#![warn(missing_docs)]

pub mod camera;
pub mod dense;
pub mod error;
pub mod eval;
pub mod fusion;
pub mod images;
pub mod maps_io;
pub mod masks;
pub mod mesh;
pub mod patchmatch;
pub mod refine;
pub mod scene;
pub mod select;
mod simd;
mod store;
pub mod texture;
pub mod undistort;

pub use camera::{Pinhole, View};
pub use dense::{
    densify, densify_from, densify_images, load_images, ControlProgress, DenseResult,
    DensifyOptions, DepthMaps, FolderImages, ImageSource, MemoryImages, NoProgress, Progress,
};
pub use error::MvsError;
pub use eval::{area_samples, evaluate_clouds, nearest_distances, CloudScore};
pub use fusion::{fuse, fuse_views, FusionOptions};
pub use images::{capture_working_sizes, load_view_image, working_size, ViewImage};
pub use maps_io::write_depth_map;
// One cloud type for the workspace: read and write it with `sherd_raster::io::ply`
// (`read_point_cloud`, `write_point_cloud_ply`).
pub use patchmatch::{
    patch_match, patch_match_until, DepthMap, PatchMatchOptions, StereoInput, WindowPattern,
};
pub use scene::{read_scene, Scene, SparsePoint};
pub use select::{depth_range_from_points, select_sources, ViewSelectionOptions};
pub use sherd_raster::io::ply::{PointCloud, PointViews};
pub use undistort::{
    undistort_camera, undistort_folder, undistort_model, UndistortMap, UndistortOptions,
    UndistortSummary, UndistortedModel,
};
