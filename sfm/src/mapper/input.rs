//! Mapper input: cameras, images with keypoints, verified matches; read from a COLMAP database.

use crate::ba::BaError;
use crate::database::{Database, DatabaseError, TwoViewConfig};
use crate::geometry::camera_model::check_model;
use crate::model::ImageId;
use nalgebra::Vector2;
use sherd_geometry::Camera;
use std::collections::HashMap;

/// An image: id, name, camera index and keypoint pixels.
#[derive(Debug, Clone)]
pub struct MapperImage {
    /// The image's id in the model.
    pub id: ImageId,
    /// Its name (file name).
    pub name: String,
    /// Index into [`MapperInput::cameras`].
    pub camera: usize,
    /// Keypoint positions, pixels.
    pub keypoints: Vec<Vector2<f64>>,
}

/// Verified inlier matches `(keypoint in image1, keypoint in image2)` of an image pair.
#[derive(Debug, Clone)]
pub struct MapperPair {
    /// Index of the first image in [`MapperInput::images`].
    pub image1: usize,
    /// Index of the second image.
    pub image2: usize,
    /// Inlier matches (keypoint of image1, keypoint of image2).
    pub matches: Vec<(u32, u32)>,
}

/// What the mapper works on: initial cameras, images with keypoints, verified pairs.
#[derive(Debug, Clone, Default)]
pub struct MapperInput {
    /// Initial camera estimates (refined in BA).
    pub cameras: Vec<Camera>,
    /// The images.
    pub images: Vec<MapperImage>,
    /// Verified image pairs.
    pub pairs: Vec<MapperPair>,
    /// Per camera: is its focal length known (COLMAP's `prior_focal_length`)? If not, the
    /// first image of that camera to register searches the focal length (the common camera's
    /// is fixed by the initial pair). Missing entries count as known.
    pub prior_focal_length: Vec<bool>,
}

impl MapperInput {
    /// Whether camera `camera` has a known focal length.
    pub fn has_prior_focal_length(&self, camera: usize) -> bool {
        self.prior_focal_length.get(camera).copied().unwrap_or(true)
    }
}

impl MapperInput {
    /// Checks camera models and indices before any work.
    pub fn validate(&self) -> Result<(), BaError> {
        for (i, c) in self.cameras.iter().enumerate() {
            check_model(c.model, &c.params)
                .map_err(|source| BaError::InvalidCamera { camera: i, source })?;
        }
        for image in &self.images {
            if image.camera >= self.cameras.len() {
                return Err(BaError::InvalidProblem(format!(
                    "image {} refers to camera {} of {}",
                    image.name,
                    image.camera,
                    self.cameras.len()
                )));
            }
        }
        for pair in &self.pairs {
            let (Some(a), Some(b)) = (self.images.get(pair.image1), self.images.get(pair.image2))
            else {
                return Err(BaError::InvalidProblem(format!(
                    "pair ({}, {}) refers to a missing image",
                    pair.image1, pair.image2
                )));
            };
            if pair
                .matches
                .iter()
                .any(|&(x, y)| x as usize >= a.keypoints.len() || y as usize >= b.keypoints.len())
            {
                return Err(BaError::InvalidProblem(format!(
                    "pair {} - {} has a match beyond the keypoints",
                    a.name, b.name
                )));
            }
        }
        Ok(())
    }
}

/// Reads cameras, keypoints and the verified inlier matches of a COLMAP database (pairs with a
/// degenerate, undefined or watermark configuration are skipped).
pub fn input_from_database(db: &Database) -> Result<MapperInput, DatabaseError> {
    let mut input = MapperInput::default();
    let mut camera_index = HashMap::new();
    for camera in db.cameras()? {
        camera_index.insert(camera.id, input.cameras.len());
        input.cameras.push(camera.camera);
        input.prior_focal_length.push(camera.prior_focal_length);
    }
    let mut image_index = HashMap::new();
    for image in db.images()? {
        // COLMAP refuses such a database too; skipping the image would drop it silently.
        let Some(&camera) = camera_index.get(&image.camera_id) else {
            return Err(DatabaseError::Invalid {
                path: db.path().display().to_string(),
                message: format!(
                    "image {} ({}) refers to camera {}, which is not in the cameras table",
                    image.id, image.name, image.camera_id
                ),
            });
        };
        let keypoints = db
            .read_keypoints(image.id)?
            .iter()
            .map(|k| Vector2::new(k.x as f64, k.y as f64))
            .collect();
        image_index.insert(image.id, input.images.len());
        input.images.push(MapperImage {
            id: image.id,
            name: image.name,
            camera,
            keypoints,
        });
    }
    for (a, b, geometry) in db.two_view_geometries()? {
        if matches!(
            geometry.config,
            TwoViewConfig::Undefined | TwoViewConfig::Degenerate | TwoViewConfig::Watermark
        ) {
            continue;
        }
        let (Some(&i1), Some(&i2)) = (image_index.get(&a), image_index.get(&b)) else {
            continue;
        };
        input.pairs.push(MapperPair {
            image1: i1,
            image2: i2,
            matches: geometry
                .inlier_matches
                .iter()
                .map(|m| (m.idx1, m.idx2))
                .collect(),
        });
    }
    Ok(input)
}
