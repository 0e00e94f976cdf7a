//! `pdesync plot RUN_DIR`: the plots of a finished sweep (instances.csv), of a run (trace.csv)
//! or of `bench --scaling --out DIR` (scaling.json).

use crate::error::{Error, Result};
use crate::reports::run_plots::write_run_plot;
use crate::reports::sweep_plots::write_sweep_plots;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A sweep's run directory (with instances.csv), a run's (with trace.csv) or a scaling
    /// study's (with scaling.json, from `bench --scaling --out`).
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
    } else if dir.join("scaling.json").exists() {
        let points = crate::bench::read_scaling(&dir.join("scaling.json"))?;
        let written = crate::reports::plots::write_scaling_plot(&dir.join("scaling"), &points)?;
        let names = written
            .iter()
            .map(|p| {
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        (names, dir.clone())
    } else {
        return Err(Error::input(format!(
            "'{}' holds no instances.csv (a finished sweep), no trace.csv (a run) and no \
             scaling.json (bench --scaling)",
            dir.display()
        )));
    };
    if !a.quiet {
        println!("pdesync plot: {} in {}", files.join(", "), at.display());
    }
    Ok(())
}
