//! What `pdesync run --out DIR` writes (`trace.csv`, `summary.json`, `manifest.json` and the
//! trace plots), as data first ([`RunRecord`]) and then as files ([`RunRecord::write`]): the
//! command line and the Python bindings both build a record from a finished one-instance
//! batch, so their files are the same.

use super::{instance_summary, prepare_dir, run_plots, trace_csv, write_atomic, write_json};
use crate::batch::{Batch, BatchResult, Precision};
use crate::error::{Error, Result};
use serde_json::{Value, json};
use std::path::Path;

/// How a traced run was asked for and where it ran: what the manifest records beyond the
/// batch and its result.
#[derive(Clone, Debug)]
pub struct RunSettings {
    /// Interval between trace rows (time units).
    pub sample_every: f64,
    /// The tabulated inputs' file, if any.
    pub inputs: Option<String>,
    pub precision: Precision,
    pub allow_unproven: bool,
    /// The backend's record (`Engine::describe`).
    pub backend: Value,
    /// The GPU kernel that ran (`Engine::gpu_kernel_run`), null on the CPU.
    pub gpu_kernel: Value,
    /// Seconds from the start of the command to the end of the simulation.
    pub total_s: f64,
}

/// The outputs of one traced instance (instance 0 of its batch), in memory.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// trace.csv's bytes.
    pub trace_csv: Vec<u8>,
    pub summary: Value,
    pub manifest: Value,
}

impl RunRecord {
    /// The record of instance 0 of `batch`, traced in `res`.
    pub fn new(batch: &Batch, res: &BatchResult, s: &RunSettings) -> Result<RunRecord> {
        let (m, trace) = match (res.metrics.first(), res.traces.first()) {
            (Some(m), Some(t)) => (m, t),
            _ => return Err(Error::input("a run needs one traced instance")),
        };
        let n = batch.n_agents();
        let t_settle = batch.grid.t(batch.settle_step);
        let mut summary = instance_summary(m, t_settle);
        summary["scenario"] = json!(batch.scenario.name);
        summary["instances"] = json!(1);
        summary["t_end"] = json!(batch.grid.t_end());
        let inst = &batch.instances[0];
        let manifest = json!({
            "pdesync_version": env!("CARGO_PKG_VERSION"),
            "command": "run",
            "created_unix_s": std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
            "parameters": {
                "scenario": batch.scenario.name,
                "N": n,
                "alpha": batch.scenario.system.alpha,
                "lambda": batch.scenario.system.lambda,
                "l": batch.scenario.system.l,
                "gains": inst.gains,
                "D0": inst.amplitudes.D0,
                "D1": inst.amplitudes.D1,
                "A": inst.amplitudes.A,
                "A0": inst.amplitudes.A0,
                "A1": inst.amplitudes.A1,
                "noise": {
                    "d0": inst.noise.d0, "d1": inst.noise.d1, "f": inst.noise.f,
                    "hold_steps": batch.noise.hold_steps, "seed": batch.noise.seed.to_string(),
                },
                "grid": batch.grid.m,
                "dt": batch.grid.dt,
                "steps": batch.grid.steps,
                "t_end": batch.grid.t_end(),
                "t_settle": t_settle,
                "sample_every": s.sample_every,
                "inputs": s.inputs,
                // the instance's factor of the tabulated inputs (a sweep's draw; 1 in a run)
                "inputs_scale": batch.inputs.as_ref().map(|_| inst.inputs_scale),
                "precision": s.precision.name(),
                "allow_unproven": s.allow_unproven,
                "theorem_check": batch.theorems.as_ref().map(|c| json!({
                    "sigma": c.sigma.sigma,
                    "tol": c.tol.map_or(json!("default: 20 h^2 max(1, largest input sup)"), |t| json!(t)),
                })),
            },
            "backend": s.backend,
            "cpu": { "isa": res.isa, "lanes": res.lanes, "threads": res.threads },
            "gpu_kernel": s.gpu_kernel,
            "timings": {
                "simulate_s": res.wall_s,
                "total_s": s.total_s,
            },
            "scenario": batch.scenario,
        });
        Ok(RunRecord {
            trace_csv: trace_csv(trace, n)?,
            summary,
            manifest,
        })
    }

    /// Writes trace.csv, summary.json, manifest.json and (with `plot`) trace.png / trace.svg
    /// into `dir` (created if missing; refused when another command's output is there, see
    /// [`super::refuse_other_kind`]); returns the names written, in that order.
    pub fn write(&self, dir: &Path, plot: bool) -> Result<Vec<String>> {
        self.write_to(dir, plot, false)
    }

    /// [`RunRecord::write`]; with `force` also into another kind's directory or a non-empty one
    /// pdesync did not write (never a sweep's: [`super::dir_kind::check_dir`]).
    pub fn write_to(&self, dir: &Path, plot: bool, force: bool) -> Result<Vec<String>> {
        super::dir_kind::check_dir(dir, "run", force)?;
        prepare_dir(dir)?;
        super::dir_kind::mark_dir(dir, "run")?;
        write_atomic(&dir.join("trace.csv"), &self.trace_csv)?;
        write_json(&dir.join("summary.json"), &self.summary)?;
        write_json(&dir.join("manifest.json"), &self.manifest)?;
        let mut files = vec!["trace.csv".to_string()];
        if plot {
            files.extend(run_plots::write_run_plot(dir)?);
        }
        files.extend(["summary.json".to_string(), "manifest.json".to_string()]);
        Ok(files)
    }
}
