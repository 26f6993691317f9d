//! Specim-like synthetic cubes with a chosen number of bands and materials, for the noise
//! tests of the clustering: an elliptical sherd on a dark cloth, painted regions of 1 to 5
//! materials (the truth), Lambertian shading of a domed surface, spectrally flat specular
//! highlights, additive Gaussian noise per band with optionally much noisier first and last
//! bands (as a Specim IQ's ends of range), and optionally a pair of similar materials whose
//! spectra differ by a given multiple of the noise.
//!
//! Value of band b at a pixel of material m: `shade * refl_m(b) + spec + noise` in
//! reflectance units (the default), or `response_b * (shade * refl_m(b) + spec) + 100 +
//! noise` in raw DN, with `response_b` a lamp-times-silicon curve (weaker at both ends of
//! 397-1004 nm), `shade` in [1 - shading, 1], `spec` a Blinn-Phong highlight (flat in
//! reflectance, so it carries the lamp's spectrum in DN), and noise N(0, sigma_b) with
//! sigma_b = `noise_dn` DN (times `noisy_band_factor` for the noisy bands), i.e.
//! `noise_dn / response_b` in reflectance.

use crate::error::{Result, SegmentError};
use crate::synthetic::SplitMix;

/// Materials of [`generate_materials`], in label order (label 1 is the first).
pub const MATERIAL_NAMES: [&str; 5] = [
    "clay body",
    "red ochre",
    "white deposit",
    "green corrosion",
    "black slip",
];

/// Parameters of a material cube. `Default`: 128 x 128 x 50, 4 materials, noise 10 DN, no
/// noisy band, shading 0.4, highlights 0.5.
#[derive(Debug, Clone)]
pub struct MaterialCubeSpec {
    /// Image size (rows, columns) and bands (evenly over 397-1004 nm).
    pub lines: usize,
    /// Columns.
    pub samples: usize,
    /// Bands.
    pub bands: usize,
    /// Materials painted on the sherd, 1..=5 (the first is the body, the others regions).
    pub materials: usize,
    /// Seed of the noise.
    pub seed: u64,
    /// Noise std of the ordinary bands, DN.
    pub noise_dn: f64,
    /// The first and/or last band have `noisy_band_factor` x `noise_dn` noise.
    pub noisy_first_band: bool,
    /// As `noisy_first_band`, for the last band.
    pub noisy_last_band: bool,
    /// How much noisier the noisy bands are (8).
    pub noisy_band_factor: f64,
    /// Depth of the Lambertian shading: the shade factor spans [1 - shading, 1].
    pub shading: f64,
    /// Peak additive reflectance of the specular highlight (0: none).
    pub specular: f64,
    /// Values as the clustering sees them: reflectance (the pipeline's preferred input) or
    /// raw DN (dark level 100 DN, highlights in the lamp's spectrum).
    pub units: CubeUnits,
    /// `Some(k)`: the last material is the first (the body) plus k x sigma_b DN in every
    /// band b at full illumination, positive in the short half of the range and negative
    /// in the long half (a slightly different slope), so the two differ by k times the
    /// noise level in each band. Needs `materials >= 2`; it replaces the last material.
    pub similar_pair: Option<f64>,
}

impl Default for MaterialCubeSpec {
    fn default() -> Self {
        MaterialCubeSpec {
            lines: 128,
            samples: 128,
            bands: 50,
            materials: 4,
            seed: 11,
            noise_dn: 10.0,
            noisy_first_band: false,
            noisy_last_band: false,
            noisy_band_factor: 8.0,
            shading: 0.4,
            specular: 0.5,
            similar_pair: None,
            units: CubeUnits::Reflectance,
        }
    }
}

/// The units of a [`MaterialCube`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CubeUnits {
    /// (raw - dark) / (white - dark): noise std `noise_dn / response_b`, highlights flat.
    Reflectance,
    /// Raw DN with a dark level of 100 DN; highlights carry the lamp's spectrum.
    RawDn,
}

/// A generated cube: (line, sample, band) f32 DN, the artefact mask and the painted
/// material per pixel (0 = background, 1..=materials).
pub struct MaterialCube {
    /// What it was generated from.
    pub spec: MaterialCubeSpec,
    /// lines x samples x bands values.
    pub bip: Vec<f32>,
    /// Band centres, nm.
    pub wavelengths: Vec<f64>,
    /// The sherd's pixels.
    pub mask: Vec<bool>,
    /// Painted material per pixel.
    pub truth: Vec<u8>,
    /// Noise std of every band, DN.
    pub sigma: Vec<f64>,
}

impl MaterialCubeSpec {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(SegmentError::InvalidOptions(format!("material cube: {m}")));
        if !(1..=MATERIAL_NAMES.len()).contains(&self.materials) {
            return bad("materials must be 1..=5");
        }
        if self.bands < 3 || self.lines < 32 || self.samples < 32 {
            return bad("at least 3 bands and 32 x 32 pixels");
        }
        if self.similar_pair.is_some() && self.materials < 2 {
            return bad("a similar pair needs 2 materials at least");
        }
        let finite = [
            self.noise_dn,
            self.noisy_band_factor,
            self.shading,
            self.specular,
            self.similar_pair.unwrap_or(0.0),
        ];
        if finite.iter().any(|v| !v.is_finite() || *v < 0.0) || self.shading > 1.0 {
            return bad("noise, factors and highlight must be finite and >= 0, shading <= 1");
        }
        Ok(())
    }
}

/// The cube of `spec` (deterministic for a seed).
pub fn generate_materials(spec: &MaterialCubeSpec) -> Result<MaterialCube> {
    spec.validate()?;
    let (ls, ss, bs) = (spec.lines, spec.samples, spec.bands);
    let wavelengths: Vec<f64> = (0..bs)
        .map(|b| 397.0 + (1004.0 - 397.0) * b as f64 / (bs - 1) as f64)
        .collect();
    let response: Vec<f64> = wavelengths
        .iter()
        .map(|&nm| 2500.0 * (0.3 + (-((nm - 650.0) / 220.0).powi(2)).exp()))
        .collect();
    // Value of reflectance 1 in band b, and the offset: DN or reflectance units.
    let (unit, offset): (Vec<f64>, f64) = match spec.units {
        CubeUnits::RawDn => (response.clone(), 100.0),
        CubeUnits::Reflectance => (vec![1.0; bs], 0.0),
    };
    let sigma: Vec<f64> = (0..bs)
        .map(|b| {
            let noisy = (b == 0 && spec.noisy_first_band) || (b == bs - 1 && spec.noisy_last_band);
            spec.noise_dn * if noisy { spec.noisy_band_factor } else { 1.0 } * unit[b] / response[b]
        })
        .collect();
    let mut refl: Vec<Vec<f64>> = (0..spec.materials)
        .map(|m| wavelengths.iter().map(|&nm| reflectance(m, nm)).collect())
        .collect();
    if let Some(k) = spec.similar_pair {
        let last = spec.materials - 1;
        refl[last] = (0..bs)
            .map(|b| {
                let sign = if b < bs / 2 { 1.0 } else { -1.0 };
                refl[0][b] + sign * k * sigma[b] / unit[b]
            })
            .collect();
    }
    let mut rng = SplitMix(spec.seed);
    let (cy, cx) = (ls as f64 * 0.5, ss as f64 * 0.5);
    let (ay, ax) = (ls as f64 * 0.42, ss as f64 * 0.45);
    // Light from the upper left, viewer overhead; half vector for the highlight.
    let light = normalise([-0.45, -0.35, 1.0]);
    let half = normalise([light[0], light[1], light[2] + 1.0]);
    let mut mask = vec![false; ls * ss];
    let mut truth = vec![0u8; ls * ss];
    let mut bip = vec![0f32; ls * ss * bs];
    for y in 0..ls {
        for x in 0..ss {
            let i = y * ss + x;
            let (fy, fx) = ((y as f64 + 0.5 - cy) / ay, (x as f64 + 0.5 - cx) / ax);
            let r2 = fy * fy + fx * fx;
            let px = &mut bip[i * bs..(i + 1) * bs];
            if r2 >= 1.0 {
                for b in 0..bs {
                    let v = 0.03 * unit[b] + offset + sigma[b] * rng.normal();
                    px[b] = v as f32;
                }
                continue;
            }
            mask[i] = true;
            let m = region(spec.materials, y as f64 / ls as f64, x as f64 / ss as f64);
            truth[i] = m as u8 + 1;
            // A dome z = 0.8 sqrt(1 - r2) over the ellipse: its normal from the gradient.
            let z = 0.8 * (1.0 - r2).max(1e-4).sqrt();
            let n = normalise([0.8 * 0.8 * fx / z, 0.8 * 0.8 * fy / z, 1.0]);
            let lambert = dot(n, light).max(0.0);
            let shade = 1.0 - spec.shading + spec.shading * lambert;
            let highlight = spec.specular * dot(n, half).max(0.0).powi(SPECULAR_EXPONENT);
            for b in 0..bs {
                let v =
                    unit[b] * (shade * refl[m][b] + highlight) + offset + sigma[b] * rng.normal();
                px[b] = v as f32;
            }
        }
    }
    Ok(MaterialCube {
        spec: spec.clone(),
        bip,
        wavelengths,
        mask,
        truth,
        sigma,
    })
}

/// Blinn-Phong exponent of the highlights: a glossy spot of a few percent of the sherd.
const SPECULAR_EXPONENT: i32 = 300;

/// Material (0-based) painted at relative position (yf, xf): the body, then a band, two
/// ellipses and a bar, all inside the part of the sherd that the clustering's erosion and
/// edge rule keep. Materials beyond `materials` fall back to the body.
fn region(materials: usize, yf: f64, xf: f64) -> usize {
    let ell = |cy: f64, cx: f64, ry: f64, rx: f64| {
        ((yf - cy) / ry).powi(2) + ((xf - cx) / rx).powi(2) < 1.0
    };
    let m = if (yf - 0.31 - 0.03 * (xf * 8.0).sin()).abs() < 0.06 {
        1
    } else if ell(0.55, 0.30, 0.11, 0.12) {
        2
    } else if ell(0.56, 0.70, 0.11, 0.12) {
        3
    } else if ell(0.75, 0.50, 0.06, 0.15) {
        4
    } else {
        0
    };
    if m < materials {
        m
    } else {
        0
    }
}

/// Reflectance of material m (see [`MATERIAL_NAMES`]) at `nm`: smooth, distinct shapes.
fn reflectance(m: usize, nm: f64) -> f64 {
    let g = |c: f64, w: f64| (-((nm - c) / w).powi(2)).exp();
    let s = |c: f64, w: f64| 1.0 / (1.0 + (-(nm - c) / w).exp());
    match m {
        0 => 0.25 + 0.25 * s(580.0, 40.0),
        1 => 0.10 + 0.45 * s(600.0, 15.0) - 0.05 * g(870.0, 60.0),
        2 => 0.70 + 0.10 * s(450.0, 30.0) - 0.15 * g(960.0, 40.0),
        3 => 0.15 + 0.25 * g(530.0, 50.0) + 0.2 * s(750.0, 30.0),
        _ => 0.08 + 0.05 * s(700.0, 60.0),
    }
}

fn normalise(v: [f64; 3]) -> [f64; 3] {
    let n = dot(v, v).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean of band b over the pixels of material m (1-based).
    fn region_mean(c: &MaterialCube, m: u8, b: usize) -> f64 {
        let bs = c.spec.bands;
        let px: Vec<f64> = (0..c.truth.len())
            .filter(|&i| c.truth[i] == m)
            .map(|i| c.bip[i * bs + b] as f64)
            .collect();
        px.iter().sum::<f64>() / px.len() as f64
    }

    #[test]
    fn regions_noise_shading_highlights_and_the_similar_pair_are_as_specified() {
        let spec = MaterialCubeSpec {
            materials: 5,
            noisy_first_band: true,
            similar_pair: Some(3.0),
            ..Default::default()
        };
        let c = generate_materials(&spec).unwrap();
        let mut count = [0usize; 6];
        for &t in &c.truth {
            count[t as usize] += 1;
        }
        assert!(count[1..].iter().all(|&k| k > 300), "{count:?}");
        // Reflectance noise is noise_dn / response: the first band 8 x its neighbour's
        // (up to the response, which changes by about 6 % between the first two bands).
        assert!(
            (c.sigma[0] / c.sigma[1] - 8.0).abs() < 1.0,
            "{:?}",
            &c.sigma[..3]
        );
        // Flat light, no highlight: the similar material (5) is the body (1) plus 3 sigma
        // in the short half of the bands and minus 3 sigma in the long half.
        let flat = generate_materials(&MaterialCubeSpec {
            shading: 0.0,
            specular: 0.0,
            ..spec.clone()
        })
        .unwrap();
        for b in [1, 10, 30, 49] {
            let d = region_mean(&flat, 5, b) - region_mean(&flat, 1, b);
            let want = if b < 25 { 3.0 } else { -3.0 } * flat.sigma[b];
            assert!(
                (d - want).abs() < 0.15 * want.abs(),
                "band {b}: {d} vs {want}"
            );
        }
        // The highlight: the same noise (same seed), so the difference is the highlight
        // alone; it covers a few percent of the sherd.
        let matte = generate_materials(&MaterialCubeSpec {
            specular: 0.0,
            ..spec.clone()
        })
        .unwrap();
        let lit = (0..c.truth.len())
            .filter(|&i| c.mask[i] && c.bip[i * 50 + 20] - matte.bip[i * 50 + 20] > 0.01)
            .count();
        let inside = c.mask.iter().filter(|&&m| m).count();
        let share = lit as f64 / inside as f64;
        assert!(share > 0.005 && share < 0.08, "highlight share {share}");
        // Shading: the body's band 20 spans about [1 - shading, 1] of its reflectance.
        let body: Vec<f64> = (0..c.truth.len())
            .filter(|&i| c.truth[i] == 1)
            .map(|i| matte.bip[i * 50 + 20] as f64)
            .collect();
        let (lo, hi) = body
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
        assert!(lo / hi > 0.5 && lo / hi < 0.75, "shade range {lo} .. {hi}");
        assert!(generate_materials(&MaterialCubeSpec {
            materials: 6,
            ..Default::default()
        })
        .is_err());
    }
}
