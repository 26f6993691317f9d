//! Summary statistics and consistency checks of a reconstruction.

use nalgebra::Point3;

use super::{Image, Point3d, Reconstruction};

/// Per-observation reprojection errors of a model, recomputed with its camera models.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReprojectionStats {
    /// Mean over observations, in pixels.
    pub mean: f64,
    /// Root mean square over observations, in pixels.
    pub rms: f64,
    /// Largest error, in pixels.
    pub max: f64,
    /// Observations scored (those of registered images whose camera can project the point).
    pub num_observations: usize,
}

impl Reconstruction {
    /// Total number of observations (track elements) of all 3D points.
    pub fn num_observations(&self) -> usize {
        self.points3d.values().map(|p| p.track.len()).sum()
    }

    /// COLMAP's "mean observations per image": 2D points with a 3D point, over registered
    /// images (0 without registered images).
    pub fn mean_observations_per_registered_image(&self) -> f64 {
        let n = self.num_registered_images();
        if n == 0 {
            return 0.0;
        }
        let obs: usize = self.registered_images().map(Image::num_points3d).sum();
        obs as f64 / n as f64
    }

    /// Mean track length of the 3D points (0 without points).
    pub fn mean_track_length(&self) -> f64 {
        if self.points3d.is_empty() {
            return 0.0;
        }
        self.num_observations() as f64 / self.points3d.len() as f64
    }

    /// COLMAP's "mean reprojection error": the mean of the errors stored with the points.
    pub fn mean_stored_reprojection_error(&self) -> f64 {
        if self.points3d.is_empty() {
            return 0.0;
        }
        self.points3d.values().map(|p| p.error).sum::<f64>() / self.points3d.len() as f64
    }

    /// Reprojection errors recomputed from poses, camera models and 3D points.
    /// Observations behind their camera, or of cameras whose model cannot project, are skipped.
    pub fn reprojection_stats(&self) -> ReprojectionStats {
        let (mut sum, mut sum_sq, mut max, mut n) = (0.0, 0.0, 0.0f64, 0usize);
        for point in self.points3d.values() {
            for e in &point.track {
                if let Some(err) = self.observation_error(point, e.image_id, e.point2d_idx) {
                    sum += err;
                    sum_sq += err * err;
                    max = max.max(err);
                    n += 1;
                }
            }
        }
        if n == 0 {
            return ReprojectionStats::default();
        }
        ReprojectionStats {
            mean: sum / n as f64,
            rms: (sum_sq / n as f64).sqrt(),
            max,
            num_observations: n,
        }
    }

    /// The reprojection error (pixels) of one observation, if it can be computed.
    pub fn observation_error(
        &self,
        point: &Point3d,
        image_id: super::ImageId,
        point2d_idx: u32,
    ) -> Option<f64> {
        let image = self.images.get(&image_id).filter(|i| i.registered)?;
        let observed = image.points2d.get(point2d_idx as usize)?;
        let camera = self.camera_of(image)?;
        if !camera.model.is_supported() {
            return None;
        }
        let point_in_cam = image.cam_from_world.transform_point(&point.xyz);
        let projected = camera.project(&point_in_cam.coords)?;
        Some((projected - observed.xy).norm())
    }

    /// Centres of the registered images, in id order.
    pub fn registered_centres(&self) -> Vec<Point3<f64>> {
        self.registered_images().map(Image::centre).collect()
    }

    /// The scene extent used by the comparison metrics: the largest distance between two
    /// registered camera centres (0 with fewer than two).
    pub fn camera_extent(&self) -> f64 {
        max_pairwise_distance(&self.registered_centres())
    }

    /// Checks references and values: camera parameters and 3D points are finite, cameras of
    /// images exist, tracks point at existing, posed images and 2D points, and 2D points
    /// reference existing 3D points. Returns a message on the first fault.
    pub fn check(&self) -> Result<(), String> {
        for c in self.cameras.values() {
            if c.camera.width == 0 || c.camera.height == 0 {
                return Err(format!(
                    "camera {} ({}) is {}x{} pixels",
                    c.id,
                    c.camera.model.name(),
                    c.camera.width,
                    c.camera.height
                ));
            }
            if let Some(i) = c.camera.params.iter().position(|p| !p.is_finite()) {
                return Err(format!(
                    "camera {} ({}): parameter {i} is not finite ({})",
                    c.id,
                    c.camera.model.name(),
                    c.camera.params[i]
                ));
            }
        }
        for (id, point) in &self.points3d {
            if point.xyz.iter().any(|v| !v.is_finite()) {
                return Err(format!("3D point {id} has a non-finite position"));
            }
        }
        for image in self.images.values() {
            if !self.cameras.contains_key(&image.camera_id) {
                return Err(format!(
                    "image {} ({}) refers to camera {}, which does not exist",
                    image.id, image.name, image.camera_id
                ));
            }
            for (idx, p) in image.points2d.iter().enumerate() {
                if let Some(pid) = p.point3d_id {
                    if !self.points3d.contains_key(&pid) {
                        return Err(format!(
                            "image {} point {idx} refers to 3D point {pid}, which does not exist",
                            image.id
                        ));
                    }
                }
            }
        }
        for (id, point) in &self.points3d {
            for e in &point.track {
                let image = self.images.get(&e.image_id).ok_or_else(|| {
                    format!(
                        "3D point {id} is observed by image {}, which does not exist",
                        e.image_id
                    )
                })?;
                // An image read without a valid pose (a zero or non-finite quaternion, or a
                // non-finite translation) counts as unregistered, and COLMAP writes only
                // registered images: a track through it would point nowhere once written.
                if !image.registered {
                    return Err(format!(
                        "3D point {id} is observed by image {} ({}), which has no valid pose \
                         (zero or non-finite quaternion, or non-finite translation)",
                        e.image_id, image.name
                    ));
                }
                if e.point2d_idx as usize >= image.points2d.len() {
                    return Err(format!(
                        "3D point {id} is observed by point {} of image {}, which has {} points",
                        e.point2d_idx,
                        e.image_id,
                        image.points2d.len()
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The largest distance between two points (0 with fewer than two).
pub fn max_pairwise_distance(points: &[Point3<f64>]) -> f64 {
    let mut best = 0.0f64;
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            best = best.max((a - b).norm());
        }
    }
    best
}
