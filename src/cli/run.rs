//! `pdesync run`: one instance, traced, with its summary and manifest.

use super::{BackendArgs, SystemArgs, backend_json};
use crate::backend::Precision;
use crate::error::Result;
use crate::metrics::max_of;
use crate::reports;
use crate::signals::table::InputTable;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub system: SystemArgs,
    /// Final time T.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub t_end: f64,
    /// Start of the settled window [t_settle, T] (default T/2).
    #[arg(long, allow_negative_numbers = true)]
    pub t_settle: Option<f64>,
    /// Interval between rows of trace.csv (a whole number of steps).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub sample_every: f64,
    /// Floating-point precision.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Do not draw trace.png / trace.svg (`pdesync plot DIR` draws them later).
    #[arg(long)]
    pub no_plot: bool,
    /// Tabulated d0_i, d1_i, f_i (uniform) or f_i_j (node j) inputs, added to the scenario's
    /// signals: a CSV with one row per step plus one for t = 0, or a `t` column of hold start
    /// times (CPU backend).
    #[arg(long, value_name = "FILE.csv")]
    pub inputs: Option<PathBuf>,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write into --out even when it holds another command's output or files pdesync did not
    /// write (never into a sweep's directory).
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: &RunArgs) -> Result<()> {
    let started = Instant::now();
    let mut batch =
        a.system
            .batch(a.t_end, a.t_settle, 1)?
            .with_trace(vec![0], a.sample_every, false)?;
    if let Some(path) = &a.inputs {
        batch = batch.with_inputs(&InputTable::read_csv(path)?)?;
    }
    reports::dir_kind::check_dir(&a.out, "run", a.force)?;
    reports::prepare_dir(&a.out)?;
    // a batch only the cpu takes (tabulated f per node): auto picks the cpu, an explicit gpu
    // is refused by the backend
    let cpu_only = batch.cpu_only().is_some();
    let engine = a.backend.engine_for(a.precision, a.quiet, cpu_only)?;
    let backend = engine.name();
    let res = engine.simulate(&batch, a.precision, None)?;
    let settings = reports::run_dir::RunSettings {
        sample_every: a.sample_every,
        inputs: a.inputs.as_ref().map(|p| p.display().to_string()),
        precision: a.precision,
        allow_unproven: a.system.model.allow_unproven,
        backend: backend_json(&engine, a.backend.backend),
        gpu_kernel: json!(engine.gpu_kernel_run()),
        total_s: started.elapsed().as_secs_f64(),
    };
    let record = reports::run_dir::RunRecord::new(&batch, &res, &settings)?;
    let files = record.write_to(&a.out, !a.no_plot, a.force)?;
    let m = &res.metrics[0];
    let n = batch.n_agents();
    let t_settle = batch.grid.t(batch.settle_step);
    let inst = &batch.instances[0];

    if !a.quiet {
        println!(
            "pdesync run: scenario {}, N = {n}, M = {}, dt = {}, T = {} ({} steps), {} on {backend} ({})",
            batch.scenario.name,
            batch.grid.m,
            batch.grid.dt,
            batch.grid.t_end(),
            batch.grid.steps,
            a.precision.name(),
            res.adapter
                .clone()
                .unwrap_or_else(|| format!("{}, {} lanes", res.isa, res.lanes)),
        );
        println!(
            "  amplitudes D0 = {}, D1 = {}, A = {}, A0 = {}, A1 = {}; gains {:?}",
            inst.amplitudes.D0,
            inst.amplitudes.D1,
            inst.amplitudes.A,
            inst.amplitudes.A0,
            inst.amplitudes.A1,
            inst.gains
        );
        if !inst.noise.is_zero() {
            println!(
                "  random term (uniform in [-a, a], held {} steps, seed {}): a = {} in d0, {} in d1, {} in f",
                batch.noise.hold_steps,
                batch.noise.seed,
                inst.noise.d0,
                inst.noise.d1,
                inst.noise.f
            );
        }
        println!(
            "  {:<24}{:>14}{:>20}{:>14}",
            "",
            "sup [0,T]",
            format!("sup [{t_settle},T]"),
            "at T"
        );
        let rows = [
            (
                "max_i track_i",
                max_of(&m.sup.track),
                max_of(&m.settled.track),
                m.last.track_max(),
            ),
            (
                "max_i est_i",
                max_of(&m.sup.est),
                max_of(&m.settled.est),
                m.last.est_max(),
            ),
            ("sync", m.sup.sync, m.settled.sync, m.last.sync),
            ("J", m.sup.j, m.settled.j, m.last.j),
        ];
        for (name, all, settled, last) in rows {
            println!("  {name:<24}{all:>14.6e}{settled:>20.6e}{last:>14.6e}");
        }
        if let Some(th) = &m.theorems {
            // the ratio that decides a violation first; obs/bound only where it means something
            println!(
                "  {:<24}{:>16}{:>12}{:>14}{:>10}{:>14}",
                "theorem check", "obs/(bound+tol)", "violations", "obs/bound", "at t", "asymptotic"
            );
            let names = [
                "1 (estimation)",
                "2 (tracking)",
                "3 (synchronisation)",
                "4 (closed loop, ISS)",
            ];
            let mut within_tol = false;
            for (k, name) in names.iter().enumerate() {
                let o = &th.outcomes[k];
                let asym = th.asymptotic[k].max_ratio();
                println!(
                    "  {name:<24}{:>16.4e}{:>12}{:>14}{:>10.3}{:>14}",
                    o.worst_ratio_with_tol,
                    o.violations,
                    obs_over_bound(o, &mut within_tol),
                    o.worst_t,
                    asym.map_or("-".to_string(), |a| format!("{a:.4e}"))
                );
            }
            // obs/bound > 1 with no violation: late in a run whose inputs vanish, the bound
            // decays to 0 while the observed error settles at the scheme's O(h^2) residual,
            // which the tolerance covers; say so rather than show a huge ratio unexplained
            if within_tol {
                println!(
                    "  (obs/bound \u{2013}: the error exceeded the bound, by less than the discretisation tolerance (the O(h^2) residual, no violation), where the bound had decayed far below it: the ratio measures the residual, not the theorem; docs/theorems.md)"
                );
            }
        }
        println!(
            "  wrote {}/{{{}}} in {:.2} s",
            a.out.display(),
            files.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// obs/bound for the printout: "\u{2013}" (and `within_tol` set) where the worst ratio exceeds 1
/// without a violation: the excess is within the tolerance, so the bound there is smaller than
/// the tolerance and the ratio measures the scheme's residual, not the theorem.
fn obs_over_bound(o: &crate::theory::check::TheoremOutcome, within_tol: &mut bool) -> String {
    if o.worst_ratio > 1.0 && o.violations == 0 {
        *within_tol = true;
        "\u{2013}".to_string()
    } else {
        format!("{:.4e}", o.worst_ratio)
    }
}
