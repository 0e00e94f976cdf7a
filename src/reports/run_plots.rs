//! The plot of one run (`pdesync run`, `pdesync plot RUN_DIR`): `trace.png` and `trace.svg`
//! from `trace.csv`, three panels over t — the tracking errors ||u_i - u_ref|| and the
//! estimation errors |q_i - qh_i(0)| of every agent, and the synchronisation error with the
//! closed-loop functional J (the quantities of the paper's Figures 1-3 and 6).

use super::plots::{Panel, Series, write_figure};
use crate::error::{Error, Result};
use std::path::Path;

/// Writes `trace.png` and `trace.svg` into `run_dir` from its `trace.csv`; returns their names.
pub fn write_run_plot(run_dir: &Path) -> Result<Vec<String>> {
    let path = run_dir.join("trace.csv");
    let bad = |e: csv::Error| Error::input(format!("{}: {e}", path.display()));
    let mut rd = csv::Reader::from_path(&path).map_err(bad)?;
    let header: Vec<String> = rd
        .headers()
        .map_err(bad)?
        .iter()
        .map(String::from)
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for rec in rd.records() {
        let rec = rec.map_err(bad)?;
        for (c, v) in cols.iter_mut().zip(rec.iter()) {
            c.push(v.parse().unwrap_or(f64::NAN));
        }
    }
    let col = |name: &str| -> Result<&Vec<f64>> {
        header
            .iter()
            .position(|h| h == name)
            .map(|k| &cols[k])
            .ok_or_else(|| Error::input(format!("{}: no column {name}", path.display())))
    };
    let t = col("t")?;
    if t.is_empty() {
        return Err(Error::input(format!("{}: no rows", path.display())));
    }
    let per_agent = |prefix: &str| -> Vec<Series> {
        (1..)
            .map_while(|i| {
                let name = format!("{prefix}_{i}");
                col(&name).ok().map(|y| Series {
                    label: format!("agent {i}"),
                    x: t.clone(),
                    y: y.clone(),
                })
            })
            .collect()
    };
    let series = |name: &str, label: &str| -> Result<Series> {
        Ok(Series {
            label: label.into(),
            x: t.clone(),
            y: col(name)?.clone(),
        })
    };
    let panels = [
        Panel::Lines {
            title: "Tracking errors".into(),
            x_label: "t".into(),
            y_label: "||u_i - u_ref||".into(),
            series: per_agent("track"),
        },
        Panel::Lines {
            title: "Estimation errors of the disturbance observers".into(),
            x_label: "t".into(),
            y_label: "|q_i - qh_i(0)|".into(),
            series: per_agent("est"),
        },
        Panel::Lines {
            title: "Synchronisation error and closed-loop functional".into(),
            x_label: "t".into(),
            y_label: "".into(),
            series: vec![
                series("sync", "sync = max_j (max_i u_i - min_i u_i)")?,
                series("J", "J = max_i (||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||)")?,
            ],
        },
    ];
    let files = write_figure(&run_dir.join("trace"), &panels, 1000, 300)?;
    Ok(files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect())
}
