//! Specim IQ capture folders: `capture/<name>.{hdr,raw}`, `capture/DARKREF_*`,
//! `capture/WHITEREF_*`, `results/REFLECTANCE_*.{hdr,dat}`, `results/RGBVIEWFINDER_*.png`,
//! `metadata/*.xml` (datacube_angle). Listings are sorted, and a header is paired with its
//! own data file (unlike the reference, §1.1, §11.3).

use std::path::{Path, PathBuf};

use crate::envi::{EnviCube, OpenOptions};
use crate::error::{Result, SegmentError};

/// What was found in a capture folder.
#[derive(Debug, Clone, Default)]
pub struct CaptureFiles {
    /// The raw capture header (`capture/<name>.hdr`).
    pub raw: Option<PathBuf>,
    /// The dark reference header (`capture/DARKREF_*.hdr`).
    pub dark: Option<PathBuf>,
    /// The white reference header (`capture/WHITEREF_*.hdr`).
    pub white: Option<PathBuf>,
    /// The reflectance header (`results/REFLECTANCE_*.hdr`).
    pub reflectance: Option<PathBuf>,
    /// The viewfinder image (`results/RGBVIEWFINDER_*.png`).
    pub viewfinder: Option<PathBuf>,
    /// The metadata XML (`metadata/*.xml`).
    pub metadata_xml: Option<PathBuf>,
}

fn sorted_entries(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.sort();
    v
}

fn name_of(p: &Path) -> String {
    p.file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default()
}

fn has_ext(p: &Path, ext: &str) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext))
}

/// Finds the files of a capture; `root` may be the capture folder itself, its parent
/// (`HSI/`, with `capture/` or `raw_data/capture/`), or an artefact folder with `HSI/`.
pub fn find_capture(root: &Path) -> Result<CaptureFiles> {
    let candidates = [
        root.to_path_buf(),
        root.join("raw_data"),
        root.join("HSI"),
        root.join("HSI").join("raw_data"),
    ];
    let base = candidates
        .iter()
        .find(|c| c.join("capture").is_dir() || c.join("results").is_dir())
        .cloned()
        .ok_or_else(|| SegmentError::file(root, "no capture/ or results/ folder found"))?;
    let mut f = CaptureFiles::default();
    let cap = base.join("capture");
    for p in sorted_entries(&cap) {
        if !has_ext(&p, "hdr") {
            continue;
        }
        let n = name_of(&p).to_ascii_uppercase();
        if n.starts_with("DARKREF") {
            f.dark.get_or_insert(p);
        } else if n.starts_with("WHITEREF") {
            f.white.get_or_insert(p);
        } else if !n.contains("DARK") && !n.contains("WHITE") {
            f.raw.get_or_insert(p);
        }
    }
    for p in sorted_entries(&base.join("results")) {
        let n = name_of(&p).to_ascii_uppercase();
        if n.starts_with("REFLECTANCE_") && has_ext(&p, "hdr") {
            f.reflectance.get_or_insert(p);
        } else if n.starts_with("RGBVIEWFINDER_") && has_ext(&p, "png") {
            f.viewfinder.get_or_insert(p);
        }
    }
    for p in sorted_entries(&base.join("metadata")) {
        if has_ext(&p, "xml") {
            f.metadata_xml.get_or_insert(p);
        }
    }
    Ok(f)
}

/// `datacube_angle` from the metadata XML: the text of the first `<key field="datacube_angle">`;
/// 0 when absent or unparsable, as the reference.
pub fn datacube_angle(xml_path: &Path) -> i64 {
    let Ok(text) = std::fs::read_to_string(xml_path) else {
        return 0;
    };
    let Some(pos) = text.find("\"datacube_angle\"") else {
        return 0;
    };
    let rest = &text[pos..];
    let Some(gt) = rest.find('>') else { return 0 };
    let rest = &rest[gt + 1..];
    let end = rest.find('<').unwrap_or(rest.len());
    rest[..end]
        .trim()
        .parse::<f64>()
        .map(|v| v as i64)
        .unwrap_or(0)
}

/// Mean over lines of a reference cube: per (sample, band), samples x bands.
fn line_mean(cube: &EnviCube) -> Vec<f64> {
    let (ss, bs) = (cube.samples(), cube.bands());
    let mut acc = vec![0.0; ss * bs];
    for l in 0..cube.lines() {
        if let Some(line) = cube.line(l) {
            for (a, v) in acc.iter_mut().zip(line) {
                *a += v;
            }
        }
    }
    for a in acc.iter_mut() {
        *a /= cube.lines() as f64;
    }
    acc
}

/// Reflectance (raw - dark) / (white - dark) with line-averaged references, per sample and
/// band (a push-broom sensor's references vary along the slit). Zero denominators give 0.
pub fn reflectance_from_raw(raw: &EnviCube, dark: &EnviCube, white: &EnviCube) -> Result<Vec<f32>> {
    for (what, r) in [("dark", dark), ("white", white)] {
        if r.samples() != raw.samples() || r.bands() != raw.bands() {
            return Err(SegmentError::file(
                &r.header_path,
                format!(
                    "{what} reference is {} samples x {} bands, the capture {} x {}",
                    r.samples(),
                    r.bands(),
                    raw.samples(),
                    raw.bands()
                ),
            ));
        }
    }
    let d = line_mean(dark);
    let w = line_mean(white);
    let mut out = raw.to_bip_f32();
    let row = raw.samples() * raw.bands();
    for (i, v) in out.iter_mut().enumerate() {
        let k = i % row;
        let den = w[k] - d[k];
        *v = if den.abs() > 0.0 {
            ((*v as f64 - d[k]) / den) as f32
        } else {
            0.0
        };
    }
    Ok(out)
}

/// Which cube a capture folder gives for clustering.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CubeKind {
    /// The camera's results/REFLECTANCE_*.dat.
    Reflectance,
    /// Computed from capture raw with DARKREF/WHITEREF.
    ComputedReflectance,
    /// Raw DN (no references available).
    Raw,
}

/// Opens the preferred cube of a capture: reflectance if present, else raw corrected with
/// the references, else raw. Returns the cube (for its header), its values and the kind.
pub fn open_preferred(files: &CaptureFiles) -> Result<(EnviCube, Vec<f32>, CubeKind)> {
    let opts = OpenOptions::default();
    if let Some(r) = &files.reflectance {
        let c = EnviCube::open(r, &opts)?;
        let v = c.to_bip_f32();
        return Ok((c, v, CubeKind::Reflectance));
    }
    let raw_path = files.raw.as_ref().ok_or_else(|| {
        SegmentError::InvalidInput("capture has neither a reflectance nor a raw cube".into())
    })?;
    let raw = EnviCube::open(raw_path, &opts)?;
    if let (Some(d), Some(w)) = (&files.dark, &files.white) {
        let dark = EnviCube::open(d, &opts)?;
        let white = EnviCube::open(w, &opts)?;
        let v = reflectance_from_raw(&raw, &dark, &white)?;
        return Ok((raw, v, CubeKind::ComputedReflectance));
    }
    let v = raw.to_bip_f32();
    Ok((raw, v, CubeKind::Raw))
}
