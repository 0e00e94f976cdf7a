//! `pdesync sweep SPEC.toml`: Monte Carlo over amplitudes, gains and phases, chunk by chunk.
//!
//! Layout of the run directory:
//! - `manifest.json` — the resolved spec (seed as a string), version, git id, backend, timings;
//!   written first, so that `--resume` can check it is continuing the same sweep;
//! - `chunks/part-NNNNNN.csv` — one file per chunk of instances, each written atomically, so an
//!   interrupted sweep (Ctrl-C, SIGKILL) loses at most the chunks in flight;
//! - `instances.csv` — all rows in instance order, assembled from the parts at the end;
//! - `summary.json` — count, mean, std, min, q05, q50, q95, max of every column; violations.

use crate::Grid;
use crate::backend::{BackendChoice, Engine};
use crate::ensemble::Batch;
use crate::ensemble::sweep::SweepSpec;
use crate::error::{Error, Result};
use crate::metrics::{InstanceMetrics, max_of};
use crate::model::Instance;
use crate::reports;
use crate::theory::SigmaGrid;
use crate::theory::check::CheckSpec;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::{Value, json};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The sweep specification (TOML).
    pub spec: PathBuf,
    /// Override a key of the spec: --set instances=1000 --set amplitudes.A='{dist="fixed",value=2}'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Run directory (default: out/<spec name>).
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
fn shard_of(arg: &Option<String>) -> Result<Option<(u64, u64)>> {
    let text = match arg {
        Some(s) => s.clone(),
        None => match (
            std::env::var("SLURM_ARRAY_TASK_ID"),
            std::env::var("SLURM_ARRAY_TASK_COUNT"),
        ) {
            (Ok(i), Ok(n)) => format!("{i}/{n}"),
            _ => return Ok(None),
        },
    };
    let bad = || Error::input(format!("--shard {text}: expected i/N with 0 <= i < N"));
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (u64, u64) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(Error::input(format!(
            "--shard {text}: the shard index must be below the shard count"
        )));
    }
    Ok(Some((i, n)))
}

fn shard_manifest(dir: &Path, (i, n): (u64, u64)) -> PathBuf {
    dir.join("shards")
        .join(format!("shard-{i:05}-of-{n:05}.json"))
}

/// The per-instance table's columns for N agents.
pub fn columns(n: usize) -> Vec<String> {
    let mut c: Vec<String> = ["instance", "D0", "D1", "A", "A0", "A1"]
        .map(String::from)
        .to_vec();
    c.extend((1..=n).map(|i| format!("k_{i}")));
    c.extend(["phase_r", "phase_q", "phase_f", "phase_d0", "phase_d1"].map(String::from));
    c.extend(["noise_d0", "noise_d1", "noise_f"].map(String::from));
    c.extend((1..=n).map(|i| format!("C_tilde_{i}")));
    for w in ["sup", "settled", "final"] {
        c.extend(["track_max", "est_max", "sync", "J"].map(|m| format!("{m}_{w}")));
    }
    c.extend((1..=n).map(|i| format!("track_{i}_settled")));
    c.extend((1..=n).map(|i| format!("est_{i}_settled")));
    c.extend(["r_sup", "q_sup", "f_sup", "d0_sup", "d1_sup", "D_measure"].map(String::from));
    for k in 1..=4 {
        c.extend(
            [
                "worst_ratio",
                "worst_ratio_with_tol",
                "worst_t",
                "violations",
                "asymptotic_ratio",
            ]
            .map(|m| format!("t{k}_{m}")),
        );
    }
    c
}

/// One row of the table (NaN where a value does not exist, written as an empty field).
fn row(b: u64, inst: &Instance, m: &InstanceMetrics, lambda: f64, l: f64) -> Vec<f64> {
    let mut r = vec![b as f64];
    let a = &inst.amplitudes;
    r.extend([a.D0, a.D1, a.A, a.A0, a.A1]);
    r.extend(&inst.gains);
    let p = &inst.phases;
    r.extend([p.r, p.q, p.f, p.d0, p.d1]);
    let z = &inst.noise;
    r.extend([z.d0, z.d1, z.f]);
    let n = inst.gains.len();
    match &m.theorems {
        Some(th) => r.extend(th.asymptotic[1].theorem_gain.clone().unwrap_or_default()),
        None => r.extend(vec![f64::NAN; n]),
    }
    for s in [&m.sup, &m.settled] {
        r.extend([max_of(&s.track), max_of(&s.est), s.sync, s.j]);
    }
    r.extend([m.last.track_max(), m.last.est_max(), m.last.sync, m.last.j]);
    r.extend(&m.settled.track);
    r.extend(&m.settled.est);
    let inp = &m.inputs;
    let (f, d0, d1) = (max_of(&inp.f), max_of(&inp.d0), max_of(&inp.d1));
    r.extend([
        inp.r,
        max_of(&inp.q),
        f,
        d0,
        d1,
        2.0 / lambda * f + d0 + d1 / l,
    ]);
    for k in 0..4 {
        match &m.theorems {
            Some(th) => {
                let o = &th.outcomes[k];
                let asym = th.asymptotic[k].max_ratio().unwrap_or(f64::NAN);
                r.extend([
                    o.worst_ratio,
                    o.worst_ratio_with_tol,
                    o.worst_t,
                    o.violations as f64,
                    asym,
                ]);
            }
            None => r.extend([f64::NAN; 5]),
        }
    }
    r
}

fn field(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        v.to_string()
    }
}

fn part_path(dir: &Path, c: u64) -> PathBuf {
    dir.join("chunks").join(format!("part-{c:06}.csv"))
}

fn read_json(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::input(format!("{}: {e}", path.display())))
}

/// The table formats written besides instances.csv.
#[derive(Clone, Copy, Debug, Default)]
pub struct Formats {
    pub jsonl: bool,
    pub parquet: bool,
}

impl Formats {
    /// Refuses formats this build cannot write, before anything runs.
    fn check(self) -> Result<Self> {
        if self.parquet && !cfg!(feature = "parquet") {
            return Err(Error::input(
                "--parquet: this build has no Parquet support; build with `cargo build --release --features parquet`",
            ));
        }
        Ok(self)
    }
}

#[cfg(feature = "parquet")]
type ParquetOut = crate::reports::parquet::ParquetTable;
#[cfg(not(feature = "parquet"))]
type ParquetOut = NoParquet;

/// Stands in for the Parquet writer in builds without the feature (never constructed:
/// `Formats::check` refuses `--parquet` first).
#[cfg(not(feature = "parquet"))]
enum NoParquet {}

#[cfg(not(feature = "parquet"))]
impl NoParquet {
    fn create(_: &Path, _: &[String]) -> Result<NoParquet> {
        Err(Error::input("this build has no Parquet support"))
    }
    fn write_rows(&mut self, _: &[Vec<f64>]) -> Result<()> {
        match *self {}
    }
    fn finish(self) -> Result<()> {
        match self {}
    }
}

/// Assembles `instances.csv` (and `instances.jsonl`, `instances.parquet`) from the part files
/// of `chunks` chunks, streaming, and returns the summary (also written to `summary.json`).
/// Memory does not grow with the number of instances: the tables stream (Parquet holds one
/// chunk, its row group), and the statistics come from a few more streaming passes over the
/// parts (`reports::stats`).
fn assemble(
    dir: &Path,
    chunks: u64,
    instances: u64,
    header: &[String],
    formats: Formats,
) -> Result<Value> {
    let jsonl = formats.jsonl;
    let parquet_path = dir.join("instances.parquet");
    let parquet_tmp = dir.join(format!("instances.parquet.tmp{}", std::process::id()));
    let mut parquet = if formats.parquet {
        Some(ParquetOut::create(&parquet_tmp, header)?)
    } else {
        None
    };
    // assemble instances.csv from the parts, streaming to a temporary file renamed at the end
    let table_path = dir.join("instances.csv");
    let tmp_path = dir.join(format!("instances.csv.tmp{}", std::process::id()));
    let jsonl_path = dir.join("instances.jsonl");
    let jsonl_tmp = dir.join(format!("instances.jsonl.tmp{}", std::process::id()));
    {
        let file = std::fs::File::create(&tmp_path).map_err(|e| Error::io(&tmp_path, e))?;
        let mut out = std::io::BufWriter::new(file);
        let mut lines = if jsonl {
            let f = std::fs::File::create(&jsonl_tmp).map_err(|e| Error::io(&jsonl_tmp, e))?;
            Some(std::io::BufWriter::new(f))
        } else {
            None
        };
        let io = |e: std::io::Error| Error::io(&table_path, e);
        writeln!(out, "{}", header.join(",")).map_err(io)?;
        for c in 0..chunks {
            let path = part_path(&dir, c);
            let bad = |e: csv::Error| Error::input(format!("{}: {e}", path.display()));
            let mut rd = csv::Reader::from_path(&path).map_err(bad)?;
            let mut group: Vec<Vec<f64>> = Vec::new();
            for rec in rd.records() {
                let rec = rec.map_err(bad)?;
                writeln!(out, "{}", rec.iter().collect::<Vec<_>>().join(",")).map_err(io)?;
                if parquet.is_some() {
                    group.push(rec.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect());
                }
                if let Some(lines) = lines.as_mut() {
                    // one object per instance; empty fields (values that do not exist) are null
                    let obj: serde_json::Map<String, Value> = header
                        .iter()
                        .zip(rec.iter())
                        .map(|(h, v)| {
                            let value = match v.parse::<f64>() {
                                Ok(x) if x.is_finite() => json!(x),
                                _ => Value::Null,
                            };
                            (h.clone(), value)
                        })
                        .collect();
                    writeln!(lines, "{}", Value::Object(obj))
                        .map_err(|e| Error::io(&jsonl_path, e))?;
                }
            }
            if let Some(p) = parquet.as_mut() {
                p.write_rows(&group)?;
            }
        }
        if let Some(p) = parquet.take() {
            p.finish()?;
            std::fs::rename(&parquet_tmp, &parquet_path)
                .map_err(|e| Error::io(&parquet_path, e))?;
        }
        if let Some(lines) = lines {
            let f = lines
                .into_inner()
                .map_err(|e| Error::io(&jsonl_path, e.into_error()))?;
            f.sync_all().map_err(|e| Error::io(&jsonl_path, e))?;
            std::fs::rename(&jsonl_tmp, &jsonl_path).map_err(|e| Error::io(&jsonl_path, e))?;
        }
        let file = out
            .into_inner()
            .map_err(|e| Error::io(&table_path, e.into_error()))?;
        file.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp_path, &table_path).map_err(|e| Error::io(&table_path, e))?;
    // the column statistics, exact, from a few streaming passes over the parts
    let mut rows = |f: &mut dyn FnMut(&[f64])| -> Result<()> {
        let mut row = vec![0.0; header.len()];
        for c in 0..chunks {
            let path = part_path(dir, c);
            let bad = |e: csv::Error| Error::input(format!("{}: {e}", path.display()));
            let mut rd = csv::Reader::from_path(&path).map_err(bad)?;
            for rec in rd.records() {
                let rec = rec.map_err(bad)?;
                for (x, v) in row.iter_mut().zip(rec.iter()) {
                    *x = v.parse().unwrap_or(f64::NAN);
                }
                f(&row);
            }
        }
        Ok(())
    };
    let summaries = crate::reports::stats::summarize(header.len(), &[0.05, 0.5, 0.95], &mut rows)?;
    let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let mut col_stats = serde_json::Map::new();
    for (name, c) in header.iter().zip(&summaries).skip(1) {
        let v = if c.count == 0 {
            json!({ "count": 0, "infinite": c.infinite })
        } else {
            json!({
                "count": c.count, "infinite": c.infinite, "mean": num(c.mean), "std": num(c.std), "min": num(c.min),
                "q05": num(c.quantiles[0]), "q50": num(c.quantiles[1]), "q95": num(c.quantiles[2]),
                "max": num(c.max),
            })
        };
        col_stats.insert(name.clone(), v);
    }
    // total violations per theorem: steps with a violation, summed over the instances
    let mut violations = serde_json::Map::new();
    for k in 1..=4 {
        let col = header
            .iter()
            .position(|h| *h == format!("t{k}_violations"))
            .expect("a table column");
        violations.insert(k.to_string(), json!(summaries[col].sum as u64));
    }
    let summary = json!({
        "instances": instances,
        "violations": violations,
        "columns": col_stats,
    });
    reports::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// `--dry-run`: what the sweep would do, from the validated spec; nothing is written.
fn dry_run(
    spec: &SweepSpec,
    sc: &crate::model::Scenario,
    dir: &Path,
    shard: Option<(u64, u64)>,
    as_json: bool,
) -> Result<()> {
    let chunks = spec.chunks();
    let mine: Vec<u64> = (0..chunks)
        .filter(|c| shard.is_none_or(|(i, n)| c % n == i))
        .collect();
    let finished = mine.iter().filter(|&&c| part_path(dir, c).exists()).count();
    let mine_instances: u64 = mine
        .iter()
        .map(|&c| spec.chunk.min(spec.instances - c * spec.chunk))
        .sum();
    let first: Vec<Instance> = (0..spec.instances.min(3))
        .map(|b| spec.instance(sc, b))
        .collect();
    let plan = json!({
        "spec": spec,
        "seed": spec.seed.to_string(),
        "out": dir.display().to_string(),
        "instances": spec.instances,
        "chunks": chunks,
        "shard": shard.map(|(i, n)| json!({ "index": i, "count": n })),
        "shard_chunks": mine.len(),
        "shard_instances": mine_instances,
        "chunks_already_finished": finished,
        "node_updates": mine_instances as f64
            * (3 * sc.system.n_agents + 1) as f64
            * spec.grid as f64
            * (spec.t_end / spec.dt).round(),
        "first_instances": first,
    });
    if as_json {
        println!("{plan}");
    } else {
        println!(
            "pdesync sweep --dry-run: {} instances in {chunks} chunks of {} (seed {}), M = {}, dt = {}, T = {}",
            spec.instances, spec.chunk, spec.seed, spec.grid, spec.dt, spec.t_end
        );
        if let Some((i, n)) = shard {
            println!(
                "  shard {i}/{n}: {} chunks, {mine_instances} instances",
                mine.len()
            );
        }
        println!(
            "  {:.3e} node-updates to run; {finished} of these chunks already finished in {}",
            plan["node_updates"].as_f64().unwrap_or(0.0),
            dir.display()
        );
        for (b, inst) in first.iter().enumerate() {
            println!(
                "  instance {b}: {}",
                serde_json::to_string(inst).unwrap_or_default()
            );
        }
        println!("  nothing was written");
    }
    Ok(())
}

pub fn sweep(a: &SweepArgs) -> Result<()> {
    let started = Instant::now();
    let origin = a.spec.display().to_string();
    let text = std::fs::read_to_string(&a.spec)
        .map_err(|e| Error::input(format!("cannot read spec '{origin}': {e}")))?;
    let spec = SweepSpec::parse(&text, &a.sets, &origin)?;
    let sc = spec.scenario()?;
    let formats = Formats {
        jsonl: a.jsonl,
        parquet: a.parquet,
    }
    .check()?;
    let grid = Grid::new(spec.grid, spec.dt, spec.t_end)?;
    let check = spec
        .theorems
        .enabled
        .then(|| -> Result<CheckSpec> {
            let mut c = CheckSpec::new(
                SigmaGrid::even(sc.system.lambda, spec.theorems.sigma_points)?,
                spec.theorems.tol,
            )?;
            c.start_step = spec.theorems.from_step;
            Ok(c)
        })
        .transpose()?;
    // validate the batch settings once on instance 0 (t_settle, gains of fixed distributions)
    Batch::new(
        sc.clone(),
        grid,
        vec![spec.instance(&sc, 0)],
        spec.t_settle,
        spec.allow_unproven,
    )?
    .with_noise(spec.seed, spec.noise_hold(), 0)?;

    let dir = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("out").join(
            a.spec
                .file_stem()
                .map(|s| s.to_os_string())
                .unwrap_or_else(|| "sweep".into()),
        )
    });
    let shard = shard_of(&a.shard)?;
    if a.dry_run {
        return dry_run(&spec, &sc, &dir, shard, a.json);
    }
    let manifest_path = match shard {
        Some(sh) => shard_manifest(&dir, sh),
        None => dir.join("manifest.json"),
    };
    let spec_json = serde_json::to_value(&spec).expect("the spec serialises");
    if a.resume {
        let old = read_json(&manifest_path).map_err(|_| {
            Error::input(format!(
                "--resume: no sweep to resume in '{}'",
                dir.display()
            ))
        })?;
        if old["spec"] != spec_json {
            let differs = spec_json
                .as_object()
                .and_then(|o| {
                    o.iter()
                        .find(|(k, v)| old["spec"].get(k.as_str()) != Some(v))
                        .map(|(k, _)| k.clone())
                })
                .unwrap_or_else(|| "?".into());
            return Err(Error::input(format!(
                "--resume: '{}' holds a sweep with a different spec ('{differs}' differs); nothing was changed",
                manifest_path.display()
            )));
        }
    } else if manifest_path.exists() {
        return Err(Error::input(format!(
            "'{}' already holds a sweep; pass --resume to continue it or choose another --out",
            dir.display()
        )));
    }
    reports::prepare_dir(&dir.join("chunks"))?;
    if shard.is_some() {
        reports::prepare_dir(&dir.join("shards"))?;
    }
    if a.resume {
        // temporaries of parts that were being written when the sweep was interrupted
        if let Ok(entries) = std::fs::read_dir(dir.join("chunks")) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().contains(".csv.tmp") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
    let choice = BackendChoice::parse(&spec.backend).expect("validated with the spec");
    let (engine, notice) = Engine::select(choice, a.adapter.as_deref(), spec.precision)?;
    if let Some(n) = notice
        && !a.quiet
    {
        eprintln!("note: {n}");
    }
    let mut manifest = json!({
        "pdesync_version": env!("CARGO_PKG_VERSION"),
        "git": env!("PDESYNC_GIT_ID"),
        "command": "sweep",
        "spec_file": origin,
        "seed": spec.seed.to_string(),
        "spec": spec_json,
        "backend": super::backend_json(&engine, choice),
        "cpu": { "isa": crate::backend::cpu::isa(), "threads": rayon::current_num_threads() },
        "shard": shard.map(|(i, n)| json!({ "index": i, "count": n })),
        "complete": false,
    });
    if !a.resume {
        reports::write_json(&manifest_path, &manifest)?;
    }

    let n = sc.system.n_agents;
    let header = columns(n);
    let chunks = spec.chunks();
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(spec.instances), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} instances  {per_sec}  ETA {eta}")
            .expect("a valid template"),
    );
    let (mut ran, mut skipped, mut simulate_s) = (0u64, 0u64, 0.0);
    for c in 0..chunks {
        let first = c * spec.chunk;
        let count = spec.chunk.min(spec.instances - first);
        if let Some((i, n)) = shard
            && c % n != i
        {
            continue;
        }
        let path = part_path(&dir, c);
        if a.resume && path.exists() {
            skipped += 1;
            bar.inc(count);
            continue;
        }
        let instances: Vec<Instance> = (first..first + count)
            .map(|b| spec.instance(&sc, b))
            .collect();
        let mut batch = Batch::new(
            sc.clone(),
            grid,
            instances,
            spec.t_settle,
            spec.allow_unproven,
        )?
        .with_noise(spec.seed, spec.noise_hold(), first)?;
        batch.theorems = check.clone();
        let progress = |k: usize| bar.inc(k as u64);
        let res = engine
            .simulate(&batch, spec.precision, Some(&progress))
            .map_err(|e| match e {
                Error::NonFinite { instance, t, step } => Error::NonFinite {
                    instance: instance + first as usize,
                    t,
                    step,
                },
                other => other,
            })?;
        simulate_s += res.wall_s;
        let mut w = csv::Writer::from_writer(Vec::new());
        let enc = |e: csv::Error| Error::Encode {
            path: path.clone(),
            message: e.to_string(),
        };
        w.write_record(&header).map_err(enc)?;
        for (k, m) in res.metrics.iter().enumerate() {
            let r = row(
                first + k as u64,
                &batch.instances[k],
                m,
                sc.system.lambda,
                sc.system.l,
            );
            w.write_record(r.iter().map(|&v| field(v))).map_err(enc)?;
        }
        let bytes = w.into_inner().map_err(|e| Error::Encode {
            path: path.clone(),
            message: e.to_string(),
        })?;
        reports::write_atomic(&path, &bytes)?;
        ran += 1;
    }
    bar.finish_and_clear();

    let summary = if shard.is_some() {
        Value::Null
    } else {
        assemble(&dir, chunks, spec.instances, &header, formats)?
    };
    manifest["complete"] = json!(true);
    manifest["timings"] = json!({
        "chunks": chunks, "chunks_run": ran, "chunks_resumed": skipped,
        "simulate_s": simulate_s, "total_s": started.elapsed().as_secs_f64(),
    });
    reports::write_json(&manifest_path, &manifest)?;
    if let Some((i, n)) = shard {
        if !a.quiet {
            println!(
                "pdesync sweep: shard {i}/{n} of '{}' done ({ran} chunks run, {skipped} resumed) in {:.2} s; assemble with: pdesync merge {}",
                sc.name,
                started.elapsed().as_secs_f64(),
                dir.display()
            );
        }
        return Ok(());
    }
    if !a.no_plot {
        crate::reports::sweep_plots::write_sweep_plots(&dir)?;
    }

    if a.json {
        println!("{summary}");
    } else if !a.quiet {
        println!(
            "pdesync sweep: {} instances of '{}' ({} chunks, {} resumed) in {:.2} s -> {}",
            spec.instances,
            sc.name,
            chunks,
            skipped,
            started.elapsed().as_secs_f64(),
            dir.display()
        );
        for k in 1..=4 {
            let s = &summary["columns"][format!("t{k}_worst_ratio_with_tol")];
            println!(
                "  theorem {k}: {} violations; observed/(bound+tol) q50 {} q95 {} max {}",
                summary["violations"][k.to_string()],
                s["q50"],
                s["q95"],
                s["max"]
            );
        }
    }
    Ok(())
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

/// `pdesync merge DIR`: checks that every shard of a sharded sweep finished with the same spec,
/// then assembles the tables, the summary and the plots, and writes `manifest.json`.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let started = Instant::now();
    let formats = Formats {
        jsonl: a.jsonl,
        parquet: a.parquet,
    }
    .check()?;
    let shards_dir = a.dir.join("shards");
    let mut manifests: Vec<(PathBuf, Value)> = Vec::new();
    let entries = std::fs::read_dir(&shards_dir).map_err(|e| {
        Error::input(format!(
            "'{}': no shards to merge ({e})",
            shards_dir.display()
        ))
    })?;
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            let v = read_json(&p)?;
            manifests.push((p, v));
        }
    }
    manifests.sort_by(|x, y| x.0.cmp(&y.0));
    let Some((first_path, first)) = manifests.first().cloned() else {
        return Err(Error::input(format!(
            "'{}' holds no shard manifests",
            shards_dir.display()
        )));
    };
    let count = first["shard"]["count"]
        .as_u64()
        .ok_or_else(|| Error::input(format!("{}: not a shard manifest", first_path.display())))?;
    let mut seen = vec![false; count as usize];
    for (p, m) in &manifests {
        if m["spec"] != first["spec"] || m["shard"]["count"] != first["shard"]["count"] {
            return Err(Error::input(format!(
                "{} disagrees with {} (spec or shard count); nothing was merged",
                p.display(),
                first_path.display()
            )));
        }
        let i = m["shard"]["index"].as_u64().unwrap_or(u64::MAX);
        if i >= count {
            return Err(Error::input(format!(
                "{}: shard index {i} is not below {count}",
                p.display()
            )));
        }
        if m["complete"] != true {
            return Err(Error::input(format!(
                "{}: shard {i} has not finished (rerun it with --resume)",
                p.display()
            )));
        }
        seen[i as usize] = true;
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(Error::input(format!(
            "shard {missing}/{count} is missing from '{}'; nothing was merged",
            shards_dir.display()
        )));
    }
    // shards that resolved different backends (e.g. `auto` on GPU and CPU nodes) agree within
    // the parity tolerance, not bit for bit: merge them, but say so and record each one
    let backend_of = |m: &Value| {
        let b = &m["backend"];
        match b["adapter"].as_str() {
            Some(adapter) => format!("{} ({adapter})", b["name"].as_str().unwrap_or("?")),
            None => b["name"].as_str().unwrap_or("?").to_string(),
        }
    };
    let mut backends: Vec<String> = manifests.iter().map(|(_, m)| backend_of(m)).collect();
    backends.sort();
    backends.dedup();
    if backends.len() > 1 {
        eprintln!(
            "warning: the shards ran on different backends ({}); their rows agree within the GPU/CPU parity tolerance, not bit for bit",
            backends.join(", ")
        );
    }
    let spec: SweepSpec = serde_json::from_value(first["spec"].clone())
        .map_err(|e| Error::input(format!("{}: {e}", first_path.display())))?;
    let sc = spec.scenario()?;
    let chunks = spec.chunks();
    if let Some(c) = (0..chunks).find(|&c| !part_path(&a.dir, c).exists()) {
        return Err(Error::input(format!(
            "{} is missing; nothing was merged",
            part_path(&a.dir, c).display()
        )));
    }
    let header = columns(sc.system.n_agents);
    let summary = assemble(&a.dir, chunks, spec.instances, &header, formats)?;
    let mut manifest = first.clone();
    manifest["shard"] = Value::Null;
    manifest["shards"] = json!(count);
    manifest["shard_backends"] = json!(backends);
    manifest["command"] = json!("sweep + merge");
    manifest["complete"] = json!(true);
    manifest["merge_s"] = json!(started.elapsed().as_secs_f64());
    manifest.as_object_mut().map(|o| o.remove("timings"));
    reports::write_json(&a.dir.join("manifest.json"), &manifest)?;
    if !a.no_plot {
        crate::reports::sweep_plots::write_sweep_plots(&a.dir)?;
    }
    if !a.quiet {
        println!(
            "pdesync merge: {count} shards, {} instances -> {}; violations {}",
            spec.instances,
            a.dir.display(),
            summary["violations"]
        );
    }
    Ok(())
}
