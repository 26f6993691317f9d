//! `sherd run`, `sherd dense` and `sherd config` (work in progress).

use clap::{Args, Subcommand};

#[derive(Args)]
pub struct DenseArgs {}

#[derive(Args)]
pub struct RunArgs {}

#[derive(Subcommand)]
pub enum ConfigCommand {
    /// Print the default sherd.toml.
    PrintDefaults,
}

pub fn run_dense(_args: DenseArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd dense is not implemented yet")
}

pub fn run_run(_args: RunArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd run is not implemented yet")
}

pub fn run_config(_c: ConfigCommand) -> anyhow::Result<()> {
    anyhow::bail!("sherd config is not implemented yet")
}
