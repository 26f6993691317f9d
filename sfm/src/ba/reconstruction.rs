//! Thin adapter between [`crate::model::Reconstruction`] and [`BundleProblem`]: registered
//! images become poses, their cameras the cameras, 3D points with >= 1 registered observation
//! the points.

use super::error::BaError;
use super::problem::{BundleObservation, BundleOptions, BundleProblem};
use super::solver::{solve_bundle, BundleSummary};
use crate::model::{CameraId, ImageId, Point3dId, Reconstruction};
use nalgebra::{Point3, Vector2};
use std::collections::HashMap;

/// A bundle problem built from a reconstruction, with the id of every index.
#[derive(Debug, Clone)]
pub struct ReconstructionBundle {
    /// The bundle problem (registered images only).
    pub problem: BundleProblem,
    /// Camera id of each problem camera.
    pub camera_ids: Vec<CameraId>,
    /// Image id of each problem pose.
    pub image_ids: Vec<ImageId>,
    /// Point id of each problem point.
    pub point_ids: Vec<Point3dId>,
}

impl ReconstructionBundle {
    /// Builds the problem. Errors name the image or point with a dangling reference.
    pub fn new(reconstruction: &Reconstruction) -> Result<Self, BaError> {
        let mut problem = BundleProblem::default();
        let mut camera_index = HashMap::new();
        let mut camera_ids = Vec::new();
        let mut image_index = HashMap::new();
        let mut image_ids = Vec::new();
        for image in reconstruction.registered_images() {
            let camera = reconstruction
                .cameras
                .get(&image.camera_id)
                .ok_or_else(|| {
                    BaError::InvalidProblem(format!(
                        "image {} ({}) refers to missing camera {}",
                        image.id, image.name, image.camera_id
                    ))
                })?;
            let c = *camera_index.entry(image.camera_id).or_insert_with(|| {
                camera_ids.push(image.camera_id);
                problem.cameras.push(camera.camera.clone());
                problem.cameras.len() - 1
            });
            image_index.insert(image.id, (problem.poses.len(), c));
            image_ids.push(image.id);
            problem.poses.push(image.cam_from_world);
        }
        let mut point_ids = Vec::new();
        for (id, point) in &reconstruction.points3d {
            let index = problem.points.len();
            let mut any = false;
            for element in &point.track {
                let Some(&(pose, camera)) = image_index.get(&element.image_id) else {
                    continue;
                };
                let image = &reconstruction.images[&element.image_id];
                let p2d = image
                    .points2d
                    .get(element.point2d_idx as usize)
                    .ok_or_else(|| {
                        BaError::InvalidProblem(format!(
                            "point {id} refers to 2D point {} of image {} which has {}",
                            element.point2d_idx,
                            image.name,
                            image.points2d.len()
                        ))
                    })?;
                problem.observations.push(BundleObservation {
                    camera,
                    pose,
                    point: index,
                    pixel: Vector2::new(p2d.xy.x, p2d.xy.y),
                });
                any = true;
            }
            if any {
                problem.points.push(point.xyz.coords);
                point_ids.push(*id);
            }
        }
        Ok(Self {
            problem,
            camera_ids,
            image_ids,
            point_ids,
        })
    }

    /// The pose index of image `image`, if it is in the problem.
    pub fn pose_index(&self, image: ImageId) -> Option<usize> {
        self.image_ids.iter().position(|&i| i == image)
    }

    /// Copies the adjusted cameras, poses and points back, and refreshes each point's mean
    /// reprojection error.
    pub fn write_back(&self, reconstruction: &mut Reconstruction) {
        for (c, id) in self.camera_ids.iter().enumerate() {
            if let Some(record) = reconstruction.cameras.get_mut(id) {
                record.camera = self.problem.cameras[c].clone();
            }
        }
        for (p, id) in self.image_ids.iter().enumerate() {
            if let Some(image) = reconstruction.images.get_mut(id) {
                image.cam_from_world = self.problem.poses[p];
            }
        }
        let errors = self.problem.reprojection_errors();
        let mut sum = vec![(0.0, 0usize); self.point_ids.len()];
        for (obs, e) in self.problem.observations.iter().zip(&errors) {
            sum[obs.point].0 += e;
            sum[obs.point].1 += 1;
        }
        for (k, id) in self.point_ids.iter().enumerate() {
            if let Some(point) = reconstruction.points3d.get_mut(id) {
                point.xyz = Point3::from(self.problem.points[k]);
                if sum[k].1 > 0 {
                    point.error = sum[k].0 / sum[k].1 as f64;
                }
            }
        }
    }
}

/// Global bundle adjustment of a reconstruction in place. If `options` fixes no pose, the gauge
/// is fixed on the first two registered images (COLMAP's global BA).
pub fn adjust_reconstruction(
    reconstruction: &mut Reconstruction,
    options: &BundleOptions,
) -> Result<BundleSummary, BaError> {
    let mut bundle = ReconstructionBundle::new(reconstruction)?;
    let mut options = options.clone();
    if options.constant_poses.is_empty() && bundle.problem.poses.len() >= 2 {
        options.fix_gauge(&bundle.problem, 0, 1);
    }
    let summary = solve_bundle(&mut bundle.problem, &options)?;
    bundle.write_back(reconstruction);
    Ok(summary)
}
