//! Monte Carlo sweeps as a library: a [`SweepSpec`] (distributions over amplitudes, gains,
//! phases and the random term) run chunk by chunk into a run directory, resumable, shardable
//! and merged, with every result file checked before it is trusted. The command line's
//! `pdesync sweep` and `pdesync merge` are thin layers over [`Sweep::run`] and [`merge`].
//!
//! Layout of a run directory:
//! - `manifest.json` — the resolved spec (seed as a string), version, git id, backend, timings;
//!   written first, so that a resumed run can check it continues the same sweep (a shard writes
//!   `shards/shard-IIIII-of-NNNNN.json` instead);
//! - `chunks/part-NNNNNN.csv` and `chunks/part-NNNNNN.json` — one table per chunk and its
//!   integrity record (row count, length, CRC-32, spec fingerprint; [`parts`]), so an
//!   interrupted sweep loses at most the chunks in flight and a damaged part is found;
//! - `instances.csv` (and `.jsonl`, `.parquet`) — all rows in instance order
//!   ([`crate::reports::sweep_table`] is the schema), assembled from the parts at the end;
//! - `summary.json` — count, mean, std, min, q05, q50, q95, max of every column; violations
//!   ([`Summary`]);
//! - `.lock` (and `shards/*.lock`) — held while a process writes ([`lock`]).

pub mod assemble;
pub mod lock;
pub mod parts;
pub mod spec;
pub mod structure;
pub mod traces;

pub use assemble::{CellSummary, ColumnSummary, Formats, Summary};
pub use spec::{Analysis, SweepSpec};
pub use structure::{CellParams, StructureSpec};
pub use traces::{TraceSpec, TracedInstance};

use crate::backend::{BackendChoice, Engine};
use crate::batch::BatchOptions;
use crate::batch::memory::Footprint;
use crate::batch::{Batch, Cancel};
use crate::discretisation::Grid;
use crate::error::{Error, Result};
use crate::gains::GainsSpec;
use crate::model::GainRange;
use crate::model::{Instance, Scenario};
use crate::reports::{self, gains_table, sweep_table};
use crate::signals::table::InputTable;
use crate::theory::SigmaGrid;
use crate::theory::check::CheckSpec;
use parts::{Expected, PartState};
use serde::Serialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Shard `index` of `count`: the chunks c with c mod count = index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub fn new(index: u64, count: u64) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(Error::invalid(
                "shard",
                format!("shard {index}/{count}: the shard index must be below the shard count"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// Parses `i/N`.
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = || {
            Error::invalid(
                "shard",
                format!("--shard {text}: expected i/N with 0 <= i < N"),
            )
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let i: u64 = i.trim().parse().map_err(|_| bad())?;
        let n: u64 = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n).map_err(|_| {
            Error::invalid(
                "shard",
                format!("--shard {text}: the shard index must be below the shard count"),
            )
        })
    }

    /// The shard of a Slurm job array task (SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT), if
    /// both are set.
    pub fn from_slurm_env() -> Result<Option<Shard>> {
        match (
            std::env::var("SLURM_ARRAY_TASK_ID"),
            std::env::var("SLURM_ARRAY_TASK_COUNT"),
        ) {
            (Ok(i), Ok(n)) => Shard::parse(&format!("{i}/{n}")).map(Some),
            _ => Ok(None),
        }
    }

    pub fn owns(&self, chunk: u64) -> bool {
        chunk % self.count == self.index
    }

    fn manifest_path(&self, dir: &Path) -> PathBuf {
        dir.join("shards")
            .join(format!("shard-{:05}-of-{:05}.json", self.index, self.count))
    }
}

/// What a running sweep or merge reports (from worker threads too).
#[derive(Debug)]
pub enum Event<'a> {
    /// `auto` fell back to the CPU, and why.
    Notice(&'a str),
    /// Something the user should know that does not stop the run.
    Warning(&'a str),
    /// Instances finished of this process's share (resumed chunks included).
    Progress { done: u64, total: u64 },
    /// A chunk whose part file is damaged runs again.
    Rerun {
        chunk: u64,
        path: &'a Path,
        reason: &'a str,
    },
}

/// What `--dry-run` prints: the plan of a sweep, from its validated spec; nothing is written.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    pub out: String,
    pub instances: u64,
    pub chunk: u64,
    pub chunks: u64,
    pub shard: Option<Shard>,
    pub shard_chunks: u64,
    pub shard_instances: u64,
    /// This share's chunks whose parts in the run directory passed their checks.
    pub chunks_already_finished: u64,
    /// This share's chunks whose parts are damaged (they would run again on resume).
    pub chunks_damaged: Vec<u64>,
    pub node_updates: f64,
    /// What one chunk allocates while it runs (on the cpu, with this process's threads; the
    /// largest over the cells).
    pub chunk_memory: Footprint,
    pub first_instances: Vec<Instance>,
    /// A structure sweep's cells (empty for a plain sweep).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cells: Vec<CellPlan>,
}

/// One cell of a structure sweep's plan.
#[derive(Clone, Debug, Serialize)]
pub struct CellPlan {
    pub cell: u64,
    pub parameters: CellParams,
    /// Its chunks are first_chunk .. first_chunk + chunks.
    pub first_chunk: u64,
    pub chunks: u64,
    /// Of this shard's chunks, in this cell.
    pub shard_chunks: u64,
    pub node_updates: f64,
    pub chunk_memory: Footprint,
}

/// One cell of a sweep (a plain sweep has one): its parameters and what its chunks run with.
#[derive(Clone, Debug)]
struct Cell {
    params: CellParams,
    /// The cell's plain spec (its values at the top level, no structure).
    spec: SweepSpec,
    scenario: Scenario,
    grid: Grid,
    check: Option<CheckSpec>,
    /// The spec's tabulated inputs on the cell's grid (resolved once; every chunk shares it).
    inputs: Option<std::sync::Arc<crate::signals::table::StepInputs>>,
    /// Where each column of the cell's own table goes in the sweep's header.
    columns: Vec<usize>,
}

impl Cell {
    /// Validates a cell's plain spec (every distribution, the grid, the theorem check, the
    /// tabulated inputs on its grid, a batch of its first instance).
    fn new(params: CellParams, spec: SweepSpec, table: Option<&InputTable>) -> Result<Cell> {
        let scenario = spec.scenario()?;
        let grid = Grid::new(spec.grid, spec.dt, spec.t_end)?;
        let check = spec
            .theorems
            .enabled
            .then(|| -> Result<CheckSpec> {
                let mut c = CheckSpec::new(
                    SigmaGrid::even(scenario.system.lambda, spec.theorems.sigma_points)?,
                    spec.theorems.tol,
                )?;
                c.start_step = spec.theorems.from_step;
                Ok(c)
            })
            .transpose()?;
        let mut cell = Cell {
            params,
            spec,
            scenario,
            grid,
            check,
            inputs: None,
            columns: Vec::new(),
        };
        // t_settle and the fixed parts of the instances, once, on instance 0; the table
        // checked against N, M and the steps
        let first = cell.batch(vec![cell.spec.instance(&cell.scenario, 0)], 0)?;
        if let Some(t) = table {
            cell.inputs = first.with_inputs(t)?.inputs;
        }
        Ok(cell)
    }

    /// A batch of this cell's `instances` with its theorem check, the random term's counter
    /// ids starting at `first_draw` (draw ids are contiguous within a cell).
    fn batch(&self, instances: Vec<Instance>, first_draw: u64) -> Result<Batch> {
        let s = &self.spec;
        let mut batch = Batch::with_options(
            self.scenario.clone(),
            self.grid,
            instances,
            BatchOptions {
                t_settle: s.t_settle,
                gains: GainRange::allowing_unproven(s.allow_unproven),
            },
        )?
        .with_noise(s.seed, s.noise_hold(), first_draw)?;
        batch.theorems = self.check.clone();
        batch.inputs = self.inputs.clone();
        Ok(batch)
    }

    /// The columns of the cell's own table (`sweep_table` or `gains_table` for its N).
    fn own_columns(&self) -> Vec<String> {
        match self.spec.analysis {
            Analysis::Simulate => {
                sweep_table::columns(self.scenario.system.n_agents, self.inputs.is_some())
            }
            Analysis::Gains => gains_table::columns(self.scenario.system.n_agents),
        }
    }
}

/// What a finished `Sweep::run` did.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The summary of the assembled tables (None for a shard: `merge` assembles).
    pub summary: Option<Summary>,
    pub chunks: u64,
    pub chunks_run: u64,
    /// Chunks whose verified parts were kept.
    pub chunks_resumed: u64,
    /// Chunks run again because their parts were damaged.
    pub chunks_rerun: u64,
    /// "cpu" or "gpu".
    pub backend: &'static str,
    pub simulate_s: f64,
    pub total_s: f64,
}

/// A sweep over a run directory: its spec validated, its shard, formats and adapter chosen.
#[derive(Clone, Debug)]
pub struct Sweep {
    spec: SweepSpec,
    /// The cells (one for a plain sweep), in the order of their chunks and rows.
    cells: Vec<Cell>,
    dir: PathBuf,
    shard: Option<Shard>,
    formats: Formats,
    adapter: Option<String>,
    origin: String,
    fingerprint: String,
    /// The fingerprint of the whole spec, `instances` included, that parts written before
    /// sweeps could grow carry: they are accepted when the spec is the same.
    legacy_fingerprint: String,
    header: Vec<String>,
    cancel: Option<Cancel>,
}

impl Sweep {
    /// Validates the spec (every distribution, the grid, the theorem check, a batch of its
    /// first instance) for a run in `dir`.
    /// A structure sweep validates every cell and names the cell in its errors.
    pub fn new(mut spec: SweepSpec, dir: impl Into<PathBuf>) -> Result<Sweep> {
        // the tabulated inputs, read once; their bytes' checksum joins the spec (so its
        // fingerprint and --resume's comparison cover the table itself)
        let table = match &spec.inputs {
            None => None,
            Some(p) => {
                let path = Path::new(p);
                let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
                if spec.analysis != Analysis::Simulate {
                    return Err(Error::invalid(
                        "inputs",
                        "inputs: apply to simulations (analysis = \"gains\" computes the worst inputs itself)",
                    ));
                }
                spec.inputs_crc32 = Some(parts::checksum(&bytes));
                Some(InputTable::from_csv_reader(&bytes[..], p)?)
            }
        };
        let table = table.as_ref();
        let mut cells = if spec.structure.is_empty() {
            let params = CellParams::of(&spec.scenario()?, &spec);
            vec![Cell::new(params, spec.clone(), table)?]
        } else {
            let sc = Scenario::with_overrides(
                &spec.scenario,
                spec.agents,
                spec.alpha,
                spec.lambda,
                spec.l,
            )?;
            structure::cells(&spec, CellParams::of(&sc, &spec))?
                .into_iter()
                .enumerate()
                .map(|(c, p)| {
                    Cell::new(p, structure::cell_spec(&spec, &p), table)
                        .map_err(|e| e.in_context(format_args!("cell {c} ({})", p.describe())))
                })
                .collect::<Result<Vec<Cell>>>()?
        };
        let fingerprint = Sweep::fingerprint_of(&spec);
        let legacy_fingerprint = Sweep::legacy_fingerprint_of(&spec);
        // the header: the widest cell's columns, after the cell's own columns in a structure
        // sweep; a cell with fewer agents leaves the other agents' fields empty
        let widest = cells
            .iter()
            .max_by_key(|c| c.scenario.system.n_agents)
            .expect("at least one cell")
            .own_columns();
        let header: Vec<String> = if spec.structure.is_empty() {
            widest
        } else {
            std::iter::once(widest[0].clone())
                .chain(std::iter::once(structure::CELL.to_string()))
                .chain(structure::KEYS.map(String::from))
                .chain(widest[1..].iter().cloned())
                .collect()
        };
        if let Some(t) = &spec.trace {
            if spec.analysis != Analysis::Simulate {
                return Err(Error::invalid(
                    "trace",
                    "trace: applies to simulations (analysis = \"gains\" has no trajectories)",
                ));
            }
            let dts: Vec<f64> = cells.iter().map(|c| c.params.dt).collect();
            t.validate(&header, spec.instances * cells.len() as u64, &dts)?;
        }
        for cell in &mut cells {
            cell.columns = cell
                .own_columns()
                .iter()
                .map(|name| {
                    header
                        .iter()
                        .position(|h| h == name)
                        .expect("the widest cell has every column")
                })
                .collect();
        }
        Ok(Sweep {
            spec,
            cells,
            dir: dir.into(),
            shard: None,
            formats: Formats::default(),
            adapter: None,
            origin: String::new(),
            fingerprint,
            legacy_fingerprint,
            header,
            cancel: None,
        })
    }

    /// Runs only this shard's chunks (`merge` assembles the shards).
    pub fn with_shard(mut self, shard: Option<Shard>) -> Sweep {
        self.shard = shard;
        self
    }

    /// Also writes these table formats (refused when this build cannot write them).
    pub fn with_formats(mut self, formats: Formats) -> Result<Sweep> {
        self.formats = formats.check()?;
        Ok(self)
    }

    /// The GPU adapter whose name contains `name` (default WGPU_ADAPTER_NAME).
    pub fn with_adapter(mut self, name: Option<String>) -> Sweep {
        self.adapter = name;
        self
    }

    /// Stops the run with [`Error::Interrupted`] once `cancel` is set: the chunk in flight is
    /// abandoned (its part is not written), the finished parts stay, and `run(true, ..)`
    /// continues from them.
    pub fn with_cancel(mut self, cancel: Cancel) -> Sweep {
        self.cancel = Some(cancel);
        self
    }

    /// Where the spec came from (recorded in the manifest).
    pub fn with_origin(mut self, origin: impl Into<String>) -> Sweep {
        self.origin = origin.into();
        self
    }

    pub fn spec(&self) -> &SweepSpec {
        &self.spec
    }
    /// The scenario (of the first cell in a structure sweep).
    pub fn scenario(&self) -> &Scenario {
        &self.cells[0].scenario
    }
    /// The parameters of every cell (one for a plain sweep), in the order of the rows.
    pub fn cells(&self) -> Vec<CellParams> {
        self.cells.iter().map(|c| c.params).collect()
    }
    /// Whether the spec has a `[structure]` (the table has the cell columns).
    pub fn is_structured(&self) -> bool {
        !self.spec.structure.is_empty()
    }
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn shard(&self) -> Option<Shard> {
        self.shard
    }
    /// The table's columns.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// A fingerprint of the spec (CRC-32 of its JSON without `instances`), recorded with every
    /// part: a part depends on the spec and its chunk's range (recorded beside it), not on how
    /// many instances the sweep has, so a sweep that grows keeps its parts.
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    fn fingerprint_of(spec: &SweepSpec) -> String {
        let mut value = serde_json::to_value(spec).expect("the spec serialises");
        if let Some(o) = value.as_object_mut() {
            o.remove("instances");
            o.remove("trace");
        }
        parts::checksum(value.to_string().as_bytes())
    }

    fn legacy_fingerprint_of(spec: &SweepSpec) -> String {
        let text = serde_json::to_string(spec).expect("the spec serialises");
        parts::checksum(text.as_bytes())
    }

    /// The cell of chunk `c` and the chunk's first instance within its cell.
    fn chunk_cell(&self, c: u64) -> (usize, u64) {
        let per_cell = self.spec.chunks_per_cell();
        ((c / per_cell) as usize, (c % per_cell) * self.spec.chunk)
    }

    /// The first global instance id and the instance count of chunk `c` (rows are cell-major:
    /// instance j of cell k has id k·instances + j).
    pub fn chunk_range(&self, c: u64) -> (u64, u64) {
        let (cell, j) = self.chunk_cell(c);
        let first = cell as u64 * self.spec.instances + j;
        (first, self.spec.chunk.min(self.spec.instances - j))
    }

    /// Instances of the whole sweep (`instances` in every cell).
    pub fn total_instances(&self) -> u64 {
        self.spec.instances * self.cells.len() as u64
    }

    /// The parameters of global instance `b`: instance j = b mod instances of cell
    /// b / instances, drawn from (seed, cell, j) (`structure::draw_id`).
    pub fn instance(&self, b: u64) -> Instance {
        let (cell, j) = (b / self.spec.instances, b % self.spec.instances);
        let c = &self.cells[cell as usize];
        c.spec
            .instance_drawn(&c.scenario, j, structure::draw_id(cell, j))
    }

    /// A cell's row in the sweep's header: the cell's columns, its own row scattered into place
    /// (empty fields for the agents it lacks).
    fn full_row(&self, cell: usize, own: Vec<f64>) -> Vec<f64> {
        if !self.is_structured() {
            return own;
        }
        let c = &self.cells[cell];
        let mut row = vec![f64::NAN; self.header.len()];
        for (&at, v) in c.columns.iter().zip(own) {
            row[at] = v;
        }
        row[1] = cell as f64;
        row[2..2 + structure::KEYS.len()].copy_from_slice(&c.params.values());
        row
    }

    fn expected(&self, c: u64) -> Expected<'_> {
        let (first, rows) = self.chunk_range(c);
        Expected {
            chunk: c,
            first,
            rows,
            spec: &self.fingerprint,
            legacy_spec: &self.legacy_fingerprint,
            header: &self.header,
        }
    }

    /// The chunks this process runs.
    fn my_chunks(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.spec.chunks()).filter(|&c| self.shard.is_none_or(|s| s.owns(c)))
    }

    fn manifest_path(&self) -> PathBuf {
        match self.shard {
            Some(s) => s.manifest_path(&self.dir),
            None => self.dir.join("manifest.json"),
        }
    }

    /// The state of chunk `c`'s part in the run directory.
    pub fn part_state(&self, c: u64) -> PartState {
        parts::check_part(&self.dir, &self.expected(c))
    }

    /// The plan: chunks, this shard's share, the parts already finished (checked), the work.
    pub fn plan(&self) -> Plan {
        let mine: Vec<u64> = self.my_chunks().collect();
        let mut finished = 0;
        let mut damaged = Vec::new();
        for &c in &mine {
            match self.part_state(c) {
                PartState::Finished => finished += 1,
                PartState::Missing | PartState::Unrecorded => {}
                PartState::Damaged(_) => damaged.push(c),
            }
        }
        let shard_instances: u64 = mine.iter().map(|&c| self.chunk_range(c).1).sum();
        let s = &self.spec;
        let per_cell = s.chunks_per_cell();
        let cells: Vec<CellPlan> = self
            .cells
            .iter()
            .enumerate()
            .map(|(k, cell)| {
                let first_chunk = k as u64 * per_cell;
                let own: Vec<u64> = (first_chunk..first_chunk + per_cell)
                    .filter(|&c| self.shard.is_none_or(|s| s.owns(c)))
                    .collect();
                let instances: u64 = own.iter().map(|&c| self.chunk_range(c).1).sum();
                let p = &cell.params;
                CellPlan {
                    cell: k as u64,
                    parameters: cell.params,
                    first_chunk,
                    chunks: per_cell,
                    shard_chunks: own.len() as u64,
                    node_updates: instances as f64
                        * (3 * p.agents + 1) as f64
                        * p.grid as f64
                        * cell.grid.steps as f64,
                    chunk_memory: self.cell_footprint(k),
                }
            })
            .collect();
        Plan {
            out: self.dir.display().to_string(),
            instances: self.total_instances(),
            chunk: s.chunk,
            chunks: s.chunks(),
            shard: self.shard,
            shard_chunks: mine.len() as u64,
            shard_instances,
            chunks_already_finished: finished,
            chunks_damaged: damaged,
            node_updates: cells.iter().map(|c| c.node_updates).sum(),
            chunk_memory: self.chunk_footprint(),
            first_instances: (0..self.total_instances().min(3))
                .map(|b| self.instance(b))
                .collect(),
            cells: if self.is_structured() {
                cells
            } else {
                Vec::new()
            },
        }
    }

    /// What one chunk allocates while it runs on the cpu (its first instance's shape; the
    /// largest over the cells).
    pub fn chunk_footprint(&self) -> Footprint {
        (0..self.cells.len())
            .map(|k| self.cell_footprint(k))
            .max_by_key(|f| f.total())
            .expect("at least one cell")
    }

    /// What one chunk of cell `k` allocates while it runs on the cpu.
    fn cell_footprint(&self, k: usize) -> Footprint {
        let cell = &self.cells[k];
        let s = &cell.spec;
        let first = self.instance(k as u64 * s.instances);
        match s.analysis {
            Analysis::Gains => crate::gains::footprint(
                &GainsSpec {
                    horizon: s.horizon,
                    allow_unproven: s.allow_unproven,
                    ..GainsSpec::new(cell.scenario.system, first.gains, s.grid, s.dt)
                },
                None,
            ),
            Analysis::Simulate => {
                let bytes = match s.precision {
                    crate::Precision::F32 => 4,
                    crate::Precision::F64 => 8,
                };
                let lanes = crate::backend::cpu::lanes_for(
                    s.precision,
                    s.chunk.min(s.instances) as usize,
                    rayon::current_num_threads(),
                    3 * cell.scenario.system.n_agents + 1,
                    s.grid + 1,
                );
                let waves = cell.scenario.signals.f_waves();
                crate::batch::memory::footprint(&crate::batch::memory::Shape {
                    agents: cell.scenario.system.n_agents,
                    grid: s.grid,
                    instances: s.chunk.min(s.instances) as usize,
                    waves,
                    value_bytes: bytes,
                    lanes,
                    in_flight: rayon::current_num_threads(),
                    theorems: cell.check.is_some(),
                    traced: 0,
                    samples: 0,
                    profiles: false,
                    tabulated: 0,
                })
            }
        }
    }

    /// Checks the run directory's manifest: a fresh run needs none, a resumed one this spec's
    /// or a spec that differs only in a larger `instances` (then returns the old count: the
    /// sweep grows). Any other difference is refused naming every differing key.
    fn check_manifest(&self, resume: bool, spec_json: &Value) -> Result<Option<u64>> {
        let path = self.manifest_path();
        if !resume {
            reports::refuse_other_kind(&self.dir, "sweep")?;
            if path.exists() {
                return Err(Error::input(format!(
                    "'{}' already holds a sweep; pass --resume to continue it or choose another --out",
                    self.dir.display()
                )));
            }
            return Ok(None);
        }
        let old = read_json(&path).map_err(|_| {
            Error::input(format!(
                "--resume: no sweep to resume in '{}'",
                self.dir.display()
            ))
        })?;
        let mut differences = Vec::new();
        spec_differences("", &old["spec"], spec_json, &mut differences);
        // the traces are drawn after the parts: they may change on --resume
        differences.retain(|(k, _, _)| k != "trace" && !k.starts_with("trace."));
        let old_instances = old["spec"]["instances"].as_u64();
        let grows = match (old_instances, differences.as_slice()) {
            (Some(n), [(key, _, _)]) if key == "instances" && self.spec.instances > n => Some(n),
            _ => None,
        };
        if grows.is_some() && self.cells.len() > 1 {
            return Err(Error::input(format!(
                "--resume: '{}' holds a structure sweep of {} cells, which cannot grow (its rows are cell-major: every cell's ids would move); nothing was changed. Run the larger spec with --out a new directory",
                path.display(),
                self.cells.len()
            )));
        }
        if differences.is_empty() || grows.is_some() {
            return Ok(grows);
        }
        let listed: Vec<String> = differences
            .iter()
            .map(|(k, a, b)| format!("{k}: {a} -> {b}"))
            .collect();
        Err(Error::input(format!(
            "--resume: '{}' holds a sweep with a different spec ({}); nothing was changed. Only a larger 'instances' may change on --resume; run this spec with --out a new directory",
            path.display(),
            listed.join("; ")
        )))
    }

    /// Runs the sweep (`resume`: keep the chunks whose parts pass their checks, run the rest),
    /// assembles the tables and the summary unless this is a shard, and completes the manifest.
    /// `on` receives progress, notices and the chunks run again (from worker threads too).
    pub fn run(&self, resume: bool, on: &(dyn Fn(Event) + Sync)) -> Result<Outcome> {
        let started = Instant::now();
        let dir = &self.dir;
        // nothing is created for a resume that has nothing to resume (checked again under the
        // lock by `check_manifest`)
        reports::refuse_other_kind(dir, "sweep")?;
        if resume && !self.manifest_path().exists() {
            return Err(Error::input(format!(
                "--resume: no sweep to resume in '{}'; nothing was changed",
                dir.display()
            )));
        }
        reports::prepare_dir(dir)?;
        reports::dir_kind::mark_dir(dir, "sweep")?;
        reports::prepare_dir(&dir.join("chunks"))?;
        if self.shard.is_some() {
            reports::prepare_dir(&dir.join("shards"))?;
        }
        let _lock = match self.shard {
            Some(s) => lock::shard(dir, s.index, s.count)?,
            None => lock::exclusive(dir)?,
        };
        let spec_json = serde_json::to_value(&self.spec).expect("the spec serialises");
        let grown_from = self.check_manifest(resume, &spec_json)?;
        if resume {
            parts::remove_temporaries(dir);
        }
        // a grown sweep: the chunk that was partial at the old end runs again whole
        if let Some(old) = grown_from {
            let chunk = self.spec.chunk;
            if old % chunk != 0 && self.shard.is_none_or(|s| s.owns(old / chunk)) {
                let c = old / chunk;
                parts::remove_part(dir, c)?;
                // a warning, shown under --quiet too: a finished chunk runs again
                on(Event::Warning(&format!(
                    "the sweep grows from {old} to {} instances: chunk {c} held the last {} and runs again with {}",
                    self.spec.instances,
                    old % chunk,
                    self.chunk_range(c).1
                )));
            }
        }
        let choice = self.spec.backend;
        // the gains analysis runs its impulse engine on the cpu in f64 (`crate::gains`)
        let (engine, notice) = match self.spec.analysis {
            Analysis::Simulate => {
                // a cell's batch only the cpu takes (tabulated f per node): auto picks the cpu
                let cpu_only = (self.cells.iter())
                    .any(|c| c.inputs.as_deref().is_some_and(|t| t.cpu_only().is_some()));
                let adapter = self.adapter.as_deref();
                Engine::select_for(choice, adapter, self.spec.precision, cpu_only)?
            }
            Analysis::Gains => (Engine::Cpu, None),
        };
        let engine = engine.with_gpu_kernel(self.spec.gpu_kernel);
        if let Some(n) = notice {
            on(Event::Notice(&n));
        }
        let mut manifest = json!({
            "pdesync_version": env!("CARGO_PKG_VERSION"),
            "git": env!("PDESYNC_GIT_ID"),
            "command": "sweep",
            "spec_file": self.origin,
            "seed": self.spec.seed.to_string(),
            "spec": spec_json,
            "spec_fingerprint": self.fingerprint,
            "backend": engine.describe(choice),
            "cpu": { "isa": crate::backend::cpu::isa(), "threads": rayon::current_num_threads() },
            "shard": self.shard,
            "complete": false,
            "grown_from_instances": grown_from,
        });
        let manifest_path = self.manifest_path();
        // a grown sweep's manifest holds the new spec from its start: an interrupted growth
        // resumes with it
        if !resume || grown_from.is_some() {
            reports::write_json(&manifest_path, &manifest)?;
        }

        let total: u64 = self.my_chunks().map(|c| self.chunk_range(c).1).sum();
        let done = AtomicU64::new(0);
        let advance = |k: u64| {
            let d = done.fetch_add(k, Ordering::Relaxed) + k;
            on(Event::Progress { done: d, total });
        };
        let (mut ran, mut kept, mut rerun, mut simulate_s) = (0u64, 0u64, 0u64, 0.0);
        let mut chunk_s = Vec::new();
        for c in self.my_chunks() {
            let count = self.chunk_range(c).1;
            if resume {
                match self.part_state(c) {
                    PartState::Finished => {
                        kept += 1;
                        advance(count);
                        continue;
                    }
                    PartState::Missing | PartState::Unrecorded => {}
                    PartState::Damaged(reason) => {
                        on(Event::Rerun {
                            chunk: c,
                            path: &parts::part_path(dir, c),
                            reason: &reason,
                        });
                        rerun += 1;
                    }
                }
            }
            crate::batch::cancel::check(self.cancel.as_ref())?;
            let s = self.run_chunk(&engine, c, &|k| advance(k as u64))?;
            simulate_s += s;
            chunk_s.push(s);
            ran += 1;
        }

        let summary = match self.shard {
            Some(_) => None,
            None => {
                assemble::verify_all(dir, self.spec.chunks(), &|c| self.expected(c))?;
                let mut summary = self.assemble(self.formats)?;
                self.write_traces(&engine, choice, &mut summary, on)?;
                Some(summary)
            }
        };
        manifest["complete"] = json!(true);
        manifest["timings"] = json!({
            "chunks": self.spec.chunks(), "chunks_run": ran, "chunks_resumed": kept,
            "chunks_rerun": rerun, "simulate_s": simulate_s, "chunk_s": chunk_s,
            "total_s": started.elapsed().as_secs_f64(),
        });
        if let Some((compiles, compile_s)) = engine.shader_compiles() {
            // the step shader is compiled once per device and shape, not once per chunk
            manifest["gpu"] = json!({
                "shader_compiles": compiles,
                "compile_s": compile_s,
                "kernel": engine.gpu_kernel_run(),
                "buffer_sets": engine.gpu_buffer_sets(),
                // devices this process opened (one, unless a device was lost and reopened)
                "device_creations": crate::backend::gpu::device_creations(),
            });
        }
        reports::write_json(&manifest_path, &manifest)?;
        Ok(Outcome {
            summary,
            chunks: self.spec.chunks(),
            chunks_run: ran,
            chunks_resumed: kept,
            chunks_rerun: rerun,
            backend: engine.name(),
            simulate_s,
            total_s: started.elapsed().as_secs_f64(),
        })
    }

    /// Simulates chunk `c` (or computes its gains) and writes its part; returns the wall time of
    /// the computation.
    fn run_chunk(&self, engine: &Engine, c: u64, progress: &(dyn Fn(usize) + Sync)) -> Result<f64> {
        if self.spec.analysis == Analysis::Gains {
            return self.gains_chunk(c, progress);
        }
        let (first, count) = self.chunk_range(c);
        let (k, j) = self.chunk_cell(c);
        let cell = &self.cells[k];
        let instances: Vec<Instance> = (first..first + count).map(|b| self.instance(b)).collect();
        let mut batch = cell.batch(instances, structure::draw_id(k as u64, j))?;
        batch.cancel = self.cancel.clone();
        let res = engine
            .simulate(&batch, self.spec.precision, Some(progress))
            .map_err(|e| match e {
                Error::NonFinite { instance, t, step } => Error::NonFinite {
                    instance: instance + first as usize,
                    t,
                    step,
                },
                other => other,
            })?;
        let sys = &cell.scenario.system;
        let rows: Vec<Vec<f64>> = res
            .metrics
            .iter()
            .zip(&batch.instances)
            .enumerate()
            .map(|(i, (m, inst))| {
                let own = sweep_table::row(
                    first + i as u64,
                    inst,
                    m,
                    sys.lambda,
                    sys.l,
                    cell.inputs.is_some(),
                );
                self.full_row(k, own)
            })
            .collect();
        parts::write_part(&self.dir, &self.expected(c), &rows)?;
        Ok(res.wall_s)
    }
}

impl Sweep {
    /// Simulates the instances `[trace]` picks again with a trace (the run `pdesync run` does:
    /// the instance's parameters and draws, the sweep's precision, on `engine`) into
    /// `traces/instance-IIIIII/`, and lists them in the summary (written again).
    fn write_traces(
        &self,
        engine: &Engine,
        choice: BackendChoice,
        summary: &mut Summary,
        on: &(dyn Fn(Event) + Sync),
    ) -> Result<()> {
        let Some(spec) = &self.spec.trace else {
            // a [trace] dropped on --resume: the summary lists none, so none stays
            return self.remove_stale_traces(&[], on);
        };
        let chosen = spec.select(&self.dir.join("instances.csv"))?;
        // traces of an earlier selection (a changed [trace] on --resume, a grown sweep whose
        // worst instances changed) would sit beside the summary's index unlisted
        self.remove_stale_traces(&chosen, on)?;
        for t in &chosen {
            crate::batch::cancel::check(self.cancel.as_ref())?;
            let started = Instant::now();
            let b = t.instance;
            let (k, j) = (b / self.spec.instances, b % self.spec.instances);
            let cell = &self.cells[k as usize];
            let mut batch = cell
                .batch(vec![self.instance(b)], structure::draw_id(k, j))?
                .with_trace(vec![0], spec.sample_every, false)?;
            batch.cancel = self.cancel.clone();
            let res = engine.simulate(&batch, self.spec.precision, None)?;
            let settings = crate::reports::run_dir::RunSettings {
                sample_every: spec.sample_every,
                inputs: self.spec.inputs.clone(),
                precision: self.spec.precision,
                allow_unproven: cell.spec.allow_unproven,
                backend: engine.describe(choice),
                gpu_kernel: json!(engine.gpu_kernel_run()),
                total_s: started.elapsed().as_secs_f64(),
            };
            let mut record = crate::reports::run_dir::RunRecord::new(&batch, &res, &settings)?;
            record.manifest["sweep"] = json!({
                "instance": b, "cell": k, "draw_id": structure::draw_id(k, j).to_string(),
                "reason": t.reason, "spec_fingerprint": self.fingerprint,
            });
            record.write(&traces::trace_dir(&self.dir, b), true)?;
            on(Event::Notice(&format!(
                "traced instance {b} ({}) into {}",
                t.reason, t.dir
            )));
        }
        summary.traces = chosen;
        reports::write_json(&self.dir.join("summary.json"), summary)?;
        Ok(())
    }

    /// Removes the `traces/instance-IIIIII/` directories of instances not in `keep`, with a
    /// warning each (they are pdesync's own output, rewritten by any run that traces them).
    fn remove_stale_traces(
        &self,
        keep: &[TracedInstance],
        on: &(dyn Fn(Event) + Sync),
    ) -> Result<()> {
        let root = self.dir.join("traces");
        let Ok(entries) = std::fs::read_dir(&root) else {
            return Ok(());
        };
        let mut stale: Vec<(u64, PathBuf)> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                let id: u64 = name.strip_prefix("instance-")?.parse().ok()?;
                (!keep.iter().any(|t| t.instance == id)).then(|| (id, e.path()))
            })
            .collect();
        stale.sort();
        for (id, path) in stale {
            std::fs::remove_dir_all(&path).map_err(|e| Error::remove(&path, e))?;
            // a warning, not a notice: files go, and --quiet must not hide that
            on(Event::Warning(&format!(
                "removed the trace of instance {id} ({}): not among the instances [trace] picks now",
                traces::trace_dir_name(id)
            )));
        }
        Ok(())
    }

    /// Assembles the tables and `summary.json` from the verified parts; a structure sweep's
    /// summary also holds every cell's statistics.
    fn assemble(&self, formats: Formats) -> Result<Summary> {
        let chunks = self.spec.chunks();
        let mut summary = assemble::assemble(
            &self.dir,
            chunks,
            self.total_instances(),
            &self.header,
            formats,
        )?;
        if self.is_structured() {
            let per_cell = self.spec.chunks_per_cell();
            for (k, cell) in self.cells.iter().enumerate() {
                let range = k as u64 * per_cell..(k as u64 + 1) * per_cell;
                let s = assemble::summarize(&self.dir, range, &self.header, self.spec.instances)?;
                summary.cells.push(CellSummary {
                    cell: k as u64,
                    parameters: cell.params,
                    instances: s.instances,
                    violations: s.violations,
                    columns: s.columns,
                });
            }
            reports::write_json(&self.dir.join("summary.json"), &summary)?;
        }
        Ok(summary)
    }

    /// The exact gains of every gain vector of chunk `c`, one row each.
    fn gains_chunk(&self, c: u64, progress: &(dyn Fn(usize) + Sync)) -> Result<f64> {
        let started = Instant::now();
        let (first, count) = self.chunk_range(c);
        let (k, _) = self.chunk_cell(c);
        let cell = &self.cells[k];
        let mut rows = Vec::with_capacity(count as usize);
        for b in first..first + count {
            crate::batch::cancel::check(self.cancel.as_ref())?;
            let spec = GainsSpec {
                horizon: cell.spec.horizon,
                allow_unproven: cell.spec.allow_unproven,
                ..GainsSpec::new(
                    cell.scenario.system,
                    self.instance(b).gains,
                    cell.spec.grid,
                    cell.spec.dt,
                )
            };
            let report = crate::gains::compute(&spec)
                .map_err(|e| e.in_context(format_args!("instance {b}")))?;
            rows.push(self.full_row(k, gains_table::row(b, &report)));
            progress(1);
        }
        parts::write_part(&self.dir, &self.expected(c), &rows)?;
        Ok(started.elapsed().as_secs_f64())
    }
}

/// The leaves where two specs (as JSON) differ, as (dotted key, old, new); a key one side lacks
/// shows as `(absent)`.
fn spec_differences(
    prefix: &str,
    old: &Value,
    new: &Value,
    out: &mut Vec<(String, String, String)>,
) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => spec_differences(&key(k), x, y, out),
                    (x, y) => out.push((
                        key(k),
                        x.map_or("(absent)".into(), short_json),
                        y.map_or("(absent)".into(), short_json),
                    )),
                }
            }
        }
        (a, b) if a != b => out.push((prefix.to_string(), short_json(a), short_json(b))),
        _ => {}
    }
}

/// A JSON value as a spec would write it: strings without quotes, numbers in short form (5,
/// not 5.0).
fn short_json(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Number(n) if n.is_f64() => n.as_f64().map_or(n.to_string(), |x| x.to_string()),
        other => other.to_string(),
    }
}

/// Refuses an exact-gains result (`gains --out DIR`) for a sweep's directory whose system or
/// scheme differs: the sweep's plots draw gains.json as the exact gain of its instances, which
/// holds only for the same N, alpha, lambda, l, M and dt. Other directories are not checked.
pub fn check_gains_fit(dir: &Path, gains: &GainsSpec) -> Result<()> {
    let is_sweep = reports::written_by(dir).is_some_and(|c| c.starts_with("sweep"));
    if !is_sweep {
        return Ok(());
    }
    let manifest = read_json(&dir.join("manifest.json"))?;
    let spec: SweepSpec = serde_json::from_value(manifest["spec"].clone()).map_err(|e| {
        Error::input(format!(
            "{}: not a sweep's spec ({e})",
            dir.join("manifest.json").display()
        ))
    })?;
    if !spec.structure.is_empty() {
        return Err(Error::input(format!(
            "gains --out: '{}' holds a structure sweep (cells over {}), whose plots draw no single exact gain; choose another --out, or add analysis = \"gains\" to the structure spec for every cell's gains",
            dir.display(),
            spec.structure.keys().join(", ")
        )));
    }
    let sweep = spec.scenario()?.system;
    let mine = &gains.system;
    let mut differ = Vec::new();
    let mut compare = |key: &str, theirs: f64, ours: f64| {
        if theirs != ours {
            differ.push(format!("{key} = {theirs} there, {ours} here"));
        }
    };
    compare("N", sweep.n_agents as f64, mine.n_agents as f64);
    compare("alpha", sweep.alpha, mine.alpha);
    compare("lambda", sweep.lambda, mine.lambda);
    compare("l", sweep.l, mine.l);
    compare("grid", spec.grid as f64, gains.grid as f64);
    compare("dt", spec.dt, gains.dt);
    if differ.is_empty() {
        return Ok(());
    }
    Err(Error::input(format!(
        "gains --out: '{}' holds a sweep of another system or grid ({}); its plots would draw these gains as its own: choose another --out or match the flags",
        dir.display(),
        differ.join(", ")
    )))
}

fn read_json(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::input(format!("{}: {e}", path.display())))
}

/// What a finished [`merge`] did.
#[derive(Clone, Debug)]
pub struct MergeOutcome {
    pub summary: Summary,
    pub shards: u64,
    pub instances: u64,
    /// The backends the shards resolved ("cpu", "gpu (adapter)"), deduplicated.
    pub backends: Vec<String>,
}

/// Assembles a sharded sweep in `dir`: every shard must have finished with the same spec and
/// every part must pass its checks (else nothing is merged and the error names the file); then
/// the tables, the summary and `manifest.json` are written.
pub fn merge(dir: &Path, formats: Formats, on: &(dyn Fn(Event) + Sync)) -> Result<MergeOutcome> {
    let started = Instant::now();
    let formats = formats.check()?;
    let shards_dir = dir.join("shards");
    let entries = std::fs::read_dir(&shards_dir).map_err(|e| {
        Error::input(format!(
            "'{}': no shards to merge ({e})",
            shards_dir.display()
        ))
    })?;
    let _lock = lock::exclusive(dir)?;
    let mut manifests: Vec<(PathBuf, Value)> = Vec::new();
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
        on(Event::Warning(&format!(
            "the shards ran on different backends ({}); their rows agree within the GPU/CPU parity tolerance, not bit for bit",
            backends.join(", ")
        )));
    }
    let spec: SweepSpec = serde_json::from_value(first["spec"].clone())
        .map_err(|e| Error::input(format!("{}: {e}", first_path.display())))?;
    let sweep = Sweep::new(spec, dir)?;
    let chunks = sweep.spec.chunks();
    assemble::verify_all(dir, chunks, &|c| sweep.expected(c)).map_err(|e| {
        Error::input(format!(
            "{e}; nothing was merged (rerun its shard with --resume)"
        ))
    })?;
    let mut summary = sweep.assemble(formats)?;
    if sweep.spec.trace.is_some() {
        let engine = match Engine::select(sweep.spec.backend, None, sweep.spec.precision) {
            Ok((engine, _)) => engine,
            Err(e) => {
                on(Event::Warning(&format!(
                    "the traces run on the cpu: the spec's backend is not available here ({e})"
                )));
                Engine::Cpu
            }
        };
        sweep.write_traces(&engine, sweep.spec.backend, &mut summary, on)?;
    }
    let mut manifest = first.clone();
    manifest["shard"] = Value::Null;
    manifest["shards"] = json!(count);
    manifest["shard_backends"] = json!(backends);
    manifest["command"] = json!("sweep + merge");
    manifest["complete"] = json!(true);
    manifest["merge_s"] = json!(started.elapsed().as_secs_f64());
    manifest.as_object_mut().map(|o| o.remove("timings"));
    reports::write_json(&dir.join("manifest.json"), &manifest)?;
    Ok(MergeOutcome {
        instances: summary.instances,
        summary,
        shards: count,
        backends,
    })
}
