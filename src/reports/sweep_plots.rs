//! Plots of a sweep's `instances.csv`: the empirical tracking error against the theorems' input
//! measure D with the theorem line C̃·D, empirical against theorem gains with the diagonal, and
//! histograms of bound tightness (observed / (bound + tol)) per theorem.

use super::plots::{Panel, Series, write_figure};
use super::sweep_table::{C_TILDE_PREFIX, D_MEASURE, TRACK_MAX_SETTLED, theorem_column};
use super::table::Columns;
use super::write_atomic;
use crate::error::{Error, Result};
use std::path::Path;

/// At most this many points per scatter (every k-th instance beyond it), to keep files small.
const MAX_POINTS: usize = 20_000;

fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let keep: Vec<(f64, f64)> = points
        .into_iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let step = keep.len().div_ceil(MAX_POINTS).max(1);
    keep.into_iter().step_by(step).collect()
}

/// Writes the sweep plots of `run_dir` into `run_dir/plots` and returns the files written.
pub fn write_sweep_plots(run_dir: &Path) -> Result<Vec<String>> {
    let table = run_dir.join("instances.csv");
    if !table.exists() {
        return Err(Error::input(format!(
            "'{}' holds no instances.csv (not a finished sweep)",
            run_dir.display()
        )));
    }
    let cols = Columns::read(&table)?;
    let out = run_dir.join("plots");
    super::prepare_dir(&out)?;
    let d = cols.col(D_MEASURE)?;
    let track = cols.col(TRACK_MAX_SETTLED)?;
    let ct = cols.max_of_prefix(C_TILDE_PREFIX);
    let mut files = Vec::new();

    // 1. sup_[t_settle, T] max_i track_i against D, with C̃ D
    let points = thin(d.iter().copied().zip(track.iter().copied()).collect());
    let dmax = d
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    // the theorem line for the median and the 95th percentile of max_i C̃_i over the instances
    let mut cts: Vec<f64> = ct.iter().copied().filter(|x| x.is_finite()).collect();
    cts.sort_by(f64::total_cmp);
    let pick = |p: f64| {
        if cts.is_empty() {
            f64::NAN
        } else {
            cts[((cts.len() - 1) as f64 * p).round() as usize]
        }
    };
    let mut lines = Vec::new();
    for (name, c) in [("median", pick(0.5)), ("95th percentile", pick(0.95))] {
        if c.is_finite()
            && lines
                .iter()
                .all(|l: &Series| (l.y[1] - c * dmax).abs() > 1e-9)
        {
            lines.push(Series {
                label: format!("C̃·D, {name} of max_i C̃_i = {c:.4}"),
                x: vec![0.0, dmax],
                y: vec![0.0, c * dmax],
            });
        }
    }
    write_figure(
        &out.join("track_vs_D"),
        &[Panel::Scatter {
            title: "Theorem 2: settled tracking error against the input measure D".into(),
            x_label: "D = (2/λ) max ||f_i|| + max ||d0_i|| + (1/l) max ||d1_i||".into(),
            y_label: "sup_[t_settle,T] max_i ||u_i - u_ref||".into(),
            points,
            points_label: "instances".into(),
            lines,
        }],
        900,
        600,
    )?;
    files.extend(["track_vs_D.png", "track_vs_D.svg"].map(String::from));

    // 2. empirical gain track / D against the theorem's gain max_i C̃_i
    let points = thin(
        ct.iter()
            .zip(track.iter().zip(&d))
            .filter(|(_, (_, d))| **d > 0.0)
            .map(|(&c, (&t, &d))| (c, t / d))
            .collect(),
    );
    let top = points.iter().map(|p| p.0).fold(0.0, f64::max);
    write_figure(
        &out.join("gain_empirical_vs_theorem"),
        &[Panel::Scatter {
            title: "Empirical against theorem gain (Theorem 2)".into(),
            x_label: "theorem gain max_i C̃_i".into(),
            y_label: "empirical gain sup max_i track_i / D".into(),
            points,
            points_label: "instances".into(),
            lines: vec![Series {
                label: "diagonal".into(),
                x: vec![0.0, top],
                y: vec![0.0, top],
            }],
        }],
        900,
        600,
    )?;
    files.extend(
        [
            "gain_empirical_vs_theorem.png",
            "gain_empirical_vs_theorem.svg",
        ]
        .map(String::from),
    );

    // 3. histograms of tightness per theorem
    let names = [
        "1 (estimation)",
        "2 (tracking)",
        "3 (synchronisation)",
        "4 (ISS)",
    ];
    let mut panels = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let values: Vec<f64> = cols
            .col(&theorem_column(k + 1, "worst_ratio_with_tol"))?
            .into_iter()
            .filter(|v| v.is_finite())
            .collect();
        panels.push(Panel::Histogram {
            title: format!("Theorem {name}: worst observed / (bound + tol) per instance"),
            x_label: "observed / (bound + tol)   (> 1: violation)".into(),
            values,
            bins: 40,
        });
    }
    write_figure(&out.join("tightness"), &panels, 900, 300)?;
    files.extend(["tightness.png", "tightness.svg"].map(String::from));

    let index = format!(
        "# Sweep plots\n\nFrom `{}` ({} instances).\n\n\
         ## Settled tracking error against D (Theorem 2)\n\n![](track_vs_D.png)\n\n\
         Each point is an instance: sup over [t_settle, T] of max_i ||u_i - u_ref|| against the theorem's \
         input measure D (sigma -> 0). Theorem 2 guarantees, after transients, at most C̃_i D.\n\n\
         ## Empirical against theorem gain\n\n![](gain_empirical_vs_theorem.png)\n\n\
         Points below the diagonal are instances whose tracking error stays below the theorem's gain times D.\n\n\
         ## Bound tightness\n\n![](tightness.png)\n\n\
         Per theorem, the worst observed / (bound + tol) of each instance over the run; above 1 is a violation.\n",
        table.display(),
        cols.rows()
    );
    write_atomic(&out.join("index.md"), index.as_bytes())?;
    files.push("index.md".into());
    Ok(files)
}
