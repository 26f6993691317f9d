//! Masks in cube space: PNG loading, the datacube_angle rotation, NEAREST resize, cross
//! erosion with border 0 (scipy `binary_erosion` semantics) and the edge band.

use std::path::Path;

use crate::error::{Result, SegmentError};

/// A boolean image, row-major (rows = cube lines, cols = cube samples).
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub data: Vec<bool>,
}

impl Mask {
    /// A mask with every pixel set.
    pub fn full(rows: usize, cols: usize) -> Self {
        Mask {
            rows,
            cols,
            data: vec![true; rows * cols],
        }
    }
    /// Number of pixels set.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }
    /// The value at row `r`, column `c` (panics out of range).
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> bool {
        self.data[r * self.cols + c]
    }
}

/// Quarter turns for a datacube_angle: k = floor(-angle / 90) mod 4 (Python semantics).
pub fn quarter_turns(angle_deg: i64) -> usize {
    (-angle_deg).div_euclid(90).rem_euclid(4) as usize
}

/// `np.rot90(img, k)`: k counter-clockwise quarter turns of a rows x cols u8 image.
pub fn rot90(img: &[u8], rows: usize, cols: usize, k: usize) -> (Vec<u8>, usize, usize) {
    let mut cur = img.to_vec();
    let (mut r, mut c) = (rows, cols);
    for _ in 0..k % 4 {
        // new[i][j] = old[j][c-1-i], new shape (c, r)
        let mut next = vec![0u8; r * c];
        for i in 0..c {
            for j in 0..r {
                next[i * r + j] = cur[j * c + (c - 1 - i)];
            }
        }
        cur = next;
        std::mem::swap(&mut r, &mut c);
    }
    (cur, r, c)
}

/// PIL NEAREST resize: source index floor((dst + 0.5) * scale).
pub fn resize_nearest(
    img: &[u8],
    rows: usize,
    cols: usize,
    new_rows: usize,
    new_cols: usize,
) -> Vec<u8> {
    let sy = rows as f64 / new_rows as f64;
    let sx = cols as f64 / new_cols as f64;
    let mut out = vec![0u8; new_rows * new_cols];
    for y in 0..new_rows {
        let src_y = (((y as f64 + 0.5) * sy) as usize).min(rows - 1);
        for x in 0..new_cols {
            let src_x = (((x as f64 + 0.5) * sx) as usize).min(cols - 1);
            out[y * new_cols + x] = img[src_y * cols + src_x];
        }
    }
    out
}

/// Loads a mask PNG (any colour type, converted to 8-bit grey), rotates it into cube space
/// by `quarter_turns`, resizes it to the cube grid if needed and thresholds at > 127.
pub fn load_mask_png(path: &Path, turns: usize, rows: usize, cols: usize) -> Result<Mask> {
    let img = sherd_io::decode_image(path).map_err(|e| SegmentError::Image {
        path: path.display().to_string(),
        message: e.reason(),
    })?;
    let grey = img.to_luma8();
    let (w, h) = (grey.width() as usize, grey.height() as usize);
    let (rot, r, c) = rot90(grey.as_raw(), h, w, turns);
    // A mask of the viewfinder's size is resized (D5.3's masks are); one of another shape is
    // another image's mask, and stretching it would cluster the wrong pixels.
    let (ours, cube) = (c as f64 / r.max(1) as f64, cols as f64 / rows.max(1) as f64);
    if (ours / cube - 1.0).abs() > MAX_ASPECT_MISMATCH {
        return Err(SegmentError::file(
            path,
            format!(
                "the mask is {w} x {h} pixels: after the datacube_angle turn its aspect ratio \
                 {ours:.3} is not the cube's {cube:.3} ({cols} x {rows}); is it another image's mask?"
            ),
        ));
    }
    let u8s = if (r, c) != (rows, cols) {
        resize_nearest(&rot, r, c, rows, cols)
    } else {
        rot
    };
    let mask = Mask {
        rows,
        cols,
        data: u8s.iter().map(|&v| v > 127).collect(),
    };
    if mask.count() == 0 {
        return Err(SegmentError::file(
            path,
            "the mask marks no pixel (white = artefact)",
        ));
    }
    Ok(mask)
}

/// Largest relative difference between a mask's aspect ratio and the cube's.
pub const MAX_ASPECT_MISMATCH: f64 = 0.02;

/// A mask given as an array must match the cube grid.
pub fn mask_from_array(values: &[bool], rows: usize, cols: usize) -> Result<Mask> {
    if values.len() != rows * cols {
        return Err(SegmentError::InvalidInput(format!(
            "mask has {} values, the cube grid is {rows} x {cols}",
            values.len()
        )));
    }
    Ok(Mask {
        rows,
        cols,
        data: values.to_vec(),
    })
}

/// `binary_erosion(mask, cross, iterations, border_value=0)`: a pixel survives iff every
/// pixel within city-block distance `iterations` is inside the image and set. Computed
/// with a two-pass L1 distance transform to the nearest unset pixel or the outside.
pub fn erode_cross(m: &Mask, iterations: usize) -> Mask {
    let d = l1_distance_to_outside(m);
    Mask {
        rows: m.rows,
        cols: m.cols,
        data: d.iter().map(|&v| v > iterations as u32).collect(),
    }
}

/// City-block distance of each set pixel to the nearest unset pixel, where the ring just
/// outside the image counts as unset (0 for unset pixels).
fn l1_distance_to_outside(m: &Mask) -> Vec<u32> {
    let (r, c) = (m.rows, m.cols);
    let big = u32::MAX / 2;
    let mut d = vec![0u32; r * c];
    for y in 0..r {
        for x in 0..c {
            if !m.data[y * c + x] {
                continue;
            }
            let up = if y == 0 { 0 } else { d[(y - 1) * c + x] };
            let left = if x == 0 { 0 } else { d[y * c + x - 1] };
            d[y * c + x] = (up.min(left) + 1).min(big);
        }
    }
    for y in (0..r).rev() {
        for x in (0..c).rev() {
            if !m.data[y * c + x] {
                continue;
            }
            let down = if y + 1 == r { 0 } else { d[(y + 1) * c + x] };
            let right = if x + 1 == c { 0 } else { d[y * c + x + 1] };
            d[y * c + x] = d[y * c + x].min(down.min(right) + 1);
        }
    }
    d
}

/// `m` as an 8-bit PNG (255 inside, 0 outside), encoded; `path` names it in errors.
pub fn mask_png_bytes(path: &Path, m: &Mask) -> Result<Vec<u8>> {
    let data = m.data.iter().map(|&b| if b { 255u8 } else { 0 }).collect();
    let img = image::GrayImage::from_raw(m.cols as u32, m.rows as u32, data)
        .ok_or_else(|| SegmentError::InvalidInput("mask buffer size mismatch".into()))?;
    crate::output::png_bytes(path, &img)
}

/// Writes `m` as an 8-bit PNG (255 inside, 0 outside), atomically.
pub fn write_mask_png(path: &Path, m: &Mask) -> Result<()> {
    crate::io_util::write_atomic(path, &mask_png_bytes(path, m)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force iterated erosion.
    fn erode_brute(m: &Mask, it: usize) -> Mask {
        let mut cur = m.clone();
        for _ in 0..it {
            let mut next = cur.clone();
            for y in 0..m.rows {
                for x in 0..m.cols {
                    let ok = cur.get(y, x)
                        && y > 0
                        && x > 0
                        && y + 1 < m.rows
                        && x + 1 < m.cols
                        && cur.get(y - 1, x)
                        && cur.get(y + 1, x)
                        && cur.get(y, x - 1)
                        && cur.get(y, x + 1);
                    next.data[y * m.cols + x] = ok;
                }
            }
            cur = next;
        }
        cur
    }

    #[test]
    fn erosion_matches_iterated_cross_erosion() {
        let (rows, cols) = (23, 31);
        let mut data = vec![false; rows * cols];
        for y in 0..rows {
            for x in 0..cols {
                let (dy, dx) = (y as f64 - 11.0, x as f64 - 14.0);
                data[y * cols + x] =
                    dy * dy / 90.0 + dx * dx / 200.0 < 1.0 && (x + 2 * y) % 17 != 0 || x < 3;
            }
        }
        let m = Mask { rows, cols, data };
        for it in [1, 2, 5] {
            assert_eq!(erode_cross(&m, it), erode_brute(&m, it), "iterations {it}");
        }
    }

    #[test]
    fn rotation_follows_numpy_rot90() {
        // [[1,2,3],[4,5,6]] rot90 -> [[3,6],[2,5],[1,4]]
        let (r, rows, cols) = rot90(&[1, 2, 3, 4, 5, 6], 2, 3, 1);
        assert_eq!((rows, cols), (3, 2));
        assert_eq!(r, vec![3, 6, 2, 5, 1, 4]);
        assert_eq!(quarter_turns(90), 3);
        assert_eq!(quarter_turns(180), 2);
        assert_eq!(quarter_turns(270), 1);
        assert_eq!(quarter_turns(-90), 1);
        assert_eq!(quarter_turns(45), 3);
        assert_eq!(quarter_turns(0), 0);
    }
}
