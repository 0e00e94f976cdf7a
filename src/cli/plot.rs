//! `pdesync plot RUN_DIR`: the plots of a finished sweep (instances.csv) or of a run
//! (trace.csv).

use crate::error::{Error, Result};
use crate::reports::run_plots::write_run_plot;
use crate::reports::sweep_plots::write_sweep_plots;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A sweep's run directory (with instances.csv) or a run's (with trace.csv).
    pub run_dir: PathBuf,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn plot(a: &PlotArgs) -> Result<()> {
    let dir = &a.run_dir;
    let (files, at) = if dir.join("instances.csv").exists() {
        (write_sweep_plots(dir)?, dir.join("plots"))
    } else if dir.join("trace.csv").exists() {
        (write_run_plot(dir)?, dir.clone())
    } else {
        return Err(Error::input(format!(
            "'{}' holds no instances.csv (a finished sweep) and no trace.csv (a run)",
            dir.display()
        )));
    };
    if !a.quiet {
        println!("pdesync plot: {} in {}", files.join(", "), at.display());
    }
    Ok(())
}
