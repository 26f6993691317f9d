//! A Specim-IQ-like hyperspectral capture of a synthetic scene: a known HSI camera looks at the
//! mesh; every pixel's reflectance spectrum is the material of the painted region under it
//! (label 0 = the clay body), scaled by the texture's brightness, so the pseudo-RGB image keeps
//! the texture that SIFT needs while SNV-normalised spectra separate the regions. Raw DN add a
//! sensor/illumination response that varies along the slit, a dark level, shot and read noise;
//! dark and white references let a reader compute the reflectance as the camera does.

use image::{GrayImage, RgbImage};
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Mesh, Rigid3};

use crate::cameras::{CameraSpec, SynthView};
use crate::render::{Light, RenderOptions, Renderer, BACKGROUND_LABEL};
use crate::texture::RegionMap;
use crate::SynthError;

/// The HSI camera and sensor. Defaults: Specim IQ geometry (512 x 512 px, 204 bands over
/// 397-1004 nm, about 31 degrees field of view), looking down at 55 degrees elevation.
#[derive(Debug, Clone, PartialEq)]
pub struct HsiSpec {
    /// Image size: samples (columns) and lines (rows).
    pub samples: u32,
    /// Image height in pixels (lines).
    pub lines: u32,
    /// Number of bands, evenly over 397-1004 nm.
    pub bands: usize,
    /// Horizontal field of view, degrees.
    pub fov_deg: f64,
    /// Camera position: distance from the object centre, elevation and azimuth (degrees).
    pub distance: f64,
    /// Camera elevation, degrees.
    pub elevation_deg: f64,
    /// Camera azimuth, degrees.
    pub azimuth_deg: f64,
    /// Lines of each reference cube (DARKREF_, WHITEREF_).
    pub reference_lines: u32,
    /// Dark level and read noise, DN.
    pub dark_dn: f64,
    /// Read noise std, DN.
    pub read_noise_dn: f64,
    /// Electrons per DN (shot noise std is sqrt(signal * gain) / gain DN).
    pub electrons_per_dn: f64,
    /// Peak signal at reflectance 1 under full illumination, DN.
    pub peak_dn: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for HsiSpec {
    fn default() -> Self {
        Self {
            samples: 512,
            lines: 512,
            bands: 204,
            fov_deg: 31.0,
            distance: 0.42,
            elevation_deg: 55.0,
            azimuth_deg: 10.0,
            reference_lines: 8,
            dark_dn: 95.0,
            read_noise_dn: 3.0,
            electrons_per_dn: 2.0,
            peak_dn: 3200.0,
            seed: 0,
        }
    }
}

/// The materials of the synthetic artefact, in label order (label 0 is the body).
pub const MATERIALS: [&str; 6] = [
    "clay body",
    "black slip",
    "red ochre (hematite)",
    "white deposit (calcite)",
    "green corrosion (malachite)",
    "yellow ochre (goethite)",
];

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Reflectance in [0, 1] of material `m` (index into [`MATERIALS`], wrapping) at `nm`: smooth
/// curves with the published shapes (hematite's red edge near 580 nm and 860 nm absorption,
/// goethite's edge near 520 nm and 920 nm band, malachite's green peak, calcite's flat high
/// reflectance, a dark slip), not measured spectra.
pub fn material_reflectance(m: usize, nm: f64) -> f64 {
    let g = |c: f64, w: f64| (-((nm - c) / w).powi(2)).exp();
    match m % MATERIALS.len() {
        0 => 0.22 + 0.22 * sigmoid((nm - 590.0) / 45.0),
        1 => 0.05 + 0.04 * sigmoid((nm - 720.0) / 60.0),
        2 => 0.08 + 0.50 * sigmoid((nm - 585.0) / 18.0) - 0.14 * g(865.0, 70.0),
        3 => 0.78 + 0.08 * sigmoid((nm - 430.0) / 25.0) - 0.10 * g(975.0, 35.0),
        4 => 0.10 + 0.28 * g(525.0, 45.0) + 0.22 * sigmoid((nm - 760.0) / 35.0),
        _ => 0.12 + 0.45 * sigmoid((nm - 525.0) / 22.0) - 0.16 * g(925.0, 60.0),
    }
}

/// Photo tints of painted regions 1..=`num_regions` (factors on the body's texture) that match
/// their materials: each material's reflectance over the body's at the pseudo-RGB bands
/// (598.60 / 548.55 / 449.35 nm), so a red ochre region is red in the photos as in the HSI
/// pseudo-RGB image.
pub fn pigment_tints(num_regions: u8) -> Vec<[f32; 3]> {
    const RGB_NM: [f64; 3] = [598.60, 548.55, 449.35];
    (1..=num_regions as usize)
        .map(|m| {
            RGB_NM.map(|nm| (material_reflectance(m, nm) / material_reflectance(0, nm)) as f32)
        })
        .collect()
}

/// Specim IQ band centres: `bands` evenly over 397-1004 nm.
pub fn specim_wavelengths(bands: usize) -> Vec<f64> {
    (0..bands)
        .map(|b| 397.0 + (1004.0 - 397.0) * b as f64 / (bands.max(2) - 1) as f64)
        .collect()
}

/// A rendered capture. Cubes are BIP (line, sample, band); lines are image rows and samples
/// image columns (datacube_angle 0).
#[derive(Debug, Clone)]
pub struct HsiCapture {
    /// The HSI camera (PINHOLE) and its pose; `name` is the capture name.
    pub view: SynthView,
    /// Band centre wavelengths, nm.
    pub wavelengths: Vec<f64>,
    /// The raw cube in DN (BIP).
    pub raw: Vec<u16>,
    /// The dark reference cube (`reference_lines` lines, BIP).
    pub dark: Vec<u16>,
    /// The white reference cube (`reference_lines` lines, BIP).
    pub white: Vec<u16>,
    /// (raw - dark) / (white - dark) with line-averaged references, as the camera computes it.
    pub reflectance: Vec<f32>,
    /// Region label per pixel (0 = body, 255 = background).
    pub labels: GrayImage,
    /// The RGB viewfinder: the scene rendered in colour by the HSI camera.
    pub viewfinder: RgbImage,
}

impl HsiCapture {
    /// Pixels per line (image width).
    pub fn samples(&self) -> u32 {
        self.view.camera.width
    }
    /// Number of lines (image height).
    pub fn lines(&self) -> u32 {
        self.view.camera.height
    }
    /// Number of bands.
    pub fn bands(&self) -> usize {
        self.wavelengths.len()
    }
    /// The true artefact silhouette: per pixel (row-major), whether the artefact is seen.
    pub fn artefact_pixels(&self) -> Vec<bool> {
        self.labels
            .as_raw()
            .iter()
            .map(|&l| l != BACKGROUND_LABEL)
            .collect()
    }
}

fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng;
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl HsiSpec {
    /// Checks the sizes, field of view, distance, elevation, noise and signal levels.
    pub fn validate(&self) -> Result<(), SynthError> {
        let ok = self.samples >= 8
            && self.lines >= 8
            && self.bands >= 3
            && (1.0..170.0).contains(&self.fov_deg)
            && self.distance.is_finite()
            && self.distance > 0.0
            && self.elevation_deg.abs() < 89.0
            && self.reference_lines >= 1
            && self.peak_dn > 0.0
            && self.peak_dn + self.dark_dn < 60000.0
            && self.electrons_per_dn > 0.0
            && self.read_noise_dn >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(SynthError::InvalidSpec(format!("bad HSI spec {self:?}")))
        }
    }

    /// The HSI camera and its pose (looking at the object centre, world +z up).
    pub fn view(&self, name: &str) -> Result<SynthView, SynthError> {
        let camera = CameraSpec {
            width: self.samples,
            height: self.lines,
            focal_px: self.samples as f64 / 2.0 / (self.fov_deg / 2.0).to_radians().tan(),
            ..CameraSpec::default()
        }
        .camera()?;
        let (el, az) = (
            self.elevation_deg.to_radians(),
            self.azimuth_deg.to_radians(),
        );
        let centre =
            Point3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * self.distance;
        let cam_from_world = Rigid3::look_at(&centre, &Point3::origin(), &Vector3::z())
            .ok_or_else(|| SynthError::InvalidSpec("degenerate HSI camera orientation".into()))?;
        Ok(SynthView {
            name: name.to_string(),
            camera,
            cam_from_world,
        })
    }

    /// Sensor x lamp response at reflectance 1, DN, per (sample, band): a halogen-times-silicon
    /// curve peaking near 650 nm, dimmer towards the ends of the slit.
    fn response(&self, wavelengths: &[f64]) -> Vec<f64> {
        let ss = self.samples as usize;
        let mut r = Vec::with_capacity(ss * wavelengths.len());
        for s in 0..ss {
            let x = (s as f64 + 0.5) / ss as f64 - 0.5;
            let slit = 1.0 - 0.6 * x * x;
            for &nm in wavelengths {
                let spectral = 0.22 + 0.78 * (-((nm - 650.0) / 230.0).powi(2)).exp();
                r.push(self.peak_dn * slit * spectral);
            }
        }
        r
    }

    fn noisy(&self, signal: f64, rng: &mut ChaCha8Rng) -> u16 {
        let shot = (signal.max(0.0) / self.electrons_per_dn).sqrt();
        let sigma = (shot * shot + self.read_noise_dn * self.read_noise_dn).sqrt();
        (self.dark_dn + signal + sigma * standard_normal(rng))
            .round()
            .clamp(0.0, 65535.0) as u16
    }
}

/// Reflectance of the dark cloth the artefact lies on.
const BACKGROUND_REFLECTANCE: f64 = 0.03;
/// Reflectance of the white reference panel.
const WHITE_PANEL: f64 = 0.98;

/// Renders the capture of `mesh` (textured, with its region map) by the camera of `spec`.
pub fn render_hsi(
    caster: &RayCaster,
    mesh: &Mesh,
    regions: &RegionMap,
    spec: &HsiSpec,
    name: &str,
) -> Result<HsiCapture, SynthError> {
    spec.validate()?;
    let view = spec.view(name)?;
    let renderer = Renderer::new(caster, mesh, Some(regions))?;
    // Diffuse halogen lamps on the HSI camera's tripod, above it: mild shading, as clustering
    // uses brightness as a feature.
    let options = RenderOptions {
        light: Light::CameraFixed(Vector3::new(0.0, -0.6, -1.0)),
        ambient: 0.55,
        diffuse: 0.45,
        ..RenderOptions::default()
    };
    let layers = renderer.render_layers(&view, &options)?;
    let viewfinder = renderer.render(&view, &options, 0)?.image;
    let wavelengths = specim_wavelengths(spec.bands);
    let bs = wavelengths.len();
    let (ss, ls) = (spec.samples as usize, spec.lines as usize);
    let response = spec.response(&wavelengths);
    let materials: Vec<Vec<f64>> = (0..MATERIALS.len())
        .map(|m| {
            wavelengths
                .iter()
                .map(|&nm| material_reflectance(m, nm))
                .collect()
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x4853_4900);
    let mut raw = Vec::with_capacity(ls * ss * bs);
    for i in 0..ls * ss {
        let s = i % ss;
        let resp = &response[s * bs..(s + 1) * bs];
        let label = layers.labels[i];
        if label == BACKGROUND_LABEL {
            for &r in resp {
                raw.push(spec.noisy(r * BACKGROUND_REFLECTANCE, &mut rng));
            }
            continue;
        }
        // Brightness of the texture scales the material's spectrum (+-15 %): the pattern stays
        // visible in the pseudo-RGB image, the spectral shape stays the material's.
        let [r, g, b] = layers.albedo[i];
        let brightness = 0.8 + 0.4 * (0.299 * r + 0.587 * g + 0.114 * b) as f64;
        let gain = brightness * layers.shading[i] as f64;
        let material = &materials[label as usize % MATERIALS.len()];
        for (resp, refl) in resp.iter().zip(material) {
            raw.push(spec.noisy(resp * (refl * gain).min(WHITE_PANEL), &mut rng));
        }
    }
    let reference = |level: f64, rng: &mut ChaCha8Rng| -> Vec<u16> {
        let mut v = Vec::with_capacity(spec.reference_lines as usize * ss * bs);
        for _ in 0..spec.reference_lines {
            for r in &response {
                v.push(spec.noisy(r * level, rng));
            }
        }
        v
    };
    let dark = reference(0.0, &mut rng);
    let white = reference(WHITE_PANEL, &mut rng);
    let line_mean = |cube: &[u16]| -> Vec<f64> {
        let mut acc = vec![0.0; ss * bs];
        for line in cube.chunks_exact(ss * bs) {
            for (a, &v) in acc.iter_mut().zip(line) {
                *a += v as f64;
            }
        }
        acc.iter()
            .map(|a| a / spec.reference_lines as f64)
            .collect()
    };
    let (d, w) = (line_mean(&dark), line_mean(&white));
    let reflectance = raw
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let k = i % (ss * bs);
            let den = w[k] - d[k];
            if den.abs() > 0.0 {
                ((v as f64 - d[k]) / den) as f32
            } else {
                0.0
            }
        })
        .collect();
    let labels = GrayImage::from_raw(spec.samples, spec.lines, layers.labels)
        .ok_or_else(|| SynthError::InvalidSpec("HSI label buffer size mismatch".into()))?;
    Ok(HsiCapture {
        view,
        wavelengths,
        raw,
        dark,
        white,
        reflectance,
        labels,
        viewfinder,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneSpec;

    fn small_capture() -> (HsiCapture, HsiSpec) {
        let scene = SceneSpec::tiny();
        let (mesh, regions) = scene.textured_mesh().unwrap();
        let caster = RayCaster::new(&mesh).unwrap();
        let spec = HsiSpec {
            samples: 64,
            lines: 64,
            bands: 40,
            seed: 3,
            ..HsiSpec::default()
        };
        (
            render_hsi(&caster, &mesh, &regions, &spec, "synthetic").unwrap(),
            spec,
        )
    }

    #[test]
    fn reflectance_recovers_the_material_spectra_up_to_brightness() {
        let (cap, spec) = small_capture();
        let bs = cap.bands();
        assert_eq!(cap.raw.len(), 64 * 64 * bs);
        assert_eq!(cap.dark.len(), (spec.reference_lines as usize) * 64 * bs);
        let mut checked = 0;
        for (i, &label) in cap.labels.as_raw().iter().enumerate() {
            let px = &cap.reflectance[i * bs..(i + 1) * bs];
            let truth: Vec<f64> = if label == BACKGROUND_LABEL {
                vec![BACKGROUND_REFLECTANCE; bs]
            } else {
                cap.wavelengths
                    .iter()
                    .map(|&nm| material_reflectance(label as usize, nm))
                    .collect()
            };
            // Best scale (brightness x shading), then the shape must match within the noise.
            let scale = px
                .iter()
                .zip(&truth)
                .map(|(p, t)| *p as f64 * t)
                .sum::<f64>()
                / truth.iter().map(|t| t * t).sum::<f64>();
            if scale < 0.1 {
                continue; // too dark for a shape check (background, shadow)
            }
            let rms = (px
                .iter()
                .zip(&truth)
                .map(|(p, t)| (*p as f64 - scale * t).powi(2))
                .sum::<f64>()
                / bs as f64)
                .sqrt();
            let mean = px.iter().map(|p| *p as f64).sum::<f64>() / bs as f64;
            assert!(
                rms < 0.1 * mean + 0.02,
                "pixel {i} label {label}: rms {rms}"
            );
            checked += 1;
        }
        assert!(checked > 500, "{checked} pixels checked");
        // The object is in the frame, with more than one material.
        let mut seen: Vec<u8> = cap.labels.as_raw().to_vec();
        seen.sort();
        seen.dedup();
        assert!(seen.len() >= 3, "labels {seen:?}");
    }

    #[test]
    fn pigment_tints_follow_the_material_colours() {
        let t = pigment_tints(4);
        assert_eq!(t.len(), 4);
        // Black slip darkens every channel; red ochre is redder than blue; calcite brightens.
        assert!(t[0].iter().all(|&c| c < 0.5), "slip {:?}", t[0]);
        assert!(t[1][0] > 1.0 && t[1][2] < 0.5, "ochre {:?}", t[1]);
        assert!(t[2].iter().all(|&c| c > 1.5), "calcite {:?}", t[2]);
        // Malachite: green over red.
        assert!(t[3][1] > t[3][0], "malachite {:?}", t[3]);
    }

    #[test]
    fn materials_are_distinct_after_normalisation() {
        let wl = specim_wavelengths(204);
        let snv = |m: usize| -> Vec<f64> {
            let v: Vec<f64> = wl.iter().map(|&nm| material_reflectance(m, nm)).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            v.iter().map(|x| (x - mean) / sd).collect()
        };
        let n = MATERIALS.len();
        for (a, name_a) in MATERIALS.iter().enumerate() {
            for (b, name_b) in MATERIALS.iter().enumerate().skip(a + 1).take(n) {
                let (va, vb) = (snv(a), snv(b));
                let d = (va
                    .iter()
                    .zip(&vb)
                    .map(|(x, y)| (x - y).powi(2))
                    .sum::<f64>()
                    / va.len() as f64)
                    .sqrt();
                assert!(d > 0.2, "{name_a} vs {name_b}: SNV distance {d}");
            }
        }
    }
}
