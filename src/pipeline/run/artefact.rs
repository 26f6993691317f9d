//! What an artefact folder holds: photos, an optional HSI capture, options, bounding box and
//! robot transform.
//!
//! ```text
//! ARTEFACT/images/     photos (*.jpg *.jpeg *.png *.tif *.tiff), or photos directly in ARTEFACT/
//! ARTEFACT/hsi/        optional: a Specim IQ capture folder or any ENVI .hdr + data file
//! ARTEFACT/sherd.toml  optional options (`sherd config --print-defaults`)
//! ARTEFACT/bbox.json   optional {"min":[x,y,z],"max":[x,y,z]} in the model frame
//! ARTEFACT/robot.json  optional robot_from_model ({scale, rotation_wxyz, translation})
//! ARTEFACT/truth/      ignored (a synthetic artefact's ground truth)
//! ```

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::config::RunConfig;

/// The HSI input found in an artefact.
#[derive(Debug, Clone, PartialEq)]
pub enum HsiInput {
    /// A Specim IQ capture folder (capture/, results/, metadata/).
    Specim(PathBuf),
    /// An ENVI header (its data file beside it).
    Envi(PathBuf),
}

impl HsiInput {
    /// What a `--cube` path names: a folder is a Specim IQ capture, a file an ENVI header.
    pub fn from_path(path: &Path) -> Self {
        if path.is_dir() {
            Self::Specim(path.to_path_buf())
        } else {
            Self::Envi(path.to_path_buf())
        }
    }

    /// The capture folder or header.
    pub fn path(&self) -> &Path {
        match self {
            Self::Specim(p) | Self::Envi(p) => p,
        }
    }
}

/// An axis-aligned box in the model frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundingBox {
    /// The lower corner (x, y, z), model units.
    pub min: [f64; 3],
    /// The upper corner (x, y, z), model units; above `min` on every axis.
    pub max: [f64; 3],
}

/// Everything discovered in an artefact folder.
#[derive(Debug, Clone)]
pub struct Artefact {
    /// The artefact folder.
    pub root: PathBuf,
    /// A name for reports and file names (the folder name).
    pub name: String,
    /// The folder the photos are in (`images/`, else the artefact folder itself).
    pub image_dir: PathBuf,
    /// Photo paths, sorted by name.
    pub photos: Vec<PathBuf>,
    /// The HSI capture in `hsi/` (or `HSI/`), if any.
    pub hsi: Option<HsiInput>,
    /// The options: the given config, else `sherd.toml`, else the defaults.
    pub config: RunConfig,
    /// The artefact's `sherd.toml`, when present.
    pub config_path: Option<PathBuf>,
    /// The bounding box of `bbox.json` (model frame), when present.
    pub bbox: Option<BoundingBox>,
    /// The artefact's `bbox.json`, when present.
    pub bbox_path: Option<PathBuf>,
    /// The artefact's `robot.json` (robot_from_model), when present.
    pub robot_path: Option<PathBuf>,
}

/// Whether anything (a file, a folder, a dangling link) has this name.
fn present(p: &Path) -> bool {
    p.symlink_metadata().is_ok()
}

fn sorted_photos(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    Ok(crate::pipeline::images::list_photos(dir)?)
}

fn find_hsi(root: &Path) -> anyhow::Result<Option<HsiInput>> {
    let dir = ["hsi", "HSI"]
        .iter()
        .map(|d| root.join(d))
        .find(|d| d.is_dir());
    let Some(dir) = dir else {
        return Ok(None);
    };
    if sherd_segment::specim::find_capture(&dir).is_ok() {
        return Ok(Some(HsiInput::Specim(dir)));
    }
    let mut headers: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("cannot read {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("hdr")))
        .collect();
    headers.sort();
    match headers.len() {
        0 => anyhow::bail!(
            "{}: neither a Specim IQ capture (capture/ or results/) nor an ENVI .hdr",
            dir.display()
        ),
        1 => Ok(Some(HsiInput::Envi(headers.remove(0)))),
        n => anyhow::bail!(
            "{}: {n} ENVI headers; keep one cube per artefact",
            dir.display()
        ),
    }
}

fn read_bbox(path: &Path) -> anyhow::Result<BoundingBox> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let b: BoundingBox = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a {{\"min\":[x,y,z],\"max\":[x,y,z]}} box",
            path.display()
        )
    })?;
    let ok = (0..3).all(|i| b.min[i].is_finite() && b.max[i].is_finite() && b.min[i] < b.max[i]);
    if !ok {
        anyhow::bail!("{}: min must be below max on every axis", path.display());
    }
    Ok(b)
}

impl Artefact {
    /// Looks at an artefact folder; `config` overrides its `sherd.toml` when given.
    pub fn discover(root: &Path, config: Option<&RunConfig>) -> anyhow::Result<Self> {
        if !root.is_dir() {
            anyhow::bail!("{}: not a folder", root.display());
        }
        let images = root.join("images");
        let image_dir = if images.is_dir() {
            images
        } else {
            root.to_path_buf()
        };
        let photos = sorted_photos(&image_dir)?;
        if photos.is_empty() {
            anyhow::bail!(
                "{}: no photos (*.jpg, *.jpeg, *.png, *.tif, *.tiff) in images/ or the folder itself",
                root.display()
            );
        }
        // Present, not `is_file`: a folder or a dangling link under one of these names is an
        // error from its reader, not silently no file.
        let config_path = Some(root.join("sherd.toml")).filter(|p| present(p));
        let config = match (config, &config_path) {
            (Some(c), _) => c.clone(),
            (None, Some(p)) => RunConfig::read(p)?,
            (None, None) => RunConfig::default(),
        };
        let bbox_path = Some(root.join("bbox.json")).filter(|p| present(p));
        let bbox = bbox_path.as_deref().map(read_bbox).transpose()?;
        let robot_path = Some(root.join("robot.json")).filter(|p| present(p));
        // Read now, though only the targets stage uses it: a broken robot.json must stop the
        // run before its work, not be ignored by a run that never reaches the targets.
        if let Some(p) = &robot_path {
            sherd_targets::report::RobotFromModel::read(p)?;
        }
        let name = root
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "artefact".into());
        Ok(Self {
            root: root.to_path_buf(),
            name,
            image_dir,
            photos,
            hsi: find_hsi(root)?,
            config,
            config_path,
            bbox,
            bbox_path,
            robot_path,
        })
    }
}

/// Initial focal length in pixels from a photo's EXIF: the 35 mm equivalent focal length
/// (f_px = f35 / 36 mm * max(w, h)), else focal length and focal-plane resolution.
pub fn exif_focal_px(path: &Path, width: u32, height: u32) -> Option<f64> {
    use exif::{In, Tag, Value};
    let file = std::fs::File::open(path).ok()?;
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(file))
        .ok()?;
    let rational = |tag: Tag| -> Option<f64> {
        match &exif.get_field(tag, In::PRIMARY)?.value {
            Value::Rational(v) => v.first().map(|r| r.to_f64()),
            Value::Short(v) => v.first().map(|&s| s as f64),
            Value::Long(v) => v.first().map(|&s| s as f64),
            _ => None,
        }
    };
    let max_side = width.max(height) as f64;
    if let Some(f35) = rational(Tag::FocalLengthIn35mmFilm).filter(|f| *f > 0.0) {
        return Some(f35 / 36.0 * max_side);
    }
    let f_mm = rational(Tag::FocalLength).filter(|f| *f > 0.0)?;
    let x_res = rational(Tag::FocalPlaneXResolution).filter(|r| *r > 0.0)?;
    // Resolution unit 2 = inch, 3 = cm (EXIF); the resolution refers to the original width.
    let per_mm = match rational(Tag::FocalPlaneResolutionUnit).unwrap_or(2.0) as u32 {
        3 => x_res / 10.0,
        4 => x_res,
        _ => x_res / 25.4,
    };
    let exif_width = rational(Tag::PixelXDimension).unwrap_or(width as f64);
    let f_px = f_mm * per_mm * width as f64 / exif_width;
    (f_px.is_finite() && f_px > 0.0).then_some(f_px)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discovers_photos_in_images_and_rejects_a_bad_box() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        std::fs::create_dir_all(root.join("images")).unwrap();
        for n in ["b.png", "a.JPG", "notes.txt"] {
            std::fs::write(root.join("images").join(n), b"x").unwrap();
        }
        let a = Artefact::discover(root, None).unwrap();
        let names: Vec<_> = a
            .photos
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.JPG", "b.png"]);
        assert!(a.hsi.is_none() && a.bbox.is_none());
        std::fs::write(root.join("bbox.json"), r#"{"min":[0,0,0],"max":[1,-1,1]}"#).unwrap();
        let err = Artefact::discover(root, None).unwrap_err().to_string();
        assert!(err.contains("bbox.json"), "{err}");
        std::fs::write(root.join("bbox.json"), r#"{"min":[0,0,0],"max":[1,1,1]}"#).unwrap();
        let a = Artefact::discover(root, None).unwrap();
        assert_eq!(a.bbox.unwrap().max, [1.0, 1.0, 1.0]);
    }
}
