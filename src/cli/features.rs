//! `sherd features` and `sherd match`.

use std::path::PathBuf;

use clap::Args;

#[derive(Args)]
pub struct FeaturesArgs {
    /// Folder of images.
    #[arg(long)]
    pub images: PathBuf,
    /// Database to write (COLMAP database.db layout).
    #[arg(long)]
    pub database: PathBuf,
}

#[derive(Args)]
pub struct MatchArgs {
    /// Database with features.
    #[arg(long)]
    pub database: PathBuf,
}

pub fn run_features(_args: FeaturesArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd features is not available yet in this build")
}

pub fn run_match(_args: MatchArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd match is not available yet in this build")
}
