//! The input of densification: posed pinhole views and the sparse points that tie them.

use nalgebra::Vector3;

use crate::{MvsError, View};

/// A sparse (SfM) point and the views that observe it (indices into `Scene::views`).
#[derive(Debug, Clone, PartialEq)]
pub struct SparsePoint {
    /// Position in the world frame.
    pub position_in_world: Vector3<f64>,
    /// Views that observe it.
    pub views: Vec<u32>,
}

/// Views and sparse points. Sparse points drive view selection and depth ranges; a scene
/// without points needs explicit depth ranges (see `DensifyOptions::depth_range`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// The posed pinhole views.
    pub views: Vec<View>,
    /// The sparse points.
    pub points: Vec<SparsePoint>,
}

impl Scene {
    /// Checks cameras and point tracks.
    pub fn validate(&self) -> Result<(), MvsError> {
        if self.views.len() < 2 {
            return Err(MvsError::InvalidScene(format!(
                "{} view(s); multi-view stereo needs at least 2",
                self.views.len()
            )));
        }
        for view in &self.views {
            view.camera
                .validate()
                .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", view.name)))?;
            let r = &view.rotation_cam_from_world;
            let orthonormal = (r * r.transpose() - nalgebra::Matrix3::identity()).norm() < 1e-6;
            if !orthonormal
                || !view
                    .translation_cam_from_world
                    .iter()
                    .all(|v| v.is_finite())
            {
                return Err(MvsError::InvalidScene(format!(
                    "image {}: pose is not a finite rigid transform",
                    view.name
                )));
            }
        }
        let n = self.views.len() as u32;
        for (i, p) in self.points.iter().enumerate() {
            if p.views.iter().any(|&v| v >= n) {
                return Err(MvsError::InvalidScene(format!(
                    "sparse point {i} refers to a view that does not exist"
                )));
            }
        }
        Ok(())
    }
}

impl Scene {
    /// Converts a COLMAP reconstruction: its registered images (which must have PINHOLE or
    /// SIMPLE_PINHOLE cameras, i.e. be undistorted) and its points with their tracks.
    pub fn from_reconstruction(rec: &sherd_sfm::model::Reconstruction) -> Result<Self, MvsError> {
        use sherd_raster::CameraModelId;
        let mut views = Vec::new();
        let mut view_of_image = std::collections::HashMap::new();
        for image in rec.registered_images() {
            let camera = rec.camera_of(image).ok_or_else(|| {
                MvsError::InvalidScene(format!(
                    "image {} uses unknown camera {}",
                    image.name, image.camera_id
                ))
            })?;
            let p = &camera.params;
            let (fx, fy, cx, cy) = match camera.model {
                CameraModelId::Pinhole => (p[0], p[1], p[2], p[3]),
                CameraModelId::SimplePinhole => (p[0], p[0], p[1], p[2]),
                other => {
                    return Err(MvsError::InvalidScene(format!(
                        "image {}: camera model {} is not undistorted; densification needs PINHOLE or SIMPLE_PINHOLE",
                        image.name,
                        other.name()
                    )))
                }
            };
            view_of_image.insert(image.id, views.len() as u32);
            views.push(View {
                name: image.name.clone(),
                camera: crate::Pinhole {
                    fx,
                    fy,
                    cx,
                    cy,
                    width: camera.width,
                    height: camera.height,
                },
                rotation_cam_from_world: *image
                    .cam_from_world
                    .rotation
                    .to_rotation_matrix()
                    .matrix(),
                translation_cam_from_world: image.cam_from_world.translation,
            });
        }
        let points = tracks_in_views(rec, &view_of_image)
            .into_iter()
            .map(|(xyz, views)| SparsePoint {
                position_in_world: xyz.coords,
                views,
            })
            .collect();
        Ok(Self { views, points })
    }
}

/// Every 3D point of `rec` with its track as sorted, unique view indices (`view_of_image` maps
/// an image id to its view; observations in other images are dropped).
pub(crate) fn tracks_in_views(
    rec: &sherd_sfm::model::Reconstruction,
    view_of_image: &std::collections::HashMap<sherd_sfm::model::ImageId, u32>,
) -> Vec<(nalgebra::Point3<f64>, Vec<u32>)> {
    rec.points3d
        .values()
        .map(|p| {
            let mut track: Vec<u32> = p
                .track
                .iter()
                .filter_map(|t| view_of_image.get(&t.image_id).copied())
                .collect();
            track.sort_unstable();
            track.dedup();
            (p.xyz, track)
        })
        .collect()
}

/// Reads a COLMAP model folder (text or binary) as a scene.
pub fn read_scene(dir: &std::path::Path) -> Result<Scene, MvsError> {
    let rec = sherd_sfm::model::read_model(dir)?;
    Scene::from_reconstruction(&rec)
}
