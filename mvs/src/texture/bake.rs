//! Baking: each chart's image rectangle (its gutter included) is resampled into its place in
//! the atlas, with the seam-levelling correction interpolated over the chart's triangles and
//! spread into the gutter; the mesh gets split vertices and UVs.

use nalgebra::Vector2;
use sherd_raster::{Mesh, Texture};

use super::atlas::{pack, Packing};
use super::charts::{Chart, Charts};
use super::levelling::Corrections;
use super::{TextureOptions, ViewImages};
use crate::{MvsError, ViewImage};

pub(crate) struct Baked {
    pub mesh: Mesh,
    pub texture_width: u32,
    pub texture_height: u32,
    pub texel_scale: f64,
}

/// Side of the flat block that holds the faces no view sees.
const UNSEEN_BLOCK: u32 = 4;

/// Bilinear colour at pixel coordinates (u, v) (COLMAP: pixel centres at +0.5), clamped to
/// the image.
pub(crate) fn bilinear(img: &ViewImage, u: f64, v: f64) -> [f32; 3] {
    let (w, h) = (img.width as i64, img.height as i64);
    let x = u - 0.5;
    let y = v - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let at = |i: i64, j: i64| {
        let (i, j) = (i.clamp(0, w - 1) as usize, j.clamp(0, h - 1) as usize);
        img.rgb[j * w as usize + i].map(f32::from)
    };
    let (i, j) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
    [0, 1, 2].map(|k| {
        (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
    })
}

/// Mean of a 5 x 5 grid of bilinear samples one pixel apart: a colour at a vertex that a pixel
/// of misregistration or a different image resolution does not change much.
pub(crate) fn box_sample(img: &ViewImage, u: f64, v: f64) -> [f32; 3] {
    const STEPS: [f64; 5] = [-2.0, -1.0, 0.0, 1.0, 2.0];
    let mut sum = [0.0f32; 3];
    for dy in STEPS {
        for dx in STEPS {
            let c = bilinear(img, u + dx, v + dy);
            for k in 0..3 {
                sum[k] += c[k];
            }
        }
    }
    sum.map(|s| s / 25.0)
}

fn chart_size(chart: &Chart, scale: f64) -> (u32, u32) {
    if chart.view.is_none() {
        return (UNSEEN_BLOCK, UNSEEN_BLOCK);
    }
    let [x0, y0, x1, y1] = chart.rect;
    let w = ((x1.saturating_sub(x0)) as f64 * scale).ceil() as u32;
    let h = ((y1.saturating_sub(y0)) as f64 * scale).ceil() as u32;
    (w.max(1), h.max(1))
}

/// A packing, the texel scale it needs and the chart sizes at that scale.
type ScaledPacking = (Packing, f64, Vec<(u32, u32)>);

/// Packs the charts at full resolution, or scaled down until the atlas fits.
fn pack_charts(charts: &Charts, max_size: u32) -> Result<ScaledPacking, MvsError> {
    let mut scale = 1.0f64;
    for _ in 0..30 {
        let sizes: Vec<(u32, u32)> = charts.charts.iter().map(|c| chart_size(c, scale)).collect();
        let packing = pack(&sizes);
        let side = packing.width.max(packing.height);
        if side <= max_size {
            return Ok((packing, scale, sizes));
        }
        scale *= 0.98 * max_size as f64 / side as f64;
    }
    Err(MvsError::InvalidOption(format!(
        "{} charts do not fit a {max_size} x {max_size} atlas; raise max_texture_size",
        charts.charts.len()
    )))
}

/// Chart-local texel coordinates of a split vertex (texel i has its centre at i + 0.5).
fn texel_of(charts: &Charts, chart: &Chart, vertex: u32, scale: f64) -> [f64; 2] {
    let p = charts.vertices[vertex as usize].pixel;
    [
        (p[0] - chart.rect[0] as f64) * scale,
        (p[1] - chart.rect[1] as f64) * scale,
    ]
}

/// The (log gain) correction at every texel of a chart's patch: interpolated over its triangles (a texel
/// within 0.75 texel of a triangle counts as covered), then spread outwards into the gutter.
fn correction_patch(
    charts: &Charts,
    chart: &Chart,
    corrections: &Corrections,
    scale: f64,
    size: (u32, u32),
) -> Vec<[f32; 3]> {
    let (w, h) = (size.0 as usize, size.1 as usize);
    let mut value = vec![[0.0f32; 3]; w * h];
    let mut covered = vec![false; w * h];
    for &f in &chart.faces {
        let corners = charts.faces[f as usize];
        let t = corners.map(|v| texel_of(charts, chart, v, scale));
        let g = corners.map(|v| corrections.per_vertex[v as usize]);
        let area2 =
            (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
        if area2.abs() < 1e-12 {
            continue;
        }
        // Edge lengths opposite each corner, to turn barycentrics into distances.
        let len =
            |a: usize, b: usize| ((t[a][0] - t[b][0]).powi(2) + (t[a][1] - t[b][1]).powi(2)).sqrt();
        let opposite = [len(1, 2), len(2, 0), len(0, 1)];
        let margin = 0.75;
        let lo_x = (t.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) - 1.0).floor();
        let hi_x = (t.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) + 1.0).ceil();
        let lo_y = (t.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min) - 1.0).floor();
        let hi_y = (t.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max) + 1.0).ceil();
        let (x0, x1) = (lo_x.max(0.0) as usize, (hi_x.max(0.0) as usize).min(w));
        let (y0, y1) = (lo_y.max(0.0) as usize, (hi_y.max(0.0) as usize).min(h));
        for j in y0..y1 {
            for i in x0..x1 {
                let (px, py) = (i as f64 + 0.5, j as f64 + 0.5);
                let edge = |a: usize, b: usize| {
                    ((t[b][0] - t[a][0]) * (py - t[a][1]) - (t[b][1] - t[a][1]) * (px - t[a][0]))
                        / area2
                };
                let bary = [edge(1, 2), edge(2, 0), edge(0, 1)];
                let inside =
                    (0..3).all(|k| bary[k] * area2.abs() / opposite[k].max(1e-12) >= -margin);
                if !inside {
                    continue;
                }
                let clamped = bary.map(|b| b.max(0.0));
                let sum: f64 = clamped.iter().sum();
                if sum <= 0.0 {
                    continue;
                }
                let k = j * w + i;
                value[k] = [0, 1, 2].map(|c| {
                    ((clamped[0] * g[0][c] as f64
                        + clamped[1] * g[1][c] as f64
                        + clamped[2] * g[2][c] as f64)
                        / sum) as f32
                });
                covered[k] = true;
            }
        }
    }
    spread(&mut value, &mut covered, w, h);
    value
}

/// Fills uncovered texels from covered 4-neighbours, ring by ring; whatever is still uncovered
/// after a few rings (far from the chart, never sampled) gets the mean.
fn spread(value: &mut [[f32; 3]], covered: &mut [bool], w: usize, h: usize) {
    const RINGS: usize = 16;
    for _ in 0..RINGS {
        let mut updates = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let k = j * w + i;
                if covered[k] {
                    continue;
                }
                let mut sum = [0.0f32; 3];
                let mut n = 0;
                let neighbours = [
                    (i > 0).then(|| k - 1),
                    (i + 1 < w).then(|| k + 1),
                    (j > 0).then(|| k - w),
                    (j + 1 < h).then(|| k + w),
                ];
                for m in neighbours.into_iter().flatten() {
                    if covered[m] {
                        for c in 0..3 {
                            sum[c] += value[m][c];
                        }
                        n += 1;
                    }
                }
                if n > 0 {
                    updates.push((k, sum.map(|s| s / n as f32)));
                }
            }
        }
        if updates.is_empty() {
            break;
        }
        for (k, v) in updates {
            value[k] = v;
            covered[k] = true;
        }
    }
    let (mut sum, mut n) = ([0.0f64; 3], 0usize);
    for (v, &c) in value.iter().zip(covered.iter()) {
        if c {
            for k in 0..3 {
                sum[k] += v[k] as f64;
            }
            n += 1;
        }
    }
    if n == 0 {
        return;
    }
    let mean = sum.map(|s| (s / n as f64) as f32);
    for (v, c) in value.iter_mut().zip(covered.iter()) {
        if !*c {
            *v = mean;
        }
    }
}

/// The RGB patch of a seen chart.
fn chart_patch(
    charts: &Charts,
    chart: &Chart,
    image: &ViewImage,
    corrections: &Corrections,
    scale: f64,
    size: (u32, u32),
) -> Vec<[u8; 3]> {
    let correction = correction_patch(charts, chart, corrections, scale, size);
    let (w, h) = (size.0 as usize, size.1 as usize);
    let mut out = vec![[0u8; 3]; w * h];
    for j in 0..h {
        let v = chart.rect[1] as f64 + (j as f64 + 0.5) / scale;
        for i in 0..w {
            let u = chart.rect[0] as f64 + (i as f64 + 0.5) / scale;
            let c = bilinear(image, u, v);
            let g = correction[j * w + i];
            out[j * w + i] = [0, 1, 2]
                .map(|k| ((c[k] + 1.0) * g[k].exp() - 1.0).round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

pub(crate) fn bake(
    mesh: &Mesh,
    charts: &Charts,
    images: &ViewImages,
    corrections: &Corrections,
    options: &TextureOptions,
) -> Result<Baked, MvsError> {
    let (packing, scale, sizes) = pack_charts(charts, options.max_texture_size)?;
    let (aw, ah) = (packing.width as usize, packing.height as usize);
    // Each view's image loaded once, for the charts it textures.
    let patches: Vec<Option<Vec<[u8; 3]>>> = images.map_items(
        charts.charts.len(),
        |ci| charts.charts[ci].view,
        |image, ci| {
            chart_patch(
                charts,
                &charts.charts[ci],
                image,
                corrections,
                scale,
                sizes[ci],
            )
        },
    )?;

    let mut sum = [0.0f64; 3];
    let mut count = 0usize;
    for p in patches.iter().flatten() {
        for c in p {
            for k in 0..3 {
                sum[k] += c[k] as f64;
            }
        }
        count += p.len();
    }
    let mean_colour = unseen_colour(mesh, charts).unwrap_or_else(|| {
        if count == 0 {
            [128; 3]
        } else {
            sum.map(|s| (s / count as f64).round() as u8)
        }
    });

    let mut rgba = vec![0u8; aw * ah * 4];
    for (ci, &size) in sizes.iter().enumerate() {
        let [px, py] = packing.positions[ci];
        let (w, h) = (size.0 as usize, size.1 as usize);
        for j in 0..h {
            for i in 0..w {
                let c = match &patches[ci] {
                    Some(p) => p[j * w + i],
                    None => mean_colour,
                };
                let k = 4 * ((py as usize + j) * aw + px as usize + i);
                rgba[k..k + 3].copy_from_slice(&c);
                rgba[k + 3] = 255;
            }
        }
    }
    // Texels outside every chart: opaque mean colour (keeps the PNG RGB and the mip levels sane).
    for texel in rgba.chunks_exact_mut(4) {
        if texel[3] == 0 {
            texel[..3].copy_from_slice(&mean_colour);
            texel[3] = 255;
        }
    }

    let (fw, fh) = (packing.width as f64, packing.height as f64);
    let uvs: Vec<Vector2<f32>> = charts
        .vertices
        .iter()
        .map(|v| {
            let chart = &charts.charts[v.chart as usize];
            let [px, py] = packing.positions[v.chart as usize];
            let (x, y) = if chart.view.is_some() {
                (
                    px as f64 + (v.pixel[0] - chart.rect[0] as f64) * scale,
                    py as f64 + (v.pixel[1] - chart.rect[1] as f64) * scale,
                )
            } else {
                (
                    px as f64 + UNSEEN_BLOCK as f64 / 2.0,
                    py as f64 + UNSEEN_BLOCK as f64 / 2.0,
                )
            };
            Vector2::new((x / fw) as f32, (y / fh) as f32)
        })
        .collect();
    let originals: Vec<u32> = charts.vertices.iter().map(|v| v.original).collect();
    let out = Mesh {
        positions: originals
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect(),
        faces: charts.faces.clone(),
        normals: if mesh.normals.is_empty() {
            Vec::new()
        } else {
            originals
                .iter()
                .map(|&v| mesh.normals[v as usize])
                .collect()
        },
        colors: if mesh.colors.is_empty() {
            Vec::new()
        } else {
            originals.iter().map(|&v| mesh.colors[v as usize]).collect()
        },
        uvs,
        texture: Some(Texture {
            width: packing.width,
            height: packing.height,
            rgba,
        }),
        face_attributes: mesh.face_attributes.clone(),
    };
    Ok(Baked {
        mesh: out,
        texture_width: packing.width,
        texture_height: packing.height,
        texel_scale: scale,
    })
}

/// Mean vertex colour of the unseen faces, if the mesh has vertex colours and such faces.
fn unseen_colour(mesh: &Mesh, charts: &Charts) -> Option<[u8; 3]> {
    if mesh.colors.is_empty() {
        return None;
    }
    let chart = charts.charts.iter().find(|c| c.view.is_none())?;
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    for &f in &chart.faces {
        for &v in &mesh.faces[f as usize] {
            let c = mesh.colors[v as usize];
            for k in 0..3 {
                sum[k] += c[k] as f64;
            }
            n += 1;
        }
    }
    (n > 0).then(|| sum.map(|s| (s / n as f64).round() as u8))
}
