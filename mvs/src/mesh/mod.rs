//! Surface reconstruction from an oriented point cloud: screened Poisson (Kazhdan & Hoppe 2013)
//! on a regular grid solved by multigrid, marching cubes at the mean indicator value of the
//! samples, trimming of the parts far from the samples (relative to the grid cell and to the
//! local sample spacing), connected components, vertex colours.
//!
//! Also [`estimate_normals`] for clouds without normals (sparse SfM points for coarse meshes).

mod grid;
mod iso;
mod multigrid;
mod normals;
mod post;
mod splat;

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use sherd_io::Control;
use sherd_raster::Mesh;

pub use normals::estimate_normals;

use crate::{MvsError, PointCloud};
use grid::Grid;
use multigrid::SolveOptions;

/// How to remove the parts of the Poisson surface that no sample supports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trim {
    /// Keep the whole (watertight) surface.
    None,
    /// Drop faces with a vertex farther from its nearest sample than the larger of `max_cells`
    /// grid cells and [`MeshOptions::trim_spacings`] local sample spacings (see there).
    Distance {
        /// Distance limit in grid cells.
        max_cells: f64,
    },
}

/// The local sample spacing is the distance to the k-th nearest sample with this k.
pub const SPACING_NEIGHBOURS: usize = 8;

/// Options of [`reconstruct_surface`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeshOptions {
    /// The grid has `2^depth` cells along the longest side of the padded bounding box. Default 8.
    pub depth: u32,
    /// Screening weight alpha (PoissonRecon's `--pointWeight`). Default 4.
    pub point_weight: f64,
    /// Padding of the bounding box on each side, as a share of its size. Default 0.1.
    pub padding: f64,
    /// Default: `Distance { max_cells: 2.0 }` with `trim_spacings` 2 (below).
    pub trim: Trim,
    /// Density-adaptive part of [`Trim::Distance`]: a vertex is also kept when it lies within
    /// this many local sample spacings of its nearest sample, the spacing there being the
    /// distance to the [`SPACING_NEIGHBOURS`]-th nearest sample (median over that sample's
    /// neighbours, so isolated outliers do not widen it). A fixed distance in grid cells cuts
    /// holes between the samples of sparsely sampled parts; the hole-filling caps of the
    /// Poisson surface still go, since they lie many spacings from any sample. 0: the fixed
    /// distance alone. Default 2 (temple_sparse_ring with ground-truth cameras at depth 8: the
    /// mesh covers 93.8 % of the temple's pixels in its 16 views, against 82.2 % with the fixed
    /// 2 cells alone; Sceaux: F against OpenMVS's mesh 0.864 / 0.934 at 0.02 / 0.05, against
    /// 0.869 / 0.937, where a fixed 4 cells gives 0.821 / 0.899).
    pub trim_spacings: f64,
    /// Keep only this many of the largest connected components (by face count). Default: all.
    pub keep_largest_components: Option<usize>,
    /// Drop components with fewer faces. Default 0 (see also `min_component_share`).
    pub min_component_faces: usize,
    /// Drop components with fewer faces than this share of the largest component's (the
    /// Poisson blobs around clusters of outliers, once trimming has cut them loose). Default
    /// 0.05 (temple: precision 80.6 -> 82.8 %, mesh area inside the box 96.1 -> 99.7 %; Sceaux:
    /// F 0.864 / 0.934 -> 0.876 / 0.943; 0.03 and 0.1 measure the same on both). 0: keep all.
    pub min_component_share: f64,
    /// Conjugate-gradient iterations (each preconditioned by a multigrid V-cycle) at most, and
    /// the relative residual that stops them. Defaults 30 and 1e-3 (on Sceaux, 1e-4 gives the
    /// same surface to 0.001 in F).
    pub max_cycles: usize,
    /// See `max_cycles`.
    pub tolerance: f64,
    /// Refuse grids of more nodes than this (the solver needs about 40 bytes per node: 0.4 GB
    /// for Sceaux at depth 8, about 3.4 GB at depth 9). Default 100 M.
    pub max_nodes: usize,
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self {
            depth: 8,
            point_weight: 4.0,
            padding: 0.1,
            trim: Trim::Distance { max_cells: 2.0 },
            trim_spacings: 2.0,
            keep_largest_components: None,
            min_component_faces: 0,
            min_component_share: 0.05,
            max_cycles: 30,
            tolerance: 1e-3,
            max_nodes: 100_000_000,
        }
    }
}

impl MeshOptions {
    /// Checks the ranges of the options (depth in 4..=11, padding in [0.05, 1], ...).
    pub fn validate(&self) -> Result<(), MvsError> {
        let bad = |m: String| Err(MvsError::InvalidOption(m));
        if !(4..=11).contains(&self.depth) {
            return bad(format!("mesh depth {} must be in 4..=11", self.depth));
        }
        if !(self.point_weight.is_finite() && self.point_weight >= 0.0) {
            return bad(format!("point weight {} must be >= 0", self.point_weight));
        }
        if !(self.padding.is_finite() && (0.05..=1.0).contains(&self.padding)) {
            return bad(format!("padding {} must be in [0.05, 1]", self.padding));
        }
        if let Trim::Distance { max_cells } = self.trim {
            if !(max_cells.is_finite() && max_cells > 0.0) {
                return bad(format!("trim distance {max_cells} cells must be > 0"));
            }
        }
        if !(self.trim_spacings.is_finite() && self.trim_spacings >= 0.0) {
            return bad(format!("trim spacings {} must be >= 0", self.trim_spacings));
        }
        if !(0.0..=1.0).contains(&self.min_component_share) {
            return bad(format!(
                "min component share {} must be in [0, 1]",
                self.min_component_share
            ));
        }
        if self.keep_largest_components == Some(0) {
            return bad("keep_largest_components must be at least 1".into());
        }
        if self.max_cycles == 0 || !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad("max_cycles must be >= 1 and tolerance > 0".into());
        }
        Ok(())
    }
}

/// What [`reconstruct_surface_with_report`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReport {
    /// Node counts of the grid and its cell size (scene units).
    pub grid_dims: [usize; 3],
    /// Grid cell size (scene units).
    pub cell_size: f64,
    /// Samples with a positive weight.
    pub samples_used: usize,
    /// Conjugate-gradient iterations, each preconditioned by one multigrid V-cycle.
    pub cycles: usize,
    /// Relative residual of the solve.
    pub relative_residual: f64,
    /// The iso-value of the extracted surface.
    pub iso_value: f64,
    /// Faces of the raw iso-surface, and after trimming and component filtering.
    pub faces_extracted: usize,
    /// Faces kept (see `faces_extracted`).
    pub faces_kept: usize,
    /// Seconds: system assembly, solve, extraction, clean-up.
    pub seconds: [f64; 4],
}

/// Screened Poisson surface of an oriented cloud (see the module docs). Vertex colours come from
/// the nearest sample when the cloud has colours; vertex normals from the faces.
pub fn reconstruct_surface(cloud: &PointCloud, options: &MeshOptions) -> Result<Mesh, MvsError> {
    reconstruct_surface_with_report(cloud, options).map(|(mesh, _)| mesh)
}

/// [`reconstruct_surface`] with sizes, convergence and timings.
pub fn reconstruct_surface_with_report(
    cloud: &PointCloud,
    options: &MeshOptions,
) -> Result<(Mesh, MeshReport), MvsError> {
    reconstruct_surface_controlled(cloud, options, &Control::default())
}

/// [`reconstruct_surface_with_report`] reporting ("mesh", step, done, total) to `control`
/// (steps "assemble", "solve" per CG cycle, "extract", "clean") and stopping with
/// [`MvsError::Cancelled`] once it is cancelled (checked between the steps and before each
/// cycle of the solve).
pub fn reconstruct_surface_controlled(
    cloud: &PointCloud,
    options: &MeshOptions,
    control: &Control,
) -> Result<(Mesh, MeshReport), MvsError> {
    options.validate()?;
    let (points, normals) = oriented_samples(cloud)?;
    control.check()?;
    control.progress("mesh", "assemble", 0, 1);
    let t0 = Instant::now();
    let (lo, hi) = points.iter().fold(
        (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN)),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let grid = Grid::around(lo, hi, options.depth, options.padding);
    if grid.len() > options.max_nodes {
        return Err(MvsError::InvalidOption(format!(
            "a depth-{} grid of {:?} nodes exceeds the limit of {} nodes; lower the depth",
            options.depth, grid.dims, options.max_nodes
        )));
    }
    let system = splat::assemble(&grid, &points, &normals, options.point_weight);
    let t1 = Instant::now();
    let weights = system.weights;
    let cycles = std::cell::Cell::new(0);
    let stop = || {
        let done = cycles.replace(cycles.get() + 1);
        // The full-multigrid start's V-cycles count too: the count stops at the total.
        control.progress(
            "mesh",
            "solve",
            done.min(options.max_cycles),
            options.max_cycles,
        );
        control.is_cancelled()
    };
    let (chi, solved) = multigrid::solve(
        grid.dims,
        system.s,
        system.b,
        vec![0.0; grid.len()],
        SolveOptions {
            max_cycles: options.max_cycles,
            tolerance: options.tolerance,
        },
        &stop,
    )
    .ok_or(sherd_io::Cancelled)?;
    control.check()?;
    control.progress("mesh", "extract", 0, 1);
    let t2 = Instant::now();
    // The iso-value: the weighted mean of the indicator at the samples.
    let (sum, total) = points
        .iter()
        .zip(&weights)
        .filter(|(_, &w)| w > 0.0)
        .filter_map(|(p, &w)| splat::interpolate(&grid, &chi, p).map(|v| (v * w, w)))
        .fold((0.0, 0.0), |(s, t), (v, w)| (s + v, t + w));
    if total <= 0.0 {
        return Err(MvsError::InvalidOption(
            "no sample contributes to the surface".into(),
        ));
    }
    let iso = sum / total;
    let values: Vec<f32> = chi.iter().map(|&v| (v as f64 - iso) as f32).collect();
    drop(chi);
    let (mut positions, mut faces) = iso::extract(&grid, &values);
    drop(values);
    let faces_extracted = faces.len();
    control.check()?;
    control.progress("mesh", "clean", 0, 1);
    let t3 = Instant::now();
    let mut vertex_kept = vec![true; positions.len()];

    let nearest = if positions.is_empty() {
        Vec::new()
    } else {
        let tree = post::SampleTree::new(&cloud.positions)?;
        let nearest = tree.nearest(&positions);
        if let Trim::Distance { max_cells } = options.trim {
            let fixed = (max_cells * grid.h) as f32;
            let spacing = if options.trim_spacings > 0.0 {
                tree.spacing(SPACING_NEIGHBOURS)
            } else {
                Vec::new()
            };
            let factor = options.trim_spacings as f32;
            vertex_kept = nearest
                .iter()
                .map(|&(i, d)| {
                    let adaptive = spacing.get(i as usize).map_or(0.0, |s| factor * s);
                    d <= fixed.max(adaptive)
                })
                .collect();
        }
        nearest
    };
    let mut keep: Vec<bool> = match options.trim {
        Trim::None => vec![true; faces.len()],
        Trim::Distance { .. } => faces
            .iter()
            .map(|f| f.iter().all(|&v| vertex_kept[v as usize]))
            .collect(),
    };
    if options.keep_largest_components.is_some()
        || options.min_component_faces > 0
        || options.min_component_share > 0.0
    {
        let trimmed: Vec<[u32; 3]> = faces
            .iter()
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|(f, _)| *f)
            .collect();
        let by_component = post::keep_components(
            positions.len(),
            &trimmed,
            options.keep_largest_components,
            options.min_component_faces,
            options.min_component_share,
        );
        let mut it = by_component.into_iter();
        for k in keep.iter_mut().filter(|k| **k) {
            *k = it.next().unwrap_or(false);
        }
    }
    let old_of_new = post::compact(&mut positions, &mut faces, &keep);
    let colors = if cloud.colors.len() == cloud.len() && !cloud.colors.is_empty() {
        old_of_new
            .iter()
            .map(|&o| cloud.colors[nearest[o as usize].0 as usize])
            .collect()
    } else {
        Vec::new()
    };
    let normals = post::vertex_normals(&positions, &faces);
    let t4 = Instant::now();
    let secs = |a: Instant, b: Instant| (b - a).as_secs_f64();
    let report = MeshReport {
        grid_dims: grid.dims,
        cell_size: grid.h,
        samples_used: weights.iter().filter(|&&w| w > 0.0).count(),
        cycles: solved.cycles,
        relative_residual: solved.relative_residual,
        iso_value: iso,
        faces_extracted,
        faces_kept: faces.len(),
        seconds: [secs(t0, t1), secs(t1, t2), secs(t2, t3), secs(t3, t4)],
    };
    let mesh = Mesh {
        positions,
        faces,
        normals,
        colors,
        ..Mesh::default()
    };
    Ok((mesh, report))
}

/// Positions and unit normals of the usable samples, in f64.
type Samples = (Vec<Point3<f64>>, Vec<Vector3<f64>>);

/// The samples of the cloud; errors on unusable clouds.
fn oriented_samples(cloud: &PointCloud) -> Result<Samples, MvsError> {
    if cloud.is_empty() {
        return Err(MvsError::InvalidOption("cannot mesh an empty cloud".into()));
    }
    if cloud.normals.len() != cloud.len() {
        return Err(MvsError::InvalidOption(format!(
            "the cloud has {} normals for {} points; meshing needs oriented normals \
             (estimate them with estimate_normals)",
            cloud.normals.len(),
            cloud.len()
        )));
    }
    let mut points = Vec::with_capacity(cloud.len());
    let mut normals = Vec::with_capacity(cloud.len());
    for (i, (p, n)) in cloud.positions.iter().zip(&cloud.normals).enumerate() {
        if !(p.coords.iter().all(|c| c.is_finite()) && n.iter().all(|c| c.is_finite())) {
            return Err(MvsError::InvalidOption(format!(
                "point {i} has a non-finite position or normal"
            )));
        }
        let n = n.cast::<f64>();
        let len = n.norm();
        // Zero normals carry no orientation: skip those samples.
        if len > 1e-12 {
            points.push(p.cast::<f64>());
            normals.push(n / len);
        }
    }
    if points.is_empty() {
        return Err(MvsError::InvalidOption(
            "every normal of the cloud is zero".into(),
        ));
    }
    Ok((points, normals))
}
