//! `sherd texture` (work in progress).

use clap::Args;

#[derive(Args)]
pub struct TextureArgs {}

pub fn run_texture(_args: TextureArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd texture is not implemented yet")
}
