//! Plots of a sweep's `instances.csv`: the empirical tracking error against the theorems' input
//! measure D with the theorem line C̃·D, empirical against theorem gains with the diagonal, and
//! histograms of bound tightness (observed / (bound + tol)) per theorem.

use super::gains_table::{GAMMA_PREFIX, RATIO_PREFIX};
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

/// max_i gamma_i and the gain vector of `run_dir/gains.json` (written by `pdesync gains --out`),
/// if there is one.
fn exact_gain(run_dir: &Path) -> Result<Option<(f64, String)>> {
    let path = run_dir.join("gains.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    let gamma = v
        .pointer("/tracking/gamma")
        .and_then(|g| g.as_array())
        .map(|g| g.iter().filter_map(|x| x.as_f64()).fold(f64::NAN, f64::max))
        .filter(|g| g.is_finite())
        .ok_or_else(|| Error::input(format!("{}: no tracking.gamma", path.display())))?;
    let gains = v
        .pointer("/parameters/gains")
        .and_then(|g| g.as_array())
        .map(|g| {
            let k: Vec<String> = g
                .iter()
                .filter_map(|x| x.as_f64())
                .map(|x| x.to_string())
                .collect();
            format!("({})", k.join(", "))
        })
        .unwrap_or_default();
    Ok(Some((gamma, gains)))
}

/// Writes the sweep plots of `run_dir` into `run_dir/plots` and returns the files written.
/// With a `gains.json` of `pdesync gains --out run_dir`, the tracking plot also draws the exact
/// gain's line γ·D beside C̃·D.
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
    if cols.has(&format!("{GAMMA_PREFIX}1")) {
        return write_gain_curve_plots(&cols, &table, &out);
    }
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
    // the exact worst-case gain, when a `pdesync gains --out DIR` result is at hand
    let exact = exact_gain(run_dir)?;
    if let Some((gamma, gains)) = &exact {
        lines.push(Series {
            label: format!("γ·D, exact gain γ = max_i γ_i = {gamma:.4} for k = {gains}"),
            x: vec![0.0, dmax],
            y: vec![0.0, gamma * dmax],
        });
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

/// The plots of a gains table (`analysis = "gains"`): per agent, the exact gain gamma_i and C̃_i
/// against the first gain k_1 (log y), and the conservatism ratio C̃_i / gamma_i.
fn write_gain_curve_plots(cols: &Columns, table: &Path, out: &Path) -> Result<Vec<String>> {
    let k = cols.col("k_1")?;
    let mut order: Vec<usize> = (0..k.len()).filter(|&r| k[r].is_finite()).collect();
    order.sort_by(|&a, &b| k[a].total_cmp(&k[b]));
    let xs: Vec<f64> = order.iter().map(|&r| k[r]).collect();
    let sorted = |v: &[f64]| order.iter().map(|&r| v[r]).collect::<Vec<f64>>();
    let n = (1..)
        .take_while(|i| cols.has(&format!("{GAMMA_PREFIX}{i}")))
        .count();
    let per_agent = |prefix: &str| -> Result<Vec<Vec<f64>>> {
        (1..=n)
            .map(|i| Ok(sorted(&cols.col(&format!("{prefix}{i}"))?)))
            .collect()
    };
    let fold = |v: &[Vec<f64>], f: fn(f64, f64) -> f64| -> Vec<f64> {
        (0..xs.len())
            .map(|r| v.iter().map(|a| a[r]).reduce(f).unwrap_or(f64::NAN))
            .collect()
    };
    let line = |label: &str, y: Vec<f64>| Series {
        label: label.into(),
        x: xs.clone(),
        y,
    };
    let (ct, gamma, ratio) = (
        per_agent(C_TILDE_PREFIX)?,
        per_agent(GAMMA_PREFIX)?,
        per_agent(RATIO_PREFIX)?,
    );
    let gains = vec![
        line("max_i C̃_i (Theorem 2)", fold(&ct, f64::max)),
        line("min_i C̃_i", fold(&ct, f64::min)),
        line("max_i gamma_i (exact)", fold(&gamma, f64::max)),
        line("min_i gamma_i", fold(&gamma, f64::min)),
        line(
            "sync: Theorem 3 bound per unit D",
            sorted(&cols.col("sync_bound")?),
        ),
        line("sync: exact gamma", sorted(&cols.col("sync_gamma")?)),
    ];
    let ratios = vec![
        line("max_i C̃_i / gamma_i", fold(&ratio, f64::max)),
        line("min_i C̃_i / gamma_i", fold(&ratio, f64::min)),
        line("sync: bound / gamma", sorted(&cols.col("sync_ratio")?)),
    ];
    write_figure(
        &out.join("exact_gain_curve"),
        &[
            Panel::LogLines {
                title: "Exact worst-case tracking gain against the theorem constant".into(),
                x_label: "gain k_1".into(),
                y_label: "gain per unit D (log)".into(),
                series: gains,
            },
            Panel::LogLines {
                title: "Conservatism of Theorem 2: C̃_i / gamma_i".into(),
                x_label: "gain k_1".into(),
                y_label: "C̃_i / gamma_i (log)".into(),
                series: ratios,
            },
        ],
        900,
        450,
    )?;
    let index = format!(
        "# Gain curve\n\nFrom `{}` ({} gain vectors).\n\n![](exact_gain_curve.png)\n\n\
         Top: the exact worst-case gain gamma_i of |u_i - u_ref| per unit of the theorems' input \
         measure D (sigma -> 0), computed from the discrete impulse responses, and Theorem 2's \
         constant C̃_i. Bottom: their ratio, how conservative the theorem is.\n",
        table.display(),
        cols.rows()
    );
    write_atomic(&out.join("index.md"), index.as_bytes())?;
    Ok(vec![
        "exact_gain_curve.png".into(),
        "exact_gain_curve.svg".into(),
        "index.md".into(),
    ])
}
