//! `sherd raster` subcommands.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum RasterCommand {
    /// Not available yet in this build.
    Pending,
}

pub fn run(cmd: RasterCommand) -> anyhow::Result<()> {
    match cmd {
        RasterCommand::Pending => anyhow::bail!("sherd raster is not available yet in this build"),
    }
}
