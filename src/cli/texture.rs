//! `sherd texture`: a textured GLB (or OBJ + MTL + PNG) of a mesh from the model's photos.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use sherd_mvs::texture::{texture_mesh_from, TextureOptions};

#[derive(Args)]
pub struct TextureArgs {
    /// Mesh to texture (.ply, .obj, .gltf or .glb), in the model's frame.
    #[arg(long)]
    pub mesh: PathBuf,
    /// COLMAP model folder (undistorted PINHOLE model, text or binary).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output: .glb (embedded PNG, or JPEG with --jpeg-quality) or .obj (with .mtl and .png).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Images at 1/2^LEVEL of their size (OpenMVS default 0).
    #[arg(long, default_value_t = 0)]
    pub resolution_level: u32,
    /// Largest atlas side in texels; a larger atlas is scaled down.
    #[arg(long, default_value_t = 8192)]
    pub max_texture_size: u32,
    /// Potts weight of view changes between adjacent faces (larger: fewer seams).
    #[arg(long, default_value_t = 0.5, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub smoothness: f64,
    /// Turn global seam levelling off.
    #[arg(long)]
    pub no_seam_levelling: bool,
    /// Gutter around each chart, in texels.
    #[arg(long, default_value_t = 4)]
    pub padding: u32,
    /// Embed the texture as JPEG of this quality (1-100) instead of PNG (GLB only).
    #[arg(long)]
    pub jpeg_quality: Option<u8>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run_texture(args: TextureArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let options = TextureOptions {
        resolution_level: args.resolution_level,
        max_texture_size: args.max_texture_size,
        smoothness: args.smoothness,
        seam_levelling: !args.no_seam_levelling,
        padding: args.padding,
        ..TextureOptions::default()
    };
    options.validate()?;
    let extension = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if extension != "glb" && extension != "obj" {
        anyhow::bail!("{}: the output must be .glb or .obj", args.output.display());
    }
    if let Some(q) = args.jpeg_quality {
        if !(1..=100).contains(&q) || extension != "glb" {
            anyhow::bail!("--jpeg-quality takes 1..=100 and a .glb output");
        }
    }
    let pool = {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = args.threads {
            builder = builder.num_threads(n);
        }
        builder.build().context("creating the thread pool")?
    };
    let mesh = sherd_raster::io::read_mesh(&args.mesh)?;
    let scene = sherd_mvs::read_scene(&args.model)?;
    let (textured, report) = pool.install(|| -> anyhow::Result<_> {
        // One view per thread at a time: memory does not grow with the number of photos.
        let source = sherd_mvs::FolderImages::for_texture(&scene, &args.images, &options);
        Ok(texture_mesh_from(&mesh, &scene, &source, &options)?)
    })?;
    if extension == "glb" {
        let glb = sherd_raster::io::GlbOptions {
            texture_encoding: match args.jpeg_quality {
                Some(q) => sherd_raster::io::TextureEncoding::Jpeg(q),
                None => sherd_raster::io::TextureEncoding::Png,
            },
            ..Default::default()
        };
        sherd_raster::io::write_glb(&args.output, &textured, &glb)?;
    } else {
        sherd_raster::io::write_obj(&args.output, &textured)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    if args.json {
        let summary = serde_json::json!({
            "faces": textured.faces.len(),
            "vertices": textured.positions.len(),
            "charts": report.num_charts,
            "unseen_faces": report.unseen_faces,
            "atlas": [report.atlas_width, report.atlas_height],
            "texel_scale": report.texel_scale,
            "seam_rms_before": report.seam_rms_before,
            "seam_rms_after": report.seam_rms_after,
            "seconds": {
                "total": seconds,
                "visibility": report.visibility_time.as_secs_f64(),
                "labeling": report.labeling_time.as_secs_f64(),
                "levelling": report.levelling_time.as_secs_f64(),
                "bake": report.bake_time.as_secs_f64(),
            },
            "output": args.output.display().to_string(),
        });
        println!("{summary}");
    } else {
        println!(
            "{} faces in {} charts ({} unseen), atlas {}x{}, seams {:.1} -> {:.1} grey levels rms, {seconds:.1} s -> {}",
            textured.faces.len(),
            report.num_charts,
            report.unseen_faces,
            report.atlas_width,
            report.atlas_height,
            report.seam_rms_before,
            report.seam_rms_after,
            args.output.display()
        );
    }
    Ok(())
}
