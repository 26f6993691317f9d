//! `sherd model` subcommands.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Not available yet in this build.
    Pending,
}

pub fn run(cmd: ModelCommand) -> anyhow::Result<()> {
    match cmd {
        ModelCommand::Pending => anyhow::bail!("sherd model is not available yet in this build"),
    }
}
