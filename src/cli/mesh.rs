//! `sherd mesh`: screened Poisson surface of an oriented point cloud.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use sherd_mvs::mesh::{estimate_normals, reconstruct_surface_with_report, MeshOptions, Trim};

#[derive(Args)]
pub struct MeshArgs {
    /// Input PLY cloud (xyz, normals; colours and view lists are used when present).
    #[arg(long)]
    pub input: PathBuf,
    /// Output mesh: .ply (binary), .obj or .glb.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Grid of 2^DEPTH cells along the longest side of the padded bounding box.
    #[arg(long, default_value_t = 8)]
    pub depth: u32,
    /// Screening weight (PoissonRecon's --pointWeight).
    #[arg(long, default_value_t = 4.0, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub point_weight: f64,
    /// Drop faces farther than this many grid cells from the nearest input point, or `none`.
    #[arg(long, default_value = "2", allow_hyphen_values = true)]
    pub trim: String,
    /// ... unless within this many local sample spacings of them (0: the cells alone).
    #[arg(long, default_value_t = 2.0, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub trim_spacings: f64,
    /// Drop components with fewer faces than this share of the largest one's (0: keep all).
    #[arg(long, default_value_t = 0.05, value_parser = super::num::unit, allow_hyphen_values = true)]
    pub min_component_share: f64,
    /// Keep only the N largest connected components.
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub keep_components: Option<usize>,
    /// Drop connected components with fewer faces.
    #[arg(long, default_value_t = 0)]
    pub min_component_faces: usize,
    /// Clouds without normals: estimate them from this many neighbours (oriented towards the
    /// cameras of --model when given, else away from the centroid).
    #[arg(long, default_value_t = 16, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub normal_neighbours: usize,
    /// COLMAP model whose camera centres orient estimated normals (view lists index its images).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_trim(text: &str) -> anyhow::Result<Trim> {
    if text.eq_ignore_ascii_case("none") {
        return Ok(Trim::None);
    }
    let max_cells: f64 = text
        .parse()
        .with_context(|| format!("--trim {text}: expected a number of cells or 'none'"))?;
    if !(max_cells.is_finite() && max_cells > 0.0) {
        anyhow::bail!("--trim {text}: expected a number of cells > 0 or 'none'");
    }
    Ok(Trim::Distance { max_cells })
}

pub fn run_mesh(args: MeshArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let options = MeshOptions {
        depth: args.depth,
        point_weight: args.point_weight,
        trim: parse_trim(&args.trim)?,
        keep_largest_components: args.keep_components,
        min_component_faces: args.min_component_faces,
        trim_spacings: args.trim_spacings,
        min_component_share: args.min_component_share,
        ..MeshOptions::default()
    };
    options.validate()?;
    let pool = {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = args.threads {
            builder = builder.num_threads(n);
        }
        builder.build().context("creating the thread pool")?
    };
    let mut cloud = sherd_raster::io::ply::read_point_cloud(&args.input)?;
    // Read whenever given, even if the cloud has normals: a model the user named that cannot be
    // read is an error, not silently unused.
    let centres: Vec<nalgebra::Vector3<f64>> = match &args.model {
        Some(dir) => sherd_mvs::read_scene(dir)
            .with_context(|| format!("--model {}", dir.display()))?
            .views
            .iter()
            .map(|v| v.centre_in_world())
            .collect(),
        None => Vec::new(),
    };
    let mut estimated = false;
    if cloud.normals.len() != cloud.len() {
        pool.install(|| estimate_normals(&mut cloud, args.normal_neighbours, &centres))
            .with_context(|| format!("estimating normals of {}", args.input.display()))?;
        estimated = true;
    }
    let (mesh, report) = pool
        .install(|| reconstruct_surface_with_report(&cloud, &options))
        .with_context(|| format!("meshing {}", args.input.display()))?;
    if mesh.num_faces() == 0 {
        anyhow::bail!(
            "{}: the surface is empty after trimming (try --trim none or a larger value)",
            args.input.display()
        );
    }
    if let Some(parent) = args.output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    sherd_raster::io::write_mesh(&args.output, &mesh)?;
    let seconds = start.elapsed().as_secs_f64();
    if args.json {
        let summary = serde_json::json!({
            "points": cloud.len(),
            "normals_estimated": estimated,
            "vertices": mesh.num_vertices(),
            "faces": mesh.num_faces(),
            "faces_before_trim": report.faces_extracted,
            "grid": report.grid_dims,
            "cell_size": report.cell_size,
            "cycles": report.cycles,
            "relative_residual": report.relative_residual,
            "seconds": seconds,
            "seconds_assemble_solve_extract_clean": report.seconds,
            "output": args.output.display().to_string(),
        });
        println!("{summary}");
    } else {
        println!(
            "{} points -> {} vertices, {} faces ({} before trimming) on a {:?} grid (cell {:.4}), \
             {} CG iterations, residual {:.1e}, in {seconds:.1} s -> {}",
            cloud.len(),
            mesh.num_vertices(),
            mesh.num_faces(),
            report.faces_extracted,
            report.grid_dims,
            report.cell_size,
            report.cycles,
            report.relative_residual,
            args.output.display()
        );
    }
    Ok(())
}
