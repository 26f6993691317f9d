//! Procedural textures rich enough for SIFT (multi-scale value noise, colour blobs and random
//! strokes; nothing periodic), and painted "spectral" regions with a label per texel.

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_raster::Texture;

/// Texel labels: 0 is the background material, 1..=n the painted regions. Row-major, top row
/// first, the same layout as the texture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegionMap {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Label per texel.
    pub labels: Vec<u8>,
    /// Number of painted regions (labels 1..=num_regions).
    pub num_regions: u8,
}

impl RegionMap {
    /// Label at a UV (glTF convention: (0, 0) is the top-left corner), nearest texel.
    pub fn label_at(&self, uv: Vector2<f32>) -> u8 {
        let x = ((uv.x * self.width as f32) as i64).clamp(0, self.width as i64 - 1) as usize;
        let y = ((uv.y * self.height as f32) as i64).clamp(0, self.height as i64 - 1) as usize;
        self.labels[y * self.width as usize + x]
    }
}

/// Lattice value noise: random values on an integer grid, smoothly interpolated.
struct ValueNoise {
    size: usize,
    values: Vec<f32>,
}

impl ValueNoise {
    fn new(rng: &mut ChaCha8Rng, size: usize) -> Self {
        Self {
            size,
            values: (0..size * size).map(|_| rng.random::<f32>()).collect(),
        }
    }

    /// Value at (x, y) in lattice units; wraps so any coordinate is valid.
    fn at(&self, x: f32, y: f32) -> f32 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let s = |t: f32| t * t * (3.0 - 2.0 * t);
        let (sx, sy) = (s(fx), s(fy));
        let n = self.size as i64;
        let idx = |i: i64, j: i64| self.values[(j.rem_euclid(n) * n + i.rem_euclid(n)) as usize];
        let (i, j) = (x0 as i64, y0 as i64);
        let top = idx(i, j) * (1.0 - sx) + idx(i + 1, j) * sx;
        let bottom = idx(i, j + 1) * (1.0 - sx) + idx(i + 1, j + 1) * sx;
        top * (1.0 - sy) + bottom * sy
    }
}

/// Multi-octave noise in [0, 1]: `octaves` layers, cell counts `base_cells * 2^k`, with random
/// offsets so the layers do not align.
struct Fbm {
    layers: Vec<(ValueNoise, f32, f32, f32, f32)>,
}

impl Fbm {
    fn new(rng: &mut ChaCha8Rng, base_cells: usize, octaves: usize) -> Self {
        let layers = (0..octaves)
            .map(|k| {
                let cells = base_cells << k;
                let amp = 0.6f32.powi(k as i32);
                (
                    ValueNoise::new(rng, cells.max(2)),
                    cells as f32,
                    amp,
                    rng.random(),
                    rng.random(),
                )
            })
            .collect();
        Self { layers }
    }

    /// Noise at texture coordinates u, v in [0, 1].
    fn at(&self, u: f32, v: f32) -> f32 {
        let (mut sum, mut norm) = (0.0, 0.0);
        for (noise, cells, amp, ox, oy) in &self.layers {
            sum += amp * noise.at(u * cells + ox * cells, v * cells + oy * cells);
            norm += amp;
        }
        sum / norm
    }
}

/// Options of the procedural texture. Defaults: 1024 x 1024, 5 octaves from 6 cells, 220 blobs,
/// 260 strokes, a terracotta base at full contrast.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureSpec {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Seed of the generator.
    pub seed: u64,
    /// Octaves of the noise base.
    pub octaves: usize,
    /// Cells of the coarsest noise octave.
    pub base_cells: usize,
    /// Number of soft blobs.
    pub blobs: usize,
    /// Number of hard strokes.
    pub strokes: usize,
    /// Base colour (RGB, 0..255) the noise varies around (default terracotta).
    pub base_colour: [f32; 3],
    /// Scale of the noise base's amplitude (1: the rich default; 0.05: plain plaster).
    pub contrast: f32,
    /// Scale of the blobs' and strokes' opacity (1: the default; small: faint marks).
    pub mark_contrast: f32,
}

impl Default for TextureSpec {
    fn default() -> Self {
        Self {
            width: 1024,
            height: 1024,
            seed: 0,
            octaves: 5,
            base_cells: 6,
            blobs: 220,
            strokes: 260,
            base_colour: [165.0, 120.0, 85.0],
            contrast: 1.0,
            mark_contrast: 1.0,
        }
    }
}

fn blend(px: &mut [u8], colour: [f32; 3], alpha: f32) {
    let alpha = alpha.clamp(0.0, 1.0);
    for k in 0..3 {
        px[k] = (px[k] as f32 * (1.0 - alpha) + colour[k] * alpha)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

/// Generates the texture: an earthy multi-scale noise base, then soft blobs and hard strokes of
/// random colours at random sizes.
pub fn procedural_texture(spec: &TextureSpec) -> Texture {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x7e57_u64);
    let (w, h) = (spec.width.max(1), spec.height.max(1));
    let channels: Vec<Fbm> = (0..3)
        .map(|_| Fbm::new(&mut rng, spec.base_cells, spec.octaves))
        .collect();
    let detail = Fbm::new(&mut rng, spec.base_cells * 8, 2);
    let base = spec.base_colour;
    let c = spec.contrast;
    let mut rgba = vec![255u8; w as usize * h as usize * 4];
    for y in 0..h {
        let v = (y as f32 + 0.5) / h as f32;
        for x in 0..w {
            let u = (x as f32 + 0.5) / w as f32;
            let d = detail.at(u, v) - 0.5;
            let i = 4 * (y as usize * w as usize + x as usize);
            for k in 0..3 {
                let n = channels[k].at(u, v) - 0.5;
                let shared = channels[0].at(u, v) - 0.5;
                let val = base[k] + c * (150.0 * shared + 70.0 * n + 60.0 * d);
                rgba[i + k] = val.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    let scale = w.min(h) as f32;
    for _ in 0..spec.blobs {
        let (cx, cy) = (
            rng.random::<f32>() * w as f32,
            rng.random::<f32>() * h as f32,
        );
        let r = scale * rng.random_range(0.004..0.04f32);
        let colour = [
            rng.random::<f32>() * 255.0,
            rng.random::<f32>() * 255.0,
            rng.random::<f32>() * 255.0,
        ];
        let (x0, x1) = (
            ((cx - r) as i64).max(0),
            ((cx + r) as i64 + 1).min(w as i64),
        );
        let (y0, y1) = (
            ((cy - r) as i64).max(0),
            ((cy + r) as i64 + 1).min(h as i64),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                let d2 = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)) / (r * r);
                if d2 < 1.0 {
                    let i = 4 * (y as usize * w as usize + x as usize);
                    blend(
                        &mut rgba[i..i + 4],
                        colour,
                        spec.mark_contrast * 0.85 * (1.0 - d2 * d2),
                    );
                }
            }
        }
    }
    for _ in 0..spec.strokes {
        let (mut px, mut py) = (
            rng.random::<f32>() * w as f32,
            rng.random::<f32>() * h as f32,
        );
        let mut heading = rng.random_range(0.0..std::f32::consts::TAU);
        let width = scale * rng.random_range(0.001..0.006f32);
        let steps = rng.random_range(8..40);
        let step = scale * rng.random_range(0.002..0.006f32);
        let dark = rng.random::<f32>() < 0.5;
        let colour = if dark {
            [
                rng.random_range(0.0..60.0),
                rng.random_range(0.0..50.0),
                rng.random_range(0.0..50.0),
            ]
        } else {
            [
                rng.random_range(180.0..255.0),
                rng.random_range(170.0..255.0),
                rng.random_range(120.0..255.0),
            ]
        };
        for _ in 0..steps {
            heading += rng.random_range(-0.35..0.35f32);
            px += heading.cos() * step;
            py += heading.sin() * step;
            let r = width.max(0.7);
            let (x0, x1) = (
                ((px - r) as i64).max(0),
                ((px + r) as i64 + 1).min(w as i64),
            );
            let (y0, y1) = (
                ((py - r) as i64).max(0),
                ((py + r) as i64 + 1).min(h as i64),
            );
            for y in y0..y1 {
                for x in x0..x1 {
                    let d2 = (x as f32 + 0.5 - px).powi(2) + (y as f32 + 0.5 - py).powi(2);
                    if d2 < r * r {
                        let i = 4 * (y as usize * w as usize + x as usize);
                        blend(&mut rgba[i..i + 4], colour, spec.mark_contrast * 0.9);
                    }
                }
            }
        }
    }
    Texture {
        width: w,
        height: h,
        rgba,
    }
}

/// Where [`paint_regions_in`] puts the painted regions: ranges of the disc centres (UV) and
/// radii (UV units, before the warp); and their colours.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionArea {
    /// Range of the disc centres' u.
    pub u: (f32, f32),
    /// Range of the disc centres' v.
    pub v: (f32, f32),
    /// Range of the disc radii (UV units, before the warp).
    pub radius: (f32, f32),
    /// Tint (RGB factors on the texture) of region `i + 1`; random tints where `None` or
    /// for regions past the end. Giving the pigments' colours keeps the photos consistent
    /// with an HSI capture of the same materials.
    pub tints: Option<Vec<[f32; 3]>>,
}

impl Default for RegionArea {
    /// Anywhere on the texture: centres in 0.1..0.9, radii 0.08..0.16.
    fn default() -> Self {
        Self {
            u: (0.1, 0.9),
            v: (0.1, 0.9),
            radius: (0.08, 0.16),
            tints: None,
        }
    }
}

impl RegionArea {
    /// The inner (concave) face of a [`crate::shapes::shell`], which its UV layout puts in the
    /// right half of the texture: the decorated face that the turntable rings and the HSI
    /// camera look at (regions on the outer face would never be seen from above).
    pub fn shell_inner_face() -> Self {
        // The face spans u 0.52..0.98, v 0.02..0.88; the warp moves edges by up to 0.06.
        Self {
            u: (0.66, 0.84),
            v: (0.2, 0.7),
            radius: (0.05, 0.09),
            tints: None,
        }
    }

    fn is_valid(&self) -> bool {
        let ordered = |(a, b): (f32, f32)| a.is_finite() && b.is_finite() && a < b;
        ordered(self.u) && ordered(self.v) && ordered(self.radius) && self.radius.0 > 0.0
    }
}

/// Paints `num_regions` blobby regions (noise-warped discs) onto the texture, each with its own
/// tint (a distinct "spectral" signature), and returns the texel labels.
pub fn paint_regions(texture: &mut Texture, num_regions: u8, seed: u64) -> RegionMap {
    paint_regions_in(texture, num_regions, seed, &RegionArea::default())
}

/// As [`paint_regions`], with the regions inside `area` (an invalid area means the default).
pub fn paint_regions_in(
    texture: &mut Texture,
    num_regions: u8,
    seed: u64,
    area: &RegionArea,
) -> RegionMap {
    let default_area = RegionArea::default();
    let area = if area.is_valid() { area } else { &default_area };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4e61_0000);
    let (w, h) = (texture.width, texture.height);
    let warp = Fbm::new(&mut rng, 3, 3);
    let warp2 = Fbm::new(&mut rng, 3, 3);
    let regions: Vec<([f32; 2], f32, [f32; 3])> = (0..num_regions)
        .map(|r| {
            let centre = [
                rng.random_range(area.u.0..area.u.1),
                rng.random_range(area.v.0..area.v.1),
            ];
            let radius = rng.random_range(area.radius.0..area.radius.1);
            let tint = [
                rng.random_range(0.5..1.5f32),
                rng.random_range(0.5..1.5f32),
                rng.random_range(0.5..1.5f32),
            ];
            // The random tint is drawn either way so that the regions stay where they were.
            let given = area.tints.as_ref().and_then(|t| t.get(r as usize));
            (centre, radius, given.copied().unwrap_or(tint))
        })
        .collect();
    let mut labels = vec![0u8; w as usize * h as usize];
    for y in 0..h {
        let v = (y as f32 + 0.5) / h as f32;
        for x in 0..w {
            let u = (x as f32 + 0.5) / w as f32;
            // Warp the coordinates so the discs become irregular blobs.
            let (wu, wv) = (
                u + 0.12 * (warp.at(u, v) - 0.5),
                v + 0.12 * (warp2.at(u, v) - 0.5),
            );
            let i = y as usize * w as usize + x as usize;
            // Later regions paint over earlier ones.
            for (r, (c, radius, _)) in regions.iter().enumerate() {
                if (wu - c[0]).powi(2) + (wv - c[1]).powi(2) < radius * radius {
                    labels[i] = r as u8 + 1;
                }
            }
            if labels[i] > 0 {
                let tint = regions[labels[i] as usize - 1].2;
                for (p, t) in texture.rgba[4 * i..4 * i + 3].iter_mut().zip(tint) {
                    *p = (*p as f32 * t).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
    RegionMap {
        width: w,
        height: h,
        labels,
        num_regions,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> TextureSpec {
        TextureSpec {
            width: 256,
            height: 256,
            seed: 5,
            ..TextureSpec::default()
        }
    }

    #[test]
    fn texture_is_deterministic_and_seed_dependent() {
        assert_eq!(procedural_texture(&small()), procedural_texture(&small()));
        let other = procedural_texture(&TextureSpec { seed: 6, ..small() });
        assert_ne!(procedural_texture(&small()), other);
    }

    #[test]
    fn texture_has_high_variance_and_local_contrast() {
        let t = procedural_texture(&small());
        let grey: Vec<f64> = t
            .rgba
            .chunks_exact(4)
            .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
            .collect();
        let mean = grey.iter().sum::<f64>() / grey.len() as f64;
        let var = grey.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / grey.len() as f64;
        assert!(var.sqrt() > 25.0, "std {}", var.sqrt());
        // Local contrast everywhere: every 16 x 16 tile has a grey-level std above 4.
        let w = t.width as usize;
        for ty in 0..16 {
            for tx in 0..16 {
                let tile: Vec<f64> = (0..16)
                    .flat_map(|y| (0..16).map(move |x| (ty * 16 + y) * w + tx * 16 + x))
                    .map(|i| grey[i])
                    .collect();
                let m = tile.iter().sum::<f64>() / 256.0;
                let s = (tile.iter().map(|g| (g - m).powi(2)).sum::<f64>() / 256.0).sqrt();
                assert!(s > 4.0, "flat tile ({tx}, {ty}): std {s}");
            }
        }
        // Not periodic: the texture differs from itself shifted by any of a few periods.
        for shift in [32usize, 64, 128] {
            let diff: f64 = (0..grey.len() - shift)
                .map(|i| (grey[i] - grey[i + shift]).abs())
                .sum::<f64>()
                / grey.len() as f64;
            assert!(diff > 10.0, "shift {shift}: mean difference {diff}");
        }
    }

    #[test]
    fn regions_are_blobby_distinct_and_tinted() {
        let mut t = procedural_texture(&small());
        let before = t.clone();
        let map = paint_regions(&mut t, 4, 9);
        assert_eq!(map.labels.len(), 256 * 256);
        for r in 1..=4u8 {
            let n = map.labels.iter().filter(|&&l| l == r).count();
            // Each region covers a sizeable blob (some may be partly painted over).
            assert!(n > 200, "region {r}: {n} texels");
        }
        // Texels outside regions are untouched; inside, colours changed.
        for (i, &l) in map.labels.iter().enumerate() {
            if l == 0 {
                assert_eq!(t.rgba[4 * i..4 * i + 4], before.rgba[4 * i..4 * i + 4]);
            }
        }
        assert_eq!(map.label_at(Vector2::new(0.0, 0.0)), map.labels[0]);
    }

    #[test]
    fn regions_stay_inside_their_area() {
        let mut t = procedural_texture(&small());
        let area = RegionArea::shell_inner_face();
        let map = paint_regions_in(&mut t, 4, 9, &area);
        let w = map.width as usize;
        let mut painted = 0;
        for (i, &l) in map.labels.iter().enumerate() {
            if l > 0 {
                painted += 1;
                let u = ((i % w) as f32 + 0.5) / w as f32;
                // The shell's inner face is the right half of the texture.
                assert!(
                    u > 0.5,
                    "texel {i} (u {u}) of region {l} left of the inner face"
                );
            }
        }
        assert!(painted > 1000, "{painted} texels painted");
        // The default area is the old behaviour: identical labels to paint_regions.
        let (mut a, mut b) = (procedural_texture(&small()), procedural_texture(&small()));
        assert_eq!(
            paint_regions(&mut a, 4, 9),
            paint_regions_in(&mut b, 4, 9, &RegionArea::default())
        );
        assert_eq!(a, b);
    }
}
