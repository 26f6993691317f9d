//! Binary dilation by a Euclidean disk.
//!
//! For each input row the distance to the nearest set pixel along the row is computed once
//! (two linear scans); an output pixel is then set if, for some row offset dy within the
//! radius, that row has a set pixel within the disk's half-width at dy. Cost O(w h (2r + 1)).

use rayon::prelude::*;

/// Dilates a 0/non-zero mask (row-major `width` x `height`) by a disk of `radius` pixels; the
/// result is 0/255.
pub(crate) fn dilate_disk(mask: &[u8], width: usize, height: usize, radius: u32) -> Vec<u8> {
    let mut out = vec![0u8; width * height];
    if width == 0 || height == 0 {
        return out;
    }
    // Horizontal distance to the nearest set pixel in the same row (u32::MAX: none).
    let mut row_dist = vec![u32::MAX; width * height];
    row_dist
        .par_chunks_mut(width)
        .zip(mask.par_chunks(width))
        .for_each(|(dist, m)| {
            let mut last: Option<usize> = None;
            for x in 0..width {
                if m[x] != 0 {
                    last = Some(x);
                }
                if let Some(l) = last {
                    dist[x] = (x - l) as u32;
                }
            }
            let mut next: Option<usize> = None;
            for x in (0..width).rev() {
                if m[x] != 0 {
                    next = Some(x);
                }
                if let Some(n) = next {
                    dist[x] = dist[x].min((n - x) as u32);
                }
            }
        });
    // A disk wider than the image's diagonal covers it all: a larger radius changes nothing
    // (and must not size the per-row table below).
    let diagonal = ((width as f64).hypot(height as f64)).ceil() as i64;
    let r = (radius as i64).min(diagonal);
    // Half-width of the disk at each row offset.
    let half_width: Vec<u32> = (-r..=r)
        .map(|dy| ((r * r - dy * dy) as f64).sqrt().floor() as u32)
        .collect();
    out.par_chunks_mut(width)
        .enumerate()
        .for_each(|(row, line)| {
            for (dy, &hw) in (-r..=r).zip(&half_width) {
                let src = row as i64 + dy;
                if src < 0 || src >= height as i64 {
                    continue;
                }
                let dist = &row_dist[src as usize * width..(src as usize + 1) * width];
                for (o, &d) in line.iter_mut().zip(dist) {
                    if d <= hw {
                        *o = 255;
                    }
                }
            }
        });
    out
}
