//! A complete synthetic artefact: the turntable photos, a Specim-IQ-like HSI capture, and the
//! ground truth, written as the folder `sherd run` discovers.
//!
//! ```text
//! ARTEFACT/images/*.png (or *.jpg with EXIF focal length)  the photos
//! ARTEFACT/hsi/capture/NAME.{hdr,raw}                    raw cube, BIL uint16
//! ARTEFACT/hsi/capture/{DARKREF,WHITEREF}_NAME.{hdr,raw} references
//! ARTEFACT/hsi/results/REFLECTANCE_NAME.{hdr,dat}        reflectance, BIL float32
//! ARTEFACT/hsi/results/RGBVIEWFINDER_NAME.png            viewfinder
//! ARTEFACT/hsi/metadata/NAME.xml                         datacube_angle
//! ARTEFACT/truth/sparse/*.txt                            true photo cameras (COLMAP text)
//! ARTEFACT/truth/hsi_camera/*.txt                        true HSI camera (COLMAP text)
//! ARTEFACT/truth/mesh.ply, texture_regions.png, hsi_labels.png, artefact.json
//! ARTEFACT/truth/hsi_mask.png                           the artefact's HSI pixels (white)
//! ```
//!
//! # Memory model
//!
//! [`SyntheticArtefact::generate`] builds the scene without its photos: the textured mesh, the
//! cameras and the HSI capture (whose cubes are 2 x 4 + 2 x 2 bytes per sample and band: about
//! 640 MB at 512 x 512 x 204). [`SyntheticArtefact::write_artefact`] renders the photos and
//! writes them one after the other, at most a few in flight ([`crate::capture`]), keeping only
//! each view's [`Silhouette`] (runs per row): memory does not grow with the number or size of
//! the photos beyond that. Checks that need pixels read the photos back from the folder.

use std::path::{Path, PathBuf};

use sherd_raster::raycast::{write_atomic, RayCaster};
use sherd_raster::{Camera, Mesh, RasterError, Rigid3};

use crate::cameras::{turntable_views, SynthView};
use crate::capture::{write_photos, PhotoFormat, PhotoOptions};
use crate::hsi::{render_hsi, HsiCapture, HsiSpec, MATERIALS};
use crate::render::{RenderOptions, Renderer, Silhouette};
use crate::scene::{SceneSpec, Shape};
use crate::shapes::{shell_with_parts, ShellParts, ShellSpec};
use crate::texture::RegionMap;
use crate::SynthError;

/// What defines an artefact.
#[derive(Debug, Clone, PartialEq)]
pub struct ArtefactSpec {
    /// The folder and capture name.
    pub name: String,
    /// The scene: shape, texture, turntable cameras, rendering.
    pub scene: SceneSpec,
    /// The HSI camera and sensor.
    pub hsi: HsiSpec,
    /// How the photos are rendered and encoded.
    pub photos: PhotoOptions,
}

impl ArtefactSpec {
    /// The D5.3 capture (8 x 24 photos at 640 x 480) and a 512 x 512 x 204 Specim IQ cube.
    pub fn d53_default(seed: u64) -> Self {
        let mut scene = SceneSpec::turntable_default();
        scene.seed = seed;
        Self {
            name: "synthetic_sherd".into(),
            scene,
            hsi: HsiSpec {
                seed,
                ..HsiSpec::default()
            },
            photos: PhotoOptions::default(),
        }
    }
}

/// A generated artefact: everything but the photos, which [`SyntheticArtefact::write_artefact`]
/// renders and writes one by one.
#[derive(Debug, Clone)]
pub struct SyntheticArtefact {
    /// The spec it was generated from.
    pub spec: ArtefactSpec,
    /// The textured mesh (the truth).
    pub mesh: Mesh,
    /// Region label per texel of `mesh.texture`.
    pub region_labels: RegionMap,
    /// The photo cameras; `views[i].name` is the photo's file name (`.png` or `.jpg`).
    pub views: Vec<SynthView>,
    /// The rendered HSI capture (cubes, labels, viewfinder).
    pub hsi: HsiCapture,
    /// Face ranges of the shell's outer face, inner face and rim (`None` for other shapes).
    pub parts: Option<ShellParts>,
}

/// The spec of the shell a scene shape is built from, if it is one.
fn shell_spec(spec: &SceneSpec) -> Option<ShellSpec> {
    match &spec.shape {
        Shape::Sherd => Some(ShellSpec::sherd(spec.seed)),
        Shape::BowlFragment => Some(ShellSpec::bowl_fragment(spec.seed)),
        Shape::FlatSlab => Some(ShellSpec::flat_slab(spec.seed)),
        Shape::Shell(s) => Some(s.clone()),
        Shape::Sphere { .. } | Shape::Box { .. } => None,
    }
}

impl SyntheticArtefact {
    /// Builds the mesh, the views and the HSI capture of `spec` (no photos yet); refuses a name
    /// that is not a plain file name and bad photo options.
    pub fn generate(spec: &ArtefactSpec) -> Result<Self, SynthError> {
        if spec.name.is_empty() || spec.name.contains(['/', '\\']) {
            return Err(SynthError::InvalidSpec(format!(
                "artefact name {:?} must be a plain file name",
                spec.name
            )));
        }
        spec.photos.validate()?;
        let (mesh, region_labels) = spec.scene.textured_mesh()?;
        let mut views = turntable_views(&spec.scene.turntable)?;
        let ext = spec.photos.format.extension();
        for v in &mut views {
            v.name = Path::new(&v.name)
                .with_extension(ext)
                .to_string_lossy()
                .into_owned();
        }
        let caster = RayCaster::new(&mesh)?;
        let hsi = render_hsi(&caster, &mesh, &region_labels, &spec.hsi, &spec.name)?;
        let parts = shell_spec(&spec.scene).map(|s| shell_with_parts(&s).1);
        Ok(Self {
            spec: spec.clone(),
            mesh,
            region_labels,
            views,
            hsi,
            parts,
        })
    }

    /// The render options of the photos (the scene's, seeded by the scene seed).
    pub fn render_options(&self) -> RenderOptions {
        RenderOptions {
            seed: self.spec.scene.seed,
            ..self.spec.scene.render.clone()
        }
    }

    /// Largest extent of the true mesh's bounding box.
    pub fn object_size(&self) -> f64 {
        self.mesh
            .bounds()
            .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
            .unwrap_or(0.0)
    }

    /// Writes the artefact folder (layout in the module docs): renders and writes the photos
    /// in bounded memory, calling `on_photo(view index)` after each one (from worker threads),
    /// then the HSI capture and the truth.
    pub fn write_artefact(
        &self,
        dir: &Path,
        on_photo: &(dyn Fn(usize) + Sync),
    ) -> Result<WrittenArtefact, SynthError> {
        let name = &self.spec.name;
        let images = dir.join("images");
        let capture = dir.join("hsi").join("capture");
        let results = dir.join("hsi").join("results");
        let metadata = dir.join("hsi").join("metadata");
        let truth = dir.join("truth");
        for d in [&images, &capture, &results, &metadata, &truth] {
            create_dir(d)?;
        }
        let caster = RayCaster::new(&self.mesh)?;
        let renderer = Renderer::new(&caster, &self.mesh, Some(&self.region_labels))?;
        let silhouettes = write_photos(
            &renderer,
            &self.views,
            &self.render_options(),
            &self.spec.photos,
            &images,
            on_photo,
        )?;
        drop(renderer);
        let hsi = &self.hsi;
        let (ss, ls, bs) = (hsi.samples() as usize, hsi.lines() as usize, hsi.bands());
        let refs = self.spec.hsi.reference_lines as usize;
        let header = |lines: usize, data_type: u8, what: &str| {
            envi_header(ss, lines, bs, data_type, &hsi.wavelengths, what)
        };
        let u16_bil = |cube: &[u16], lines: usize| {
            bil_bytes(cube, lines, ss, bs, |v: &u16, out: &mut Vec<u8>| {
                out.extend_from_slice(&v.to_le_bytes())
            })
        };
        let f32_bil = |cube: &[f32], lines: usize| {
            bil_bytes(cube, lines, ss, bs, |v: &f32, out: &mut Vec<u8>| {
                out.extend_from_slice(&v.to_le_bytes())
            })
        };
        for (stem, cube, lines, what) in [
            (name.clone(), &hsi.raw, ls, "raw"),
            (format!("DARKREF_{name}"), &hsi.dark, refs, "dark reference"),
            (
                format!("WHITEREF_{name}"),
                &hsi.white,
                refs,
                "white reference",
            ),
        ] {
            write_atomic(&capture.join(format!("{stem}.raw")), &u16_bil(cube, lines))?;
            write_atomic(
                &capture.join(format!("{stem}.hdr")),
                header(lines, 12, what).as_bytes(),
            )?;
        }
        let stem = format!("REFLECTANCE_{name}");
        write_atomic(
            &results.join(format!("{stem}.dat")),
            &f32_bil(&hsi.reflectance, ls),
        )?;
        write_atomic(
            &results.join(format!("{stem}.hdr")),
            header(ls, 4, "reflectance").as_bytes(),
        )?;
        write_png(
            &results.join(format!("RGBVIEWFINDER_{name}.png")),
            hsi.viewfinder.clone().into(),
        )?;
        // The true artefact mask, in the truth folder: `sherd run` makes its own from the mesh
        // (copy it to hsi/mask.png to supply it). datacube_angle is 0, so viewfinder and cube
        // orientation agree.
        let mask = image::GrayImage::from_fn(hsi.samples(), hsi.lines(), |x, y| {
            let inside = hsi.labels.get_pixel(x, y)[0] != crate::render::BACKGROUND_LABEL;
            image::Luma([if inside { 255 } else { 0 }])
        });
        write_png(&truth.join("hsi_mask.png"), mask.into())?;
        write_atomic(
            &metadata.join(format!("{name}.xml")),
            metadata_xml(name, ss, ls, bs).as_bytes(),
        )?;
        self.write_truth(&truth)?;
        Ok(WrittenArtefact {
            dir: dir.to_path_buf(),
            photos: self.views.iter().map(|v| images.join(&v.name)).collect(),
            silhouettes,
        })
    }

    fn write_truth(&self, truth: &Path) -> Result<(), SynthError> {
        let photos: Vec<(String, &Camera, Rigid3)> = self
            .views
            .iter()
            .map(|v| (v.name.clone(), &v.camera, v.cam_from_world))
            .collect();
        write_colmap_text(&truth.join("sparse"), &photos)?;
        let hsi_view = &self.hsi.view;
        write_colmap_text(
            &truth.join("hsi_camera"),
            &[(
                format!("{}.png", hsi_view.name),
                &hsi_view.camera,
                hsi_view.cam_from_world,
            )],
        )?;
        sherd_raster::io::write_mesh(truth.join("mesh.ply"), &self.mesh)?;
        let r = &self.region_labels;
        let regions = image::GrayImage::from_raw(r.width, r.height, r.labels.clone())
            .ok_or_else(|| SynthError::InvalidSpec("region map size mismatch".into()))?;
        write_png(&truth.join("texture_regions.png"), regions.into())?;
        write_png(
            &truth.join("hsi_labels.png"),
            self.hsi.labels.clone().into(),
        )?;
        let range = |r: &std::ops::Range<usize>| serde_json::json!([r.start, r.end]);
        let json = serde_json::json!({
            "name": self.spec.name,
            "object_size": self.object_size(),
            "num_regions": self.region_labels.num_regions,
            "materials": MATERIALS[..=(self.region_labels.num_regions as usize).min(MATERIALS.len() - 1)],
            "num_photos": self.views.len(),
            "photo_format": match self.spec.photos.format {
                PhotoFormat::Png => "png".to_string(),
                PhotoFormat::Jpeg { quality } => format!("jpeg q{quality}"),
            },
            "render_scale": self.spec.photos.render_scale,
            "hsi": {
                "samples": self.hsi.samples(),
                "lines": self.hsi.lines(),
                "bands": self.hsi.bands(),
                "datacube_angle": 0,
                "label_image": "hsi_labels.png (0 = body, 255 = background)",
            },
            "mesh_faces": self.parts.as_ref().map(|p| serde_json::json!({
                "outer": range(&p.outer), "inner": range(&p.inner), "rim": range(&p.rim),
            })),
        });
        let bytes = serde_json::to_vec_pretty(&json)
            .map_err(|e| SynthError::InvalidSpec(format!("cannot encode artefact.json: {e}")))?;
        write_atomic(&truth.join("artefact.json"), &bytes)?;
        Ok(())
    }
}

/// What [`SyntheticArtefact::write_artefact`] wrote.
#[derive(Debug, Clone)]
pub struct WrittenArtefact {
    /// The artefact's folder.
    pub dir: PathBuf,
    /// The photo files, in view order.
    pub photos: Vec<PathBuf>,
    /// Each view's object pixels (the per-view truth the checks need), in view order.
    pub silhouettes: Vec<Silhouette>,
}

fn create_dir(d: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(d).map_err(|e| {
        SynthError::Raster(RasterError::Io {
            path: d.display().to_string(),
            source: e,
        })
    })
}

fn write_png(path: &Path, img: image::DynamicImage) -> Result<(), SynthError> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| RasterError::File {
            path: path.display().to_string(),
            message: format!("cannot encode PNG: {e}"),
        })?;
    write_atomic(path, bytes.get_ref())?;
    Ok(())
}

/// BIP (line, sample, band) values to BIL bytes (line, band, sample).
fn bil_bytes<T>(
    bip: &[T],
    lines: usize,
    samples: usize,
    bands: usize,
    mut encode: impl FnMut(&T, &mut Vec<u8>),
) -> Vec<u8> {
    let mut out = Vec::with_capacity(std::mem::size_of_val(bip));
    for l in 0..lines {
        for b in 0..bands {
            for s in 0..samples {
                encode(&bip[(l * samples + s) * bands + b], &mut out);
            }
        }
    }
    out
}

/// An ENVI header as the Specim IQ writes one (the keys readers use).
fn envi_header(
    samples: usize,
    lines: usize,
    bands: usize,
    data_type: u8,
    wavelengths: &[f64],
    what: &str,
) -> String {
    // 1-based bands nearest the Specim IQ's RGB visualisation wavelengths.
    let nearest = |nm: f64| {
        wavelengths
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - nm).abs().total_cmp(&(b.1 - nm).abs()))
            .map_or(1, |(i, _)| i + 1)
    };
    let wl: Vec<String> = wavelengths.iter().map(|w| format!("{w:.2}")).collect();
    format!(
        "ENVI\ndescription = {{sherd synthetic Specim IQ-like {what}}}\nsamples = {samples}\n\
         lines = {lines}\nbands = {bands}\nheader offset = 0\nfile type = ENVI Standard\n\
         data type = {data_type}\ninterleave = bil\nbyte order = 0\n\
         default bands = {{{}, {}, {}}}\nwavelength units = Nanometers\nwavelength = {{{}}}\n",
        nearest(598.60),
        nearest(548.55),
        nearest(449.35),
        wl.join(", ")
    )
}

fn metadata_xml(name: &str, samples: usize, lines: usize, bands: usize) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<properties>\n  <key field=\"name\">{name}</key>\n  \
         <key field=\"camera\">sherd synthetic Specim IQ</key>\n  <key field=\"samples\">{samples}</key>\n  \
         <key field=\"lines\">{lines}</key>\n  <key field=\"bands\">{bands}</key>\n  \
         <key field=\"datacube_angle\">0</key>\n</properties>\n"
    )
}

/// A COLMAP text model (cameras.txt, images.txt, empty points3D.txt); images with equal
/// cameras share one.
fn write_colmap_text(dir: &Path, images: &[(String, &Camera, Rigid3)]) -> Result<(), SynthError> {
    create_dir(dir)?;
    let mut cameras: Vec<&Camera> = Vec::new();
    let mut image_lines = String::new();
    for (i, (name, camera, pose)) in images.iter().enumerate() {
        let id = match cameras.iter().position(|c| *c == *camera) {
            Some(k) => k + 1,
            None => {
                cameras.push(camera);
                cameras.len()
            }
        };
        let (q, t) = (pose.rotation, pose.translation);
        image_lines.push_str(&format!(
            "{} {} {} {} {} {} {} {} {id} {name}\n\n",
            i + 1,
            q.w,
            q.i,
            q.j,
            q.k,
            t.x,
            t.y,
            t.z
        ));
    }
    let mut cams = format!(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: {}\n",
        cameras.len()
    );
    for (k, c) in cameras.iter().enumerate() {
        let params: Vec<String> = c.params.iter().map(|p| p.to_string()).collect();
        cams.push_str(&format!(
            "{} {} {} {} {}\n",
            k + 1,
            c.model.name(),
            c.width,
            c.height,
            params.join(" ")
        ));
    }
    let imgs = format!(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: {}, mean observations per image: 0\n{image_lines}",
        images.len()
    );
    let points = "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n# Number of points: 0, mean track length: 0\n";
    write_atomic(&dir.join("cameras.txt"), cams.as_bytes())?;
    write_atomic(&dir.join("images.txt"), imgs.as_bytes())?;
    write_atomic(&dir.join("points3D.txt"), points.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SyntheticScene;

    fn tiny_spec() -> ArtefactSpec {
        let mut spec = ArtefactSpec::d53_default(3);
        spec.scene = SceneSpec::tiny();
        spec.scene.seed = 3;
        spec.hsi.samples = 32;
        spec.hsi.lines = 32;
        spec.hsi.bands = 8;
        spec
    }

    #[test]
    fn streamed_photos_are_the_scene_images() {
        let spec = tiny_spec();
        let artefact = SyntheticArtefact::generate(&spec).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let count = std::sync::atomic::AtomicUsize::new(0);
        let written = artefact
            .write_artefact(dir.path(), &|_| {
                count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            })
            .unwrap();
        assert_eq!(count.into_inner(), artefact.views.len());
        // The in-memory scene renders the same pixels and silhouettes (bit for bit).
        let scene = SyntheticScene::generate(&spec.scene).unwrap();
        assert_eq!(written.photos.len(), scene.images.len());
        for (i, path) in written.photos.iter().enumerate() {
            let back = image::open(path).unwrap().into_rgb8();
            assert_eq!(back, scene.images[i], "{}", path.display());
            let (w, h) = scene.images[i].dimensions();
            let s = Silhouette::from_faces(w, h, &scene.face_buffers[i]);
            assert_eq!(written.silhouettes[i], s);
            assert!(s.area() > 0);
        }
        assert!(dir.path().join("truth/sparse/images.txt").exists());
        assert!(dir.path().join("truth/hsi_mask.png").exists());
        assert!(!dir.path().join("hsi/mask.png").exists());
    }

    #[test]
    fn half_size_jpeg_capture_has_exif_and_matching_silhouettes() {
        let mut spec = tiny_spec();
        spec.photos = PhotoOptions {
            format: PhotoFormat::Jpeg { quality: 90 },
            render_scale: 2,
            in_flight: 2,
            ..PhotoOptions::default()
        };
        let artefact = SyntheticArtefact::generate(&spec).unwrap();
        assert!(artefact.views.iter().all(|v| v.name.ends_with(".jpg")));
        let dir = tempfile::tempdir().unwrap();
        let written = artefact.write_artefact(dir.path(), &|_| {}).unwrap();
        let scene = SyntheticScene::generate(&spec.scene).unwrap();
        for (i, path) in written.photos.iter().enumerate() {
            let back = image::open(path).unwrap().into_rgb8();
            assert_eq!(back.dimensions(), (160, 120));
            // The half-size silhouette agrees with the full-size one but for its 2 px edge.
            let (w, h) = back.dimensions();
            let full = Silhouette::from_faces(w, h, &scene.face_buffers[i]);
            let s = &written.silhouettes[i];
            let mut differ = 0;
            for r in 0..h as i64 {
                for c in 0..w as i64 {
                    if s.is_object(c, r) != full.is_object(c, r) {
                        differ += 1;
                        assert!(full.near_background(c, r, 2) || !full.is_object(c, r));
                    }
                }
            }
            assert!(
                (differ as f64) < 0.05 * full.area() as f64 + 20.0,
                "{differ}"
            );
            // Mean colour close to the full-size render's (JPEG and upsampling).
            let mean = |img: &image::RgbImage| {
                img.as_raw().iter().map(|&v| v as f64).sum::<f64>() / img.as_raw().len() as f64
            };
            assert!((mean(&back) - mean(&scene.images[i])).abs() < 3.0);
        }
        let bytes = std::fs::read(&written.photos[0]).unwrap();
        let exif = exif::Reader::new()
            .read_from_container(&mut std::io::Cursor::new(&bytes))
            .unwrap();
        assert!(exif
            .get_field(exif::Tag::FocalLength, exif::In::PRIMARY)
            .is_some());
    }
}
