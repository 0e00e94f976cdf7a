//! Worst cases traced: `[trace]` of a sweep spec picks instances (the `worst` K by a table
//! column, and/or listed ids) that are simulated again at the end with a trace — the run
//! `pdesync run` does, with the instance's parameters, its draws and the sweep's precision and
//! backend — into `traces/instance-IIIIII/` (`trace.csv`, `summary.json`, `manifest.json`,
//! `trace.png`). `summary.json` of the sweep lists them under `traces`.

use crate::error::{Error, Result};
use crate::reports::sweep_table;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// At most this many traced instances per sweep (each is a run directory with its plots).
pub const MAX_TRACES: usize = 100;

/// `[trace]`: which instances to trace and how often to sample them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceSpec {
    /// Trace the `worst` instances with the largest value of column `by`.
    #[serde(default)]
    pub worst: usize,
    /// A column of the table (default: Theorem 2's worst observed / (bound + tol)).
    #[serde(default = "default_by")]
    pub by: String,
    /// And these instance ids (the table's `instance`).
    #[serde(default)]
    pub instances: Vec<u64>,
    /// Interval between trace rows, a whole number of steps (default 0.01, as `pdesync run`).
    #[serde(default = "default_sample_every")]
    pub sample_every: f64,
}

fn default_by() -> String {
    sweep_table::theorem_column(2, "worst_ratio_with_tol")
}
fn default_sample_every() -> f64 {
    0.01
}

/// One traced instance, as `summary.json` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TracedInstance {
    pub instance: u64,
    /// Why: `worst 1 by t2_worst_ratio_with_tol` or `listed`.
    pub reason: String,
    /// Its value of the `by` column (None where it is empty or not finite).
    pub value: Option<f64>,
    /// Its run directory, relative to the sweep's.
    pub dir: String,
}

impl TraceSpec {
    /// Checks the spec against the table's header, the instance count and every cell's dt.
    pub fn validate(&self, header: &[String], total: u64, dts: &[f64]) -> Result<()> {
        if !header.contains(&self.by) {
            let numeric: Vec<&str> = header
                .iter()
                .filter(|h| h.contains("ratio") || h.ends_with("_settled"))
                .map(String::as_str)
                .take(4)
                .collect();
            return Err(Error::input(format!(
                "trace.by: '{}' is not a column of the table (e.g. {})",
                self.by,
                numeric.join(", ")
            )));
        }
        if let Some(&b) = self.instances.iter().find(|&&b| b >= total) {
            return Err(Error::input(format!(
                "trace.instances: instance {b} does not exist (the sweep has {total})"
            )));
        }
        if self.worst + self.instances.len() > MAX_TRACES {
            return Err(Error::input(format!(
                "trace: at most {MAX_TRACES} traced instances, asked for {} worst and {} listed",
                self.worst,
                self.instances.len()
            )));
        }
        crate::model::positive("trace.sample_every", self.sample_every)?;
        for &dt in dts {
            crate::discretisation::steps_in("trace.sample_every", self.sample_every, dt)?;
        }
        Ok(())
    }

    /// The instances to trace, from the assembled `instances.csv`: the `worst` largest finite
    /// values of `by` (ties: the lower id first), then the listed ids not already chosen.
    pub fn select(&self, table: &Path) -> Result<Vec<TracedInstance>> {
        let bad = |e: csv::Error| Error::input(format!("{}: {e}", table.display()));
        let mut rd = csv::Reader::from_path(table).map_err(bad)?;
        let header = rd.headers().map_err(bad)?.clone();
        let col = header
            .iter()
            .position(|h| h == self.by)
            .ok_or_else(|| Error::input(format!("{}: no column '{}'", table.display(), self.by)))?;
        let mut values: Vec<(u64, Option<f64>)> = Vec::new();
        for rec in rd.records() {
            let rec = rec.map_err(bad)?;
            let id: u64 = rec[0]
                .parse()
                .map_err(|_| Error::input(format!("{}: bad instance id", table.display())))?;
            let v = rec[col].parse::<f64>().ok().filter(|v| v.is_finite());
            values.push((id, v));
        }
        let mut ranked: Vec<(u64, f64)> = values
            .iter()
            .filter_map(|&(id, v)| v.map(|v| (id, v)))
            .collect();
        ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut chosen: Vec<TracedInstance> = ranked
            .iter()
            .take(self.worst)
            .enumerate()
            .map(|(k, &(id, v))| TracedInstance {
                instance: id,
                reason: format!("worst {} by {}", k + 1, self.by),
                value: Some(v),
                dir: trace_dir_name(id),
            })
            .collect();
        for &id in &self.instances {
            if chosen.iter().all(|t| t.instance != id) {
                let value = values.iter().find(|(b, _)| *b == id).and_then(|(_, v)| *v);
                chosen.push(TracedInstance {
                    instance: id,
                    reason: "listed".into(),
                    value,
                    dir: trace_dir_name(id),
                });
            }
        }
        Ok(chosen)
    }
}

/// `traces/instance-000017`.
pub fn trace_dir_name(id: u64) -> String {
    format!("traces/instance-{id:06}")
}

/// The run directory of a traced instance.
pub fn trace_dir(sweep_dir: &Path, id: u64) -> PathBuf {
    sweep_dir.join(trace_dir_name(id))
}
