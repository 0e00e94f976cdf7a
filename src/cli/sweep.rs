//! `pdesync sweep SPEC.toml` and `pdesync merge DIR`: flags into a [`crate::sweep::Sweep`],
//! the progress bar and the printing. The run directory's layout, resume, shards, integrity
//! checks and assembly are the library's ([`crate::sweep`]).

use crate::batch::Cancel;
use crate::error::{Error, Result};
use crate::reports::sweep_table;
use crate::sweep::{self, Event, Formats, Shard, Summary, Sweep, SweepSpec};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The sweep specification (TOML).
    pub spec: PathBuf,
    /// Override a key of the spec: --set instances=1000 --set amplitudes.A='{dist="fixed",value=2}'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Run directory (default: out/SPEC_NAME, the spec file's name without .toml).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue an interrupted sweep in --out: finished chunks are kept, the rest run.
    #[arg(long)]
    pub resume: bool,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the final summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Do not draw the plots (pdesync plot DIR draws them later).
    #[arg(long)]
    pub no_plot: bool,
    /// Also write the table as JSON Lines (instances.jsonl, one object per instance).
    #[arg(long)]
    pub jsonl: bool,
    /// Validate the spec and print the plan (instances, chunks, this shard's chunks, chunks
    /// already finished in --out, the first instances' parameters); write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Also write the table as Apache Parquet (instances.parquet; builds with the cargo
    /// feature `parquet`).
    #[arg(long)]
    pub parquet: bool,
    /// Run only shard i of N (chunks c with c mod N = i); `pdesync merge DIR` assembles the
    /// shards. Default: SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT when both are set.
    #[arg(long, value_name = "i/N")]
    pub shard: Option<String>,
    /// GPU adapter whose name contains NAME (default WGPU_ADAPTER_NAME); the spec's `backend`
    /// key (auto, cpu, gpu; `--set backend=gpu`) chooses the backend.
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
}

/// The shard of this process: from --shard, else from a Slurm job array's environment.
fn shard_of(arg: &Option<String>) -> Result<Option<Shard>> {
    match arg {
        Some(s) => Shard::parse(s).map(Some),
        None => Shard::from_slurm_env(),
    }
}

/// Prints what the library reports: notices, warnings (even with --quiet: a chunk run again
/// or shards on different backends must not pass unseen) and the progress bar.
fn reporter(bar: &ProgressBar, quiet: bool) -> impl Fn(Event) + Sync + '_ {
    move |e| match e {
        Event::Notice(n) if !quiet => bar.suspend(|| eprintln!("note: {n}")),
        Event::Notice(_) => {}
        Event::Warning(w) => bar.suspend(|| eprintln!("warning: {w}")),
        Event::Rerun {
            chunk,
            path,
            reason,
        } => bar.suspend(|| {
            eprintln!(
                "warning: {}: {reason}; running chunk {chunk} again",
                path.display()
            )
        }),
        Event::Progress { done, total } => {
            bar.set_length(total);
            bar.set_position(done);
        }
    }
}

fn progress_bar(quiet: bool) -> ProgressBar {
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} instances  {per_sec}  ETA {eta}")
            .expect("a valid template"),
    );
    bar
}

fn print_dry_run(plan: &sweep::Plan, spec: &SweepSpec) {
    if plan.cells.is_empty() {
        println!(
            "pdesync sweep --dry-run: {} instances in {} chunks of {} (seed {}), M = {}, dt = {}, T = {}",
            plan.instances, plan.chunks, plan.chunk, spec.seed, spec.grid, spec.dt, spec.t_end
        );
    } else {
        println!(
            "pdesync sweep --dry-run: {} instances in {} cells of {} ({} chunks of {}, seed {})",
            plan.instances,
            plan.cells.len(),
            spec.instances,
            plan.chunks,
            plan.chunk,
            spec.seed
        );
        let keys = spec.structure.keys();
        for c in &plan.cells {
            println!(
                "  cell {}: {}; chunks {}..{}{}, {:.3e} node-updates, {} per chunk",
                c.cell,
                c.parameters.describe(),
                c.first_chunk,
                c.first_chunk + c.chunks - 1,
                if plan.shard.is_some() {
                    format!(" ({} in this shard)", c.shard_chunks)
                } else {
                    String::new()
                },
                c.node_updates,
                crate::batch::memory::bytes(c.chunk_memory.total()),
            );
        }
        println!("  varied: {}", keys.join(", "));
    }
    if let Some(s) = plan.shard {
        println!(
            "  shard {}/{}: {} chunks, {} instances",
            s.index, s.count, plan.shard_chunks, plan.shard_instances
        );
    }
    println!(
        "  {:.3e} node-updates to run; {} of these chunks already finished in {}",
        plan.node_updates, plan.chunks_already_finished, plan.out
    );
    println!(
        "  memory per chunk (cpu, {} threads): {} ({}), available {}",
        rayon::current_num_threads(),
        crate::batch::memory::bytes(plan.chunk_memory.total()),
        plan.chunk_memory.describe(),
        crate::batch::memory::available().map_or("unknown".to_string(), |l| format!(
            "{} ({})",
            crate::batch::memory::bytes(l.bytes),
            l.source
        ))
    );
    if !plan.chunks_damaged.is_empty() {
        println!(
            "  damaged parts (run again on --resume): chunks {:?}",
            plan.chunks_damaged
        );
    }
    for (b, inst) in plan.first_instances.iter().enumerate() {
        println!(
            "  instance {b}: {}",
            serde_json::to_string(inst).unwrap_or_default()
        );
    }
    println!("  nothing was written");
}

/// A number with 4 significant digits for the printouts (the JSON keeps every digit): fixed
/// notation from 1e-3 to 1e4, else scientific.
fn significant4(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return x.to_string();
    }
    let decade = x.abs().log10().floor() as i32;
    if (-3..4).contains(&decade) {
        format!("{x:.*}", (3 - decade) as usize)
    } else {
        format!("{x:.3e}")
    }
}

fn print_theorems(summary: &Summary) {
    // a gains table (analysis = "gains") has no theorem check
    if summary.violations.is_empty() {
        return;
    }
    for k in 1..=4 {
        let s = summary
            .columns
            .get(&sweep_table::theorem_column(k, "worst_ratio_with_tol"));
        let show = |v: Option<f64>| v.map_or("null".to_string(), significant4);
        println!(
            "  theorem {k}: {} violations; observed/(bound+tol) q50 {} q95 {} max {}",
            summary.violations.get(&k.to_string()).copied().unwrap_or(0),
            show(s.and_then(|s| s.q50)),
            show(s.and_then(|s| s.q95)),
            show(s.and_then(|s| s.max)),
        );
    }
}

pub fn sweep(a: &SweepArgs) -> Result<()> {
    let origin = a.spec.display().to_string();
    let text = std::fs::read_to_string(&a.spec).map_err(|e| Error::read(&a.spec, e))?;
    let spec = SweepSpec::parse(&text, &a.sets, &origin)?;
    let dir = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("out").join(
            a.spec
                .file_stem()
                .map(|s| s.to_os_string())
                .unwrap_or_else(|| "sweep".into()),
        )
    });
    let formats = Formats {
        jsonl: a.jsonl,
        parquet: a.parquet,
    };
    let sweep = Sweep::new(spec, &dir)?
        .with_formats(formats)?
        .with_shard(shard_of(&a.shard)?)
        .with_adapter(a.adapter.clone())
        .with_origin(origin);
    if a.dry_run {
        let plan = sweep.plan();
        if a.json {
            let mut v = serde_json::to_value(&plan).expect("the plan serialises");
            v["spec"] = serde_json::to_value(sweep.spec()).expect("the spec serialises");
            v["seed"] = sweep.spec().seed.to_string().into();
            println!("{v}");
        } else {
            print_dry_run(&plan, sweep.spec());
        }
        return Ok(());
    }
    // SIGINT / SIGTERM: the chunk in flight is abandoned (its part is never half-written), the
    // finished ones stay, and the command exits 130 with one line (`main_with_args`)
    let cancel = Cancel::new();
    let on_signal = cancel.clone();
    // refused only when a handler is already set (a second sweep in one process): that one
    // keeps cancelling its own flag, and this sweep ends on a signal as a process would
    let _ = ctrlc::try_set_handler(move || on_signal.cancel());
    let sweep = sweep.with_cancel(cancel);
    let bar = progress_bar(a.quiet);
    let outcome = sweep.run(a.resume, &reporter(&bar, a.quiet));
    bar.finish_and_clear();
    let outcome = match outcome {
        Err(Error::Interrupted) => {
            let plan = sweep.plan();
            let total = match plan.shard {
                Some(_) => plan.shard_chunks,
                None => plan.chunks,
            };
            eprintln!(
                "interrupted: {} of {total} chunks finished; --resume continues",
                plan.chunks_already_finished
            );
            return Err(Error::Interrupted);
        }
        other => other?,
    };
    let name = &sweep.scenario().name;
    let Some(summary) = outcome.summary else {
        if let (Some(s), false) = (sweep.shard(), a.quiet) {
            println!(
                "pdesync sweep: shard {}/{} of '{name}' done ({} chunks run, {} resumed) in {:.2} s; assemble with: pdesync merge {}",
                s.index,
                s.count,
                outcome.chunks_run,
                outcome.chunks_resumed,
                outcome.total_s,
                dir.display()
            );
        }
        return Ok(());
    };
    if !a.no_plot {
        crate::reports::sweep_plots::write_sweep_plots(&dir)?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&summary).expect("the summary serialises")
        );
    } else if !a.quiet {
        println!(
            "pdesync sweep: {} instances of '{name}' ({} chunks, {} resumed, {} run again) in {:.2} s -> {}",
            summary.instances,
            outcome.chunks,
            outcome.chunks_resumed,
            outcome.chunks_rerun,
            outcome.total_s,
            dir.display()
        );
        print_theorems(&summary);
        print_cells(&summary, sweep.spec());
        for t in &summary.traces {
            println!(
                "  traced instance {} ({}{}) -> {}",
                t.instance,
                t.reason,
                t.value
                    .map_or(String::new(), |v| format!(" = {}", significant4(v))),
                dir.join(&t.dir).display()
            );
        }
    }
    Ok(())
}

/// One line per cell of a structure sweep: its varied parameters, its violations and the
/// tightness of Theorem 2 (for a gains table: the range of its exact gains).
fn print_cells(summary: &Summary, spec: &SweepSpec) {
    let keys = spec.structure.keys();
    for c in &summary.cells {
        let col = |name: &str| c.columns.get(name);
        let show = |v: Option<f64>| v.map_or("null".to_string(), significant4);
        let tail = if c.violations.is_empty() {
            // a gains table: agent 1's exact gain per family (gamma_i alone is the d0
            // feed-through, 1 for every gain) and C~_1, medians over the cell's gain vectors
            let median = |name: &str| show(col(name).and_then(|s| s.q50));
            format!(
                "agent 1 (medians): G_f {}, G_d0 {}, G_d1 {}, C~ {}",
                median("G_f_1"),
                median("G_d0_1"),
                median("G_d1_1"),
                median("C_tilde_1")
            )
        } else {
            let v: Vec<String> = (1..=4)
                .map(|k| {
                    c.violations
                        .get(&k.to_string())
                        .copied()
                        .unwrap_or(0)
                        .to_string()
                })
                .collect();
            let t2 = col(&sweep_table::theorem_column(2, "worst_ratio_with_tol"));
            format!(
                "violations {}; theorem 2 observed/(bound+tol) max {}",
                v.join(" "),
                show(t2.and_then(|s| s.max))
            )
        };
        println!(
            "  cell {} ({}): {} instances; {tail}",
            c.cell,
            c.parameters.describe_keys(&keys),
            c.instances
        );
    }
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The run directory the shards wrote into.
    pub dir: PathBuf,
    /// Also write instances.jsonl.
    #[arg(long)]
    pub jsonl: bool,
    /// Also write instances.parquet (cargo feature `parquet`).
    #[arg(long)]
    pub parquet: bool,
    /// Do not draw the plots.
    #[arg(long)]
    pub no_plot: bool,
    /// Print nothing on success.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `pdesync merge DIR`: checks that every shard of a sharded sweep finished with the same spec
/// and that every part passes its checks, then assembles the tables, the summary and the plots.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let formats = Formats {
        jsonl: a.jsonl,
        parquet: a.parquet,
    };
    let bar = ProgressBar::hidden();
    let outcome = sweep::merge(&a.dir, formats, &reporter(&bar, a.quiet))?;
    if !a.no_plot {
        crate::reports::sweep_plots::write_sweep_plots(&a.dir)?;
    }
    if !a.quiet {
        println!(
            "pdesync merge: {} shards, {} instances -> {}; violations {}",
            outcome.shards,
            outcome.instances,
            a.dir.display(),
            serde_json::to_string(&outcome.summary.violations).unwrap_or_default()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn printout_numbers_have_four_significant_digits() {
        use super::significant4 as s;
        assert_eq!(s(0.123456789), "0.1235");
        assert_eq!(s(1.0), "1.000");
        assert_eq!(s(9999.4), "9999");
        assert_eq!(s(12346.0), "1.235e4");
        assert_eq!(s(0.00123456), "0.001235");
        assert_eq!(s(0.000123456), "1.235e-4");
        assert_eq!(s(-2.5), "-2.500");
        assert_eq!(s(0.0), "0");
        assert_eq!(s(8.29e17), "8.290e17");
    }
}
