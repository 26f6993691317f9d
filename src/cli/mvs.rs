//! `sherd densify` and `sherd eval`.

use std::path::PathBuf;

use clap::{Args, Subcommand};

#[derive(Args)]
pub struct DensifyArgs {
    /// COLMAP model folder (undistorted PINHOLE model).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output PLY cloud.
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Subcommand)]
pub enum EvalCommand {
    /// Accuracy, completeness and F-score of cloud A against reference cloud B.
    Cloud {
        a: PathBuf,
        b: PathBuf,
    },
}

pub fn run_densify(_args: DensifyArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd densify is not available yet in this build")
}

pub fn run_eval(_cmd: EvalCommand) -> anyhow::Result<()> {
    anyhow::bail!("sherd eval is not available yet in this build")
}
