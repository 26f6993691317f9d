//! Artefact masks from the spectra: a model of the background (the velvet, the support, the
//! frame around the artefact) fitted on pixels known to be background, and the pixels that it
//! does not explain.
//!
//! The model: the good bands (header `bbl`) are averaged into at most [`MAX_BINS`] contiguous
//! bins (noise down, cost flat in the band count); k-means (k <= [`MAX_BACKGROUND_CLASSES`],
//! farthest-point start, so a velvet and a support each get a class) over at most
//! [`MAX_SAMPLES`] background pixels; per class and bin a robust spread (1.4826 x MAD, floored
//! at [`MIN_SPREAD`] of reflectance so a perfectly flat synthetic cloth does not make every
//! other pixel infinitely far). A pixel is background when its RMS z-score to the nearest class
//! is below [`BackgroundOptions::max_z`].
//!
//! Two uses:
//! - [`auto_mask`]: no geometry (`sherd hsi cluster` on a cube alone). The background samples
//!   are a band along the frame border; the mask is what the model does not explain, opened by
//!   one pixel, its small components dropped and its holes (dark paint that looks like velvet,
//!   enclosed by the artefact) filled. Limits: the border must show background on most of its
//!   length (an artefact that fills or crosses the frame takes the border's classes with it); a
//!   cast shadow on the velvet darker than the velvet's spread becomes foreground; an artefact
//!   region spectrally equal to the background *and* touching the border is lost.
//! - [`refine_silhouette`]: a silhouette from the mesh (the HSI camera's view of it). The model
//!   is fitted outside the silhouette; inside, background-like pixels connected to the outside
//!   through background-like pixels (a support in front of the artefact, the mixed pixels of the
//!   edge) are removed, enclosed ones (dark paint) kept.

use crate::error::{Result, SegmentError};
use crate::mask::Mask;
use crate::recipe::CubeData;

/// Spectral bins at most (bands averaged into contiguous bins).
pub const MAX_BINS: usize = 24;
/// Background classes at most.
pub const MAX_BACKGROUND_CLASSES: usize = 4;
/// Background pixels used to fit the model at most (a regular subsample).
pub const MAX_SAMPLES: usize = 20_000;
/// Spread floor per bin, in reflectance units.
pub const MIN_SPREAD: f64 = 0.002;

/// Options of the background model and masks.
#[derive(Debug, Clone, PartialEq)]
pub struct BackgroundOptions {
    /// Background when the RMS z-score to the nearest class is below this.
    pub max_z: f64,
    /// [`auto_mask`]: width of the frame-border band used as background, as a fraction of the
    /// smaller image side (at least 2 pixels).
    pub border_fraction: f64,
    /// [`auto_mask`]: components smaller than this fraction of the largest are dropped.
    pub min_component_fraction: f64,
    /// [`refine_silhouette`]: pixels this close to the silhouette (outside) are not used to fit
    /// the model (their spectra mix artefact and background).
    pub silhouette_margin: usize,
}

impl Default for BackgroundOptions {
    fn default() -> Self {
        Self {
            max_z: 4.0,
            border_fraction: 0.03,
            min_component_fraction: 0.1,
            silhouette_margin: 3,
        }
    }
}

/// Checks that the cube's sizes agree (the background model indexes it directly).
fn validate(cube: &CubeData) -> Result<()> {
    let n = cube
        .lines
        .checked_mul(cube.samples)
        .and_then(|p| p.checked_mul(cube.bands));
    if n != Some(cube.bip.len()) || cube.bands == 0 || cube.lines == 0 || cube.samples == 0 {
        return Err(SegmentError::InvalidOptions(format!(
            "cube of {} values is not {} lines x {} samples x {} bands",
            cube.bip.len(),
            cube.lines,
            cube.samples,
            cube.bands
        )));
    }
    if cube.bbl.is_some_and(|b| b.len() != cube.bands) {
        return Err(SegmentError::InvalidOptions(
            "bbl length differs from the band count".into(),
        ));
    }
    Ok(())
}

/// A pixel with the header's `data ignore value` (no data): background for every mask.
fn ignored(cube: &CubeData, pixel: usize) -> bool {
    cube.ignore_value
        .is_some_and(|v| cube.bip[pixel * cube.bands] as f64 == v)
}

/// The fitted background: class means and spreads over the spectral bins.
#[derive(Debug, Clone)]
pub struct BackgroundModel {
    /// Band ranges averaged into each bin.
    bins: Vec<Vec<usize>>,
    means: Vec<Vec<f64>>,
    spreads: Vec<Vec<f64>>,
}

fn spectral_bins(bands: usize, bbl: Option<&[f64]>) -> Vec<Vec<usize>> {
    let good: Vec<usize> = (0..bands)
        .filter(|&b| bbl.is_none_or(|l| l[b] > 0.5))
        .collect();
    let good = if good.is_empty() {
        (0..bands).collect()
    } else {
        good
    };
    let nbins = good.len().min(MAX_BINS);
    (0..nbins)
        .map(|k| good[k * good.len() / nbins..(k + 1) * good.len() / nbins].to_vec())
        .collect()
}

fn binned(cube: &CubeData, bins: &[Vec<usize>], pixel: usize) -> Vec<f64> {
    let px = &cube.bip[pixel * cube.bands..(pixel + 1) * cube.bands];
    bins.iter()
        .map(|b| b.iter().map(|&i| px[i] as f64).sum::<f64>() / b.len() as f64)
        .collect()
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, f64::total_cmp);
    v[mid]
}

impl BackgroundModel {
    /// Fits the model on the pixels where `background` is true.
    pub fn fit(cube: &CubeData, background: &Mask) -> Result<Self> {
        validate(cube)?;
        check_size(background, cube)?;
        let bins = spectral_bins(cube.bands, cube.bbl);
        let idx: Vec<usize> = (0..background.data.len())
            .filter(|&i| background.data[i] && !ignored(cube, i))
            .collect();
        if idx.len() < 16 {
            return Err(SegmentError::InvalidOptions(format!(
                "only {} background pixels to model the background (16 at least)",
                idx.len()
            )));
        }
        let step = idx.len().div_ceil(MAX_SAMPLES);
        let samples: Vec<Vec<f64>> = idx
            .iter()
            .step_by(step)
            .map(|&i| binned(cube, &bins, i))
            .filter(|s| s.iter().all(|v| v.is_finite()))
            .collect();
        if samples.len() < 16 {
            return Err(SegmentError::InvalidOptions(
                "fewer than 16 finite background spectra".into(),
            ));
        }
        let (means, assignment) = kmeans(&samples, MAX_BACKGROUND_CLASSES);
        let nbins = bins.len();
        let spreads = (0..means.len())
            .map(|c| {
                (0..nbins)
                    .map(|b| {
                        let mut dev: Vec<f64> = samples
                            .iter()
                            .zip(&assignment)
                            .filter(|(_, &a)| a == c)
                            .map(|(s, _)| (s[b] - means[c][b]).abs())
                            .collect();
                        (1.4826 * median(&mut dev)).max(MIN_SPREAD)
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            bins,
            means,
            spreads,
        })
    }

    /// Number of background classes.
    pub fn classes(&self) -> usize {
        self.means.len()
    }

    /// RMS z-score of pixel `pixel` (index in raster order) to the nearest class.
    pub fn z_score(&self, cube: &CubeData, pixel: usize) -> f64 {
        let x = binned(cube, &self.bins, pixel);
        if x.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        self.means
            .iter()
            .zip(&self.spreads)
            .map(|(m, s)| {
                let ss: f64 = x
                    .iter()
                    .zip(m)
                    .zip(s)
                    .map(|((v, m), s)| ((v - m) / s).powi(2))
                    .sum();
                (ss / x.len() as f64).sqrt()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Per pixel: does the model explain it (RMS z below `max_z`)?
    pub fn explained(&self, cube: &CubeData, max_z: f64) -> Mask {
        use rayon::prelude::*;
        let data = (0..cube.lines * cube.samples)
            .into_par_iter()
            .map(|i| ignored(cube, i) || self.z_score(cube, i) < max_z)
            .collect();
        Mask {
            rows: cube.lines,
            cols: cube.samples,
            data,
        }
    }
}

/// k-means with a farthest-point start (deterministic): at most `k` classes, fewer when the
/// samples are fewer or a class would start at distance zero.
fn kmeans(samples: &[Vec<f64>], k: usize) -> (Vec<Vec<f64>>, Vec<usize>) {
    let dim = samples[0].len();
    let mean: Vec<f64> = (0..dim)
        .map(|b| samples.iter().map(|s| s[b]).sum::<f64>() / samples.len() as f64)
        .collect();
    let mut centres: Vec<Vec<f64>> = Vec::new();
    let mut nearest: Vec<f64> = samples.iter().map(|s| sq_dist(s, &mean)).collect();
    // The first centre is the sample nearest the mean (the dominant background), then each next
    // the sample farthest from every centre so far.
    let first = (0..samples.len())
        .min_by(|&a, &b| nearest[a].total_cmp(&nearest[b]))
        .unwrap_or(0);
    centres.push(samples[first].clone());
    nearest = samples.iter().map(|s| sq_dist(s, &centres[0])).collect();
    while centres.len() < k {
        let (far, d) = nearest
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, d)| (i, *d))
            .unwrap_or((0, 0.0));
        if d <= 0.0 {
            break;
        }
        centres.push(samples[far].clone());
        for (n, s) in nearest.iter_mut().zip(samples) {
            *n = n.min(sq_dist(s, centres.last().unwrap_or(&mean)));
        }
    }
    let mut assignment = vec![0usize; samples.len()];
    for _ in 0..25 {
        let mut changed = false;
        for (a, s) in assignment.iter_mut().zip(samples) {
            let best = (0..centres.len())
                .min_by(|&x, &y| sq_dist(s, &centres[x]).total_cmp(&sq_dist(s, &centres[y])))
                .unwrap_or(0);
            changed |= *a != best;
            *a = best;
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&Vec<f64>> = samples
                .iter()
                .zip(&assignment)
                .filter(|(_, &a)| a == c)
                .map(|(s, _)| s)
                .collect();
            if members.is_empty() {
                continue;
            }
            for b in 0..dim {
                centre[b] = members.iter().map(|s| s[b]).sum::<f64>() / members.len() as f64;
            }
        }
        if !changed {
            break;
        }
    }
    (centres, assignment)
}

fn check_size(mask: &Mask, cube: &CubeData) -> Result<()> {
    if mask.rows != cube.lines
        || mask.cols != cube.samples
        || mask.data.len() != mask.rows * mask.cols
    {
        return Err(SegmentError::InvalidOptions(format!(
            "mask of {} x {} for a cube of {} lines x {} samples",
            mask.rows, mask.cols, cube.lines, cube.samples
        )));
    }
    Ok(())
}

/// 4-connected components of `m`: a label per pixel (`usize::MAX` outside) and their sizes.
fn components(m: &Mask) -> (Vec<usize>, Vec<usize>) {
    let mut label = vec![usize::MAX; m.data.len()];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..m.data.len() {
        if !m.data[start] || label[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let mut size = 0;
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (r, c) = (i / m.cols, i % m.cols);
            let mut visit = |j: usize| {
                if m.data[j] && label[j] == usize::MAX {
                    label[j] = id;
                    stack.push(j);
                }
            };
            if r > 0 {
                visit(i - m.cols);
            }
            if r + 1 < m.rows {
                visit(i + m.cols);
            }
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < m.cols {
                visit(i + 1);
            }
        }
        sizes.push(size);
    }
    (label, sizes)
}

/// Grows `seed` through the pixels where `through` is true (4-connected flood fill).
fn flood(seed: &Mask, through: &Mask) -> Mask {
    let mut reached = seed.data.clone();
    let mut stack: Vec<usize> = (0..seed.data.len()).filter(|&i| seed.data[i]).collect();
    let cols = seed.cols;
    while let Some(i) = stack.pop() {
        let (r, c) = (i / cols, i % cols);
        let mut neighbours = [usize::MAX; 4];
        if r > 0 {
            neighbours[0] = i - cols;
        }
        if r + 1 < seed.rows {
            neighbours[1] = i + cols;
        }
        if c > 0 {
            neighbours[2] = i - 1;
        }
        if c + 1 < cols {
            neighbours[3] = i + 1;
        }
        for j in neighbours.into_iter().filter(|&j| j != usize::MAX) {
            if through.data[j] && !reached[j] {
                reached[j] = true;
                stack.push(j);
            }
        }
    }
    Mask {
        rows: seed.rows,
        cols: seed.cols,
        data: reached,
    }
}

/// Square dilation by `radius` pixels (separable max filter).
fn dilate(m: &Mask, radius: usize) -> Mask {
    if radius == 0 {
        return m.clone();
    }
    let (rows, cols) = (m.rows, m.cols);
    let mut tmp = vec![false; m.data.len()];
    for r in 0..rows {
        for c in 0..cols {
            let lo = c.saturating_sub(radius);
            let hi = (c + radius).min(cols - 1);
            tmp[r * cols + c] = (lo..=hi).any(|k| m.data[r * cols + k]);
        }
    }
    let mut data = vec![false; m.data.len()];
    for r in 0..rows {
        let lo = r.saturating_sub(radius);
        let hi = (r + radius).min(rows - 1);
        for c in 0..cols {
            data[r * cols + c] = (lo..=hi).any(|k| tmp[k * cols + c]);
        }
    }
    Mask { rows, cols, data }
}

fn invert(m: &Mask) -> Mask {
    Mask {
        rows: m.rows,
        cols: m.cols,
        data: m.data.iter().map(|b| !b).collect(),
    }
}

/// The frame-border band of `width` pixels.
fn border_band(rows: usize, cols: usize, width: usize) -> Mask {
    let data = (0..rows * cols)
        .map(|i| {
            let (r, c) = (i / cols, i % cols);
            r < width || c < width || r + width >= rows || c + width >= cols
        })
        .collect();
    Mask { rows, cols, data }
}

/// A mask's IoU with another of the same size (1 when both are empty).
pub fn iou(a: &Mask, b: &Mask) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (x, y) in a.data.iter().zip(&b.data) {
        inter += (*x && *y) as usize;
        union += (*x || *y) as usize;
    }
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// What [`auto_mask`] found.
#[derive(Debug, Clone)]
pub struct AutoMask {
    /// The artefact mask found (rows x cols of the cube).
    pub mask: Mask,
    /// Background classes of the model.
    pub classes: usize,
    /// Components kept.
    pub components: usize,
}

/// The artefact mask of a cube with no geometry: what a background model fitted on the frame
/// border does not explain (see the module docs for the method and its limits).
pub fn auto_mask(cube: &CubeData, options: &BackgroundOptions) -> Result<AutoMask> {
    validate(cube)?;
    let side = cube.lines.min(cube.samples);
    let width = ((options.border_fraction * side as f64).round() as usize).max(2);
    if 2 * width >= side {
        return Err(SegmentError::InvalidOptions(format!(
            "a {}-pixel border band leaves nothing of a {} x {} frame",
            width, cube.lines, cube.samples
        )));
    }
    let border = border_band(cube.lines, cube.samples, width);
    let model = BackgroundModel::fit(cube, &border)?;
    let explained = model.explained(cube, options.max_z);
    // Opening of the foreground by one pixel: isolated noisy pixels go, the artefact stays.
    let foreground = invert(&explained);
    let opened = dilate(&invert(&dilate(&explained, 1)), 1);
    let opened = Mask {
        data: opened
            .data
            .iter()
            .zip(&foreground.data)
            .map(|(a, b)| *a && *b)
            .collect(),
        ..opened
    };
    let (label, sizes) = components(&opened);
    let largest = sizes.iter().copied().max().unwrap_or(0);
    if largest == 0 {
        return Err(SegmentError::InvalidOptions(
            "the background model explains every pixel: no artefact found in the cube".into(),
        ));
    }
    let min = ((options.min_component_fraction * largest as f64).ceil() as usize).max(1);
    let kept: Vec<bool> = sizes.iter().map(|&s| s >= min).collect();
    let mask = Mask {
        rows: cube.lines,
        cols: cube.samples,
        data: label.iter().map(|&l| l != usize::MAX && kept[l]).collect(),
    };
    Ok(AutoMask {
        mask: fill_holes(&mask),
        classes: model.classes(),
        components: kept.iter().filter(|&&k| k).count(),
    })
}

/// `m` with its holes filled: the pixels outside `m` that the frame border cannot reach
/// without crossing `m`.
pub fn fill_holes(m: &Mask) -> Mask {
    let border = border_band(m.rows, m.cols, 1);
    invert(&flood(&invert_and(&border, m), &invert(m)))
}

/// `a && !b` per pixel.
fn invert_and(a: &Mask, b: &Mask) -> Mask {
    Mask {
        rows: a.rows,
        cols: a.cols,
        data: a.data.iter().zip(&b.data).map(|(x, y)| *x && !*y).collect(),
    }
}

/// What [`refine_silhouette`] did.
#[derive(Debug, Clone)]
pub struct RefinedSilhouette {
    /// The refined silhouette.
    pub mask: Mask,
    /// Silhouette pixels removed as background seen in front of or around the artefact.
    pub removed: usize,
    /// Background classes of the model.
    pub classes: usize,
}

/// The silhouette of the mesh minus the background seen through it (see the module docs).
pub fn refine_silhouette(
    cube: &CubeData,
    silhouette: &Mask,
    options: &BackgroundOptions,
) -> Result<RefinedSilhouette> {
    validate(cube)?;
    check_size(silhouette, cube)?;
    // Holes in the silhouette are holes in the mesh (a dark or glossy region MVS missed), not
    // background: filled, so that only the frame around the artefact seeds the background.
    let filled = fill_holes(silhouette);
    let outside = invert(&dilate(&filled, options.silhouette_margin));
    let model = BackgroundModel::fit(cube, &outside)?;
    let explained = model.explained(cube, options.max_z);
    let background = flood(&invert(&filled), &explained);
    let mask = invert_and(&filled, &background);
    let removed = filled.count().saturating_sub(mask.count());
    Ok(RefinedSilhouette {
        mask,
        removed,
        classes: model.classes(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64 x 80 cube: a disc of material A with an enclosed dark spot equal to the velvet, a
    /// grey post from the bottom edge in front of it, on velvet. Noise 0.002.
    fn scene() -> (Vec<f32>, Mask, Mask, usize, usize, usize) {
        let (rows, cols, bands) = (64usize, 80usize, 30usize);
        let mut rng = 12345u64;
        let mut noise = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.007
        };
        let mut bip = Vec::with_capacity(rows * cols * bands);
        let mut artefact = vec![false; rows * cols];
        let mut disc = vec![false; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let (dy, dx) = (r as f64 - 30.0, c as f64 - 40.0);
                let in_disc = dx * dx + dy * dy < 20.0 * 20.0;
                let spot = (dx - 5.0).powi(2) + dy * dy < 16.0;
                let post = (37..44).contains(&c) && r > 40;
                disc[r * cols + c] = in_disc;
                artefact[r * cols + c] = in_disc && !post;
                for b in 0..bands {
                    let x = b as f64 / bands as f64;
                    let v = if post {
                        0.35
                    } else if in_disc && !spot {
                        0.2 + 0.3 * x
                    } else {
                        0.03
                    };
                    bip.push((v + noise()) as f32);
                }
            }
        }
        let m = |d: Vec<bool>| Mask {
            rows,
            cols,
            data: d,
        };
        (bip, m(artefact), m(disc), rows, cols, bands)
    }

    fn view(bip: &[f32], rows: usize, cols: usize, bands: usize) -> CubeData<'_> {
        CubeData {
            bip,
            lines: rows,
            samples: cols,
            bands,
            bbl: None,
            ignore_value: None,
        }
    }

    #[test]
    fn auto_mask_finds_the_artefact_and_fills_its_dark_spot() {
        let (bip, artefact, _, rows, cols, bands) = scene();
        let cube = view(&bip, rows, cols, bands);
        let out = auto_mask(&cube, &BackgroundOptions::default()).unwrap();
        // The post reaches the border, so it is background everywhere; the enclosed spot is
        // velvet-like but filled.
        let truth = artefact;
        let score = iou(&out.mask, &truth);
        assert!(score > 0.97, "IoU {score}");
    }

    #[test]
    fn refinement_removes_the_support_in_front_and_keeps_enclosed_dark_paint() {
        let (bip, artefact, disc, rows, cols, bands) = scene();
        let cube = view(&bip, rows, cols, bands);
        let before = iou(&disc, &artefact);
        let out = refine_silhouette(&cube, &disc, &BackgroundOptions::default()).unwrap();
        let after = iou(&out.mask, &artefact);
        assert!(before < 0.97, "the post must matter: {before}");
        assert!(after > 0.995, "IoU {before} -> {after}");
        assert!(out.classes >= 2, "velvet and post: {} classes", out.classes);
    }

    #[test]
    fn a_hole_in_the_mesh_over_dark_paint_stays_in_the_mask() {
        let (bip, artefact, disc, rows, cols, bands) = scene();
        let cube = view(&bip, rows, cols, bands);
        // The mesh misses the velvet-dark spot (MVS finds no texture there).
        let mut holed = disc.clone();
        for r in 0..rows {
            for c in 0..cols {
                if (c as f64 - 45.0).powi(2) + (r as f64 - 30.0).powi(2) < 9.0 {
                    holed.data[r * cols + c] = false;
                }
            }
        }
        let out = refine_silhouette(&cube, &holed, &BackgroundOptions::default()).unwrap();
        let after = iou(&out.mask, &artefact);
        assert!(after > 0.995, "IoU {after}");
    }

    #[test]
    fn an_all_background_cube_is_an_error_not_an_empty_mask() {
        let bip = vec![0.03f32; 32 * 32 * 5];
        let cube = CubeData {
            bip: &bip,
            lines: 32,
            samples: 32,
            bands: 5,
            bbl: None,
            ignore_value: None,
        };
        let err = auto_mask(&cube, &BackgroundOptions::default()).unwrap_err();
        assert!(err.to_string().contains("no artefact"), "{err}");
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let bip = vec![0.0f32; 10];
        let cube = CubeData {
            bip: &bip,
            lines: 4,
            samples: 4,
            bands: 1,
            bbl: None,
            ignore_value: None,
        };
        assert!(auto_mask(&cube, &BackgroundOptions::default()).is_err());
        let bip = vec![0.0f32; 16];
        let cube = CubeData { bip: &bip, ..cube };
        let m = Mask::full(3, 4);
        assert!(refine_silhouette(&cube, &m, &BackgroundOptions::default()).is_err());
    }
}
