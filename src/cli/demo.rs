//! `sherd demo`: a synthetic scene through every stage, compared with its ground truth.

use std::path::PathBuf;

use clap::Args;

#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(short, long, default_value = "sherd-demo")]
    pub output: PathBuf,
    /// Random seed of the synthetic scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(_args: DemoArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd demo is not available yet in this build")
}
