//! `sherd targets`: pXRF and Raman targets on a mesh seen by the HSI camera.

use clap::Args;

#[derive(Args)]
pub struct TargetsArgs {}

pub fn run(_args: TargetsArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd targets is not available yet in this build")
}
