//! Grey-level image pyramids of the views at the working size, and bilinear sampling.
//!
//! Each view keeps 8-bit grey levels at its working size and every halving below it (4/3 byte
//! per working pixel in all) and its mask at the working size (1 byte per pixel, when given):
//! the colour image it is made from is dropped once converted.

use crate::{Pinhole, ViewImage};

/// One level of a pyramid: grey levels 0..255, row-major.
pub(crate) struct GreyLevel {
    pub width: u32,
    pub height: u32,
    pixels: Vec<u8>,
}

impl GreyLevel {
    /// Bilinear grey level at pixel coordinates `(u, v)` (COLMAP convention: the centre of the
    /// top-left pixel is (0.5, 0.5)); `None` outside the pixel centres' hull.
    #[inline]
    pub fn sample(&self, u: f64, v: f64) -> Option<f32> {
        let x = u - 0.5;
        let y = v - 0.5;
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x as usize, y as usize);
        let (w, h) = (self.width as usize, self.height as usize);
        if x0 + 1 >= w || y0 + 1 >= h {
            return None;
        }
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let i = y0 * w + x0;
        let p = &self.pixels;
        let top = p[i] as f32 * (1.0 - fx) + p[i + 1] as f32 * fx;
        let bottom = p[i + w] as f32 * (1.0 - fx) + p[i + w + 1] as f32 * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// The next level: 2x2 box average (an odd last row or column is dropped, so level `l`
    /// has exactly the intrinsics of level 0 scaled by 2^-l).
    fn halved(&self) -> Self {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let sw = self.width as usize;
        let mut pixels = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h as usize {
            for x in 0..w as usize {
                let at = |dx: usize, dy: usize| {
                    let (xx, yy) = (
                        (2 * x + dx).min(sw - 1),
                        (2 * y + dy).min(self.height as usize - 1),
                    );
                    self.pixels[yy * sw + xx] as u32
                };
                let sum = at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1);
                pixels.push(((sum + 2) / 4) as u8);
            }
        }
        Self {
            width: w,
            height: h,
            pixels,
        }
    }
}

/// A view's pyramid and mask.
pub(crate) struct ViewPyramid {
    /// Level 0 is the working size.
    pub levels: Vec<GreyLevel>,
    /// Mask at the working size (`true`: the object), if the source gave one.
    mask: Option<Vec<bool>>,
}

impl ViewPyramid {
    /// Builds `num_levels` levels (at least one) from a view image.
    pub fn new(image: &ViewImage, num_levels: usize) -> Self {
        let pixels = if image.gray.len() == image.rgb.len() {
            image
                .gray
                .iter()
                .map(|g| g.round().clamp(0.0, 255.0) as u8)
                .collect()
        } else {
            image
                .rgb
                .iter()
                .map(|c| {
                    let g = 0.299 * c[0] as f32 + 0.587 * c[1] as f32 + 0.114 * c[2] as f32;
                    g.round().clamp(0.0, 255.0) as u8
                })
                .collect()
        };
        let mut levels = vec![GreyLevel {
            width: image.width,
            height: image.height,
            pixels,
        }];
        while levels.len() < num_levels.max(1) {
            let next = levels[levels.len() - 1].halved();
            levels.push(next);
        }
        Self {
            levels,
            mask: image.mask.clone(),
        }
    }

    /// Whether pixel coordinates `(u, v)` of the working size are on the object (always true
    /// without a mask; false outside the image).
    pub fn in_mask(&self, u: f64, v: f64) -> bool {
        let l0 = &self.levels[0];
        if !(u >= 0.0 && v >= 0.0 && u < l0.width as f64 && v < l0.height as f64) {
            return false;
        }
        match &self.mask {
            None => true,
            Some(m) => m[v as usize * l0.width as usize + u as usize],
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.pixels.len()).sum::<usize>()
            + self.mask.as_ref().map_or(0, |m| m.len())
    }
}

/// The intrinsics of pyramid level `level` of a working-size camera.
pub(crate) fn level_camera(camera: &Pinhole, level: usize, size: (u32, u32)) -> Pinhole {
    let s = 0.5f64.powi(level as i32);
    Pinhole {
        fx: camera.fx * s,
        fy: camera.fy * s,
        cx: camera.cx * s,
        cy: camera.cy * s,
        width: size.0,
        height: size.1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_sampling_interpolates_between_pixel_centres() {
        let image = ViewImage::from_rgb(
            2,
            2,
            vec![[0, 0, 0], [100, 100, 100], [0, 0, 0], [100, 100, 100]],
        );
        let p = ViewPyramid::new(&image, 1);
        let l = &p.levels[0];
        assert!((l.sample(0.5, 0.5).unwrap() - 0.0).abs() < 1e-3);
        assert!((l.sample(1.0, 1.0).unwrap() - 50.0).abs() < 0.5);
        assert!(l.sample(1.6, 0.5).is_none());
        assert!(l.sample(0.4, 0.5).is_none());
    }

    #[test]
    fn halving_keeps_the_mean_and_scales_the_camera() {
        let rgb = (0..16).map(|i| [(i * 10) as u8; 3]).collect();
        let p = ViewPyramid::new(&ViewImage::from_rgb(4, 4, rgb), 3);
        assert_eq!(p.levels.len(), 3);
        assert_eq!((p.levels[1].width, p.levels[1].height), (2, 2));
        // The top-left 2x2 block holds 0, 10, 40, 50.
        assert_eq!(p.levels[1].pixels[0], 25);
        let cam = Pinhole {
            fx: 8.0,
            fy: 8.0,
            cx: 2.0,
            cy: 2.0,
            width: 4,
            height: 4,
        };
        let c1 = level_camera(&cam, 1, (2, 2));
        assert_eq!((c1.fx, c1.cx), (4.0, 1.0));
    }
}
