//! Reconstruction model (cameras, images, points) and COLMAP text/binary I/O.
//!
//! The types mirror COLMAP's: a camera is shared by images, an image has a `cam_from_world`
//! pose and 2D points that may observe a 3D point, a 3D point has a track of observations.
//! Maps are `BTreeMap`s keyed by id so written files are deterministic (sorted by id).

/// Declares an id newtype with `Display`.
macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident($inner:ty)) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(pub $inner);

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

mod binary;
pub mod compare;
mod error;
pub mod format;
pub mod ground_truth;
mod io;
mod rig;
mod stats;
mod text;

use std::collections::BTreeMap;

use nalgebra::{Point2, Point3};
use sherd_geometry::{Camera, Rigid3};

pub use binary::{parse_binary, read_binary, write_binary, BinaryModelFiles};
pub use compare::{compare, CompareOptions, Comparison, ErrorSummary, ImageError};
pub use error::ModelError;
pub use ground_truth::{read_any, read_middlebury, read_strecha};
pub use io::{detect_format, read_model, write_model, ModelFormat};
pub use rig::{Frame, FrameId, Rig, RigId, RigSensor, SensorRef};
pub use stats::{max_pairwise_distance, ReprojectionStats};
pub use text::{
    parse_text, read_text, write_text, write_text_dialect, TextDialect, TextModelFiles,
};

id_type!(
    /// A camera id (COLMAP `camera_t`).
    CameraId(u32)
);
id_type!(
    /// An image id (COLMAP `image_t`).
    ImageId(u32)
);
id_type!(
    /// A 3D point id (COLMAP `point3D_t`).
    Point3dId(u64)
);

/// A camera with its id. Any COLMAP model round-trips, even those `sherd_geometry` cannot project.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRecord {
    /// Camera id.
    pub id: CameraId,
    /// The camera.
    pub camera: Camera,
}

/// A 2D feature of an image, possibly the observation of a 3D point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2d {
    /// Pixel position (COLMAP convention: centre of the top-left pixel at (0.5, 0.5)).
    pub xy: Point2<f64>,
    /// The 3D point it observes, if any.
    pub point3d_id: Option<Point3dId>,
}

/// An image: its camera, pose and 2D points.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Image id.
    pub id: ImageId,
    /// File name relative to the image folder; the key used to compare models.
    pub name: String,
    /// The camera it was taken with.
    pub camera_id: CameraId,
    /// The pose: world to camera.
    pub cam_from_world: Rigid3,
    /// Whether the image has a pose in the reconstruction. Only registered images are written
    /// to COLMAP models (as COLMAP does).
    pub registered: bool,
    /// 2D features, in feature order.
    pub points2d: Vec<Point2d>,
}

impl Image {
    /// Number of 2D points that observe a 3D point.
    pub fn num_points3d(&self) -> usize {
        self.points2d
            .iter()
            .filter(|p| p.point3d_id.is_some())
            .count()
    }

    /// The camera centre in the world frame.
    pub fn centre(&self) -> Point3<f64> {
        self.cam_from_world.centre()
    }
}

/// One observation of a 3D point: the image and the index of the 2D point in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrackElement {
    /// The image.
    pub image_id: ImageId,
    /// Index into the image's `points2d`.
    pub point2d_idx: u32,
}

/// A triangulated 3D point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point3d {
    /// Position in the world frame.
    pub xyz: Point3<f64>,
    /// RGB colour.
    pub color: [u8; 3],
    /// Mean reprojection error in pixels, as stored by COLMAP.
    pub error: f64,
    /// The observations of the point.
    pub track: Vec<TrackElement>,
}

/// A reconstruction: cameras, images and 3D points, plus the rigs and frames of COLMAP 4.x
/// models (empty for COLMAP 3.x models).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reconstruction {
    /// Cameras by id.
    pub cameras: BTreeMap<CameraId, CameraRecord>,
    /// Images by id.
    pub images: BTreeMap<ImageId, Image>,
    /// 3D points by id.
    pub points3d: BTreeMap<Point3dId, Point3d>,
    /// Rigs by id (COLMAP 4.x).
    pub rigs: BTreeMap<RigId, Rig>,
    /// Frames by id (COLMAP 4.x).
    pub frames: BTreeMap<FrameId, Frame>,
}

impl Reconstruction {
    /// An empty reconstruction.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registered images, in id order.
    pub fn registered_images(&self) -> impl Iterator<Item = &Image> {
        self.images.values().filter(|i| i.registered)
    }

    /// Number of registered images.
    pub fn num_registered_images(&self) -> usize {
        self.registered_images().count()
    }

    /// The image with this name, if any.
    pub fn image_by_name(&self, name: &str) -> Option<&Image> {
        self.images.values().find(|i| i.name == name)
    }

    /// The camera of an image.
    pub fn camera_of(&self, image: &Image) -> Option<&Camera> {
        self.cameras.get(&image.camera_id).map(|c| &c.camera)
    }

    /// Adds `camera` under the next id (one past the largest; 1 in an empty model).
    pub fn add_camera(&mut self, camera: Camera) -> CameraId {
        let id = CameraId(self.cameras.keys().next_back().map_or(1, |c| c.0 + 1));
        self.cameras.insert(id, CameraRecord { id, camera });
        id
    }
}
