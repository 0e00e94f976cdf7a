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
        Ok(Series::data(label, t.clone(), table.col(name)?))
    };
    let per_agent = |prefix: &str| -> Result<Vec<Series>> {
        (1..)
            .map(|i| format!("{prefix}_{i}"))
            .take_while(|name| table.has(name))
            .enumerate()
            .map(|(i, name)| series(&name, &format!("agent {}", i + 1)))
            .collect()
    };
    // each theorem's bound where the run's check reported it (the envelope over agents: the
    // largest and smallest per-agent bound, one entry where they agree), and the check's
    // tolerance as a line of its own: the check compares each error with bound + tol, and late
    // in a run the bound decays below tol, which then decides alone
    let tol = table.col("tol").ok().filter(|v| v.iter().any(|&e| e > 0.0));
    let tol_line = || {
        tol.iter()
            .map(|v| {
                Series::reference(
                    "tol (the check: error <= bound + tol)",
                    t.clone(),
                    v.clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    let bound_lines = |prefix: &str, theorem: &str| -> Vec<Series> {
        let cols: Vec<Vec<f64>> = (1..)
            .map(|i| format!("{prefix}_{i}"))
            .take_while(|name| table.has(name))
            .filter_map(|name| table.col(&name).ok())
            .collect();
        if cols.is_empty() {
            return Vec::new();
        }
        let fold = |f: fn(f64, f64) -> f64| -> Vec<f64> {
            (0..t.len())
                .map(|r| cols.iter().map(|c| c[r]).reduce(f).unwrap_or(f64::NAN))
                .collect()
        };
        let mut lines = vec![Series::reference(
            format!("{theorem} bound, max over agents"),
            t.clone(),
            fold(f64::max),
        )];
        if cols.len() > 1 {
            lines.push(Series::reference(
                format!("{theorem} bound, min over agents"),
                t.clone(),
                fold(f64::min),
            ));
        }
        lines.extend(tol_line());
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
    let mut sync_bounds = false;
    if table.has("t3_bound") {
        sync_series.push(Series::reference(
            "Theorem 3 bound (on sync)",
            t.clone(),
            table.col("t3_bound")?,
        ));
        sync_bounds = true;
    }
    if let Some(mut j) = bound_lines("t4_bound", "Theorem 4").into_iter().next() {
        j.label = "Theorem 4 bound (on J)".into();
        sync_series.push(j);
        sync_bounds = true;
    }
    if sync_bounds {
        sync_series.extend(tol_line());
    }
    // errors decay over decades: log axes (the bounds drawn where the check applies)
    let panels = [
        Panel::LogLines {
            title: "Tracking errors and Theorem 2's bound".into(),
            x_label: "t".into(),
            y_label: "tracking error ||u_i - u_ref||".into(),
            series: with(per_agent("track")?, bound_lines("t2_bound", "Theorem 2")),
        },
        Panel::LogLines {
            title: "Estimation errors of the disturbance observers and Theorem 1's bound".into(),
            x_label: "t".into(),
            y_label: "estimation error |q_i - qh_i(0)|".into(),
            series: with(per_agent("est")?, bound_lines("t1_bound", "Theorem 1")),
        },
        Panel::LogLines {
            title: "Synchronisation error and closed-loop functional, with Theorems 3 and 4".into(),
            x_label: "t".into(),
            y_label: "sync error, J".into(),
            series: sync_series,
        },
    ];
    let files = write_figure(&run_dir.join("trace"), &panels, 1250, 320)?;
    Ok(files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect())
}
