//! `sherd mesh` (work in progress).

use clap::Args;

#[derive(Args)]
pub struct MeshArgs {}

pub fn run_mesh(_args: MeshArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd mesh is not implemented yet")
}
