//! The tables and the summary of a finished sweep, assembled from its verified part files:
//! `instances.csv` (and `instances.jsonl`, `instances.parquet`) streamed in instance order,
//! then `summary.json` from a few more streaming passes (`reports::stats`), so memory does not
//! grow with the number of instances. Every output goes to a temporary name and is renamed into
//! place only after its row count equals the spec's instance count.

use super::parts::{self, Expected, PartState};
use crate::error::{Error, Result};
use crate::reports::{self, sweep_table};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The table formats written besides `instances.csv`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Formats {
    /// `instances.jsonl`: one JSON object per instance, null where a value does not exist.
    pub jsonl: bool,
    /// `instances.parquet` (cargo feature `parquet`).
    pub parquet: bool,
}

impl Formats {
    /// Refuses formats this build cannot write, before anything runs.
    pub fn check(self) -> Result<Self> {
        if self.parquet && !cfg!(feature = "parquet") {
            return Err(Error::input(
                "--parquet: this build has no Parquet support; build with `cargo build --release --features parquet`",
            ));
        }
        Ok(self)
    }
}

/// Statistics of one column over the instances (finite values only; infinite ones counted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColumnSummary {
    /// Finite values.
    pub count: u64,
    /// Infinite values (a ratio to a zero bound).
    pub infinite: u64,
    /// Empty fields (values that do not exist); count + infinite + missing = instances.
    #[serde(default)]
    pub missing: u64,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub min: Option<f64>,
    pub q05: Option<f64>,
    pub q50: Option<f64>,
    pub q95: Option<f64>,
    pub max: Option<f64>,
}

/// `summary.json`: the instance count (always the table's row count), the violations of each
/// theorem summed over the instances ("1".."4"), and every column's statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub instances: u64,
    pub violations: BTreeMap<String, u64>,
    pub columns: BTreeMap<String, ColumnSummary>,
    /// A structure sweep's cells, each with its own statistics (empty for a plain sweep).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cells: Vec<CellSummary>,
    /// The instances traced into `traces/` (`[trace]` of the spec).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub traces: Vec<super::traces::TracedInstance>,
}

/// The statistics of one cell of a structure sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    pub cell: u64,
    pub parameters: super::structure::CellParams,
    pub instances: u64,
    pub violations: BTreeMap<String, u64>,
    pub columns: BTreeMap<String, ColumnSummary>,
}

impl Summary {
    /// Reads a run directory's `summary.json`.
    pub fn read(dir: &Path) -> Result<Summary> {
        let path = dir.join("summary.json");
        let bytes = std::fs::read(&path).map_err(|e| Error::read(&path, e))?;
        serde_json::from_slice(&bytes).map_err(|e| Error::input(format!("{}: {e}", path.display())))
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

fn tmp_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Checks every part (`expected(c)` for chunks 0..chunks) and names the first damaged or
/// missing one.
pub fn verify_all<'a>(
    dir: &Path,
    chunks: u64,
    expected: &dyn Fn(u64) -> Expected<'a>,
) -> Result<()> {
    for c in 0..chunks {
        match parts::check_part(dir, &expected(c)) {
            PartState::Finished => {}
            PartState::Missing => {
                return Err(Error::input(format!(
                    "{} is missing",
                    parts::part_path(dir, c).display()
                )));
            }
            PartState::Unrecorded => {
                return Err(Error::input(format!(
                    "{} has no integrity record (its writer was interrupted)",
                    parts::part_path(dir, c).display()
                )));
            }
            PartState::Damaged(why) => {
                return Err(Error::input(format!(
                    "{} is damaged: {why}",
                    parts::part_path(dir, c).display()
                )));
            }
        }
    }
    Ok(())
}

fn parse(v: &str) -> f64 {
    v.parse().unwrap_or(f64::NAN)
}

/// Assembles the tables from the parts of `chunks` chunks (verified by the caller) and writes
/// `summary.json`. Refuses, writing nothing, when the rows read are not `instances`.
pub fn assemble(
    dir: &Path,
    chunks: u64,
    instances: u64,
    header: &[String],
    formats: Formats,
) -> Result<Summary> {
    let table_path = dir.join("instances.csv");
    let jsonl_path = dir.join("instances.jsonl");
    let parquet_path = dir.join("instances.parquet");
    let (table_tmp, jsonl_tmp, parquet_tmp) = (
        tmp_name(&table_path),
        tmp_name(&jsonl_path),
        tmp_name(&parquet_path),
    );
    let cleanup = || {
        for p in [&table_tmp, &jsonl_tmp, &parquet_tmp] {
            let _ = std::fs::remove_file(p);
        }
    };
    let written = write_tables(
        dir,
        chunks,
        header,
        formats,
        (&table_path, &table_tmp),
        (&jsonl_path, &jsonl_tmp),
        &parquet_tmp,
    );
    let rows = match written {
        Ok(rows) => rows,
        Err(e) => {
            cleanup();
            return Err(e);
        }
    };
    if rows != instances {
        cleanup();
        return Err(Error::input(format!(
            "'{}': the parts hold {rows} rows for {instances} instances; nothing was assembled",
            dir.display()
        )));
    }
    let summary = summarize(dir, 0..chunks, header, rows)?;
    let renames = [
        (true, &table_tmp, &table_path),
        (formats.jsonl, &jsonl_tmp, &jsonl_path),
        (formats.parquet, &parquet_tmp, &parquet_path),
    ];
    for (on, tmp, path) in renames {
        if on {
            std::fs::rename(tmp, path).map_err(|e| {
                cleanup();
                Error::rename(path, e)
            })?;
        }
    }
    reports::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// Streams the parts into the temporary tables; returns the rows written.
fn write_tables(
    dir: &Path,
    chunks: u64,
    header: &[String],
    formats: Formats,
    (table_path, table_tmp): (&Path, &Path),
    (jsonl_path, jsonl_tmp): (&Path, &Path),
    parquet_tmp: &Path,
) -> Result<u64> {
    let create = |p: &Path| -> Result<std::io::BufWriter<std::fs::File>> {
        let f = std::fs::File::create(p).map_err(|e| Error::write(p, e))?;
        Ok(std::io::BufWriter::new(f))
    };
    let mut out = create(table_tmp)?;
    let mut lines = if formats.jsonl {
        Some(create(jsonl_tmp)?)
    } else {
        None
    };
    let mut parquet = if formats.parquet {
        Some(ParquetOut::create(parquet_tmp, header)?)
    } else {
        None
    };
    let io = |e: std::io::Error| Error::write(table_path, e);
    writeln!(out, "{}", header.join(",")).map_err(io)?;
    let mut rows = 0u64;
    for c in 0..chunks {
        let mut group: Vec<Vec<f64>> = Vec::new();
        rows += parts::read_rows(dir, c, &mut |rec| {
            writeln!(out, "{}", rec.iter().collect::<Vec<_>>().join(",")).map_err(io)?;
            if parquet.is_some() {
                group.push(rec.iter().map(parse).collect());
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
                    .map_err(|e| Error::write(jsonl_path, e))?;
            }
            Ok(())
        })?;
        if let Some(p) = parquet.as_mut() {
            p.write_rows(&group)?;
        }
    }
    if let Some(p) = parquet.take() {
        p.finish()?;
    }
    let finish = |w: std::io::BufWriter<std::fs::File>, path: &Path| -> Result<()> {
        let f = w
            .into_inner()
            .map_err(|e| Error::write(path, e.into_error()))?;
        f.sync_all().map_err(|e| Error::write(path, e))
    };
    if let Some(lines) = lines {
        finish(lines, jsonl_path)?;
    }
    finish(out, table_path)?;
    Ok(rows)
}

/// The column statistics of the rows of `chunks` (`rows` of them), exact, from a few streaming
/// passes over the parts.
pub fn summarize(
    dir: &Path,
    chunks: std::ops::Range<u64>,
    header: &[String],
    rows: u64,
) -> Result<Summary> {
    let mut each_row = |f: &mut dyn FnMut(&[f64])| -> Result<()> {
        let mut row = vec![0.0; header.len()];
        for c in chunks.clone() {
            parts::read_rows(dir, c, &mut |rec| {
                for (x, v) in row.iter_mut().zip(rec.iter()) {
                    *x = parse(v);
                }
                f(&row);
                Ok(())
            })?;
        }
        Ok(())
    };
    let stats = reports::stats::summarize(header.len(), &[0.05, 0.5, 0.95], &mut each_row)?;
    let num = |x: f64| x.is_finite().then_some(x);
    let mut columns = BTreeMap::new();
    for (name, c) in header.iter().zip(&stats).skip(1) {
        let some = |x: f64| if c.count == 0 { None } else { num(x) };
        columns.insert(
            name.clone(),
            ColumnSummary {
                count: c.count,
                infinite: c.infinite,
                missing: rows.saturating_sub(c.count + c.infinite),
                mean: some(c.mean),
                std: some(c.std),
                min: some(c.min),
                q05: some(c.quantiles[0]),
                q50: some(c.quantiles[1]),
                q95: some(c.quantiles[2]),
                max: some(c.max),
            },
        );
    }
    // total violations per theorem: steps with a violation, summed over the instances
    // (a gains table has no theorem check: no violations to count)
    let mut violations = BTreeMap::new();
    for k in 1..=4 {
        let name = sweep_table::theorem_column(k, "violations");
        if let Some(col) = header.iter().position(|h| *h == name) {
            violations.insert(k.to_string(), stats[col].sum as u64);
        }
    }
    let summary = Summary {
        instances: rows,
        violations,
        columns,
        cells: Vec::new(),
        traces: Vec::new(),
    };
    Ok(summary)
}
