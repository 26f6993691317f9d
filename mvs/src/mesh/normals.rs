//! Normals of an unoriented cloud (for example sparse SfM points): PCA of the k nearest
//! neighbours, oriented towards the cameras that see each point.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::{MvsError, PointCloud};

/// Sets `cloud.normals` to the direction of least variance of each point's `k` nearest
/// neighbours (the point included), oriented towards the cameras: the mean direction to the
/// centres of the views that see the point when the cloud has view lists (view index = index
/// into `camera_centres_in_world`), else the nearest camera centre, else (no cameras) away from
/// the cloud's centroid.
pub fn estimate_normals(
    cloud: &mut PointCloud,
    k: usize,
    camera_centres_in_world: &[Vector3<f64>],
) -> Result<(), MvsError> {
    if cloud.is_empty() {
        return Err(MvsError::InvalidOption(
            "cannot estimate normals of an empty cloud".into(),
        ));
    }
    if k < 3 {
        return Err(MvsError::InvalidOption(format!(
            "normal estimation needs k >= 3 neighbours, got {k}"
        )));
    }
    if let Some(i) = cloud
        .positions
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(MvsError::InvalidOption(format!("point {i} is not finite")));
    }
    if let Some(c) = camera_centres_in_world
        .iter()
        .position(|c| !c.iter().all(|v| v.is_finite()))
    {
        return Err(MvsError::InvalidOption(format!(
            "camera centre {c} is not finite"
        )));
    }
    if let Some(views) = &cloud.views {
        if !camera_centres_in_world.is_empty() {
            if let Some(&bad) = views
                .indices
                .iter()
                .find(|&&v| v as usize >= camera_centres_in_world.len())
            {
                return Err(MvsError::InvalidOption(format!(
                    "point view index {bad} is out of range of {} camera centres",
                    camera_centres_in_world.len()
                )));
            }
        }
    }
    let points: Vec<[f64; 3]> = cloud
        .positions
        .iter()
        .map(|p| [p.x as f64, p.y as f64, p.z as f64])
        .collect();
    let tree = ImmutableKdTree::<f64, 3>::new_from_slice(&points)
        .map_err(|e| MvsError::InvalidOption(format!("k-d tree construction failed: {e:?}")))?;
    let k = NonZeroUsize::new(k.min(points.len()).max(1)).unwrap_or(NonZeroUsize::MIN);
    let centroid = points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + Vector3::from(*p))
        / points.len() as f64;
    let views = cloud.views.as_ref();
    let normals: Vec<Vector3<f32>> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let p = Vector3::from(*p);
            let neighbours = tree
                .query(&[p.x, p.y, p.z])
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .execute();
            let mean = neighbours.iter().fold(Vector3::zeros(), |acc, nn| {
                acc + Vector3::from(points[nn.item as usize])
            }) / neighbours.len() as f64;
            let cov = neighbours.iter().fold(Matrix3::zeros(), |acc, nn| {
                let d = Vector3::from(points[nn.item as usize]) - mean;
                acc + d * d.transpose()
            });
            let eigen = cov.symmetric_eigen();
            let smallest = eigen.eigenvalues.imin();
            let mut normal: Vector3<f64> = eigen.eigenvectors.column(smallest).into_owned();
            let towards = orientation(i, &p, views, camera_centres_in_world, &centroid);
            if normal.dot(&towards) < 0.0 {
                normal = -normal;
            }
            let len = normal.norm();
            if len > 0.0 && len.is_finite() {
                (normal / len).cast::<f32>()
            } else {
                Vector3::z()
            }
        })
        .collect();
    cloud.normals = normals;
    Ok(())
}

/// The direction a normal at point `i` should face.
fn orientation(
    i: usize,
    p: &Vector3<f64>,
    views: Option<&crate::PointViews>,
    centres: &[Vector3<f64>],
    centroid: &Vector3<f64>,
) -> Vector3<f64> {
    if centres.is_empty() {
        return p - centroid;
    }
    if let Some(views) = views {
        let seen = views.views_of(i);
        if !seen.is_empty() {
            return seen.iter().fold(Vector3::zeros(), |acc, &v| {
                let to_camera = centres[v as usize] - p;
                let len = to_camera.norm();
                if len > 0.0 {
                    acc + to_camera / len
                } else {
                    acc
                }
            });
        }
    }
    let nearest = centres
        .iter()
        .min_by(|a, b| (*a - p).norm_squared().total_cmp(&(*b - p).norm_squared()))
        .unwrap_or(centroid);
    nearest - p
}
