//! `pdesync plot RUN_DIR`: the plots of a finished sweep.

use crate::error::Result;
use crate::reports::sweep_plots::write_sweep_plots;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A sweep's run directory (with instances.csv).
    pub run_dir: PathBuf,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn plot(a: &PlotArgs) -> Result<()> {
    let files = write_sweep_plots(&a.run_dir)?;
    if !a.quiet {
        println!(
            "pdesync plot: {} in {}",
            files.join(", "),
            a.run_dir.join("plots").display()
        );
    }
    Ok(())
}
