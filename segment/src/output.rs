//! Outputs of a clustering: a 16-bit label PNG (0 = none, k + 1 = cluster k), the coloured
//! PNG of the reference, and a JSON summary with per-cluster statistics.

use std::path::Path;

use serde::Serialize;

use crate::error::{Result, SegmentError};
use crate::postprocess::{palette, PostResult, NOISE_GREY};

/// Encodes an image as PNG in memory.
pub(crate) fn png_bytes<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<Vec<u8>>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| SegmentError::Image {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(bytes)
}

/// Encodes an image as PNG and writes it through the one atomic writer.
pub(crate) fn save_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    crate::io_util::write_atomic(path, &png_bytes(path, img)?)
}

/// One id per pixel: 0 outside / unclustered, k + 1 for cluster k. No colour round trip.
pub fn label_ids(post: &PostResult) -> Vec<u16> {
    post.labels
        .iter()
        .map(|l| match l {
            Some(k) if *k >= 0 => (*k as u16).saturating_add(1),
            _ => 0,
        })
        .collect()
}

/// The 16-bit label PNG (0 = none, k + 1 = cluster k), encoded.
pub fn label_png_bytes(
    path: &Path,
    post: &PostResult,
    rows: usize,
    cols: usize,
) -> Result<Vec<u8>> {
    let ids = label_ids(post);
    let img =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(cols as u32, rows as u32, ids)
            .ok_or_else(|| SegmentError::InvalidInput("label image size mismatch".into()))?;
    png_bytes(path, &img)
}

/// Writes the 16-bit label PNG atomically.
pub fn write_label_png(path: &Path, post: &PostResult, rows: usize, cols: usize) -> Result<()> {
    crate::io_util::write_atomic(path, &label_png_bytes(path, post, rows, cols)?)
}

/// Colour image: cluster colours, noise grey (40, 40, 40) inside the mask, black elsewhere.
pub fn colour_image(post: &PostResult) -> Vec<u8> {
    let pal = palette(post.n_clusters.max(1));
    let mut out = Vec::with_capacity(post.labels.len() * 3);
    for l in &post.labels {
        let c = match l {
            Some(k) if *k >= 0 => pal[*k as usize],
            Some(-1) => NOISE_GREY,
            _ => [0, 0, 0],
        };
        out.extend_from_slice(&c);
    }
    out
}

/// The coloured cluster PNG, encoded.
pub fn colour_png_bytes(
    path: &Path,
    post: &PostResult,
    rows: usize,
    cols: usize,
) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(cols as u32, rows as u32, colour_image(post))
        .ok_or_else(|| SegmentError::InvalidInput("colour image size mismatch".into()))?;
    png_bytes(path, &img)
}

/// Writes the coloured cluster PNG atomically.
pub fn write_colour_png(path: &Path, post: &PostResult, rows: usize, cols: usize) -> Result<()> {
    crate::io_util::write_atomic(path, &colour_png_bytes(path, post, rows, cols)?)
}

/// One cluster's entry in the summary JSON.
#[derive(Debug, Serialize)]
pub struct ClusterSummary {
    /// 1-based id as written in the label image.
    pub id: usize,
    /// Colour in the colour PNG (RGB).
    pub colour: [u8; 3],
    /// Number of pixels.
    pub size: usize,
    /// (x = sample, y = line) mean pixel position, pixel-centre convention (+0.5).
    pub centroid_xy: [f64; 2],
    /// [x_min, y_min, x_max, y_max], inclusive pixel indices.
    pub bbox: [usize; 4],
    /// Per-band mean of the cluster's spectra.
    pub mean_spectrum: Vec<f64>,
    /// Per-band standard deviation of the cluster's spectra.
    pub std_spectrum: Vec<f64>,
}

/// The summary JSON of a clustering.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// The cube's header path.
    pub cube: String,
    /// What kind of cube it is (as the caller names it).
    pub cube_kind: String,
    /// The recipe used.
    pub recipe: String,
    /// Cube lines.
    pub lines: usize,
    /// Cube samples.
    pub samples: usize,
    /// Cube bands.
    pub bands: usize,
    /// The header's wavelengths, if any.
    pub wavelengths: Option<Vec<f64>>,
    /// Pixels in the eroded mask.
    pub masked_pixels: usize,
    /// Pixels the specular rule flags.
    pub specular_pixels: usize,
    /// Shape components used.
    pub pca_components: usize,
    /// Features per pixel.
    pub feature_dim: usize,
    /// Clusters HDBSCAN found (before post-processing).
    pub hdbscan_clusters: usize,
    /// Points HDBSCAN ran on and its spanning tree ("prim": the Python package's labels).
    pub hdbscan_points: usize,
    /// The spanning tree's name.
    pub hdbscan_tree: String,
    /// Per-cluster statistics.
    pub clusters: Vec<ClusterSummary>,
}

impl Summary {
    /// The summary of a clustering of `cube` (its spectra `bip`, all bands).
    pub fn of_outcome(
        cube: &crate::envi::EnviCube,
        cube_kind: String,
        recipe: String,
        out: &crate::recipe::ClusterOutcome,
        bip: &[f32],
    ) -> Summary {
        Summary {
            cube: cube.header_path.display().to_string(),
            cube_kind,
            recipe,
            lines: cube.lines(),
            samples: cube.samples(),
            bands: cube.bands(),
            wavelengths: cube.header.wavelength.clone(),
            masked_pixels: out.n_masked,
            specular_pixels: out.n_specular,
            pca_components: out.pca_components,
            feature_dim: out.feature_dim,
            hdbscan_clusters: out.hdbscan_clusters,
            hdbscan_points: out.hdbscan_points,
            hdbscan_tree: out.hdbscan_tree.name().to_string(),
            clusters: cluster_summaries(&out.post, bip, cube.samples(), cube.bands()),
        }
    }
}

/// Per-cluster statistics over the cube spectra (all bands).
pub fn cluster_summaries(
    post: &PostResult,
    bip: &[f32],
    cols: usize,
    bands: usize,
) -> Vec<ClusterSummary> {
    let k = post.n_clusters;
    let pal = palette(k.max(1));
    let mut size = vec![0usize; k];
    let mut sum_xy = vec![[0.0f64; 2]; k];
    let mut bbox = vec![[usize::MAX, usize::MAX, 0, 0]; k];
    let mut s1 = vec![0.0f64; k * bands];
    let mut s2 = vec![0.0f64; k * bands];
    for (i, l) in post.labels.iter().enumerate() {
        let Some(c) = l else { continue };
        if *c < 0 {
            continue;
        }
        let c = *c as usize;
        let (y, x) = (i / cols, i % cols);
        size[c] += 1;
        sum_xy[c][0] += x as f64 + 0.5;
        sum_xy[c][1] += y as f64 + 0.5;
        let b = &mut bbox[c];
        b[0] = b[0].min(x);
        b[1] = b[1].min(y);
        b[2] = b[2].max(x);
        b[3] = b[3].max(y);
        for band in 0..bands {
            let v = bip[i * bands + band] as f64;
            s1[c * bands + band] += v;
            s2[c * bands + band] += v * v;
        }
    }
    (0..k)
        .map(|c| {
            let n = size[c].max(1) as f64;
            let mean: Vec<f64> = (0..bands).map(|b| s1[c * bands + b] / n).collect();
            let std: Vec<f64> = (0..bands)
                .map(|b| (s2[c * bands + b] / n - mean[b] * mean[b]).max(0.0).sqrt())
                .collect();
            ClusterSummary {
                id: c + 1,
                colour: pal[c],
                size: size[c],
                centroid_xy: [sum_xy[c][0] / n, sum_xy[c][1] / n],
                bbox: if size[c] == 0 { [0; 4] } else { bbox[c] },
                mean_spectrum: mean,
                std_spectrum: std,
            }
        })
        .collect()
}

/// The summary as pretty JSON.
pub fn summary_bytes(summary: &Summary) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(summary)
        .map_err(|e| SegmentError::InvalidInput(format!("summary JSON: {e}")))
}

/// Writes the summary atomically.
pub fn write_summary(path: &Path, summary: &Summary) -> Result<()> {
    crate::io_util::write_atomic(path, &summary_bytes(summary)?)
}

/// Writes a clustering's files into `dir` together (`mask.png` when a mask is given,
/// `labels.png`, `clusters.png`, `summary.json`): none is changed unless all are complete.
pub fn write_clustering(
    dir: &Path,
    post: &PostResult,
    (rows, cols): (usize, usize),
    summary: &Summary,
    mask: Option<&crate::mask::Mask>,
) -> Result<()> {
    let mut batch = sherd_io::AtomicBatch::new();
    if let Some(m) = mask {
        let path = dir.join("mask.png");
        batch.add(&path, &crate::mask::mask_png_bytes(&path, m)?)?;
    }
    let labels = dir.join("labels.png");
    batch.add(&labels, &label_png_bytes(&labels, post, rows, cols)?)?;
    let colours = dir.join("clusters.png");
    batch.add(&colours, &colour_png_bytes(&colours, post, rows, cols)?)?;
    batch.add(&dir.join("summary.json"), &summary_bytes(summary)?)?;
    Ok(batch.commit()?)
}
