//! Files a run leaves behind: `trace.csv`, `summary.json`, `manifest.json`.
//! Every file is written to a temporary name and renamed into place, so a reader never sees a
//! half-written file and an interrupted run never leaves one.

pub mod dir_kind;
pub mod figures;
pub mod gains_table;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod plots;
pub mod run_dir;
pub mod run_plots;
pub mod stats;
pub mod sweep_plots;
pub mod sweep_table;
mod table;

use crate::error::{Error, Result};
use crate::metrics::{InstanceMetrics, Snapshot, Sups, Trace, max_of};
use crate::theory::check::TheoremReport;
use serde::Serialize;
use serde_json::{Value, json};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Creates the output directory (and parents) and checks that it can be written.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir).map_err(|e| Error::write(dir, e))?;
    let probe = dir.join(".pdesync-write-test");
    fs::write(&probe, b"").map_err(|e| Error::write(dir, e))?;
    let _ = fs::remove_file(&probe);
    Ok(())
}

/// The command that wrote `dir` ("run", "sweep", ...), from its manifest.json, if any.
pub fn written_by(dir: &Path) -> Option<String> {
    let bytes = fs::read(dir.join("manifest.json")).ok()?;
    let v: Value = serde_json::from_slice(&bytes).ok()?;
    v["command"].as_str().map(String::from)
}

/// Refuses `dir` for a command of kind `kind` when another kind's output, or a non-empty
/// directory pdesync did not write, is there ([`dir_kind::check_dir`] without `--force`).
pub fn refuse_other_kind(dir: &Path, kind: &str) -> Result<()> {
    dir_kind::check_dir(dir, kind, false)
}

/// Writes `bytes` to `path` atomically (temporary file in the same directory, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp: PathBuf = {
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        name.push(format!(".tmp{}", std::process::id()));
        path.with_file_name(name)
    };
    let write = || -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = fs::remove_file(&tmp);
        Error::write(path, e)
    })
}

pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text = serde_json::to_vec_pretty(value).map_err(|e| Error::Encode {
        path: path.into(),
        message: e.to_string(),
    })?;
    text.push(b'\n');
    write_atomic(path, &text)
}

/// The columns of `trace.csv`: t, track_max, est_max, sync, J, track_1..N, est_1..N (then the
/// bounds of [`trace_bound_header`] when the check reported them).
pub fn trace_header(n: usize) -> Vec<String> {
    let mut h: Vec<String> = ["t", "track_max", "est_max", "sync", "J"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend((1..=n).map(|i| format!("track_{i}")));
    h.extend((1..=n).map(|i| format!("est_{i}")));
    h
}

/// The bound columns `trace.csv` has when the run's theorem check reported them: Theorem 1's
/// bound per agent (`t1_bound_i`, on est_i), Theorem 2's (`t2_bound_i`, on track_i), Theorem 3's
/// (`t3_bound`, on sync) and Theorem 4's (`t4_bound_i`, on J_i), and the discretisation
/// tolerance `tol` (a violation is observed > bound + tol); empty before the check starts.
pub fn trace_bound_header(n: usize) -> Vec<String> {
    let mut h: Vec<String> = (1..=n).map(|i| format!("t1_bound_{i}")).collect();
    h.extend((1..=n).map(|i| format!("t2_bound_{i}")));
    h.push("t3_bound".into());
    h.extend((1..=n).map(|i| format!("t4_bound_{i}")));
    h.push("tol".into());
    h
}

fn trace_row(s: &Snapshot) -> Vec<f64> {
    let mut row = vec![s.t, s.track_max(), s.est_max(), s.sync, s.j];
    row.extend(&s.track);
    row.extend(&s.est);
    row
}

fn bound_row(b: &crate::theory::check::Bounds) -> Vec<f64> {
    let mut row = b.est.clone();
    row.extend(&b.track);
    row.push(b.sync);
    row.extend(&b.closed_loop);
    row.push(b.tol);
    row
}

/// A CSV field: shortest round-trip decimal, empty for NaN.
fn csv_number(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        v.to_string()
    }
}

/// The decimated trace as a table: trace.csv's header (with the bound columns where the check
/// ran) and one row of numbers per sample (NaN where a bound does not exist yet).
pub fn trace_table(trace: &Trace, n: usize) -> (Vec<String>, Vec<Vec<f64>>) {
    let with_bounds = !trace.bounds.is_empty() && trace.bounds.len() == trace.samples.len();
    let mut header = trace_header(n);
    if with_bounds {
        header.extend(trace_bound_header(n));
    }
    let rows = trace
        .samples
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let mut row = trace_row(s);
            if with_bounds {
                row.extend(bound_row(&trace.bounds[k]));
            }
            row
        })
        .collect();
    (header, rows)
}

/// The decimated trace as CSV (full precision, shortest round-trip decimal form).
pub fn trace_csv(trace: &Trace, n: usize) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let enc = |e: csv::Error| Error::Encode {
        path: "trace.csv".into(),
        message: e.to_string(),
    };
    let (header, rows) = trace_table(trace, n);
    w.write_record(header).map_err(enc)?;
    for row in rows {
        w.write_record(row.iter().map(|&v| csv_number(v)))
            .map_err(enc)?;
    }
    w.into_inner().map_err(|e| Error::Encode {
        path: "trace.csv".into(),
        message: e.to_string(),
    })
}

fn sups_json(s: &Sups) -> Value {
    json!({
        "track_max": max_of(&s.track),
        "est_max": max_of(&s.est),
        "sync": s.sync,
        "J": s.j,
        "track": s.track,
        "est": s.est,
        "closed_loop": s.closed_loop,
    })
}

fn snapshot_json(s: &Snapshot) -> Value {
    json!({
        "t": s.t,
        "track_max": s.track_max(),
        "est_max": s.est_max(),
        "sync": s.sync,
        "J": s.j,
        "track": s.track,
        "est": s.est,
        "closed_loop": s.closed_loop,
        "norm_u": s.norm_u,
        "norm_v": s.norm_v,
        "norm_qh": s.norm_qh,
        "norm_uref": s.norm_uref,
    })
}

/// The check of Theorems 1-4 as JSON: one entry per theorem ("1".."4") with `worst_ratio`,
/// `worst_t`, `worst_agent`, `violations` and the asymptotic comparison.
pub fn theorems_json(r: &TheoremReport) -> Value {
    let mut out = serde_json::Map::new();
    for (k, (o, a)) in r.outcomes.iter().zip(&r.asymptotic).enumerate() {
        out.insert(
            (k + 1).to_string(),
            json!({
                "worst_ratio": finite_or_null(o.worst_ratio),
                "worst_t": o.worst_t,
                "worst_agent": o.worst_agent,
                "worst_ratio_with_tol": o.worst_ratio_with_tol,
                "worst_t_with_tol": o.worst_t_with_tol,
                "violations": o.violations,
                "asymptotic": a,
            }),
        );
    }
    Value::Object(out)
}

/// JSON has no infinity: an infinite ratio (a zero bound exceeded) is written as null.
fn finite_or_null(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The summary of one instance: sups over [0, T] and [t_settle, T], the values at T, the
/// running sups of the inputs and the theorem check.
pub fn instance_summary(m: &InstanceMetrics, t_settle: f64) -> Value {
    let theorems = m
        .theorems
        .as_ref()
        .map(theorems_json)
        .unwrap_or(Value::Null);
    json!({
        "theorems": theorems,
        "t_settle": t_settle,
        "sup": sups_json(&m.sup),
        "settled_sup": sups_json(&m.settled),
        "final": snapshot_json(&m.last),
        "input_sups": {
            "r": m.inputs.r,
            "q": m.inputs.q,
            "f": m.inputs.f,
            "d0": m.inputs.d0,
            "d1": m.inputs.d1,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("pdesync-reports-{}", std::process::id()));
        prepare_dir(&dir).unwrap();
        let p = dir.join("a.json");
        write_json(&p, &json!({"x": 1})).unwrap();
        write_json(&p, &json!({"x": 2})).unwrap();
        let v: Value = serde_json::from_slice(&fs::read(&p).unwrap()).unwrap();
        assert_eq!(v["x"], 2);
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn trace_csv_has_the_documented_columns() {
        let mut s = Snapshot::zeros(2);
        s.t = 0.5;
        s.track = vec![0.1, 0.3];
        s.est = vec![0.2, 0.05];
        s.sync = 0.25;
        s.j = 4.0;
        let trace = Trace {
            instance: 0,
            samples: vec![s],
            fields: vec![],
            bounds: vec![],
        };
        let text = String::from_utf8(trace_csv(&trace, 2).unwrap()).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next().unwrap(),
            "t,track_max,est_max,sync,J,track_1,track_2,est_1,est_2"
        );
        assert_eq!(lines.next().unwrap(), "0.5,0.3,0.2,0.25,4,0.1,0.3,0.2,0.05");
    }
}
