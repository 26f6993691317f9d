//! `sherd hsi` subcommands.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum HsiCommand {
    /// Not available yet in this build.
    Pending,
}

pub fn run(cmd: HsiCommand) -> anyhow::Result<()> {
    match cmd {
        HsiCommand::Pending => anyhow::bail!("sherd hsi is not available yet in this build"),
    }
}
