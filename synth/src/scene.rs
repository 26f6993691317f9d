//! Whole synthetic scenes: a textured shape with painted regions, turntable cameras, rendered
//! images and per-view ground truth, all deterministic from the spec (seed included).

use image::{GrayImage, RgbImage};
use nalgebra::Vector3;
use std::path::Path;

use sherd_raster::io::{write_glb, GlbOptions};
use sherd_raster::raycast::{write_atomic, RayCaster};
use sherd_raster::{Mesh, RasterError};

use crate::cameras::{turntable_views, CameraSpec, SynthView, TurntableSpec};
use crate::render::{RenderOptions, Renderer};
use crate::shapes::{box_mesh, shell, uv_sphere, ShellSpec};
use crate::texture::{paint_regions_in, procedural_texture, RegionArea, RegionMap, TextureSpec};
use crate::SynthError;

/// The object on the turntable.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A UV sphere centred at the origin.
    Sphere {
        /// Radius (mesh units).
        radius: f64,
    },
    /// A gently curved potsherd ([`ShellSpec::sherd`]).
    Sherd,
    /// A deep, concave bowl fragment ([`ShellSpec::bowl_fragment`]).
    BowlFragment,
    /// A flat decorated slab ([`ShellSpec::flat_slab`]).
    FlatSlab,
    /// An axis-aligned box centred at the origin.
    Box {
        /// Side lengths (x, y, z).
        size: Vector3<f64>,
    },
    /// A custom shell piece.
    Shell(ShellSpec),
}

/// Everything that defines a scene. `seed` drives the shape's irregularities, the texture, the
/// regions and the noise (the seeds inside `texture` and `render` are ignored).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// The object.
    pub shape: Shape,
    /// Seed of the scene: shape, texture, regions and noise.
    pub seed: u64,
    /// The procedural texture (its seed is ignored).
    pub texture: TextureSpec,
    /// Number of painted regions (labels 1..=n), 0 for none.
    pub num_regions: u8,
    /// Where on the texture the regions are painted.
    pub region_area: RegionArea,
    /// The camera rings.
    pub turntable: TurntableSpec,
    /// How the views are rendered (its seed is ignored).
    pub render: RenderOptions,
}

impl SceneSpec {
    /// D5.3's capture: a sherd, 8 elevations x 24 azimuths over +-45 degrees, 640 x 480 PINHOLE.
    pub fn turntable_default() -> Self {
        Self {
            shape: Shape::Sherd,
            seed: 1,
            texture: TextureSpec::default(),
            num_regions: 4,
            region_area: RegionArea::default(),
            turntable: TurntableSpec::default(),
            render: RenderOptions::default(),
        }
    }

    /// One ring of 24 views at 640 x 480 (elevation 20 degrees).
    pub fn ring24() -> Self {
        let mut s = Self::turntable_default();
        s.turntable.elevations = 1;
        s.turntable.min_elevation_deg = 20.0;
        s.turntable.max_elevation_deg = 20.0;
        s
    }

    /// A small, fast scene for tests: 2 elevations x 6 azimuths at 160 x 120, 256 px texture.
    pub fn tiny() -> Self {
        let mut s = Self::turntable_default();
        s.turntable.elevations = 2;
        s.turntable.azimuths = 6;
        s.turntable.min_elevation_deg = -30.0;
        s.turntable.max_elevation_deg = 30.0;
        s.turntable.camera = CameraSpec {
            width: 160,
            height: 120,
            focal_px: 80.0 / 25f64.to_radians().tan(),
            ..CameraSpec::default()
        };
        s.texture.width = 256;
        s.texture.height = 256;
        s.texture.blobs = 60;
        s.texture.strokes = 60;
        s
    }

    /// The textured mesh and its texel region labels.
    pub fn textured_mesh(&self) -> Result<(Mesh, RegionMap), SynthError> {
        let mut mesh = match &self.shape {
            Shape::Sphere { radius } => uv_sphere(*radius, 48, 96),
            Shape::Sherd => shell(&ShellSpec::sherd(self.seed)),
            Shape::BowlFragment => shell(&ShellSpec::bowl_fragment(self.seed)),
            Shape::FlatSlab => shell(&ShellSpec::flat_slab(self.seed)),
            Shape::Box { size } => box_mesh(*size),
            Shape::Shell(spec) => shell(spec),
        };
        mesh.validate()?;
        let mut texture = procedural_texture(&TextureSpec {
            seed: self.seed,
            ..self.texture.clone()
        });
        let regions =
            paint_regions_in(&mut texture, self.num_regions, self.seed, &self.region_area);
        mesh.texture = Some(texture);
        Ok((mesh, regions))
    }
}

/// A generated scene. `images[i]`, `view_labels[i]` and `face_buffers[i]` belong to `views[i]`.
#[derive(Debug, Clone)]
pub struct SyntheticScene {
    /// The textured mesh (the truth).
    pub mesh: Mesh,
    /// The cameras, in turntable order.
    pub views: Vec<SynthView>,
    /// The rendered images.
    pub images: Vec<RgbImage>,
    /// Region label per texel of `mesh.texture`.
    pub region_labels: RegionMap,
    /// Region label per pixel (255 = background).
    pub view_labels: Vec<GrayImage>,
    /// Face per pixel (`u32::MAX` = background), row-major.
    pub face_buffers: Vec<Vec<u32>>,
}

impl SyntheticScene {
    /// Builds the textured mesh and renders every view with its truth.
    pub fn generate(spec: &SceneSpec) -> Result<Self, SynthError> {
        let (mesh, region_labels) = spec.textured_mesh()?;
        let views = turntable_views(&spec.turntable)?;
        let caster = RayCaster::new(&mesh)?;
        let renderer = Renderer::new(&caster, &mesh, Some(&region_labels))?;
        let options = RenderOptions {
            seed: spec.seed,
            ..spec.render.clone()
        };
        let mut images = Vec::with_capacity(views.len());
        let mut view_labels = Vec::with_capacity(views.len());
        let mut face_buffers = Vec::with_capacity(views.len());
        for (i, view) in views.iter().enumerate() {
            let r = renderer.render(view, &options, i as u64)?;
            images.push(r.image);
            view_labels.push(r.labels);
            face_buffers.push(r.faces);
        }
        Ok(Self {
            mesh,
            views,
            images,
            region_labels,
            view_labels,
            face_buffers,
        })
    }

    /// Writes the scene under `dir`: `images/NAME.png`, `labels/NAME.png` (region label per
    /// pixel, 255 = background), `mesh.glb` (textured), `texture_regions.png` (label per texel)
    /// and `cameras.json` (per view: name, COLMAP model and parameters, `cam_from_world` as
    /// quaternion w x y z and translation). Every file is written to a temporary name and renamed.
    pub fn write_to_dir(&self, dir: &Path) -> Result<(), SynthError> {
        let io = |path: &Path, e: std::io::Error| RasterError::Io {
            path: path.display().to_string(),
            source: e,
        };
        for sub in ["images", "labels"] {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        }
        let png = |path: &Path, img: image::DynamicImage| -> Result<(), SynthError> {
            let mut bytes = std::io::Cursor::new(Vec::new());
            img.write_to(&mut bytes, image::ImageFormat::Png)
                .map_err(|e| RasterError::File {
                    path: path.display().to_string(),
                    message: format!("cannot encode PNG: {e}"),
                })?;
            write_atomic(path, bytes.get_ref())?;
            Ok(())
        };
        let mut cameras = Vec::with_capacity(self.views.len());
        for ((view, img), labels) in self.views.iter().zip(&self.images).zip(&self.view_labels) {
            png(&dir.join("images").join(&view.name), img.clone().into())?;
            png(&dir.join("labels").join(&view.name), labels.clone().into())?;
            let q = view.cam_from_world.rotation;
            let t = view.cam_from_world.translation;
            cameras.push(serde_json::json!({
                "name": view.name,
                "model": view.camera.model.name(),
                "width": view.camera.width,
                "height": view.camera.height,
                "params": view.camera.params,
                "cam_from_world": {"qvec": [q.w, q.i, q.j, q.k], "tvec": [t.x, t.y, t.z]},
            }));
        }
        let r = &self.region_labels;
        let regions =
            GrayImage::from_raw(r.width, r.height, r.labels.clone()).ok_or_else(|| {
                SynthError::InvalidSpec("region map size does not match its labels".into())
            })?;
        png(&dir.join("texture_regions.png"), regions.into())?;
        write_glb(dir.join("mesh.glb"), &self.mesh, &GlbOptions::default())?;
        let json = serde_json::to_vec_pretty(&serde_json::json!({ "views": cameras }))
            .map_err(|e| SynthError::InvalidSpec(format!("cannot encode cameras.json: {e}")))?;
        write_atomic(&dir.join("cameras.json"), &json)?;
        Ok(())
    }
}
