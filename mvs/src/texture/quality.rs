//! Data term of view selection: how much image detail a view holds of a face. Waechter et al.
//! 2014 and OpenMVS TextureMesh integrate the gradient magnitude over the projected face: it
//! grows with the projected area (distance, angle) and falls with defocus and motion blur,
//! which the area alone does not see.

use super::TextureOptions;
use crate::ViewImage;

/// What measures a view's quality for a face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataTerm {
    /// Projected area in pixels.
    Area,
    /// Integral of the grey-level gradient magnitude over the projected face (Waechter's GMI).
    GradientMagnitude,
}

/// Gradient magnitude per pixel of a view's grey image (Sobel, divided by 8 so that it is in
/// grey levels per pixel), or nothing if the data term does not need it.
pub(crate) fn gradient_image(image: &ViewImage, options: &TextureOptions) -> Option<Vec<f32>> {
    (options.data_term == DataTerm::GradientMagnitude).then(|| gradient_magnitude(image))
}

fn gradient_magnitude(image: &ViewImage) -> Vec<f32> {
    let (w, h) = (image.width as usize, image.height as usize);
    let g = &image.gray;
    let mut out = vec![0.0f32; w * h];
    if w < 3 || h < 3 {
        return out;
    }
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let at = |dx: isize, dy: isize| {
                g[(y as isize + dy) as usize * w + (x as isize + dx) as usize]
            };
            let gx = (at(1, -1) + 2.0 * at(1, 0) + at(1, 1))
                - (at(-1, -1) + 2.0 * at(-1, 0) + at(-1, 1));
            let gy = (at(-1, 1) + 2.0 * at(0, 1) + at(1, 1))
                - (at(-1, -1) + 2.0 * at(0, -1) + at(1, -1));
            out[y * w + x] = (gx * gx + gy * gy).sqrt() / 8.0;
        }
    }
    out
}

/// Gradient floor (grey levels per pixel) so that faces in flat regions still prefer larger
/// projections.
const GRADIENT_FLOOR: f32 = 1.0;

/// Quality of a face in one view: its projected area `area` (pixels) and corners `q`.
pub(crate) fn face_quality(
    options: &TextureOptions,
    gradient: Option<(&[f32], u32, u32)>,
    area: f64,
    q: &[(f64, f64); 3],
) -> f32 {
    match (options.data_term, gradient) {
        (DataTerm::GradientMagnitude, Some((grad, w, h))) => {
            let mut sum = 0.0f32;
            for s in super::consistency::SAMPLE_WEIGHTS {
                let u = s[0] * q[0].0 + s[1] * q[1].0 + s[2] * q[2].0;
                let v = s[0] * q[0].1 + s[1] * q[1].1 + s[2] * q[2].1;
                let (i, j) = (u.floor() as i64, v.floor() as i64);
                let (i, j) = (i.clamp(0, w as i64 - 1), j.clamp(0, h as i64 - 1));
                sum += grad[j as usize * w as usize + i as usize];
            }
            let mean = sum / super::consistency::SAMPLE_WEIGHTS.len() as f32;
            area as f32 * (mean + GRADIENT_FLOOR)
        }
        _ => area as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_of_a_ramp_is_its_slope() {
        // Grey ramp of 3 levels per pixel along x.
        let (w, h) = (10u32, 6u32);
        let rgb = (0..h)
            .flat_map(|_| (0..w).map(|x| [(3 * x) as u8; 3]))
            .collect();
        let img = ViewImage::from_rgb(w, h, rgb);
        let g = gradient_magnitude(&img);
        for y in 1..h as usize - 1 {
            for x in 1..w as usize - 1 {
                assert!(
                    (g[y * w as usize + x] - 3.0).abs() < 1e-3,
                    "{}",
                    g[y * w as usize + x]
                );
            }
        }
    }
}
