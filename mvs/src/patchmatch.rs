//! PatchMatch stereo for one reference view: per-pixel depth and normal (a local plane),
//! scored by bilateral-weighted NCC over a sparse window against each source view through the
//! plane-induced homography, aggregated over the best views per pixel (top-k, as ACMH's view
//! selection in its simplest form), improved by red-black checkerboard propagation (Gipuma)
//! and random refinement; optionally with a geometric-consistency term against the source
//! views' depth maps (forward-backward reprojection error, as ACMM / COLMAP).

use crate::{View, ViewImage};

/// Options of PatchMatch; defaults follow OpenMVS / ACMH where they have one.
#[derive(Debug, Clone, PartialEq)]
pub struct PatchMatchOptions {
    /// Half size of the matching window in pixels (OpenMVS: 4, i.e. a 9x9 window).
    pub window_radius: u32,
    /// Sample every `window_step` pixels inside the window (OpenMVS / Gipuma: 2).
    pub window_step: u32,
    /// Which of those grid samples the cost uses.
    pub window_pattern: WindowPattern,
    /// Bilateral weight: exp(-r / (2 sigma_spatial^2) - |dI| / (2 sigma_color^2)), grey 0..255
    /// (ACMH: 5 and 3).
    pub sigma_spatial: f32,
    /// Colour sigma of the bilateral weight (see `sigma_spatial`).
    pub sigma_color: f32,
    /// Number of best source views whose costs are averaged per pixel.
    pub num_best_views: usize,
    /// Photometric iterations (each a red and a black sweep).
    pub iterations: u32,
    /// Iterations with the geometric-consistency term (0 disables the pass).
    pub geometric_iterations: u32,
    /// Weight of the forward-backward reprojection error (pixels) added to each view's cost.
    pub geometric_weight: f32,
    /// The reprojection error is clamped to this many pixels.
    pub geometric_max_error: f32,
    /// Pixels whose window has a weighted grey-level standard deviation below this (0..255)
    /// are not estimated: their matching cost is meaningless.
    pub min_texture_std: f32,
    /// Far propagation candidates are searched up to this distance along each axis.
    pub far_reach: u32,
    /// Seed of the random initialisation and refinement.
    pub seed: u64,
}

impl Default for PatchMatchOptions {
    fn default() -> Self {
        Self {
            window_radius: 4,
            window_step: 2,
            window_pattern: WindowPattern::Grid,
            sigma_spatial: 5.0,
            sigma_color: 3.0,
            num_best_views: 3,
            iterations: 4,
            geometric_iterations: 1,
            geometric_weight: 0.2,
            geometric_max_error: 3.0,
            min_texture_std: 1.0,
            far_reach: 11,
            seed: 0,
        }
    }
}

impl PatchMatchOptions {
    /// Checks window sizes, positive sigmas, `num_best_views >= 1` and the geometric terms.
    pub fn validate(&self) -> Result<(), crate::MvsError> {
        let bad = |m: &str| Err(crate::MvsError::InvalidOption(m.to_string()));
        if self.window_radius == 0 || self.window_radius > 10 {
            return bad("window_radius must be in 1..=10");
        }
        if self.window_step == 0 || self.window_step > self.window_radius {
            return bad("window_step must be in 1..=window_radius");
        }
        if self.window_pattern == WindowPattern::Sparse && self.window_radius < 2 {
            return bad("the sparse window needs window_radius >= 2");
        }
        if self.sigma_spatial <= 0.0 || self.sigma_color <= 0.0 {
            return bad("bilateral sigmas must be positive");
        }
        if self.num_best_views == 0 {
            return bad("num_best_views must be at least 1");
        }
        if self.geometric_weight < 0.0 || self.geometric_max_error <= 0.0 {
            return bad("geometric weight must be >= 0 and its max error > 0");
        }
        Ok(())
    }
}

/// The samples of the matching window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WindowPattern {
    #[default]
    /// Every `window_step`-th pixel in both axes, the centre included (OpenMVS, Gipuma):
    /// (2 r / step + 1)^2 samples, 25 for a 9x9 window at step 2.
    Grid,
    /// Offsets -r, -1, 1 and r along each axis: 16 samples spanning the same window, one
    /// 16-lane vector instead of two, about 0.8 of the grid's time. Of the 16-sample
    /// patterns tried on Sceaux (F at 0.02 against OpenMVS's cloud: the grid 0.870; this
    /// 0.864; -4, -2, 2, 4: 0.836; -3, -1, 1, 3: 0.858; -5, -1, 1, 5: 0.852) the closest to
    /// the grid. The centre pixel still sets the bilateral weights. Needs r >= 2.
    Sparse,
}

impl WindowPattern {
    /// The pattern named `name` ("grid" or "sparse"), as settings spell it.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "grid" => Some(Self::Grid),
            "sparse" => Some(Self::Sparse),
            _ => None,
        }
    }
}

/// Largest cost (NCC of -1, or no valid projection).
pub const MAX_COST: f32 = 2.0;
const MAX_SOURCES: usize = 16;

/// A depth map with per-pixel normals (in the reference camera frame) and costs.
/// Depth 0 marks pixels without an estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Depth (camera-frame z) per pixel, row-major; 0 = no estimate.
    pub depth: Vec<f32>,
    /// Unit normal per pixel, reference camera frame.
    pub normal: Vec<[f32; 3]>,
    /// Matching cost per pixel (lower is better).
    pub cost: Vec<f32>,
}

/// What one PatchMatch run needs; all views at the working size of their images.
pub struct StereoInput<'a> {
    /// The reference view.
    pub reference: &'a View,
    /// Its image.
    pub reference_image: &'a ViewImage,
    /// Source views, their images and (for the geometric pass) their depth maps.
    pub sources: Vec<(&'a View, &'a ViewImage, Option<&'a DepthMap>)>,
    /// Depth range searched, (min, max).
    pub depth_range: (f64, f64),
    /// A previous estimate (any size, e.g. a coarser level) to start from instead of random.
    pub init: Option<&'a DepthMap>,
}

/// Per-source constants for one reference view.
struct Source<'a> {
    /// K_s R K_r^-1, row-major.
    a: [f32; 9],
    /// K_s t.
    b: [f32; 3],
    /// src_from_ref rotation (row-major) and translation.
    r: [f32; 9],
    t: [f32; 3],
    k: [f32; 4],
    image: crate::simd::SourceGrey<'a>,
    x_limit: f32,
    y_limit: f32,
    depth: Option<&'a DepthMap>,
}

struct Rng(u64);

impl Rng {
    /// SplitMix64: fast, and enough for sampling hypotheses.
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    fn symmetric(&mut self) -> f32 {
        2.0 * self.uniform() - 1.0
    }
}

fn padded(values: impl Iterator<Item = f32>) -> Vec<f32> {
    let mut v: Vec<f32> = values.collect();
    v.resize(
        v.len().div_ceil(crate::simd::LANES) * crate::simd::LANES,
        0.0,
    );
    v
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > 0.0 {
        [v[0] / n, v[1] / n, v[2] / n]
    } else {
        [0.0, 0.0, -1.0]
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The matcher for one reference view: constants and scratch-free cost evaluation.
struct Matcher<'a> {
    width: usize,
    height: usize,
    ref_k: [f32; 4],
    ref_gray: &'a [f32],
    mask: Option<&'a [bool]>,
    sources: Vec<Source<'a>>,
    offsets: Vec<(i32, i32)>,
    radius: i32,
    /// Window offsets as f32 lanes, padded to a multiple of `simd::LANES`.
    lane_x: Vec<f32>,
    lane_y: Vec<f32>,
    kernel: crate::simd::Kernel,
    spatial_weight: Vec<f32>,
    inv_two_sigma_color_sq: f32,
    num_best: usize,
    geometric: Option<(f32, f32)>,
    depth_min: f32,
    depth_max: f32,
    min_variance: f32,
}

/// The reference window of one pixel: normalised weights and weighted, centred grey levels.
struct RefPatch {
    weight: Vec<f32>,
    centred: Vec<f32>,
    variance: f32,
}

impl<'a> Matcher<'a> {
    fn new(
        input: &StereoInput<'a>,
        options: &PatchMatchOptions,
        geometric: bool,
        kernel: crate::simd::Kernel,
    ) -> Self {
        let rv = input.reference;
        let k_r_inv = rv.camera.k_inv();
        let sources = input
            .sources
            .iter()
            .take(MAX_SOURCES)
            .map(|(view, image, depth)| {
                let r = view.rotation_cam_from_world * rv.rotation_cam_from_world.transpose();
                let t = view.translation_cam_from_world - r * rv.translation_cam_from_world;
                let k_s = view.camera.k();
                let a = k_s * r * k_r_inv;
                let b = k_s * t;
                let m9 = |m: nalgebra::Matrix3<f64>| {
                    let mut o = [0f32; 9];
                    for i in 0..3 {
                        for j in 0..3 {
                            o[3 * i + j] = m[(i, j)] as f32;
                        }
                    }
                    o
                };
                Source {
                    a: m9(a),
                    b: [b.x as f32, b.y as f32, b.z as f32],
                    r: m9(r),
                    t: [t.x as f32, t.y as f32, t.z as f32],
                    k: [
                        view.camera.fx as f32,
                        view.camera.fy as f32,
                        view.camera.cx as f32,
                        view.camera.cy as f32,
                    ],
                    image: crate::simd::SourceGrey {
                        gray: &image.gray,
                        quads: if kernel == crate::simd::Kernel::Avx512 {
                            crate::simd::pack_quads(
                                &image.gray,
                                image.width as usize,
                                image.height as usize,
                            )
                        } else {
                            Vec::new()
                        },
                        width: image.width as usize,
                        height: image.height as usize,
                    },
                    x_limit: image.width as f32 - 1.0,
                    y_limit: image.height as f32 - 1.0,
                    depth: if geometric { *depth } else { None },
                }
            })
            .collect();
        let rad = options.window_radius as i32;
        let step = options.window_step as i32;
        let axis: Vec<i32> = match options.window_pattern {
            WindowPattern::Grid => (-rad..=rad).step_by(step as usize).collect(),
            WindowPattern::Sparse => vec![-rad, -1, 1, rad],
        };
        let mut offsets = Vec::new();
        let mut spatial_weight = Vec::new();
        for &dy in &axis {
            for &dx in &axis {
                offsets.push((dx, dy));
                let r = ((dx * dx + dy * dy) as f32).sqrt();
                spatial_weight
                    .push((-r / (2.0 * options.sigma_spatial * options.sigma_spatial)).exp());
            }
        }
        let c = &rv.camera;
        Self {
            width: input.reference_image.width as usize,
            height: input.reference_image.height as usize,
            ref_k: [c.fx as f32, c.fy as f32, c.cx as f32, c.cy as f32],
            ref_gray: &input.reference_image.gray,
            mask: input.reference_image.mask.as_deref(),
            sources,
            radius: rad,
            lane_x: padded(offsets.iter().map(|o| o.0 as f32)),
            lane_y: padded(offsets.iter().map(|o| o.1 as f32)),
            kernel,
            offsets,
            spatial_weight,
            inv_two_sigma_color_sq: 1.0 / (2.0 * options.sigma_color * options.sigma_color),
            num_best: options.num_best_views,
            geometric: geometric.then_some((options.geometric_weight, options.geometric_max_error)),
            depth_min: input.depth_range.0 as f32,
            depth_max: input.depth_range.1 as f32,
            min_variance: options.min_texture_std * options.min_texture_std,
        }
    }

    fn ray(&self, x: usize, y: usize) -> [f32; 3] {
        let k = self.ref_k;
        [
            (x as f32 + 0.5 - k[2]) / k[0],
            (y as f32 + 0.5 - k[3]) / k[1],
            1.0,
        ]
    }

    fn ref_patch(&self, x: usize, y: usize, patch: &mut RefPatch) {
        let w = self.width as i32;
        let h = self.height as i32;
        let centre = self.ref_gray[y * self.width + x];
        let mut sum_w = 0.0;
        let mut sum_wr = 0.0;
        for (i, &(dx, dy)) in self.offsets.iter().enumerate() {
            let xi = (x as i32 + dx).clamp(0, w - 1) as usize;
            let yi = (y as i32 + dy).clamp(0, h - 1) as usize;
            let g = self.ref_gray[yi * self.width + xi];
            let wt =
                self.spatial_weight[i] * (-(g - centre).abs() * self.inv_two_sigma_color_sq).exp();
            patch.weight[i] = wt;
            patch.centred[i] = g;
            sum_w += wt;
            sum_wr += wt * g;
        }
        let mean = sum_wr / sum_w;
        let mut var = 0.0;
        for i in 0..self.offsets.len() {
            patch.weight[i] /= sum_w;
            let c = patch.centred[i] - mean;
            var += patch.weight[i] * c * c;
            // Pre-multiplied by the weight: the covariance is then a plain dot product.
            patch.centred[i] = patch.weight[i] * c;
        }
        patch.variance = var;
    }

    /// Aggregated cost of the plane (depth, normal) at pixel (x, y).
    fn cost(&self, x: usize, y: usize, depth: f32, normal: [f32; 3], patch: &RefPatch) -> f32 {
        if patch.variance < self.min_variance || depth <= 0.0 {
            return MAX_COST;
        }
        let ray = self.ray(x, y);
        let point = [ray[0] * depth, ray[1] * depth, depth];
        let c = dot(normal, point);
        if c >= -1e-6 * depth {
            return MAX_COST;
        }
        let k = self.ref_k;
        // n' = K_r^-T n / c, so that H = A + b n'^T.
        let np = [
            normal[0] / k[0] / c,
            normal[1] / k[1] / c,
            (normal[2] - normal[0] * k[2] / k[0] - normal[1] * k[3] / k[1]) / c,
        ];
        let u = x as f32 + 0.5;
        let v = y as f32 + 0.5;
        let mut costs = [MAX_COST; MAX_SOURCES];
        for (si, s) in self.sources.iter().enumerate() {
            let mut h = s.a;
            for r in 0..3 {
                for col in 0..3 {
                    h[3 * r + col] += s.b[r] * np[col];
                }
            }
            let Some((s1, s2, sc)) = self.sample_source(s, &h, u, v, patch) else {
                continue;
            };
            let var_s = s2 - s1 * s1;
            if var_s < 1.0 {
                continue;
            }
            let ncc = sc / (patch.variance * var_s).sqrt();
            let mut cost = (1.0 - ncc).clamp(0.0, MAX_COST);
            if let (Some((weight, max_error)), Some(dm)) = (self.geometric, s.depth) {
                cost += weight * self.reprojection_error(s, dm, point, u, v).min(max_error);
            }
            costs[si] = cost;
        }
        let n = self.sources.len();
        let costs = &mut costs[..n];
        // Top-k mean: insertion sort of a handful of values.
        for i in 1..n {
            let mut j = i;
            while j > 0 && costs[j - 1] > costs[j] {
                costs.swap(j - 1, j);
                j -= 1;
            }
        }
        let k = self.num_best.min(n).max(1);
        costs[..k].iter().sum::<f32>() / k as f32
    }

    /// Weighted sums (w s, w s^2, w r' s) of the source grey levels under the window mapped by
    /// the homography `h`, or `None` when the window leaves the source image. The vector paths
    /// test every sample; the scalar one the window's corners: its image is the convex hull
    /// of the mapped corners (the map is projective and `hz > 0` at every corner), so that
    /// bounds every sample and the loop needs no test.
    fn sample_source(
        &self,
        s: &Source,
        h: &[f32; 9],
        u: f32,
        v: f32,
        patch: &RefPatch,
    ) -> Option<(f32, f32, f32)> {
        let lanes = crate::simd::WindowLanes {
            active: self.offsets.len(),
            offset_x: &self.lane_x,
            offset_y: &self.lane_y,
            weight: &patch.weight,
            centred: &patch.centred,
        };
        match crate::simd::sample_window(self.kernel, h, u, v, &lanes, &s.image) {
            crate::simd::Sampled::Sums(s1, s2, sc) => return Some((s1, s2, sc)),
            crate::simd::Sampled::Outside => return None,
            crate::simd::Sampled::Unavailable => {}
        }
        let r = self.radius as f32;
        let margin = crate::simd::MARGIN;
        for (cx, cy) in [(-r, -r), (r, -r), (-r, r), (r, r)] {
            let (px, py) = (u + cx, v + cy);
            let hz = h[6] * px + h[7] * py + h[8];
            if hz <= 0.0 {
                return None;
            }
            let sx = (h[0] * px + h[1] * py + h[2]) / hz - 0.5;
            let sy = (h[3] * px + h[4] * py + h[5]) / hz - 0.5;
            if !(sx >= margin && sy >= margin && sx < s.x_limit - margin && sy < s.y_limit - margin)
            {
                return None;
            }
        }
        let mut s1 = 0.0f32;
        let mut s2 = 0.0f32;
        let mut sc = 0.0f32;
        let gray = s.image.gray;
        let sw = s.image.width;
        for ((&(dx, dy), &w), &c) in self.offsets.iter().zip(&patch.weight).zip(&patch.centred) {
            let (px, py) = (u + dx as f32, v + dy as f32);
            let iz = 1.0 / (h[6] * px + h[7] * py + h[8]);
            let sx = ((h[0] * px + h[1] * py + h[2]) * iz - 0.5).max(0.0);
            let sy = ((h[3] * px + h[4] * py + h[5]) * iz - 0.5).max(0.0);
            let ix = sx as usize;
            let iy = sy as usize;
            let fx = sx - ix as f32;
            let fy = sy - iy as f32;
            let o = iy * sw + ix;
            let row0 = &gray[o..o + 2];
            let row1 = &gray[o + sw..o + sw + 2];
            let top = row0[0] + fx * (row0[1] - row0[0]);
            let bottom = row1[0] + fx * (row1[1] - row1[0]);
            let g = top + fy * (bottom - top);
            s1 += w * g;
            s2 += w * g * g;
            sc += c * g;
        }
        Some((s1, s2, sc))
    }

    /// Forward-backward reprojection error in reference pixels (infinite without an estimate).
    fn reprojection_error(&self, s: &Source, dm: &DepthMap, p: [f32; 3], u: f32, v: f32) -> f32 {
        let r = &s.r;
        let q = [
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + s.t[0],
            r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + s.t[1],
            r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + s.t[2],
        ];
        if q[2] <= 0.0 {
            return f32::INFINITY;
        }
        let qx = s.k[0] * q[0] / q[2] + s.k[2];
        let qy = s.k[1] * q[1] / q[2] + s.k[3];
        if !(qx >= 0.0 && qy >= 0.0 && qx < dm.width as f32 && qy < dm.height as f32) {
            return f32::INFINITY;
        }
        let (ix, iy) = (qx as usize, qy as usize);
        let d = dm.depth[iy * dm.width as usize + ix];
        if d <= 0.0 {
            return f32::INFINITY;
        }
        let xs = [
            (ix as f32 + 0.5 - s.k[2]) / s.k[0] * d,
            (iy as f32 + 0.5 - s.k[3]) / s.k[1] * d,
            d,
        ];
        let diff = [xs[0] - s.t[0], xs[1] - s.t[1], xs[2] - s.t[2]];
        // ref = R^T (xs - t)
        let back = [
            r[0] * diff[0] + r[3] * diff[1] + r[6] * diff[2],
            r[1] * diff[0] + r[4] * diff[1] + r[7] * diff[2],
            r[2] * diff[0] + r[5] * diff[1] + r[8] * diff[2],
        ];
        if back[2] <= 0.0 {
            return f32::INFINITY;
        }
        let k = self.ref_k;
        let bu = k[0] * back[0] / back[2] + k[2];
        let bv = k[1] * back[1] / back[2] + k[3];
        ((bu - u) * (bu - u) + (bv - v) * (bv - v)).sqrt()
    }

    fn random_normal(&self, rng: &mut Rng, ray: [f32; 3]) -> [f32; 3] {
        loop {
            let v = [rng.symmetric(), rng.symmetric(), rng.symmetric()];
            let n2 = dot(v, v);
            if n2 > 1e-4 && n2 <= 1.0 {
                let n = normalize(v);
                return if dot(n, ray) > 0.0 {
                    [-n[0], -n[1], -n[2]]
                } else {
                    n
                };
            }
        }
    }

    fn random_depth(&self, rng: &mut Rng) -> f32 {
        self.depth_min + rng.uniform() * (self.depth_max - self.depth_min)
    }

    fn active(&self, idx: usize) -> bool {
        self.mask.is_none_or(|m| m[idx])
    }
}

/// Runs PatchMatch for one reference view. `geometric` adds the consistency term against the
/// sources' depth maps given in `input.sources`.
pub fn patch_match(
    input: &StereoInput,
    options: &PatchMatchOptions,
    iterations: u32,
    geometric: bool,
    seed: u64,
) -> DepthMap {
    patch_match_until(input, options, iterations, geometric, seed, &|| false)
        .expect("a run that is never stopped returns its map")
}

/// [`patch_match`] that asks `stop` before each row of each sweep and returns `None` as soon as
/// it answers true, so that a cancelled densification waits for one row, not for a whole view.
pub fn patch_match_until(
    input: &StereoInput,
    options: &PatchMatchOptions,
    iterations: u32,
    geometric: bool,
    seed: u64,
    stop: &dyn Fn() -> bool,
) -> Option<DepthMap> {
    let kernel = crate::simd::Kernel::detect();
    patch_match_with(kernel, input, options, iterations, geometric, seed, stop)
}

/// [`patch_match_until`] with the window-sampling path given.
fn patch_match_with(
    kernel: crate::simd::Kernel,
    input: &StereoInput,
    options: &PatchMatchOptions,
    iterations: u32,
    geometric: bool,
    seed: u64,
    stop: &dyn Fn() -> bool,
) -> Option<DepthMap> {
    let m = Matcher::new(input, options, geometric, kernel);
    let (w, h) = (m.width, m.height);
    let mut rng = Rng(seed ^ options.seed.wrapping_mul(0x2545_F491_4F6C_DD1D));
    let mut depth = vec![0f32; w * h];
    let mut normal = vec![[0f32, 0.0, -1.0]; w * h];
    let mut cost = vec![MAX_COST; w * h];
    let mut patch = RefPatch {
        weight: vec![0.0; m.lane_x.len()],
        centred: vec![0.0; m.lane_x.len()],
        variance: 0.0,
    };
    for y in 0..h {
        if stop() {
            return None;
        }
        for x in 0..w {
            let idx = y * w + x;
            if !m.active(idx) {
                continue;
            }
            let ray = m.ray(x, y);
            let (d, n) = match input.init {
                Some(prior) => {
                    let px = ((x * prior.width as usize) / w).min(prior.width as usize - 1);
                    let py = ((y * prior.height as usize) / h).min(prior.height as usize - 1);
                    let pi = py * prior.width as usize + px;
                    if prior.depth[pi] > 0.0 {
                        (prior.depth[pi], prior.normal[pi])
                    } else {
                        (m.random_depth(&mut rng), m.random_normal(&mut rng, ray))
                    }
                }
                None => (m.random_depth(&mut rng), m.random_normal(&mut rng, ray)),
            };
            depth[idx] = d;
            normal[idx] = n;
            m.ref_patch(x, y, &mut patch);
            cost[idx] = m.cost(x, y, d, n, &patch);
        }
    }
    let warm = input.init.is_some();
    // A warm start (from a coarser level or a previous pass) is already close: near
    // neighbours and small perturbations suffice, at half the cost per pixel.
    let reach = if warm { 0 } else { options.far_reach as usize };
    // A warm start continues with small perturbations.
    let first = if input.init.is_some() { 2 } else { 0 };
    for it in first..first + iterations {
        let scale = 0.5f32.powi(it as i32);
        let depth_sigma = 0.1 * scale;
        let normal_sigma = 0.4 * scale;
        for parity in 0..2 {
            for y in 0..h {
                if stop() {
                    return None;
                }
                let mut x = (y + parity) % 2;
                while x < w {
                    let idx = y * w + x;
                    if m.active(idx) {
                        m.ref_patch(x, y, &mut patch);
                        let ray = m.ray(x, y);
                        let mut best = (depth[idx], normal[idx], cost[idx]);
                        let mut candidates = [usize::MAX; 8];
                        if x > 0 {
                            candidates[0] = idx - 1;
                        }
                        if x + 1 < w {
                            candidates[1] = idx + 1;
                        }
                        if y > 0 {
                            candidates[2] = idx - w;
                        }
                        if y + 1 < h {
                            candidates[3] = idx + w;
                        }
                        // Far candidates: the cheapest hypothesis along each axis direction.
                        let dirs: [(isize, isize); 4] = [(-1, 0), (1, 0), (0, -1), (0, 1)];
                        for (di, (ddx, ddy)) in dirs.iter().enumerate() {
                            let mut best_far = (MAX_COST, usize::MAX);
                            let mut k = 3;
                            while k <= reach {
                                let xx = x as isize + ddx * k as isize;
                                let yy = y as isize + ddy * k as isize;
                                if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                                    break;
                                }
                                let j = yy as usize * w + xx as usize;
                                if cost[j] < best_far.0 {
                                    best_far = (cost[j], j);
                                }
                                k += 2;
                            }
                            candidates[4 + di] = best_far.1;
                        }
                        for &j in &candidates {
                            if j == usize::MAX || depth[j] <= 0.0 {
                                continue;
                            }
                            let (d, n) = (depth[j], normal[j]);
                            if d == best.0 && n == best.1 {
                                continue;
                            }
                            if dot(n, ray) >= 0.0 {
                                continue;
                            }
                            let c = m.cost(x, y, d, n, &patch);
                            if c < best.2 {
                                best = (d, n, c);
                            }
                        }
                        // Random refinement around the current best.
                        let (d0, n0) = (best.0, best.1);
                        let perturbed_depth = (d0 * (1.0 + depth_sigma * rng.symmetric()))
                            .clamp(m.depth_min, m.depth_max);
                        let perturbed_normal = {
                            let p = normalize([
                                n0[0] + normal_sigma * rng.symmetric(),
                                n0[1] + normal_sigma * rng.symmetric(),
                                n0[2] + normal_sigma * rng.symmetric(),
                            ]);
                            if dot(p, ray) < 0.0 {
                                p
                            } else {
                                n0
                            }
                        };
                        let mut trials = [
                            (perturbed_depth, perturbed_normal),
                            (d0, perturbed_normal),
                            (perturbed_depth, n0),
                            (0.0, n0),
                        ];
                        let num_trials = if warm {
                            2
                        } else if it < 2 {
                            trials[3] = (m.random_depth(&mut rng), m.random_normal(&mut rng, ray));
                            4
                        } else {
                            3
                        };
                        for &(d, n) in &trials[..num_trials] {
                            let c = m.cost(x, y, d, n, &patch);
                            if c < best.2 {
                                best = (d, n, c);
                            }
                        }
                        depth[idx] = best.0;
                        normal[idx] = best.1;
                        cost[idx] = best.2;
                    }
                    x += 2;
                }
            }
        }
    }
    for (idx, d) in depth.iter_mut().enumerate() {
        if !m.active(idx) {
            *d = 0.0;
        }
    }
    Some(DepthMap {
        width: w as u32,
        height: h as u32,
        depth,
        normal,
        cost,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::Kernel;
    use nalgebra::{Matrix3, Vector3};

    /// A textured fronto-parallel-ish plane z = 4 + 0.1 x seen by two pinhole cameras.
    fn stereo_pair() -> (Vec<View>, Vec<ViewImage>) {
        let (w, h) = (96u32, 72u32);
        let camera = crate::Pinhole {
            fx: 90.0,
            fy: 90.0,
            cx: 48.0,
            cy: 36.0,
            width: w,
            height: h,
        };
        let views: Vec<View> = [0.0, 0.4]
            .iter()
            .enumerate()
            .map(|(i, &x)| View {
                name: format!("v{i}"),
                camera,
                rotation_cam_from_world: Matrix3::identity(),
                translation_cam_from_world: Vector3::new(-x, 0.0, 0.0),
            })
            .collect();
        let images = views
            .iter()
            .map(|view| {
                let mut rgb = Vec::new();
                for y in 0..h {
                    for x in 0..w {
                        let ray = Vector3::new(
                            (x as f64 + 0.5 - camera.cx) / camera.fx,
                            (y as f64 + 0.5 - camera.cy) / camera.fy,
                            1.0,
                        );
                        // Camera at (cx, 0, 0) looking down +z: plane z = 4 + 0.1 X.
                        let c = -view.translation_cam_from_world.x;
                        let t = (4.0 + 0.1 * c) / (1.0 - 0.1 * ray.x);
                        let (px, py) = (c + t * ray.x, t * ray.y);
                        let g = 128.0
                            + 60.0 * (px * 23.0).sin() * (py * 17.0).cos()
                            + 40.0 * (px * 7.0 + py * 11.0).sin();
                        let g = g.round().clamp(0.0, 255.0) as u8;
                        rgb.push([g, g, g]);
                    }
                }
                ViewImage::from_rgb(w, h, rgb)
            })
            .collect();
        (views, images)
    }

    /// Every window-sampling path this CPU runs gives the same depth map as the scalar
    /// reference, up to the rounding of a few decisions.
    #[test]
    fn vector_paths_agree_with_the_scalar_path() {
        let (views, images) = stereo_pair();
        let input = StereoInput {
            reference: &views[0],
            reference_image: &images[0],
            sources: vec![(&views[1], &images[1], None)],
            depth_range: (3.0, 5.5),
            init: None,
        };
        let options = PatchMatchOptions::default();
        // Share of pixels within 1 % of the plane's depth (reference camera at the origin).
        let accuracy = |map: &DepthMap| {
            let camera = &views[0].camera;
            let good = (0..map.depth.len())
                .filter(|&i| {
                    let x = (i % map.width as usize) as f64 + 0.5;
                    let truth = 4.0 / (1.0 - 0.1 * (x - camera.cx) / camera.fx);
                    (map.depth[i] as f64 - truth).abs() < 0.01 * truth
                })
                .count();
            good as f64 / map.depth.len() as f64
        };
        let reference =
            patch_match_with(Kernel::Scalar, &input, &options, 3, false, 7, &|| false).unwrap();
        let reference_accuracy = accuracy(&reference);
        assert!(
            reference_accuracy > 0.6,
            "scalar path: {reference_accuracy:.3}"
        );
        let mut kernels = Vec::new();
        match Kernel::detect() {
            Kernel::Avx512 => kernels.extend([Kernel::Avx2, Kernel::Avx512]),
            Kernel::Avx2 => kernels.push(Kernel::Avx2),
            Kernel::Scalar => eprintln!("skipped: no vector path on this CPU"),
        }
        for kernel in kernels {
            let map = patch_match_with(kernel, &input, &options, 3, false, 7, &|| false).unwrap();
            // Rounding flips a few decisions, which propagate: most depths stay the same.
            let same = map
                .depth
                .iter()
                .zip(&reference.depth)
                .filter(|(a, b)| (*a - *b).abs() <= 1e-3 * b.abs().max(1e-3))
                .count() as f64
                / map.depth.len() as f64;
            let acc = accuracy(&map);
            eprintln!(
                "{kernel:?}: {:.2} % of depths as the scalar path's; within 1 % of the truth {:.2} % (scalar {:.2} %)",
                100.0 * same,
                100.0 * acc,
                100.0 * reference_accuracy
            );
            assert!(
                same > 0.9,
                "{kernel:?}: {same:.3} of depths as the scalar path's"
            );
            assert!(
                acc > reference_accuracy - 0.02,
                "{kernel:?}: accuracy {acc:.3}"
            );
        }
    }
}
