//! `sherd hsi` subcommands: header info, pseudo-RGB, clustering.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Subcommand, ValueEnum};
use sherd::pipeline::run::{open_cube, Cube, HsiInput};
use sherd_segment::envi::{ByteOrder, OpenOptions};
use sherd_segment::hdbscan::MstAlgorithm;
use sherd_segment::mask::{load_mask_png, quarter_turns};
use sherd_segment::output::{write_clustering, Summary};
use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
use sherd_segment::rgb::{pseudo_rgb, RgbOptions};
use sherd_segment::specim::CubeKind;

#[derive(Clone, Copy, ValueEnum)]
pub enum RecipeArg {
    /// Ours: brightness kept, bad bands dropped, leaf clusters merged to the best silhouette.
    Default,
    /// automata_crosshair's production recipe (SNV, PCA 95 %, HDBSCAN EOM eps 0.3).
    Reference,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ByteOrderArg {
    Little,
    Big,
}

#[derive(Subcommand)]
pub enum HsiCommand {
    /// Print the header facts of an ENVI cube.
    Info {
        /// An ENVI header, or a Specim IQ capture folder (reflectance preferred).
        #[arg(long)]
        cube: PathBuf,
        /// Byte order when the header has none (default little-endian, with a warning).
        #[arg(long, value_enum)]
        byte_order: Option<ByteOrderArg>,
        #[arg(long)]
        json: bool,
    },
    /// Pseudo-RGB PNG from the bands nearest to 598.60 / 548.55 / 449.35 nm.
    Rgb {
        /// An ENVI header, or a Specim IQ capture folder (reflectance preferred).
        #[arg(long)]
        cube: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// Target wavelengths R,G,B in nm.
        #[arg(long, value_delimiter = ',', value_parser = super::num::positive, allow_hyphen_values = true)]
        wavelengths: Option<Vec<f64>>,
        #[arg(long, value_enum)]
        byte_order: Option<ByteOrderArg>,
    },
    /// Cluster a cube: labels PNG (16-bit ids), coloured PNG and summary JSON in DIR.
    Cluster {
        /// An ENVI header, or a Specim IQ capture folder (reflectance preferred).
        #[arg(long)]
        cube: PathBuf,
        /// Mask PNG in viewfinder orientation (rotated by the capture's datacube_angle).
        #[arg(long, conflicts_with = "auto_mask")]
        mask: Option<PathBuf>,
        /// Without a mask: find the artefact with a spectral background model fitted on the
        /// frame border (the velvet and support around it); the mask is written as mask.png.
        /// Limits: the border must show background; see `sherd_segment::background`.
        #[arg(long)]
        auto_mask: bool,
        /// datacube_angle in degrees (overrides the capture metadata).
        #[arg(long, value_parser = super::num::right_angle, allow_hyphen_values = true)]
        angle: Option<i64>,
        #[arg(long, value_enum, default_value = "default")]
        recipe: RecipeArg,
        /// PCA cumulative variance target (reference code 0.95; the D5.3 text says 0.99).
        #[arg(long, value_parser = super::num::fraction, allow_hyphen_values = true)]
        pca_variance: Option<f64>,
        /// Gaussian smoothing sigma in pixels (0 = none).
        #[arg(long, value_parser = super::num::non_negative, allow_hyphen_values = true)]
        smooth: Option<f64>,
        /// HDBSCAN spanning tree: prim reproduces the Python package's labels exactly
        /// (O(n^2)), boruvka is fast; auto takes prim up to 40,000 pixels. Defaults: auto
        /// for the reference recipe, boruvka for the default recipe.
        #[arg(long, value_enum)]
        hdbscan_mst: Option<MstArg>,
        #[arg(long, value_enum)]
        byte_order: Option<ByteOrderArg>,
        #[arg(short, long)]
        output: PathBuf,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub enum MstArg {
    Auto,
    Prim,
    Boruvka,
}

fn open_opts(b: Option<ByteOrderArg>) -> OpenOptions {
    OpenOptions {
        byte_order: b.map(|b| match b {
            ByteOrderArg::Little => ByteOrder::Little,
            ByteOrderArg::Big => ByteOrder::Big,
        }),
        data_path: None,
    }
}

/// Opens `--cube` with the resolver `sherd run` uses (a Specim IQ capture folder, reflectance
/// preferred, or an ENVI header), so that every `sherd hsi` subcommand accepts the same inputs.
fn open(path: &Path, b: Option<ByteOrderArg>) -> anyhow::Result<Cube> {
    let c = open_cube(&HsiInput::from_path(path), &open_opts(b))
        .with_context(|| format!("cannot open the cube {}", path.display()))?;
    for w in &c.cube.warnings {
        eprintln!("warning: {w}");
    }
    Ok(c)
}

pub fn run(cmd: HsiCommand) -> anyhow::Result<()> {
    match cmd {
        HsiCommand::Info {
            cube,
            byte_order,
            json,
        } => {
            let c = open(&cube, byte_order)?.cube;
            let h = &c.header;
            let wl = h.wavelength.as_ref();
            let info = serde_json::json!({
                "header": c.header_path.display().to_string(),
                "data": c.data_path.display().to_string(),
                "samples": h.samples, "lines": h.lines, "bands": h.bands,
                "data_type": h.data_type.code(), "interleave": h.interleave.name(),
                "byte_order": match c.byte_order { ByteOrder::Little => "little", ByteOrder::Big => "big" },
                "byte_order_in_header": h.byte_order.is_some(),
                "header_offset": h.header_offset,
                "wavelength_range": wl.map(|w| [w.iter().cloned().fold(f64::INFINITY, f64::min), w.iter().cloned().fold(f64::NEG_INFINITY, f64::max)]),
                "wavelength_units": h.wavelength_units,
                "bad_bands": h.bbl.as_ref().map(|b| b.iter().filter(|&&v| v == 0.0).count()),
                "data_ignore_value": h.data_ignore_value,
                "default_bands": h.default_bands,
            });
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                println!("{}: {} samples x {} lines x {} bands, data type {}, {}, {} endian{}, offset {}",
                    c.header_path.display(), h.samples, h.lines, h.bands, h.data_type.code(), h.interleave.name(),
                    info["byte_order"].as_str().unwrap_or("?"),
                    if h.byte_order.is_none() { " (assumed)" } else { "" }, h.header_offset);
                if let Some(w) = wl {
                    println!(
                        "wavelengths: {} values, {:.2} .. {:.2} {}",
                        w.len(),
                        info["wavelength_range"][0],
                        info["wavelength_range"][1],
                        h.wavelength_units.clone().unwrap_or_default()
                    );
                }
                if let Some(v) = h.data_ignore_value {
                    println!("data ignore value: {v}");
                }
                if let Some(b) = &h.bbl {
                    println!("bad bands: {}", b.iter().filter(|&&v| v == 0.0).count());
                }
            }
            Ok(())
        }
        HsiCommand::Rgb {
            cube,
            output,
            wavelengths,
            byte_order,
        } => {
            let c = open(&cube, byte_order)?.cube;
            let mut opts = RgbOptions::default();
            // `num_args = 3` would count the comma-separated list as one value: the length is
            // checked here.
            match wavelengths.as_deref() {
                None => {}
                Some(&[r, g, b]) => opts.wavelengths_nm = [r, g, b],
                Some(other) => anyhow::bail!(
                    "--wavelengths takes R,G,B (three numbers), got {} values",
                    other.len()
                ),
            }
            let (rgb, bands) = pseudo_rgb(&c, &opts)?;
            let img = image::RgbImage::from_raw(c.samples() as u32, c.lines() as u32, rgb)
                .context("pseudo-RGB buffer size")?;
            sherd_io::write_image(&output, &image::DynamicImage::ImageRgb8(img))?;
            let wl = |b: usize| c.header.wavelength.as_ref().map(|w| w[b]);
            eprintln!(
                "bands (0-based) R {} G {} B {} ({:?}, {:?}, {:?} nm) -> {}",
                bands[0],
                bands[1],
                bands[2],
                wl(bands[0]),
                wl(bands[1]),
                wl(bands[2]),
                output.display()
            );
            Ok(())
        }
        HsiCommand::Cluster {
            cube,
            mask,
            auto_mask,
            angle,
            recipe,
            pca_variance,
            smooth,
            hdbscan_mst,
            byte_order,
            output,
        } => {
            let t0 = std::time::Instant::now();
            let Cube {
                cube: c,
                bip,
                kind,
                angle: meta_angle,
            } = open(&cube, byte_order)?;
            let kind_name = match kind {
                CubeKind::Reflectance => "reflectance (results/REFLECTANCE_*)",
                CubeKind::ComputedReflectance => {
                    "reflectance computed from raw with DARKREF/WHITEREF"
                }
                CubeKind::Raw => "the cube as given",
            };
            eprintln!("clustering {}: {kind_name}", c.header_path.display());
            let data = CubeData {
                bip: &bip,
                lines: c.lines(),
                samples: c.samples(),
                bands: c.bands(),
                bbl: c.header.bbl.as_deref(),
                ignore_value: c.header.data_ignore_value,
            };
            let mut mask_to_write = None;
            let m = match &mask {
                Some(p) => Some(load_mask_png(
                    p,
                    quarter_turns(angle.unwrap_or(meta_angle)),
                    c.lines(),
                    c.samples(),
                )?),
                None if auto_mask => {
                    use sherd_segment::background::BackgroundOptions;
                    let found =
                        sherd_segment::background::auto_mask(&data, &BackgroundOptions::default())
                            .with_context(|| {
                                format!("{}: no automatic mask", c.header_path.display())
                            })?;
                    eprintln!(
                        "automatic mask: {} of {} pixels ({} background classes, {} components)",
                        found.mask.count(),
                        c.lines() * c.samples(),
                        found.classes,
                        found.components
                    );
                    // Written with the clustering's files, so a failure leaves none of them.
                    mask_to_write = Some(found.mask.clone());
                    Some(found.mask)
                }
                None => None,
            };
            let mut opts = ClusterOptions::for_recipe(match recipe {
                RecipeArg::Default => Recipe::Default,
                RecipeArg::Reference => Recipe::Reference,
            });
            if let Some(v) = pca_variance {
                opts.pca_variance = v;
            }
            if let Some(s) = smooth {
                opts.smoothing_sigma = s;
            }
            if let Some(m) = hdbscan_mst {
                opts.hdbscan_mst = match m {
                    MstArg::Auto => MstAlgorithm::Auto,
                    MstArg::Prim => MstAlgorithm::Prim,
                    MstArg::Boruvka => MstAlgorithm::Boruvka,
                };
            }
            let read_s = t0.elapsed().as_secs_f64();
            let out = cluster_cube(&data, m.as_ref(), &opts)?;
            std::fs::create_dir_all(&output)
                .with_context(|| format!("creating {}", output.display()))?;
            let (rows, cols) = (c.lines(), c.samples());
            let summary = Summary::of_outcome(
                &c,
                kind_name.to_string(),
                match recipe {
                    RecipeArg::Default => "default",
                    RecipeArg::Reference => "reference",
                }
                .to_string(),
                &out,
                &bip,
            );
            write_clustering(
                &output,
                &out.post,
                (rows, cols),
                &summary,
                mask_to_write.as_ref(),
            )?;
            let tm = &out.timings;
            eprintln!(
                "steps: read {read_s:.2}s, select {:.2}s, features {:.2}s ({} dims), hdbscan {:.2}s ({} points, {} tree), merge {:.2}s, post {:.2}s",
                tm.select, tm.features, out.feature_dim, tm.hdbscan, out.hdbscan_points, out.hdbscan_tree.name(), tm.merge, tm.post
            );
            eprintln!(
                "{} clusters ({} masked px, {} specular) in {:.2}s -> {}",
                out.post.n_clusters,
                out.n_masked,
                out.n_specular,
                t0.elapsed().as_secs_f64(),
                output.display()
            );
            Ok(())
        }
    }
}
