//! `sherd raster` subcommands: depth maps, masks and face buffers of a mesh seen by cameras.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use clap::{Args, Subcommand};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use sherd_raster::raycast::{PerspectiveView, RayCaster};
use sherd_raster::{Camera, CameraModelId, Rigid3};

#[derive(Subcommand)]
pub enum RasterCommand {
    /// Camera-frame depth per pixel: NAME.depth.npy (f32) and NAME.depth.png (16-bit).
    Depth(RasterArgs),
    /// Binary mask of the mesh per image: NAME.mask.png (0/255).
    Mask(RasterArgs),
    /// Face id per pixel: NAME.faces.npy (int32, -1 = none), NAME.bary.npy (f32 u, v) and
    /// NAME.faces.png (id + 1 as 24-bit RGB).
    Facebuffer(RasterArgs),
}

#[derive(Args)]
pub struct RasterArgs {
    /// Mesh file (.ply, .obj, .gltf, .glb), in the frame of the cameras.
    #[arg(long)]
    pub mesh: PathBuf,
    /// COLMAP model folder (text or binary) whose registered images are rendered.
    #[arg(long, required_unless_present = "camera_json")]
    pub model: Option<PathBuf>,
    /// Only these images of the model (repeatable).
    #[arg(long = "image")]
    pub images: Vec<String>,
    /// Cameras as JSON instead of a model: one object or a list of
    /// {name?, model, width, height, params, cam_from_world: {rotation_wxyz, translation}}.
    #[arg(long, conflicts_with = "model")]
    pub camera_json: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Grow masks by a disk of this many pixels.
    #[arg(long, default_value_t = 0)]
    pub dilate: u32,
    /// Render at this fraction of the camera resolution (COLMAP's Camera::Rescale).
    #[arg(long, default_value_t = 1.0, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub scale: f64,
    /// Depth PNG value per model unit (1000: millimetres for a model in metres).
    #[arg(long, default_value_t = 1000.0, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub depth_png_scale: f64,
}

/// A camera to render, with the stem of its output files.
struct Shot {
    name: String,
    camera: Camera,
    cam_from_world: Rigid3,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonPose {
    rotation_wxyz: [f64; 4],
    translation: [f64; 3],
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonCamera {
    name: Option<String>,
    model: String,
    width: u32,
    height: u32,
    params: Vec<f64>,
    cam_from_world: JsonPose,
}

fn shots_from_json(path: &Path) -> anyhow::Result<Vec<Shot>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    // One object or a list of them. Parsed in two steps, not as an untagged enum, so that a
    // wrong field is reported as such ("camera 1: unknown field `widht`, expected ...")
    // instead of serde's "did not match any variant".
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let one = |i: usize, v: serde_json::Value| {
        serde_json::from_value::<JsonCamera>(v).with_context(|| {
            format!(
                "{}: camera {i}: expected {{name?, model, width, height, params, \
                 cam_from_world: {{rotation_wxyz, translation}}}}",
                path.display()
            )
        })
    };
    let list = match value {
        serde_json::Value::Array(items) => items
            .into_iter()
            .enumerate()
            .map(|(i, v)| one(i, v))
            .collect::<anyhow::Result<Vec<_>>>()?,
        v @ serde_json::Value::Object(_) => vec![one(0, v)?],
        _ => bail!(
            "{}: expected a camera object or a list of them",
            path.display()
        ),
    };
    if list.is_empty() {
        bail!("{}: an empty list of cameras", path.display());
    }
    list.into_iter()
        .enumerate()
        .map(|(i, c)| {
            let model = CameraModelId::from_name(&c.model).with_context(|| {
                format!("{}: camera {i}: unknown model {}", path.display(), c.model)
            })?;
            let camera = Camera::new(model, c.width, c.height, c.params)
                .with_context(|| format!("{}: camera {i}", path.display()))?;
            let [w, x, y, z] = c.cam_from_world.rotation_wxyz;
            let q = Quaternion::new(w, x, y, z);
            if !q.coords.iter().all(|c| c.is_finite()) || q.norm() == 0.0 {
                bail!(
                    "{}: camera {i}: rotation quaternion is zero or not finite",
                    path.display()
                );
            }
            let [tx, ty, tz] = c.cam_from_world.translation;
            Ok(Shot {
                name: c.name.unwrap_or_else(|| format!("camera{i:04}")),
                camera,
                cam_from_world: Rigid3 {
                    rotation: UnitQuaternion::from_quaternion(q),
                    translation: Vector3::new(tx, ty, tz),
                },
            })
        })
        .collect()
}

fn shots_from_model(dir: &Path, only: &[String]) -> anyhow::Result<Vec<Shot>> {
    let model = sherd_sfm::model::read_model(dir)
        .with_context(|| format!("cannot read COLMAP model {}", dir.display()))?;
    for name in only {
        if model.image_by_name(name).is_none() {
            bail!("{}: no image named {name}", dir.display());
        }
    }
    let mut shots = Vec::new();
    for image in model.registered_images() {
        if !only.is_empty() && !only.contains(&image.name) {
            continue;
        }
        let camera = model
            .camera_of(image)
            .with_context(|| format!("{}: image {} has no camera", dir.display(), image.name))?;
        shots.push(Shot {
            name: image.name.clone(),
            camera: camera.clone(),
            cam_from_world: image.cam_from_world,
        });
    }
    if shots.is_empty() {
        bail!("{}: no registered images to render", dir.display());
    }
    Ok(shots)
}

/// Output file stem: the image name without its extension, path separators flattened.
fn stem(name: &str) -> String {
    let base = Path::new(name)
        .with_extension("")
        .to_string_lossy()
        .replace(['/', '\\'], "_");
    if base.is_empty() {
        "image".into()
    } else {
        base
    }
}

pub fn run(cmd: RasterCommand) -> anyhow::Result<()> {
    let (kind, args) = match cmd {
        RasterCommand::Depth(a) => ("depth", a),
        RasterCommand::Mask(a) => ("mask", a),
        RasterCommand::Facebuffer(a) => ("facebuffer", a),
    };
    let shots = match (&args.model, &args.camera_json) {
        (Some(dir), _) => shots_from_model(dir, &args.images)?,
        (None, Some(json)) => shots_from_json(json)?,
        (None, None) => bail!("give --model DIR or --camera-json FILE"),
    };
    let mesh = sherd_raster::io::read_mesh(&args.mesh)
        .with_context(|| format!("cannot read mesh {}", args.mesh.display()))?;
    let caster = RayCaster::new(&mesh).with_context(|| format!("mesh {}", args.mesh.display()))?;
    tracing::info!(
        "BVH over {} faces built in {:.2?}",
        caster.num_indexed_faces(),
        caster.build_time()
    );
    // Every buffer of every view, or none: staged, moved into place at the end.
    let staged = sherd_io::StagedDir::create(&args.output)?;
    let bar = super::progress(shots.len() as u64, kind);
    let written = (|| -> anyhow::Result<()> {
        for shot in &shots {
            let camera = if args.scale == 1.0 {
                shot.camera.clone()
            } else {
                shot.camera
                    .rescaled(args.scale, args.scale)
                    .with_context(|| format!("--scale {}: camera of {}", args.scale, shot.name))?
            };
            let view = PerspectiveView::new(&camera, shot.cam_from_world)
                .with_context(|| format!("camera of {}", shot.name))?;
            let out = |suffix: &str| staged.path().join(format!("{}.{suffix}", stem(&shot.name)));
            match kind {
                "depth" => {
                    let depth = caster.depth_buffer(&view);
                    depth.write_npy(&out("depth.npy"))?;
                    depth.write_png16(&out("depth.png"), args.depth_png_scale)?;
                }
                "mask" => caster
                    .mask(&view, args.dilate)
                    .write_png(&out("mask.png"))?,
                _ => {
                    let faces = caster.face_buffer(&view);
                    faces.write_face_npy(&out("faces.npy"))?;
                    faces.write_barycentric_npy(&out("bary.npy"))?;
                    faces.write_face_png(&out("faces.png"))?;
                }
            }
            bar.inc(1);
        }
        Ok(())
    })();
    written.map_err(|e| anyhow::anyhow!(staged.named(&format!("{e:#}"))))?;
    staged.commit()?;
    bar.finish_and_clear();
    println!(
        "{kind}: {} image(s) written to {}",
        shots.len(),
        args.output.display()
    );
    Ok(())
}
