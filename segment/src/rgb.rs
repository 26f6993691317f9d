//! Pseudo-RGB from three bands (D5.3 §3.2: 598.60, 548.55, 449.35 nm) with a percentile
//! stretch, as an 8-bit RGB image SIFT can use. Optionally each channel is the mean of the bands
//! within a half-width of its wavelength: a single narrow band of a push-broom sensor is noisy,
//! and averaging k bands cuts the noise by about sqrt(k), which sharpens SIFT keypoints (an RGB
//! camera integrates about 100 nm per channel anyway).

use crate::envi::EnviCube;
use crate::error::{Result, SegmentError};
use crate::features::percentile;

/// Target wavelengths (nm) for R, G, B.
pub const DEFAULT_RGB_NM: [f64; 3] = [598.60, 548.55, 449.35];

/// Options of the pseudo-RGB image.
#[derive(Debug, Clone)]
pub struct RgbOptions {
    /// Target wavelengths (nm) for R, G, B.
    pub wavelengths_nm: [f64; 3],
    /// Lower and upper stretch percentiles per channel.
    pub low_pct: f64,
    /// Upper stretch percentile.
    pub high_pct: f64,
    /// Each channel averages the bands within this many nm of its wavelength (always at least
    /// the nearest band). 0: the nearest band alone, as the reference.
    pub band_halfwidth_nm: f64,
}

impl Default for RgbOptions {
    fn default() -> Self {
        RgbOptions {
            wavelengths_nm: DEFAULT_RGB_NM,
            low_pct: 2.0,
            high_pct: 98.0,
            band_halfwidth_nm: 0.0,
        }
    }
}

/// The bands used: nearest wavelengths, else the header's 1-based default bands, else
/// 70 %, 50 % and 20 % of the band count.
pub fn rgb_bands(cube: &EnviCube, opts: &RgbOptions) -> [usize; 3] {
    let h = &cube.header;
    if h.wavelength.is_some() {
        let f = |nm| h.nearest_band(nm).unwrap_or(0);
        return [
            f(opts.wavelengths_nm[0]),
            f(opts.wavelengths_nm[1]),
            f(opts.wavelengths_nm[2]),
        ];
    }
    if let Some(d) = &h.default_bands {
        if d.len() >= 3 {
            return [d[0] - 1, d[1] - 1, d[2] - 1];
        }
    }
    let b = h.bands;
    [(b * 7 / 10).min(b - 1), b / 2, b / 5]
}

/// The bands averaged into each channel: [`rgb_bands`] plus, with wavelengths and a
/// half-width, every band within the half-width of the channel's wavelength.
pub fn rgb_band_sets(cube: &EnviCube, opts: &RgbOptions) -> [Vec<usize>; 3] {
    let centre = rgb_bands(cube, opts);
    std::array::from_fn(|ch| {
        let mut set = vec![centre[ch]];
        if let (Some(w), true) = (&cube.header.wavelength, opts.band_halfwidth_nm > 0.0) {
            let nm = opts.wavelengths_nm[ch];
            set.extend(
                w.iter()
                    .enumerate()
                    .filter(|&(i, &x)| i != centre[ch] && (x - nm).abs() <= opts.band_halfwidth_nm)
                    .map(|(i, _)| i),
            );
            set.sort_unstable();
        }
        set
    })
}

/// Per-pixel mean of `bands` over their finite, not-ignored values (NaN where none is).
fn mean_of_bands(cube: &EnviCube, bands: &[usize]) -> Result<Vec<f64>> {
    let n = cube.lines() * cube.samples();
    let (mut sum, mut count) = (vec![0.0; n], vec![0u32; n]);
    for &b in bands {
        let v = cube
            .band(b)
            .ok_or_else(|| SegmentError::InvalidInput(format!("band {b} out of range")))?;
        for i in 0..n {
            let x = v[i];
            if x.is_finite() && Some(x) != cube.header.data_ignore_value {
                sum[i] += x;
                count[i] += 1;
            }
        }
    }
    Ok(sum
        .iter()
        .zip(&count)
        .map(|(&s, &c)| if c > 0 { s / c as f64 } else { f64::NAN })
        .collect())
}

/// Row-major RGB bytes (lines x samples x 3) and the nearest band of each channel.
pub fn pseudo_rgb(cube: &EnviCube, opts: &RgbOptions) -> Result<(Vec<u8>, [usize; 3])> {
    let bands = rgb_bands(cube, opts);
    let sets = rgb_band_sets(cube, opts);
    let n = cube.lines() * cube.samples();
    let mut out = vec![0u8; n * 3];
    for (ch, set) in sets.iter().enumerate() {
        let v = mean_of_bands(cube, set)?;
        let finite: Vec<f64> = v
            .iter()
            .copied()
            .filter(|x| x.is_finite() && Some(*x) != cube.header.data_ignore_value)
            .collect();
        let (lo, hi) = if finite.is_empty() {
            (0.0, 1.0)
        } else {
            (
                percentile(&finite, opts.low_pct),
                percentile(&finite, opts.high_pct),
            )
        };
        let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
        for i in 0..n {
            let x = v[i];
            let s = if x.is_finite() {
                ((x - lo) * scale).clamp(0.0, 255.0)
            } else {
                0.0
            };
            out[i * 3 + ch] = s.round() as u8;
        }
    }
    Ok((out, bands))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envi::{write_envi, DataType, EnviHeader, OpenOptions};

    /// A 64 x 64 cube of 21 bands, 500-700 nm every 10 nm: a left-right ramp plus noise that is
    /// independent per band.
    fn noisy_cube(dir: &std::path::Path) -> (EnviCube, Vec<f64>) {
        let (s, l, b) = (64, 64, 21);
        let mut h = EnviHeader::new(s, l, b, DataType::F64);
        h.wavelength = Some((0..b).map(|i| 500.0 + 10.0 * i as f64).collect());
        let mut state = 12345u64;
        let mut noise = || {
            // xorshift, then the sum of 4 uniforms (close to a Gaussian, std 0.577)
            (0..4)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                })
                .sum::<f64>()
        };
        let truth: Vec<f64> = (0..l * s).map(|i| (i % s) as f64).collect();
        let mut bip = Vec::with_capacity(s * l * b);
        for &t in &truth {
            for _ in 0..b {
                bip.push(t + 8.0 * noise());
            }
        }
        let hdr = dir.join("c.hdr");
        write_envi(&hdr, &dir.join("c.raw"), &h, &bip).unwrap();
        (
            EnviCube::open(&hdr, &OpenOptions::default()).unwrap(),
            truth,
        )
    }

    /// RMS of the green channel's deviation from the best affine map of the true ramp.
    fn green_noise(rgb: &[u8], truth: &[f64]) -> f64 {
        let g: Vec<f64> = rgb.chunks(3).map(|p| p[1] as f64).collect();
        let n = g.len() as f64;
        let (mt, mg) = (truth.iter().sum::<f64>() / n, g.iter().sum::<f64>() / n);
        let cov: f64 = truth.iter().zip(&g).map(|(t, y)| (t - mt) * (y - mg)).sum();
        let var: f64 = truth.iter().map(|t| (t - mt).powi(2)).sum();
        let slope = cov / var;
        let rss: f64 = truth
            .iter()
            .zip(&g)
            .map(|(t, y)| (y - mg - slope * (t - mt)).powi(2))
            .sum();
        (rss / n).sqrt()
    }

    #[test]
    fn averaging_bands_cuts_the_noise_and_zero_width_is_the_single_band() {
        let dir = tempfile::tempdir().unwrap();
        let (cube, truth) = noisy_cube(dir.path());
        let opts = RgbOptions {
            wavelengths_nm: [650.0, 600.0, 520.0],
            ..Default::default()
        };
        assert_eq!(rgb_band_sets(&cube, &opts), [vec![15], vec![10], vec![2]]);
        let (single, bands) = pseudo_rgb(&cube, &opts).unwrap();
        assert_eq!(bands, [15, 10, 2]);
        // The single-band channel is that band stretched, pixel for pixel.
        let band = cube.band(10).unwrap();
        let (lo, hi) = (percentile(&band, 2.0), percentile(&band, 98.0));
        for (i, p) in single.chunks(3).enumerate() {
            let want = ((band[i] - lo) * 255.0 / (hi - lo))
                .clamp(0.0, 255.0)
                .round() as u8;
            assert_eq!(p[1], want);
        }
        let wide = RgbOptions {
            band_halfwidth_nm: 30.0,
            ..opts
        };
        assert_eq!(rgb_band_sets(&cube, &wide)[1], (7..=13).collect::<Vec<_>>());
        let (averaged, _) = pseudo_rgb(&cube, &wide).unwrap();
        let (n1, n7) = (green_noise(&single, &truth), green_noise(&averaged, &truth));
        // Seven bands: sqrt(7) = 2.6 times less noise, less the 8-bit rounding.
        assert!(n7 < n1 / 2.2, "noise {n1} -> {n7}");
    }
}
