//! Fusion of depth maps into one cloud (in the spirit of COLMAP's StereoFusion): a pixel's
//! point is kept when enough other views hold a consistent estimate (reprojection error,
//! relative depth error and normal angle within bounds); the consistent estimates are averaged
//! and marked as used, so each surface patch yields one point with its list of views.

use std::sync::Arc;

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
    /// Checks positive thresholds and `min_views >= 1`.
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

/// One bit per depth-map pixel: whether fusion used it already.
struct UsedFlags(Vec<u64>);

impl UsedFlags {
    fn new(pixels: usize) -> Self {
        Self(vec![0; pixels.div_ceil(64)])
    }

    fn get(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 == 1
    }

    fn set(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }
}

/// A view's index, depth map and colours, held while one reference is fused.
type Held = (usize, Arc<DepthMap>, Arc<Vec<[u8; 3]>>);

/// Fuses depth maps held in memory, each pixel checked against every other view.
/// `views`, `images` and `maps` are parallel and at the same working size.
pub fn fuse(
    views: &[View],
    images: &[ViewImage],
    maps: &[DepthMap],
    options: &FusionOptions,
) -> Result<PointCloud, MvsError> {
    if views.len() != maps.len() || views.len() != images.len() {
        return Err(MvsError::InvalidOption(
            "fusion needs one image and one depth map per view".into(),
        ));
    }
    let n = views.len();
    let neighbours: Vec<Vec<usize>> = (0..n)
        .map(|r| (0..n).filter(|&j| j != r).collect())
        .collect();
    let maps: Vec<Arc<DepthMap>> = maps.iter().cloned().map(Arc::new).collect();
    let colours: Vec<Arc<Vec<[u8; 3]>>> = images.iter().map(|i| Arc::new(i.rgb.clone())).collect();
    fuse_views(
        views,
        &neighbours,
        |v| Ok(maps[v].clone()),
        |v| Ok(colours[v].clone()),
        options,
        &|| {},
    )
}

/// Fuses depth maps loaded on demand: reference by reference in view order, each pixel checked
/// against the maps of `neighbours[r]` (ascending view indices). `map(v)` and `rgb(v)` give
/// view `v`'s depth map and colours at the size of `views[v]`; only one reference's and its
/// neighbours' are held at a time. `done` is called after each reference.
pub fn fuse_views(
    views: &[View],
    neighbours: &[Vec<usize>],
    map: impl Fn(usize) -> Result<Arc<DepthMap>, MvsError>,
    rgb: impl Fn(usize) -> Result<Arc<Vec<[u8; 3]>>, MvsError>,
    options: &FusionOptions,
    done: &dyn Fn(),
) -> Result<PointCloud, MvsError> {
    options.validate()?;
    let n = views.len();
    if neighbours.len() != n || neighbours.iter().flatten().any(|&j| j >= n) {
        return Err(MvsError::InvalidOption(
            "fusion needs a neighbour list of existing views per view".into(),
        ));
    }
    let pixels = |v: usize| views[v].camera.width as usize * views[v].camera.height as usize;
    let mut used: Vec<UsedFlags> = (0..n).map(|v| UsedFlags::new(pixels(v))).collect();
    let cos_max_normal = options.max_normal_error_deg.to_radians().cos();
    let max_reproj_sq = options.max_reprojection_error * options.max_reprojection_error;
    let mut cloud = PointCloud::default();
    // Per-point view lists in CSR form (OpenMVS `view_indices`).
    let mut views_csr = PointViews {
        offsets: vec![0],
        ..PointViews::default()
    };
    // (slot in `held`, pixel index) of each consistent estimate.
    let mut members: Vec<(usize, usize)> = Vec::with_capacity(n);
    for r in 0..n {
        // The reference first, then its neighbours: their maps and colours for this reference.
        let mut held: Vec<Held> = Vec::with_capacity(1 + neighbours[r].len());
        for &v in std::iter::once(&r).chain(&neighbours[r]) {
            let m = map(v)?;
            let c = rgb(v)?;
            if m.depth.len() != pixels(v)
                || m.cost.len() != m.depth.len()
                || m.normal.len() != m.depth.len()
                || c.len() != m.depth.len()
            {
                return Err(MvsError::InvalidOption(format!(
                    "fusion: the depth map or colours of view {} do not match its size",
                    views[v].name
                )));
            }
            held.push((v, m, c));
        }
        let valid =
            |m: &DepthMap, idx: usize| m.depth[idx] > 0.0 && m.cost[idx] <= options.max_cost;
        let normal_in_world = |v: usize, m: &DepthMap, idx: usize| -> Vector3<f64> {
            let nc = m.normal[idx];
            views[v].rotation_cam_from_world.transpose()
                * Vector3::new(nc[0] as f64, nc[1] as f64, nc[2] as f64)
        };
        let ref_map = held[0].1.clone();
        let (w, h) = (ref_map.width as usize, ref_map.height as usize);
        for y in 0..h {
            for x in 0..w {
                let idx = y * w + x;
                if used[r].get(idx) || !valid(&ref_map, idx) {
                    continue;
                }
                let (u, v) = (x as f64 + 0.5, y as f64 + 0.5);
                let point = views[r].unproject(u, v, ref_map.depth[idx] as f64);
                let normal = normal_in_world(r, &ref_map, idx);
                members.clear();
                members.push((0, idx));
                for (slot, (j, mj, _)) in held.iter().enumerate().skip(1) {
                    let j = *j;
                    let Some((pu, pv, z)) = views[j].project(&point) else {
                        continue;
                    };
                    if pu < 0.0 || pv < 0.0 || pu >= mj.width as f64 || pv >= mj.height as f64 {
                        continue;
                    }
                    let (qx, qy) = (pu as usize, pv as usize);
                    let jdx = qy * mj.width as usize + qx;
                    if used[j].get(jdx) || !valid(mj, jdx) {
                        continue;
                    }
                    let dj = mj.depth[jdx] as f64;
                    if (dj - z).abs() > options.max_depth_error * z {
                        continue;
                    }
                    if normal.dot(&normal_in_world(j, mj, jdx)) < cos_max_normal {
                        continue;
                    }
                    let back = views[j].unproject(qx as f64 + 0.5, qy as f64 + 0.5, dj);
                    let Some((bu, bv, _)) = views[r].project(&back) else {
                        continue;
                    };
                    if (bu - u).powi(2) + (bv - v).powi(2) > max_reproj_sq {
                        continue;
                    }
                    members.push((slot, jdx));
                }
                if members.len() < options.min_views {
                    continue;
                }
                let mut sum_point = Vector3::zeros();
                let mut sum_normal = Vector3::zeros();
                let mut sum_color = [0f64; 3];
                let mut member_views = Vec::with_capacity(members.len());
                for &(slot, jdx) in &members {
                    let (j, mj, cj) = &held[slot];
                    let j = *j;
                    let (qx, qy) = (jdx % mj.width as usize, jdx / mj.width as usize);
                    sum_point +=
                        views[j].unproject(qx as f64 + 0.5, qy as f64 + 0.5, mj.depth[jdx] as f64);
                    sum_normal += normal_in_world(j, mj, jdx);
                    let c = cj[jdx];
                    for k in 0..3 {
                        sum_color[k] += c[k] as f64;
                    }
                    used[j].set(jdx);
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
        drop(held);
        done();
    }
    cloud.views = Some(views_csr);
    Ok(cloud)
}
