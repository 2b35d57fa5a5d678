//! `genmapping ipm`: camera images → the BEV IPM image, as a PNG.

use anyhow::Result;
use clap::Args;

use crate::GridArgs;

/// Arguments of `genmapping ipm`.
#[derive(Debug, Args)]
pub struct IpmArgs {
    #[command(flatten)]
    grid: GridArgs,
}

/// Runs `genmapping ipm`.
pub fn run(args: IpmArgs) -> Result<()> {
    let _ = args.grid.grid()?;
    anyhow::bail!("not implemented yet")
}
