//! Pseudo-RGB from three bands (D5.3 §3.2: 598.60, 548.55, 449.35 nm) with a percentile
//! stretch, as an 8-bit RGB image SIFT can use.

use crate::envi::EnviCube;
use crate::error::{Result, SegmentError};
use crate::features::percentile;

/// Target wavelengths (nm) for R, G, B.
pub const DEFAULT_RGB_NM: [f64; 3] = [598.60, 548.55, 449.35];

#[derive(Debug, Clone)]
pub struct RgbOptions {
    pub wavelengths_nm: [f64; 3],
    /// Lower and upper stretch percentiles per channel.
    pub low_pct: f64,
    pub high_pct: f64,
}

impl Default for RgbOptions {
    fn default() -> Self {
        RgbOptions {
            wavelengths_nm: DEFAULT_RGB_NM,
            low_pct: 2.0,
            high_pct: 98.0,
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

/// Row-major RGB bytes (lines x samples x 3) and the bands used.
pub fn pseudo_rgb(cube: &EnviCube, opts: &RgbOptions) -> Result<(Vec<u8>, [usize; 3])> {
    let bands = rgb_bands(cube, opts);
    let n = cube.lines() * cube.samples();
    let mut out = vec![0u8; n * 3];
    for (ch, &b) in bands.iter().enumerate() {
        let v = cube
            .band(b)
            .ok_or_else(|| SegmentError::InvalidInput(format!("band {b} out of range")))?;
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
