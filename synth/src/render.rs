//! Rendering of synthetic images by ray casting (sherd_raster's BVH): bilinear texture lookup at
//! the hit's interpolated UV, Lambert shading, optional supersampling, Gaussian blur and noise.
//! Also renders the ground truth that goes with each image: the region label and face per pixel.

use image::{GrayImage, RgbImage};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use sherd_raster::raycast::{Hit, RayCaster};
use sherd_raster::{Mesh, Texture};

use crate::cameras::SynthView;
use crate::texture::RegionMap;
use crate::SynthError;

/// Where the light comes from (a directional light; vectors point towards the light).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// Fixed to the camera rig, in the camera frame: on a turntable the lamps stay with the
    /// camera while the object turns.
    CameraFixed(Vector3<f64>),
    /// Fixed in the world frame.
    World(Vector3<f64>),
}

/// Rendering options. Defaults: a lamp above-left of the camera, ambient 0.35, diffuse 0.75,
/// no highlight, dark grey background, one ray per pixel (the texture is mip-mapped, so only
/// silhouettes alias), no blur, no noise.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// The directional light.
    pub light: Light,
    /// Ambient term of the Lambert shading.
    pub ambient: f64,
    /// Weight of the diffuse term (times the cosine to the light).
    pub diffuse: f64,
    /// RGB colour where the ray misses the object.
    pub background: [u8; 3],
    /// Samples per pixel side (1 = one ray through the pixel centre).
    pub supersampling: u32,
    /// Gaussian blur sigma in pixels (0 = none).
    pub blur_sigma: f64,
    /// Gaussian noise sigma in grey levels (0 = none); seeded by `seed` and the view index.
    pub noise_sigma: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// Weight of a white Blinn-Phong highlight (0 = matte; 1 = up to 255 grey levels added).
    pub specular: f64,
    /// Blinn-Phong exponent of the highlight (larger: smaller, sharper highlights).
    pub shininess: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            light: Light::CameraFixed(Vector3::new(-0.3, -0.5, -1.0)),
            ambient: 0.35,
            diffuse: 0.75,
            background: [40, 40, 40],
            supersampling: 1,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            seed: 0,
            specular: 0.0,
            shininess: 50.0,
        }
    }
}

impl RenderOptions {
    /// Checks supersampling in 1..=8, a blur sigma in [0, 50), a non-negative noise sigma and
    /// finite shading weights.
    pub fn validate(&self) -> Result<(), SynthError> {
        let ok = (1..=8).contains(&self.supersampling)
            && self.blur_sigma >= 0.0
            && self.blur_sigma < 50.0
            && self.noise_sigma >= 0.0
            && self.ambient.is_finite()
            && self.diffuse.is_finite()
            && self.specular.is_finite()
            && self.specular >= 0.0
            && self.shininess.is_finite()
            && self.shininess >= 1.0;
        if ok {
            Ok(())
        } else {
            Err(SynthError::InvalidSpec(format!(
                "bad render options {self:?}"
            )))
        }
    }
}

/// One rendered image and its per-pixel ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    /// The rendered colour image.
    pub image: RgbImage,
    /// Region label at the pixel centre (0 = unpainted surface), 255 where the ray misses.
    pub labels: GrayImage,
    /// Face hit by the pixel-centre ray, `u32::MAX` where it misses. Row-major.
    pub faces: Vec<u32>,
}

/// Albedo, shading factor, hit and region label of one pixel-centre ray.
type LayerSample = ([f64; 3], f64, Hit, u8);

/// Unshaded per-pixel layers of a view, row-major ([`Renderer::render_layers`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewLayers {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Surface albedo in [0, 1] per channel (the prefiltered texture); zero on background.
    pub albedo: Vec<[f32; 3]>,
    /// Lambert shading factor (ambient + diffuse * cos); zero on background.
    pub shading: Vec<f32>,
    /// Region label (0 = unpainted), `BACKGROUND_LABEL` where the ray misses.
    pub labels: Vec<u8>,
    /// Face hit, `u32::MAX` where the ray misses.
    pub faces: Vec<u32>,
}

/// Label value of background pixels in `RenderedView::labels`.
pub const BACKGROUND_LABEL: u8 = 255;

/// The pixels of a view that see the object, as runs per row: `rows[r]` holds `[start, end)`
/// column ranges, sorted. A few bytes per row (an object pixel mask of a 45 MP photo would
/// be 45 MB), so a capture writer can keep every view's silhouette for the checks.
///
/// `scale` > 1: the runs are at a render size `scale` times smaller than the photo (the photo
/// was upsampled); the queries take photo pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Silhouette {
    /// Size of the grid the runs are on (the render size).
    pub width: u32,
    /// Height of the run grid.
    pub height: u32,
    /// Photo pixels per run-grid pixel.
    pub scale: u32,
    /// Per row, the `[start, end)` column runs that see the object.
    pub rows: Vec<Vec<(u32, u32)>>,
}

impl Silhouette {
    /// From a face buffer (`u32::MAX` = background), row-major `width` x `height`.
    pub fn from_faces(width: u32, height: u32, faces: &[u32]) -> Self {
        let rows = faces
            .chunks(width.max(1) as usize)
            .take(height as usize)
            .map(|row| {
                let mut runs: Vec<(u32, u32)> = Vec::new();
                for (c, &f) in row.iter().enumerate() {
                    if f == u32::MAX {
                        continue;
                    }
                    match runs.last_mut() {
                        Some(run) if run.1 == c as u32 => run.1 += 1,
                        _ => runs.push((c as u32, c as u32 + 1)),
                    }
                }
                runs
            })
            .collect();
        Self {
            width,
            height,
            scale: 1,
            rows,
        }
    }

    /// Object pixels.
    pub fn area(&self) -> u64 {
        let s = self.scale.max(1) as u64;
        self.rows
            .iter()
            .flatten()
            .map(|(a, b)| (b - a) as u64)
            .sum::<u64>()
            * s
            * s
    }

    /// Whether photo pixel (col, row) sees the object (false outside the image).
    pub fn is_object(&self, col: i64, row: i64) -> bool {
        let s = self.scale.max(1) as i64;
        if col < 0 || row < 0 {
            return false;
        }
        let (c, r) = (col / s, row / s);
        if c >= self.width as i64 || r >= self.height as i64 {
            return false;
        }
        self.rows[r as usize]
            .iter()
            .any(|&(a, b)| (a as i64..b as i64).contains(&c))
    }

    /// Whether a background pixel (or the image border) lies within `radius` photo pixels
    /// (a square window) of photo pixel (col, row).
    pub fn near_background(&self, col: i64, row: i64, radius: i64) -> bool {
        let s = self.scale.max(1) as i64;
        let (x0, x1) = (col - radius, col + radius);
        let (y0, y1) = (row - radius, row + radius);
        if x0 < 0 || y0 < 0 || x1 >= self.width as i64 * s || y1 >= self.height as i64 * s {
            return true;
        }
        let (gx0, gx1) = (x0.div_euclid(s), x1.div_euclid(s));
        (y0.div_euclid(s)..=y1.div_euclid(s)).any(|r| {
            // Background unless one run covers the whole window of this row.
            !self.rows[r as usize]
                .iter()
                .any(|&(a, b)| a as i64 <= gx0 && gx1 < b as i64)
        })
    }
}

/// A mip pyramid of the texture (2 x 2 box filter per level), RGB as f32, for trilinear
/// lookups: one ray per pixel then sees the texture prefiltered to its footprint instead of
/// aliasing when the texture is minified.
struct MipTexture {
    levels: Vec<(usize, usize, Vec<f32>)>,
}

impl MipTexture {
    fn new(t: &Texture) -> Self {
        let (w, h) = (t.width as usize, t.height as usize);
        let base: Vec<f32> = t
            .rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        let mut levels = vec![(w, h, base)];
        while let Some((w, h, prev)) = levels.last().filter(|l| l.0 > 1 || l.1 > 1) {
            let (nw, nh) = ((*w / 2).max(1), (*h / 2).max(1));
            let mut next = vec![0.0f32; nw * nh * 3];
            for y in 0..nh {
                for x in 0..nw {
                    for c in 0..3 {
                        let at = |xx: usize, yy: usize| {
                            prev[3 * (yy.min(h - 1) * w + xx.min(w - 1)) + c]
                        };
                        next[3 * (y * nw + x) + c] = 0.25
                            * (at(2 * x, 2 * y)
                                + at(2 * x + 1, 2 * y)
                                + at(2 * x, 2 * y + 1)
                                + at(2 * x + 1, 2 * y + 1));
                    }
                }
            }
            levels.push((nw, nh, next));
        }
        Self { levels }
    }

    fn bilinear(&self, level: usize, uv: Vector2<f64>) -> [f64; 3] {
        let (w, h, data) = &self.levels[level];
        let (w, h) = (*w as i64, *h as i64);
        let x = uv.x * w as f64 - 0.5;
        let y = uv.y * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let texel = |i: i64, j: i64| {
            let (i, j) = (i.clamp(0, w - 1) as usize, j.clamp(0, h - 1) as usize);
            let k = 3 * (j * w as usize + i);
            [data[k] as f64, data[k + 1] as f64, data[k + 2] as f64]
        };
        let (i, j) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (
            texel(i, j),
            texel(i + 1, j),
            texel(i, j + 1),
            texel(i + 1, j + 1),
        );
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] =
                (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
        }
        out
    }

    /// Trilinear lookup; `lod` is log2 of the footprint in level-0 texels.
    fn sample(&self, uv: Vector2<f64>, lod: f64) -> [f64; 3] {
        let lod = lod.clamp(0.0, (self.levels.len() - 1) as f64);
        let l0 = lod.floor() as usize;
        let f = lod - l0 as f64;
        let a = self.bilinear(l0, uv);
        if f == 0.0 || l0 + 1 >= self.levels.len() {
            return a;
        }
        let b = self.bilinear(l0 + 1, uv);
        [0, 1, 2].map(|k| a[k] * (1.0 - f) + b[k] * f)
    }
}

/// Level-0 texels per world unit on each face (square root of the UV-to-world area ratio).
fn texel_density(mesh: &Mesh, t: &Texture) -> Vec<f32> {
    let texels = t.width as f64 * t.height as f64;
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| mesh.positions[v as usize].cast::<f64>());
            let world = (b - a).cross(&(c - a)).norm();
            let [p, q, r] = f.map(|v| mesh.uvs[v as usize].cast::<f64>());
            let uv = ((q - p).perp(&(r - p))).abs();
            if world > 0.0 {
                (uv * texels / world).sqrt() as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// What a renderer prepares once per mesh: the texture pyramid and per-face texel density.
pub struct Renderer<'a> {
    caster: &'a RayCaster,
    mesh: &'a Mesh,
    regions: Option<&'a RegionMap>,
    mip: Option<MipTexture>,
    density: Vec<f32>,
}

impl<'a> Renderer<'a> {
    /// `caster` must have been built from `mesh`.
    pub fn new(
        caster: &'a RayCaster,
        mesh: &'a Mesh,
        regions: Option<&'a RegionMap>,
    ) -> Result<Self, SynthError> {
        if caster.num_faces() != mesh.faces.len() {
            return Err(SynthError::InvalidSpec(
                "ray caster was built for another mesh".into(),
            ));
        }
        let (mip, density) = match &mesh.texture {
            Some(t) if mesh.uvs.len() == mesh.positions.len() => {
                (Some(MipTexture::new(t)), texel_density(mesh, t))
            }
            _ => (None, Vec::new()),
        };
        Ok(Self {
            caster,
            mesh,
            regions,
            mip,
            density,
        })
    }

    /// The unshaded layers of one view at the pixel centres (no supersampling, blur or noise):
    /// what a spectral renderer needs to build its own pixel values.
    pub fn render_layers(
        &self,
        view: &SynthView,
        options: &RenderOptions,
    ) -> Result<ViewLayers, SynthError> {
        options.validate()?;
        view.camera.validate()?;
        let scene = scene_for(self, view, options)?;
        let (w, h) = (view.camera.width as usize, view.camera.height as usize);
        let rows: Vec<Vec<Option<LayerSample>>> = (0..h)
            .into_par_iter()
            .map(|row| {
                (0..w)
                    .map(|col| {
                        let centre = Point2::new(col as f64 + 0.5, row as f64 + 0.5);
                        scene
                            .surface(&scene.ray(centre))
                            .map(|(a, s, hit)| (a, s, hit, scene.label(&hit)))
                    })
                    .collect()
            })
            .collect();
        let mut layers = ViewLayers {
            width: w as u32,
            height: h as u32,
            albedo: Vec::with_capacity(w * h),
            shading: Vec::with_capacity(w * h),
            labels: Vec::with_capacity(w * h),
            faces: Vec::with_capacity(w * h),
        };
        for px in rows.into_iter().flatten() {
            match px {
                Some((a, s, hit, label)) => {
                    layers.albedo.push(a.map(|v| (v / 255.0) as f32));
                    layers.shading.push(s as f32);
                    layers.labels.push(label);
                    layers.faces.push(hit.face);
                }
                None => {
                    layers.albedo.push([0.0; 3]);
                    layers.shading.push(0.0);
                    layers.labels.push(BACKGROUND_LABEL);
                    layers.faces.push(u32::MAX);
                }
            }
        }
        Ok(layers)
    }

    /// Renders one view's photo straight into 8-bit RGB, with its silhouette as row runs
    /// (what a streaming capture writer keeps): 3 bytes per pixel, no per-pixel truth layers
    /// and no floating-point copy of the image. Pixel values are those of [`Renderer::render`]
    /// (bit for bit); with blur or noise it renders through [`Renderer::render`].
    pub fn render_photo(
        &self,
        view: &SynthView,
        options: &RenderOptions,
        view_index: u64,
    ) -> Result<(RgbImage, Silhouette), SynthError> {
        if options.blur_sigma > 0.0 || options.noise_sigma > 0.0 {
            let r = self.render(view, options, view_index)?;
            let (w, h) = r.image.dimensions();
            let silhouette = Silhouette::from_faces(w, h, &r.faces);
            return Ok((r.image, silhouette));
        }
        options.validate()?;
        view.camera.validate()?;
        let scene = scene_for(self, view, options)?;
        let (w, h) = (view.camera.width as usize, view.camera.height as usize);
        let (c0, r0, c1, r1) = footprint(self.mesh, view);
        let s = options.supersampling;
        let bg = options.background.map(|b| b as f64);
        let to_u8 = |v: f64| v.round().clamp(0.0, 255.0) as u8;
        let mut bytes = vec![0u8; 3 * w * h];
        let rows: Vec<Vec<(u32, u32)>> = bytes
            .par_chunks_mut(3 * w.max(1))
            .enumerate()
            .map(|(row, out)| {
                let mut runs: Vec<(u32, u32)> = Vec::new();
                for col in 0..w {
                    let inside = (c0 as usize..c1 as usize).contains(&col)
                        && (r0 as usize..r1 as usize).contains(&row);
                    let px = &mut out[3 * col..3 * col + 3];
                    if !inside {
                        px.copy_from_slice(&options.background);
                        continue;
                    }
                    let centre = Point2::new(col as f64 + 0.5, row as f64 + 0.5);
                    let centre_hit = scene.shade(&scene.ray(centre));
                    if centre_hit.is_some() {
                        match runs.last_mut() {
                            Some(run) if run.1 == col as u32 => run.1 += 1,
                            _ => runs.push((col as u32, col as u32 + 1)),
                        }
                    }
                    let colour = if s == 1 {
                        centre_hit.map_or(bg, |c| c.0)
                    } else {
                        scene.supersampled(col, row, s, bg)
                    };
                    for k in 0..3 {
                        px[k] = to_u8(colour[k]);
                    }
                }
                runs
            })
            .collect();
        let image = RgbImage::from_raw(w as u32, h as u32, bytes)
            .ok_or_else(|| SynthError::InvalidSpec("image buffer size mismatch".into()))?;
        Ok((
            image,
            Silhouette {
                width: w as u32,
                height: h as u32,
                scale: 1,
                rows,
            },
        ))
    }

    /// Renders one view; `view_index` seeds the noise so that every view gets its own,
    /// reproducible noise.
    pub fn render(
        &self,
        view: &SynthView,
        options: &RenderOptions,
        view_index: u64,
    ) -> Result<RenderedView, SynthError> {
        render_impl(self, view, options, view_index)
    }
}

struct Scene<'a> {
    renderer: &'a Renderer<'a>,
    caster: &'a RayCaster,
    mesh: &'a Mesh,
    regions: Option<&'a RegionMap>,
    view: &'a SynthView,
    /// Pixel size at unit depth (world units), divided by the supersampling factor.
    pixel_angle: f64,
    options: &'a RenderOptions,
    origin: Point3<f64>,
    world_from_cam: nalgebra::UnitQuaternion<f64>,
    light_in_world: Vector3<f64>,
}

impl Scene<'_> {
    fn ray(&self, pixel: Point2<f64>) -> Vector3<f64> {
        let xy = self.view.camera.cam_from_img(pixel);
        self.world_from_cam * Vector3::new(xy.x, xy.y, 1.0)
    }

    fn uv(&self, hit: &Hit) -> Option<Vector2<f64>> {
        let f = self.mesh.faces[hit.face as usize];
        let uvs = &self.mesh.uvs;
        if uvs.is_empty() {
            return None;
        }
        let [a, b, c] = f.map(|v| uvs[v as usize].cast::<f64>());
        Some(a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v)
    }

    fn albedo(&self, hit: &Hit, dir: &Vector3<f64>, n: &Vector3<f64>) -> [f64; 3] {
        if let (Some(mip), Some(uv)) = (&self.renderer.mip, self.uv(hit)) {
            // Footprint of the sample on the surface: depth times pixel angle, stretched by
            // obliquity (geometric mean of the stretched and unstretched axes).
            let cos = (n.dot(dir).abs() / dir.norm()).max(0.05);
            let footprint = hit.t * self.pixel_angle / cos.sqrt();
            let texels = footprint * self.renderer.density[hit.face as usize] as f64;
            return mip.sample(uv, texels.max(1.0).log2());
        }
        if !self.mesh.colors.is_empty() {
            let f = self.mesh.faces[hit.face as usize];
            let w = [1.0 - hit.u - hit.v, hit.u, hit.v];
            let mut out = [0.0; 3];
            for (corner, weight) in f.iter().zip(w) {
                let c = self.mesh.colors[*corner as usize];
                for k in 0..3 {
                    out[k] += weight * c[k] as f64;
                }
            }
            return out;
        }
        [180.0; 3]
    }

    /// Albedo and shading factor along one ray, or `None` if it misses.
    fn surface(&self, dir: &Vector3<f64>) -> Option<([f64; 3], f64, Hit)> {
        self.surface_lit(dir).map(|(a, s, _, hit)| (a, s, hit))
    }

    /// Albedo, shading factor and specular highlight (grey levels, added to the shaded colour)
    /// along one ray, or `None` if it misses.
    fn surface_lit(&self, dir: &Vector3<f64>) -> Option<([f64; 3], f64, f64, Hit)> {
        let hit = self
            .caster
            .closest_hit(&self.origin, dir, 0.0, f64::INFINITY)?;
        let mut n = self.caster.shading_normal(&hit);
        if n.dot(dir) > 0.0 {
            n = -n; // back side seen (inside of a bowl, say): light it as a two-sided surface
        }
        let lambert = n.dot(&self.light_in_world).max(0.0);
        let s = self.options.ambient + self.options.diffuse * lambert;
        let highlight = if self.options.specular > 0.0 && lambert > 0.0 {
            // Blinn-Phong: the half vector between the light and the viewer, so a highlight
            // moves over the surface as the object turns under a camera-fixed lamp.
            let half = (self.light_in_world - dir.normalize()).normalize();
            255.0 * self.options.specular * n.dot(&half).max(0.0).powf(self.options.shininess)
        } else {
            0.0
        };
        Some((self.albedo(&hit, dir, &n), s, highlight, hit))
    }

    /// Shaded colour along one ray, or `None` if it misses.
    /// The mean colour of an `s` x `s` grid of rays over pixel (`col`, `row`) (`bg` where a
    /// ray misses).
    fn supersampled(&self, col: usize, row: usize, s: u32, bg: [f64; 3]) -> [f64; 3] {
        let mut acc = [0.0; 3];
        for sy in 0..s {
            for sx in 0..s {
                let p = Point2::new(
                    col as f64 + (sx as f64 + 0.5) / s as f64,
                    row as f64 + (sy as f64 + 0.5) / s as f64,
                );
                let c = self.shade(&self.ray(p)).map_or(bg, |c| c.0);
                for k in 0..3 {
                    acc[k] += c[k];
                }
            }
        }
        let n = (s * s) as f64;
        acc.map(|v| v / n)
    }

    fn shade(&self, dir: &Vector3<f64>) -> Option<([f64; 3], Hit)> {
        let (a, s, spec, hit) = self.surface_lit(dir)?;
        Some(([a[0] * s + spec, a[1] * s + spec, a[2] * s + spec], hit))
    }

    fn label(&self, hit: &Hit) -> u8 {
        match (self.regions, self.uv(hit)) {
            (Some(r), Some(uv)) => r.label_at(uv.cast()),
            _ => 0,
        }
    }
}

/// Pixel rectangle (col0, row0, col1, row1), exclusive ends, that can contain the mesh; the
/// whole image unless the camera is distortion-free and the mesh box is in front of it.
fn footprint(mesh: &Mesh, view: &SynthView) -> (u32, u32, u32, u32) {
    let (w, h) = (view.camera.width, view.camera.height);
    let full = (0, 0, w, h);
    let Some((lo, hi)) = mesh.bounds() else {
        return full;
    };
    if !view.camera.is_pinhole() {
        return full;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in 0..8 {
        let corner = Point3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        )
        .cast::<f64>();
        let in_cam = view.cam_from_world.transform_point(&corner);
        let Some(px) = view.camera.project(&in_cam.coords) else {
            return full;
        };
        x0 = x0.min(px.x);
        y0 = y0.min(px.y);
        x1 = x1.max(px.x);
        y1 = y1.max(px.y);
    }
    let clamp = |v: f64, max: u32| v.clamp(0.0, max as f64) as u32;
    (
        clamp(x0 - 2.0, w),
        clamp(y0 - 2.0, h),
        clamp(x1 + 3.0, w),
        clamp(y1 + 3.0, h),
    )
}

fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.into_iter().map(|v| v / s).collect()
}

/// Separable Gaussian blur of an interleaved RGB float image, edges clamped.
fn blur(rgb: &mut [f64], w: usize, h: usize, sigma: f64) {
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as i64;
    let mut tmp = vec![0.0; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                tmp[3 * (y * w + x) + c] = k
                    .iter()
                    .enumerate()
                    .map(|(i, kv)| {
                        kv * rgb[3
                            * (y * w + (x as i64 + i as i64 - r).clamp(0, w as i64 - 1) as usize)
                            + c]
                    })
                    .sum();
            }
        }
    }
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                rgb[3 * (y * w + x) + c] = k
                    .iter()
                    .enumerate()
                    .map(|(i, kv)| {
                        kv * tmp[3
                            * ((y as i64 + i as i64 - r).clamp(0, h as i64 - 1) as usize * w + x)
                            + c]
                    })
                    .sum();
            }
        }
    }
}

fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng;
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Renders one view of `mesh` (texture, else vertex colours, else grey). `view_index` seeds
/// the noise so that every view gets its own, reproducible noise. For many views build a
/// `Renderer` once instead (this rebuilds the texture pyramid).
pub fn render_view(
    caster: &RayCaster,
    mesh: &Mesh,
    regions: Option<&RegionMap>,
    view: &SynthView,
    options: &RenderOptions,
    view_index: u64,
) -> Result<RenderedView, SynthError> {
    Renderer::new(caster, mesh, regions)?.render(view, options, view_index)
}

fn scene_for<'a>(
    renderer: &'a Renderer<'a>,
    view: &'a SynthView,
    options: &'a RenderOptions,
) -> Result<Scene<'a>, SynthError> {
    let (caster, mesh, regions) = (renderer.caster, renderer.mesh, renderer.regions);
    let (fx, fy) = view.camera.focal_lengths();
    let world_from_cam = view.cam_from_world.inverse();
    let light_in_world = match options.light {
        Light::CameraFixed(l) => world_from_cam.rotation * l,
        Light::World(l) => l,
    }
    .try_normalize(1e-12)
    .ok_or_else(|| SynthError::InvalidSpec("light direction is zero".into()))?;
    Ok(Scene {
        renderer,
        pixel_angle: 1.0 / (fx.abs().min(fy.abs()).max(1e-9) * options.supersampling as f64),
        caster,
        mesh,
        regions,
        view,
        options,
        origin: Point3::from(world_from_cam.translation),
        world_from_cam: world_from_cam.rotation,
        light_in_world,
    })
}

fn render_impl(
    renderer: &Renderer<'_>,
    view: &SynthView,
    options: &RenderOptions,
    view_index: u64,
) -> Result<RenderedView, SynthError> {
    options.validate()?;
    view.camera.validate()?;
    let scene = scene_for(renderer, view, options)?;
    let mesh = renderer.mesh;
    let (w, h) = (view.camera.width as usize, view.camera.height as usize);
    let (c0, r0, c1, r1) = footprint(mesh, view);
    let s = options.supersampling;
    let bg = options.background.map(|b| b as f64);
    let rows: Vec<(Vec<f64>, Vec<u8>, Vec<u32>)> = (0..h)
        .into_par_iter()
        .map(|row| {
            let mut rgb = Vec::with_capacity(3 * w);
            let mut labels = vec![BACKGROUND_LABEL; w];
            let mut faces = vec![u32::MAX; w];
            for col in 0..w {
                let inside = (c0 as usize..c1 as usize).contains(&col)
                    && (r0 as usize..r1 as usize).contains(&row);
                if !inside {
                    rgb.extend_from_slice(&bg);
                    continue;
                }
                let centre = Point2::new(col as f64 + 0.5, row as f64 + 0.5);
                let centre_hit = scene.shade(&scene.ray(centre));
                if let Some((_, hit)) = &centre_hit {
                    labels[col] = scene.label(hit);
                    faces[col] = hit.face;
                }
                if s == 1 {
                    rgb.extend_from_slice(&centre_hit.map_or(bg, |c| c.0));
                    continue;
                }
                rgb.extend_from_slice(&scene.supersampled(col, row, s, bg));
            }
            (rgb, labels, faces)
        })
        .collect();
    let mut rgb = Vec::with_capacity(3 * w * h);
    let mut labels = Vec::with_capacity(w * h);
    let mut faces = Vec::with_capacity(w * h);
    for (c, l, f) in rows {
        rgb.extend(c);
        labels.extend(l);
        faces.extend(f);
    }
    if options.blur_sigma > 0.0 {
        blur(&mut rgb, w, h, options.blur_sigma);
    }
    if options.noise_sigma > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(
            options.seed ^ view_index.wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        for v in &mut rgb {
            *v += options.noise_sigma * standard_normal(&mut rng);
        }
    }
    let bytes: Vec<u8> = rgb
        .iter()
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    let image = RgbImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| SynthError::InvalidSpec("image buffer size mismatch".into()))?;
    let labels = GrayImage::from_raw(w as u32, h as u32, labels)
        .ok_or_else(|| SynthError::InvalidSpec("label buffer size mismatch".into()))?;
    Ok(RenderedView {
        image,
        labels,
        faces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mip_pyramid_levels_average_the_texture() {
        let t = crate::texture::procedural_texture(&crate::TextureSpec {
            width: 64,
            height: 32,
            ..Default::default()
        });
        let mip = MipTexture::new(&t);
        // 64x32, 32x16, ..., 1x1: 7 levels; the last one is the mean colour (power-of-two sizes).
        assert_eq!(mip.levels.len(), 7);
        let (w, h, top) = mip.levels.last().unwrap();
        assert_eq!((*w, *h), (1, 1));
        for c in 0..3 {
            let mean = t.rgba.chunks_exact(4).map(|p| p[c] as f64).sum::<f64>() / (64.0 * 32.0);
            assert!((top[c] as f64 - mean).abs() < 1e-3);
        }
        // Level 0 bilinear at a texel centre is that texel; lod beyond the top clamps.
        let uv = Vector2::new(5.5 / 64.0, 7.5 / 32.0);
        let p = &t.rgba[4 * (7 * 64 + 5)..];
        assert_eq!(mip.sample(uv, 0.0), [p[0] as f64, p[1] as f64, p[2] as f64]);
        assert_eq!(mip.sample(uv, 99.0), mip.bilinear(6, uv));
    }
}
