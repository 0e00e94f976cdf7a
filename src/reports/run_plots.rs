//! The plot of one run (`pdesync run`, `pdesync plot RUN_DIR`): `trace.png` and `trace.svg`
//! from `trace.csv`, three panels over t — the tracking errors ||u_i - u_ref|| and the
//! estimation errors |q_i - qh_i(0)| of every agent, and the synchronisation error with the
//! closed-loop functional J (the quantities of the paper's Figures 1-3 and 6).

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
    let panels = [
        Panel::Lines {
            title: "Tracking errors".into(),
            x_label: "t".into(),
            y_label: "||u_i - u_ref||".into(),
            series: per_agent("track")?,
        },
        Panel::Lines {
            title: "Estimation errors of the disturbance observers".into(),
            x_label: "t".into(),
            y_label: "|q_i - qh_i(0)|".into(),
            series: per_agent("est")?,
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
