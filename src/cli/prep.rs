//! `sherd undistort` and `sherd masks` (work in progress).

use clap::Args;

#[derive(Args)]
pub struct UndistortArgs {}

#[derive(Args)]
pub struct MasksArgs {}

pub fn run_undistort(_args: UndistortArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd undistort is not implemented yet")
}

pub fn run_masks(_args: MasksArgs) -> anyhow::Result<()> {
    anyhow::bail!("sherd masks is not implemented yet")
}
