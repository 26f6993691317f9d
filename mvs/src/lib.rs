//! sherd-mvs: multi-view stereo on CPU. View selection from sparse points, PatchMatch stereo
//! (bilateral NCC, red-black propagation, random refinement, top-k view aggregation,
//! geometric consistency), fusion of depth maps into a cloud with normals, colours and
//! visibility, and cloud-to-cloud evaluation (accuracy, completeness, F-score).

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
pub use eval::{evaluate_clouds, nearest_distances, CloudScore};
pub use fusion::{fuse, fuse_views, FusionOptions};
pub use images::{capture_working_sizes, load_view_image, working_size, ViewImage};
pub use maps_io::write_depth_map;
// One cloud type for the workspace: read and write it with `sherd_raster::io::ply`
// (`read_point_cloud`, `write_point_cloud_ply`).
pub use patchmatch::{patch_match, DepthMap, PatchMatchOptions, StereoInput};
pub use scene::{read_scene, Scene, SparsePoint};
pub use select::{depth_range_from_points, select_sources, ViewSelectionOptions};
pub use sherd_raster::io::ply::{PointCloud, PointViews};
pub use undistort::{
    undistort_camera, undistort_folder, undistort_model, UndistortMap, UndistortOptions,
    UndistortSummary, UndistortedModel,
};
