//! The plot of one run (`pdesync run`, `pdesync plot RUN_DIR`): `trace.png` and `trace.svg`
//! from `trace.csv`, three panels over t — the tracking errors ||u_i - u_ref|| and the
//! estimation errors |q_i - qh_i(0)| of every agent, and the synchronisation error with the
//! closed-loop functional J (the quantities of the paper's Figures 1-3 and 6), on log axes, each
//! with its theorem's bound where the run's check reported it (`t*_bound*` columns).

use super::plots::{Panel, Series, write_figure};
use super::table::Columns;
use crate::error::{Error, Result};
use std::path::Path;

/// Writes `trace.png` and `trace.svg` into `run_dir` from its `trace.csv`; returns their names.
pub fn write_run_plot(run_dir: &Path) -> Result<Vec<String>> {
    let table = Columns::read(&run_dir.join("trace.csv"))?;
    if table.rows() == 0 {
        return Err(Error::input(format!(
            "{}: no rows",
            run_dir.join("trace.csv").display()
        )));
    }
    let t = table.col("t")?;
    let series = |name: &str, label: &str| -> Result<Series> {
        Ok(Series {
            label: label.into(),
            x: t.clone(),
            y: table.col(name)?,
        })
    };
    let per_agent = |prefix: &str| -> Result<Vec<Series>> {
        (1..)
            .map(|i| format!("{prefix}_{i}"))
            .take_while(|name| table.has(name))
            .enumerate()
            .map(|(i, name)| series(&name, &format!("agent {}", i + 1)))
            .collect()
    };
    // each theorem's bound over the observed errors, when the run's check reported them (the
    // envelope over agents: the largest and smallest per-agent bound)
    // drawn as bound + tol, what the check compares with
    let tol = table.col("tol").unwrap_or_else(|_| vec![0.0; t.len()]);
    let plus_tol = |v: Vec<f64>| -> Vec<f64> { v.iter().zip(&tol).map(|(b, e)| b + e).collect() };
    let bound_lines = |prefix: &str, theorem: &str| -> Vec<Series> {
        let cols: Vec<Vec<f64>> = (1..)
            .map(|i| format!("{prefix}_{i}"))
            .take_while(|name| table.has(name))
            .filter_map(|name| table.col(&name).ok())
            .map(plus_tol)
            .collect();
        if cols.is_empty() {
            return Vec::new();
        }
        let fold = |f: fn(f64, f64) -> f64| -> Vec<f64> {
            (0..t.len())
                .map(|r| cols.iter().map(|c| c[r]).reduce(f).unwrap_or(f64::NAN))
                .collect()
        };
        let mut lines = vec![Series {
            label: format!("{theorem} bound + tol, max over agents"),
            x: t.clone(),
            y: fold(f64::max),
        }];
        if cols.len() > 1 {
            lines.push(Series {
                label: format!("{theorem} bound + tol, min over agents"),
                x: t.clone(),
                y: fold(f64::min),
            });
        }
        lines
    };
    let with = |mut a: Vec<Series>, b: Vec<Series>| {
        a.extend(b);
        a
    };
    let mut sync_series = vec![
        series("sync", "sync = max_j (max_i u_i - min_i u_i)")?,
        series("J", "J = max_i (||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||)")?,
    ];
    if table.has("t3_bound") {
        sync_series.push(Series {
            label: "Theorem 3 bound + tol (on sync)".into(),
            x: t.clone(),
            y: plus_tol(table.col("t3_bound")?),
        });
    }
    if let Some(mut j) = bound_lines("t4_bound", "Theorem 4").into_iter().next() {
        j.label = "Theorem 4 bound + tol (on J)".into();
        sync_series.push(j);
    }
    // errors decay over decades: a log axis (the bounds, drawn where the check applies)
    let panels = [
        Panel::LogLines {
            title: "Tracking errors and Theorem 2's bound".into(),
            x_label: "t".into(),
            y_label: "||u_i - u_ref|| (log)".into(),
            series: with(per_agent("track")?, bound_lines("t2_bound", "Theorem 2")),
        },
        Panel::LogLines {
            title: "Estimation errors of the disturbance observers and Theorem 1's bound".into(),
            x_label: "t".into(),
            y_label: "|q_i - qh_i(0)| (log)".into(),
            series: with(per_agent("est")?, bound_lines("t1_bound", "Theorem 1")),
        },
        Panel::LogLines {
            title: "Synchronisation error and closed-loop functional, with Theorems 3 and 4".into(),
            x_label: "t".into(),
            y_label: "(log)".into(),
            series: sync_series,
        },
    ];
    let files = write_figure(&run_dir.join("trace"), &panels, 1000, 300)?;
    Ok(files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect())
}
