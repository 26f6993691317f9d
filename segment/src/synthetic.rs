//! A synthetic Specim-IQ-like capture for tests, benches and the demo: 512 x 512 x 204
//! bands (397-1004 nm), an elliptical sherd on a dark background, painted regions with
//! smooth reflectance spectra, a smooth illumination field, a sensor response and noise.

/// Parameters of the generator.
#[derive(Debug, Clone)]
pub struct SyntheticSpec {
    /// Number of lines.
    pub lines: usize,
    /// Pixels per line.
    pub samples: usize,
    /// Number of bands (397-1004 nm).
    pub bands: usize,
    /// Seed of the noise.
    pub seed: u64,
    /// Peak-to-peak relative illumination variation over the frame.
    pub illumination: f64,
    /// Noise std in DN.
    pub noise_dn: f64,
}

impl Default for SyntheticSpec {
    fn default() -> Self {
        SyntheticSpec {
            lines: 512,
            samples: 512,
            bands: 204,
            seed: 7,
            illumination: 0.25,
            noise_dn: 12.0,
        }
    }
}

/// The cube (line, sample, band) as f32 DN, its wavelengths, the artefact mask and the
/// painted region per pixel (0 = background, 1.. = regions).
pub struct SyntheticCube {
    /// The parameters it was made with.
    pub spec: SyntheticSpec,
    /// Values, `lines * samples * bands`, band fastest.
    pub bip: Vec<f32>,
    /// Band wavelengths in nm.
    pub wavelengths: Vec<f64>,
    /// The artefact mask, one per pixel.
    pub mask: Vec<bool>,
    /// The painted region per pixel (0 = background).
    pub truth: Vec<u8>,
    /// Number of painted regions.
    pub n_regions: usize,
}

/// SplitMix64: the crate's one seeded generator (synthetic cubes, test noise).
pub(crate) struct SplitMix(pub(crate) u64);
impl SplitMix {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(crate) fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Reflectance of region r (1-based) at wavelength nm: smooth and distinct.
fn reflectance(r: usize, nm: f64) -> f64 {
    let g = |c: f64, w: f64| (-((nm - c) / w).powi(2)).exp();
    match r {
        1 => 0.25 + 0.25 * sigmoid((nm - 580.0) / 40.0), // clay body
        2 => 0.08 + 0.05 * sigmoid((nm - 700.0) / 60.0), // black slip
        3 => 0.10 + 0.45 * sigmoid((nm - 600.0) / 15.0) - 0.05 * g(870.0, 60.0), // red paint (hematite)
        4 => 0.70 + 0.10 * sigmoid((nm - 450.0) / 30.0) - 0.15 * g(960.0, 40.0), // white deposit
        5 => 0.15 + 0.25 * g(530.0, 50.0) + 0.2 * sigmoid((nm - 750.0) / 30.0),  // green corrosion
        _ => 0.35 + 0.10 * sigmoid((nm - 520.0) / 25.0) + 0.1 * g(650.0, 80.0),  // yellow ochre
    }
}

/// Generates the cube of `spec` (deterministic for a seed).
pub fn generate(spec: &SyntheticSpec) -> SyntheticCube {
    let (ls, ss, bs) = (spec.lines, spec.samples, spec.bands);
    let wavelengths: Vec<f64> = (0..bs)
        .map(|b| 397.0 + (1004.0 - 397.0) * b as f64 / (bs.max(2) - 1) as f64)
        .collect();
    // Sensor x illumination spectral response (DN at reflectance 1).
    let response: Vec<f64> = wavelengths
        .iter()
        .map(|&nm| 2500.0 * (0.3 + (-((nm - 650.0) / 220.0).powi(2)).exp()))
        .collect();
    let mut rng = SplitMix(spec.seed);
    let (cy, cx) = (ls as f64 * 0.5, ss as f64 * 0.5);
    let (ay, ax) = (ls as f64 * 0.38, ss as f64 * 0.42);
    let mut truth = vec![0u8; ls * ss];
    let mut mask = vec![false; ls * ss];
    // Painted shapes: positions relative to the frame.
    let spots: Vec<(f64, f64, f64)> = (0..7)
        .map(|_| {
            (
                cy + (rng.uniform() - 0.5) * ay,
                cx + (rng.uniform() - 0.5) * ax,
                0.03 * ls as f64 + 0.02 * ls as f64 * rng.uniform(),
            )
        })
        .collect();
    for y in 0..ls {
        for x in 0..ss {
            let (fy, fx) = ((y as f64 - cy) / ay, (x as f64 - cx) / ax);
            if fy * fy + fx * fx >= 1.0 {
                continue;
            }
            let i = y * ss + x;
            mask[i] = true;
            let (yf, xf) = (y as f64 / ls as f64, x as f64 / ss as f64);
            let mut r = 1u8;
            // a black slip band, a red stripe, a white deposit patch, green spots, ochre lobe
            if (yf - 0.35 - 0.05 * (xf * 9.0).sin()).abs() < 0.04 {
                r = 2;
            }
            if (xf - 0.62 + 0.3 * (yf - 0.5)).abs() < 0.03 {
                r = 3;
            }
            if ((yf - 0.68) / 0.08).powi(2) + ((xf - 0.35) / 0.12).powi(2) < 1.0 {
                r = 4;
            }
            for (k, &(sy, sx, rad)) in spots.iter().enumerate() {
                if k % 2 == 0 && (y as f64 - sy).powi(2) + (x as f64 - sx).powi(2) < rad * rad {
                    r = 5;
                }
            }
            if ((yf - 0.5) / 0.1).powi(2) + ((xf - 0.8) / 0.06).powi(2) < 1.0 {
                r = 6;
            }
            truth[i] = r;
        }
    }
    let refl: Vec<Vec<f64>> = (0..=6)
        .map(|r| wavelengths.iter().map(|&nm| reflectance(r, nm)).collect())
        .collect();
    let mut bip = vec![0f32; ls * ss * bs];
    for y in 0..ls {
        for x in 0..ss {
            let i = y * ss + x;
            let (yf, xf) = (y as f64 / ls as f64, x as f64 / ss as f64);
            let illum =
                1.0 - spec.illumination * (0.5 * xf + 0.3 * yf + 0.2 * (yf * 5.0).sin().abs());
            let px = &mut bip[i * bs..(i + 1) * bs];
            for b in 0..bs {
                let dn = if truth[i] == 0 {
                    60.0 + 0.02 * response[b] // dark cloth background
                } else {
                    illum * response[b] * refl[truth[i] as usize][b]
                } + 100.0
                    + spec.noise_dn * rng.normal();
                px[b] = dn.round().max(0.0) as f32;
            }
        }
    }
    SyntheticCube {
        spec: spec.clone(),
        bip,
        wavelengths,
        mask,
        truth,
        n_regions: 6,
    }
}

impl SyntheticCube {
    /// Writes the cube as ENVI BIL float32 (`hdr` + `raw`, with wavelengths) and the
    /// artefact mask as an 8-bit PNG (255 inside), as a capture's files would be.
    pub fn write_files(
        &self,
        hdr: &std::path::Path,
        raw: &std::path::Path,
        mask_png: &std::path::Path,
    ) -> crate::error::Result<()> {
        use crate::envi::{write_envi, DataType, EnviHeader, Interleave};
        let s = &self.spec;
        let mut h = EnviHeader::new(s.samples, s.lines, s.bands, DataType::F32);
        h.interleave = Interleave::Bil;
        h.wavelength = Some(self.wavelengths.clone());
        let v: Vec<f64> = self.bip.iter().map(|&x| x as f64).collect();
        write_envi(hdr, raw, &h, &v)?;
        let png: Vec<u8> = self.mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
        let img = image::GrayImage::from_raw(s.samples as u32, s.lines as u32, png)
            .ok_or_else(|| crate::error::SegmentError::InvalidInput("mask size mismatch".into()))?;
        crate::output::save_png(mask_png, &img)
    }
}
