//! `Sweep` (a spec, TOML text or a dict as JSON, over a run directory: plan, run with resume
//! and shards, summary) and `merge`. The run directory, its parts, locks and tables are the
//! library's (`pdesync::sweep`): a sweep from Python writes what `pdesync sweep` writes.

use crate::detach;
use crate::errors::{input, to_py};
use pdesync::batch::Cancel;
use pdesync::sweep::{self, Event, Formats, Shard, SweepSpec};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// What a run reported since the last poll: the latest progress and the messages in order.
#[derive(Default)]
struct Events {
    progress: Option<(u64, u64)>,
    messages: Vec<(&'static str, String)>,
}

impl Events {
    fn record(&mut self, e: Event) {
        match e {
            Event::Progress { done, total } => self.progress = Some((done, total)),
            Event::Notice(n) => self.messages.push(("notice", n.to_string())),
            Event::Warning(w) => self.messages.push(("warning", w.to_string())),
            Event::Rerun {
                chunk,
                path,
                reason,
            } => self.messages.push((
                "rerun",
                format!("{}: {reason}; running chunk {chunk} again", path.display()),
            )),
        }
    }

    /// Calls `on_event(kind, value)`: ("progress", (done, total)) or (kind, message).
    fn deliver(&mut self, py: Python<'_>, on_event: Option<&Py<PyAny>>) -> PyResult<()> {
        let Some(f) = on_event else {
            self.messages.clear();
            self.progress = None;
            return Ok(());
        };
        for (kind, text) in self.messages.drain(..) {
            f.call1(py, (kind, text))?;
        }
        if let Some(p) = self.progress.take() {
            f.call1(py, ("progress", p))?;
        }
        Ok(())
    }
}

/// A spec from TOML text, or from JSON text (a dict from Python) turned into TOML, so that
/// both are validated by the same parser with the same messages.
fn spec_of(text: &str, is_json: bool, sets: &[String], origin: &str) -> PyResult<SweepSpec> {
    let toml_text = if is_json {
        let value: toml::Value = serde_json::from_str(text)
            .map_err(|e| input(format!("{origin}: not a spec ({e}; a dict of str keys, numbers, strings, booleans, lists and dicts, no None)")))?;
        toml::to_string(&value).map_err(|e| input(format!("{origin}: {e}")))?
    } else {
        text.to_string()
    };
    SweepSpec::parse(&toml_text, sets, origin).map_err(to_py)
}

fn formats(jsonl: bool, parquet: bool) -> PyResult<Formats> {
    Formats { jsonl, parquet }.check().map_err(to_py)
}

#[pyclass(module = "pdesync._core", frozen, name = "SweepCore")]
pub struct PySweep {
    sweep: sweep::Sweep,
}

#[pymethods]
impl PySweep {
    #[new]
    #[pyo3(signature = (text, is_json, origin, out, sets, shard, jsonl, parquet, adapter))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        text: &str,
        is_json: bool,
        origin: &str,
        out: PathBuf,
        sets: Vec<String>,
        shard: Option<String>,
        jsonl: bool,
        parquet: bool,
        adapter: Option<String>,
    ) -> PyResult<PySweep> {
        let spec = spec_of(text, is_json, &sets, origin)?;
        let shard = shard.map(|s| Shard::parse(&s)).transpose().map_err(to_py)?;
        let sweep = sweep::Sweep::new(spec, out)
            .map_err(to_py)?
            .with_shard(shard)
            .with_formats(formats(jsonl, parquet)?)
            .map_err(to_py)?
            .with_adapter(adapter)
            .with_origin(origin);
        Ok(PySweep { sweep })
    }

    /// The plan (`sweep --dry-run`) as JSON text.
    fn plan_json(&self) -> String {
        serde_json::to_string(&self.sweep.plan()).expect("a plan serialises")
    }

    /// The validated spec as JSON text.
    fn spec_json(&self) -> String {
        serde_json::to_string(self.sweep.spec()).expect("a spec serialises")
    }

    /// The run directory.
    #[getter]
    fn out(&self) -> PathBuf {
        self.sweep.dir().to_path_buf()
    }

    /// The table's column names.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.sweep.header().to_vec()
    }

    /// Runs (or resumes) the sweep; `on_event(kind, value)` is called from this thread with
    /// the progress and messages. Returns the outcome as a dict.
    #[pyo3(signature = (resume, on_event=None, threads=None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        resume: bool,
        on_event: Option<Py<PyAny>>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let cancel = Cancel::new();
        let sweep = self.sweep.clone().with_cancel(cancel.clone());
        let events = Mutex::new(Events::default());
        let record = |e: Event| events.lock().unwrap_or_else(|p| p.into_inner()).record(e);
        let poll = |py: Python<'_>| {
            let mut ev = std::mem::take(&mut *events.lock().unwrap_or_else(|p| p.into_inner()));
            ev.deliver(py, on_event.as_ref())
        };
        let outcome = detach::run(py, threads, &cancel, poll, || sweep.run(resume, &record))?;
        // what came after the last poll
        std::mem::take(&mut *events.lock().unwrap_or_else(|p| p.into_inner()))
            .deliver(py, on_event.as_ref())?;
        let d = pyo3::types::PyDict::new(py);
        d.set_item("chunks", outcome.chunks)?;
        d.set_item("chunks_run", outcome.chunks_run)?;
        d.set_item("chunks_resumed", outcome.chunks_resumed)?;
        d.set_item("chunks_rerun", outcome.chunks_rerun)?;
        d.set_item("backend", outcome.backend)?;
        d.set_item("simulate_s", outcome.simulate_s)?;
        d.set_item("total_s", outcome.total_s)?;
        d.set_item(
            "summary",
            outcome
                .summary
                .map(|s| serde_json::to_string(&s).expect("a summary serialises")),
        )?;
        Ok(d)
    }
}

/// `merge(dir)`: assembles a sharded sweep; returns its summary as JSON text.
#[pyfunction]
#[pyo3(signature = (dir, jsonl=false, parquet=false))]
pub fn merge(py: Python<'_>, dir: PathBuf, jsonl: bool, parquet: bool) -> PyResult<String> {
    let formats = formats(jsonl, parquet)?;
    let cancel = Cancel::new();
    let out = detach::run(
        py,
        None,
        &cancel,
        |_| Ok(()),
        || sweep::merge(&dir, formats, &|_| {}),
    )?;
    Ok(serde_json::to_string(&out.summary).expect("a summary serialises"))
}
