//! Fusion of depth maps into one cloud (in the spirit of COLMAP's StereoFusion): a pixel's
//! point is kept when enough other views hold a consistent estimate (reprojection error,
//! relative depth error and normal angle within bounds); the consistent estimates are averaged
//! and marked as used, so each surface patch yields one point with its list of views.

use nalgebra::{Point3, Vector3};

use crate::{DepthMap, MvsError, PointCloud, PointViews, View, ViewImage};

/// Options of fusion; defaults are COLMAP's StereoFusion ones.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionOptions {
    /// Pixels of the reference view (COLMAP: 2).
    pub max_reprojection_error: f64,
    /// Relative depth error (COLMAP: 0.01).
    pub max_depth_error: f64,
    /// Degrees (COLMAP: 10).
    pub max_normal_error_deg: f64,
    /// Views that must agree, the reference included (COLMAP: min_num_pixels 5; OpenMVS and
    /// this crate: 3).
    pub min_views: usize,
    /// Depth estimates with a larger PatchMatch cost are ignored.
    pub max_cost: f32,
}

impl Default for FusionOptions {
    fn default() -> Self {
        Self {
            max_reprojection_error: 2.0,
            max_depth_error: 0.01,
            max_normal_error_deg: 10.0,
            min_views: 3,
            max_cost: 0.6,
        }
    }
}

impl FusionOptions {
    pub fn validate(&self) -> Result<(), MvsError> {
        if !(self.max_reprojection_error > 0.0
            && self.max_depth_error > 0.0
            && self.max_normal_error_deg > 0.0
            && self.min_views >= 1)
        {
            return Err(MvsError::InvalidOption(
                "fusion thresholds must be positive and min_views at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// Fuses depth maps. `views`, `images` and `maps` are parallel and at the same working size.
pub fn fuse(
    views: &[View],
    images: &[ViewImage],
    maps: &[DepthMap],
    options: &FusionOptions,
) -> Result<PointCloud, MvsError> {
    options.validate()?;
    if views.len() != maps.len() || views.len() != images.len() {
        return Err(MvsError::InvalidOption(
            "fusion needs one image and one depth map per view".into(),
        ));
    }
    let n = views.len();
    let mut used: Vec<Vec<bool>> = maps.iter().map(|m| vec![false; m.depth.len()]).collect();
    let valid =
        |v: usize, idx: usize| maps[v].depth[idx] > 0.0 && maps[v].cost[idx] <= options.max_cost;
    let cos_max_normal = options.max_normal_error_deg.to_radians().cos();
    let max_reproj_sq = options.max_reprojection_error * options.max_reprojection_error;
    let normal_in_world = |v: usize, idx: usize| -> Vector3<f64> {
        let nc = maps[v].normal[idx];
        views[v].rotation_cam_from_world.transpose()
            * Vector3::new(nc[0] as f64, nc[1] as f64, nc[2] as f64)
    };
    let mut cloud = PointCloud::default();
    // Per-point view lists in CSR form (OpenMVS `view_indices`).
    let mut views_csr = PointViews {
        offsets: vec![0],
        ..PointViews::default()
    };
    let mut members: Vec<(usize, usize)> = Vec::with_capacity(n);
    for r in 0..n {
        let map = &maps[r];
        let (w, h) = (map.width as usize, map.height as usize);
        for y in 0..h {
            for x in 0..w {
                let idx = y * w + x;
                if used[r][idx] || !valid(r, idx) {
                    continue;
                }
                let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
                let point = views[r].unproject(u, v, map.depth[idx] as f64);
                let normal = normal_in_world(r, idx);
                members.clear();
                members.push((r, idx));
                for j in 0..n {
                    if j == r {
                        continue;
                    }
                    let Some((pu, pv, z)) = views[j].project(&point) else {
                        continue;
                    };
                    let mj = &maps[j];
                    if pu < 0.0 || pv < 0.0 || pu >= mj.width as f64 || pv >= mj.height as f64 {
                        continue;
                    }
                    let (qx, qy) = (pu as usize, pv as usize);
                    let jdx = qy * mj.width as usize + qx;
                    if used[j][jdx] || !valid(j, jdx) {
                        continue;
                    }
                    let dj = mj.depth[jdx] as f64;
                    if (dj - z).abs() > options.max_depth_error * z {
                        continue;
                    }
                    if normal.dot(&normal_in_world(j, jdx)) < cos_max_normal {
                        continue;
                    }
                    let back = views[j].unproject(qx as f64 + 0.5, qy as f64 + 0.5, dj);
                    let Some((bu, bv, _)) = views[r].project(&back) else {
                        continue;
                    };
                    if (bu - u).powi(2) + (bv - v).powi(2) > max_reproj_sq {
                        continue;
                    }
                    members.push((j, jdx));
                }
                if members.len() < options.min_views {
                    continue;
                }
                let mut sum_point = Vector3::zeros();
                let mut sum_normal = Vector3::zeros();
                let mut sum_color = [0f64; 3];
                let mut member_views = Vec::with_capacity(members.len());
                for &(j, jdx) in &members {
                    let (qx, qy) = (jdx % maps[j].width as usize, jdx / maps[j].width as usize);
                    sum_point += views[j].unproject(
                        qx as f64 + 0.5,
                        qy as f64 + 0.5,
                        maps[j].depth[jdx] as f64,
                    );
                    sum_normal += normal_in_world(j, jdx);
                    let c = images[j].rgb[jdx];
                    for k in 0..3 {
                        sum_color[k] += c[k] as f64;
                    }
                    used[j][jdx] = true;
                    member_views.push(j as u32);
                }
                let count = members.len() as f64;
                let p = sum_point / count;
                let nrm = sum_normal.normalize();
                cloud
                    .positions
                    .push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
                cloud.normals.push(nrm.cast::<f32>());
                let [r, g, b] = sum_color.map(|c| (c / count).round().clamp(0.0, 255.0) as u8);
                cloud.colors.push([r, g, b, 255]);
                member_views.sort_unstable();
                // PLY list counts are uchar (as OpenMVS writes them).
                member_views.truncate(255);
                views_csr.indices.extend_from_slice(&member_views);
                views_csr.offsets.push(views_csr.indices.len() as u32);
            }
        }
    }
    cloud.views = Some(views_csr);
    Ok(cloud)
}
