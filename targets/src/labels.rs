//! The cluster label image (u16 cluster ids, 0 = none) and the small image operations the
//! reference does with OpenCV: quarter-turn rotation, 8-connected components, closing with a
//! square, and the 3x3 chamfer distance transform (a = 0.955, b = 1.3693).

use std::path::Path;

use crate::TargetsError;

/// A label image in the orientation of the HSI camera. Row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Cluster id per pixel (0 = none), row-major.
    pub labels: Vec<u16>,
}

impl LabelImage {
    /// A label image; refuses an empty size or a label count other than `width * height`.
    pub fn new(width: u32, height: u32, labels: Vec<u16>) -> Result<Self, TargetsError> {
        if labels.len() != width as usize * height as usize || width == 0 || height == 0 {
            return Err(TargetsError::InvalidLabels(format!(
                "{} labels for a {width}x{height} image",
                labels.len()
            )));
        }
        Ok(Self {
            width,
            height,
            labels,
        })
    }

    /// Reads a single-channel 16- or 8-bit PNG of cluster ids. Colour images are refused: the
    /// clusters must come as ids, not re-derived from colours (spec §11.6).
    pub fn read(path: &Path) -> Result<Self, TargetsError> {
        let img = sherd_io::decode_image(path).map_err(|e| {
            TargetsError::file(path, format!("cannot read label image: {}", e.reason()))
        })?;
        let (w, h) = (img.width(), img.height());
        let labels = match img {
            image::DynamicImage::ImageLuma16(b) => b.into_raw(),
            image::DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(u16::from).collect(),
            other => {
                return Err(TargetsError::file(
                    path,
                    format!(
                        "label image must be single-channel 8/16-bit cluster ids, got {:?}",
                        other.color()
                    ),
                ))
            }
        };
        Self::new(w, h, labels)
    }

    /// Rotated by `k` counter-clockwise quarter turns (numpy `rot90(img, k)`).
    pub fn rot90(&self, k: i64) -> Self {
        let k = k.rem_euclid(4);
        let mut cur = self.clone();
        for _ in 0..k {
            let (w, h) = (cur.width as usize, cur.height as usize);
            // One CCW turn: new[i, j] = old[j, W-1-i]; new size is W rows by H columns.
            let mut out = vec![0u16; w * h];
            for i in 0..w {
                for j in 0..h {
                    out[i * h + j] = cur.labels[j * w + (w - 1 - i)];
                }
            }
            cur = Self {
                width: h as u32,
                height: w as u32,
                labels: out,
            };
        }
        cur
    }

    /// The label at column `col`, row `row` (panics out of range).
    pub fn get(&self, col: u32, row: u32) -> u16 {
        self.labels[(row * self.width + col) as usize]
    }
}

/// The quarter turns that take a cube-space image to viewfinder space for a given
/// `datacube_angle` (the inverse of the reference's k = floor(-angle/90) mod 4).
pub fn cube_to_viewfinder_turns(datacube_angle_deg: i64) -> i64 {
    let k = (-datacube_angle_deg).div_euclid(90).rem_euclid(4);
    (4 - k) % 4
}

/// A binary image.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` values, row-major.
    pub data: Vec<bool>,
}

impl Mask {
    /// An empty mask (nothing set).
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![false; width * height],
        }
    }
    /// True when any pixel is set.
    pub fn any(&self) -> bool {
        self.data.iter().any(|&b| b)
    }
    /// Number of pixels set.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }
    /// The value at column `col`, row `row` (panics out of range).
    pub fn at(&self, col: usize, row: usize) -> bool {
        self.data[row * self.width + col]
    }

    /// Morphological closing with a k x k square; outside the image is neutral (0 for the
    /// dilation, 1 for the erosion), as OpenCV's default border.
    pub fn close(&self, k: usize) -> Self {
        if k <= 1 {
            return self.clone();
        }
        let dil = self.filter(k, true);
        dil.filter(k, false)
    }

    /// Separable max (dilate) or min (erode) over a k x k square anchored at its centre.
    fn filter(&self, k: usize, dilate: bool) -> Self {
        let (w, h) = (self.width, self.height);
        let (lo, hi) = ((k - 1) / 2, k / 2);
        let pass = |src: &[bool], horizontal: bool| -> Vec<bool> {
            let mut out = vec![false; w * h];
            for r in 0..h {
                for c in 0..w {
                    let (pos, len) = if horizontal { (c, w) } else { (r, h) };
                    let a = pos.saturating_sub(lo);
                    let b = (pos + hi).min(len - 1);
                    let mut acc = !dilate;
                    for q in a..=b {
                        let v = if horizontal {
                            src[r * w + q]
                        } else {
                            src[q * w + c]
                        };
                        if dilate && v {
                            acc = true;
                            break;
                        }
                        if !dilate && !v {
                            acc = false;
                            break;
                        }
                    }
                    out[r * w + c] = acc;
                }
            }
            out
        };
        let tmp = pass(&self.data, true);
        Self {
            width: w,
            height: h,
            data: pass(&tmp, false),
        }
    }
}

/// Chamfer distance (3x3 mask, a = 0.955, b = 1.3693, OpenCV DIST_L2 with mask 3) from every
/// pixel to the nearest `source` pixel; infinity where there is none. Outside the image is not a
/// source.
pub fn chamfer_distance(source: &Mask) -> Vec<f32> {
    const A: f32 = 0.955;
    const B: f32 = 1.3693;
    let (w, h) = (source.width, source.height);
    let mut d: Vec<f32> = source
        .data
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    for r in 0..h {
        for c in 0..w {
            let mut v = d[r * w + c];
            if c > 0 {
                v = v.min(d[r * w + c - 1] + A);
            }
            if r > 0 {
                v = v.min(d[(r - 1) * w + c] + A);
                if c > 0 {
                    v = v.min(d[(r - 1) * w + c - 1] + B);
                }
                if c + 1 < w {
                    v = v.min(d[(r - 1) * w + c + 1] + B);
                }
            }
            d[r * w + c] = v;
        }
    }
    for r in (0..h).rev() {
        for c in (0..w).rev() {
            let mut v = d[r * w + c];
            if c + 1 < w {
                v = v.min(d[r * w + c + 1] + A);
            }
            if r + 1 < h {
                v = v.min(d[(r + 1) * w + c] + A);
                if c + 1 < w {
                    v = v.min(d[(r + 1) * w + c + 1] + B);
                }
                if c > 0 {
                    v = v.min(d[(r + 1) * w + c - 1] + B);
                }
            }
            d[r * w + c] = v;
        }
    }
    d
}

/// An 8-connected component: pixel list (row, col) in row-major order, centroid (row, col).
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Its pixels (row, col), row-major order.
    pub pixels: Vec<(u32, u32)>,
    /// Mean (row, col) of its pixels.
    pub centroid: (f64, f64),
}

/// 8-connected components of a mask in raster order of their first pixel (an explicit
/// tie-break, spec §11.22).
pub fn components(mask: &Mask) -> Vec<Component> {
    let (w, h) = (mask.width, mask.height);
    let mut label = vec![u32::MAX; w * h];
    let mut comps: Vec<Vec<(u32, u32)>> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask.data[start] || label[start] != u32::MAX {
            continue;
        }
        let id = comps.len() as u32;
        let mut pix = Vec::new();
        label[start] = id;
        stack.push(start);
        while let Some(p) = stack.pop() {
            let (r, c) = (p / w, p % w);
            pix.push((r as u32, c as u32));
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                    if rr < 0 || cc < 0 || rr >= h as i64 || cc >= w as i64 {
                        continue;
                    }
                    let q = rr as usize * w + cc as usize;
                    if mask.data[q] && label[q] == u32::MAX {
                        label[q] = id;
                        stack.push(q);
                    }
                }
            }
        }
        pix.sort_unstable();
        comps.push(pix);
    }
    comps
        .into_iter()
        .map(|pixels| {
            let n = pixels.len() as f64;
            let (sr, sc) = pixels
                .iter()
                .fold((0.0, 0.0), |(a, b), &(r, c)| (a + r as f64, b + c as f64));
            Component {
                centroid: (sr / n, sc / n),
                pixels,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rot90_matches_numpy_and_inverse_turns_round_trip() {
        // numpy: rot90([[1,2,3],[4,5,6]]) == [[3,6],[2,5],[1,4]]
        let img = LabelImage::new(3, 2, vec![1, 2, 3, 4, 5, 6]).unwrap();
        let r = img.rot90(1);
        assert_eq!((r.width, r.height), (2, 3));
        assert_eq!(r.labels, vec![3, 6, 2, 5, 1, 4]);
        for angle in [0i64, 90, 180, 270, -90, 45] {
            let k = (-angle).div_euclid(90).rem_euclid(4);
            let back = img.rot90(k).rot90(cube_to_viewfinder_turns(angle));
            assert_eq!(back, img, "angle {angle}");
        }
    }

    #[test]
    fn chamfer_matches_opencv_steps_and_bounds_euclid() {
        let mut m = Mask::new(9, 9);
        m.data[4 * 9 + 4] = true;
        let d = chamfer_distance(&m);
        assert!((d[4 * 9 + 5] - 0.955).abs() < 1e-6);
        assert!((d[5 * 9 + 5] - 1.3693).abs() < 1e-6);
        assert!((d[4 * 9 + 7] - 3.0 * 0.955).abs() < 1e-5);
        for r in 0..9 {
            for c in 0..9 {
                let e = (((r as f32) - 4.0).powi(2) + ((c as f32) - 4.0).powi(2)).sqrt();
                assert!((d[r * 9 + c] - e).abs() <= 0.1 * e + 1e-6);
            }
        }
    }

    #[test]
    fn components_are_8_connected_and_closing_fills_gaps() {
        let mut m = Mask::new(6, 4);
        for (r, c) in [(0, 0), (1, 1), (3, 5), (3, 4)] {
            m.data[r * 6 + c] = true;
        }
        let cc = components(&m);
        assert_eq!(cc.len(), 2);
        assert_eq!(cc[0].pixels, vec![(0, 0), (1, 1)]);
        assert_eq!(cc[1].centroid, (3.0, 4.5));
        let mut g = Mask::new(7, 5);
        for c in [0, 1, 2, 4, 5, 6] {
            g.data[2 * 7 + c] = true;
        }
        let closed = g.close(3);
        assert!(closed.at(3, 2));
        assert!(!closed.at(3, 1));
        assert_eq!(closed.count(), 7);
    }
}
