//! `pdesync figures [DIR | --out DIR]`: the paper's Section 6 figures.

use crate::error::Result;
use crate::reports::figures::{FigureSettings, write_paper_figures};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct FiguresArgs {
    /// Output directory (created if missing; default out/figures). Same as --out.
    pub dir: Option<PathBuf>,
    /// Output directory, as for `run` and `sweep`.
    #[arg(long, value_name = "DIR", conflicts_with = "dir")]
    pub out: Option<PathBuf>,
    /// Grid intervals M.
    #[arg(long, value_name = "M", default_value_t = 100)]
    pub grid: usize,
    /// Time step.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub dt: f64,
    /// Final time T.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub t_end: f64,
    /// Interval of the time series (a whole number of steps).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub sample_every: f64,
    /// Interval of the surfaces u(x, t) (a whole number of steps).
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    pub surface_every: f64,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write into the directory even when it holds another command's output or files pdesync
    /// did not write (never into a sweep's directory).
    #[arg(long)]
    pub force: bool,
}

pub fn figures(a: &FiguresArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let dir = a
        .out
        .clone()
        .or_else(|| a.dir.clone())
        .unwrap_or_else(|| PathBuf::from("out/figures"));
    let settings = FigureSettings {
        grid: a.grid,
        dt: a.dt,
        t_end: a.t_end,
        sample_every: a.sample_every,
        surface_every: a.surface_every,
        force: a.force,
    };
    let figs = write_paper_figures(&dir, settings)?;
    if !a.quiet {
        for f in &figs {
            println!(
                "  Figure {} ({}): {}",
                f.number,
                f.label,
                f.files.join(", ")
            );
        }
        println!(
            "pdesync figures: {} figures in {} ({:.1} s); index: {}",
            figs.len(),
            dir.display(),
            started.elapsed().as_secs_f64(),
            dir.join("index.md").display()
        );
    }
    Ok(())
}
