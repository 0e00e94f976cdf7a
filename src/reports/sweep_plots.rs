//! Plots of a sweep's `instances.csv`: the empirical tracking error against the theorems' input
//! measure D with the theorem line C̃·D, empirical against theorem gains with the diagonal, and
//! histograms of bound tightness (observed / (bound + tol)) per theorem.

use super::gains_table::{GAMMA_PREFIX, RATIO_PREFIX};
use super::plots::{Panel, Series, write_figure};
use super::sweep_table::{
    C_TILDE_PREFIX, CELL, CELL_KEYS, D_MEASURE, TRACK_MAX_SETTLED, cell_symbol, theorem_column,
};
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
    let text = std::fs::read(&path).map_err(|e| Error::read(&path, e))?;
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
    // and the system and grid they were computed for (`gains --out` checks that they are the
    // sweep's)
    let p = &v["parameters"];
    let num = |x: &serde_json::Value| x.as_f64().map_or("?".to_string(), |x| x.to_string());
    let gains = format!(
        "{gains}, N = {}, α = {}, λ = {}, l = {}, M = {}, dt = {}",
        num(&p["system"]["n_agents"]),
        num(&p["system"]["alpha"]),
        num(&p["system"]["lambda"]),
        num(&p["system"]["l"]),
        num(&p["grid"]),
        num(&p["dt"])
    );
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
    let gains = cols.has(&format!("{GAMMA_PREFIX}1"));
    if !cols.has(CELL) {
        return if gains {
            let system = sweep_system(run_dir);
            write_gain_curve_plots(&cols, &table.display().to_string(), &out, system)
        } else {
            write_instance_plots(
                &cols,
                &table.display().to_string(),
                &out,
                exact_gain(run_dir)?,
                &traced(run_dir),
            )
        };
    }
    // a structure sweep: the plots of every cell in plots/cell-K, and (for simulations) the
    // plots of all instances together; a gain curve mixing cells would mean nothing
    let mut cells: Vec<f64> = cols
        .col(CELL)?
        .into_iter()
        .filter(|c| c.is_finite())
        .collect();
    cells.sort_by(f64::total_cmp);
    cells.dedup();
    let mut files = Vec::new();
    let mut index = format!(
        "# Structure sweep plots\n\nFrom `{}` ({} instances in {} cells).\n\n",
        table.display(),
        cols.rows(),
        cells.len()
    );
    if !gains {
        let traced = traced(run_dir);
        for f in write_instance_plots(&cols, &table.display().to_string(), &out, None, &traced)? {
            if f != "index.md" {
                files.push(f);
            }
        }
        std::fs::rename(out.join("index.md"), out.join("all-cells.md"))
            .map_err(|e| Error::rename(out.join("all-cells.md"), e))?;
        files.push("all-cells.md".into());
        index.push_str("All cells together: [all-cells.md](all-cells.md).\n\n");
    }
    if !gains {
        files.extend(write_cell_overview(&cols, &cells, &out)?);
        index.push_str(
            "## Bound tightness per cell\n\n![](cells.png)\n\nPer theorem, the median and the largest \
             observed / (bound + tol) over each cell's instances (above 1: a violation); the cells are listed below.\n\n",
        );
    }
    let drawn = cells.len().min(MAX_CELL_PLOTS);
    for &c in &cells[..drawn] {
        let part = cols.rows_where(CELL, c)?;
        let name = format!("cell-{:04}", c as u64);
        let dir = out.join(&name);
        super::prepare_dir(&dir)?;
        let label = format!(
            "{} cell {} ({})",
            table.display(),
            c as u64,
            cell_label(&part)?
        );
        let written = if gains {
            // the cell's lambda and l are columns of its rows
            write_gain_curve_plots(&part, &label, &dir, None)?
        } else {
            write_instance_plots(&part, &label, &dir, None, &traced(run_dir))?
        };
        files.extend(written.into_iter().map(|f| format!("{name}/{f}")));
        index.push_str(&format!(
            "- [cell {}]({name}/index.md): {}\n",
            c as u64,
            cell_label(&part)?
        ));
    }
    if drawn < cells.len() {
        index.push_str(&format!(
            "\n{} more cells are not drawn (at most {MAX_CELL_PLOTS}); their rows are in the table.\n",
            cells.len() - drawn
        ));
    }
    write_atomic(&out.join("index.md"), index.as_bytes())?;
    files.push("index.md".into());
    Ok(files)
}

/// `cells.png`: per theorem, the median and the maximum over each cell's instances of
/// observed / (bound + tol), against the cell index, with the violation line at 1.
fn write_cell_overview(cols: &Columns, cells: &[f64], out: &Path) -> Result<Vec<String>> {
    let cell = cols.col(CELL)?;
    let xs: Vec<f64> = cells.to_vec();
    let mut panels = Vec::new();
    for k in 1..=4 {
        let v = cols.col(&theorem_column(k, "worst_ratio_with_tol"))?;
        let (mut median, mut max) = (Vec::new(), Vec::new());
        for &c in cells {
            let mut mine: Vec<f64> = (0..v.len())
                .filter(|&r| cell[r] == c && v[r].is_finite())
                .map(|r| v[r])
                .collect();
            mine.sort_by(f64::total_cmp);
            median.push(mine.get(mine.len() / 2).copied().unwrap_or(f64::NAN));
            max.push(mine.last().copied().unwrap_or(f64::NAN));
        }
        panels.push(Panel::Lines {
            title: format!("Theorem {k}: observed / (bound + tol) per cell"),
            x_label: "cell (plots/index.md lists their parameters)".into(),
            y_label: "observed / (bound + tol)".into(),
            series: vec![
                Series::data("max over the cell's instances", xs.clone(), max),
                Series::data("median", xs.clone(), median),
                Series::reference(
                    "1 (violation above)",
                    vec![xs[0], xs[xs.len() - 1]],
                    vec![1.0, 1.0],
                ),
            ],
        });
    }
    write_figure(&out.join("cells"), &panels, 900, 300)?;
    Ok(vec!["cells.png".into(), "cells.svg".into()])
}

/// At most this many cells of a structure sweep get their own plots.
const MAX_CELL_PLOTS: usize = 64;

/// `N = 5, alpha = 2, M = 40, ...`: a cell's parameters from its first row.
fn cell_label(part: &Columns) -> Result<String> {
    let mut p = Vec::new();
    for key in CELL_KEYS {
        let v = part.col(key)?.first().copied().unwrap_or(f64::NAN);
        p.push(format!("{} = {v}", cell_symbol(key)));
    }
    Ok(p.join(", "))
}

/// The instances a sweep traced (`summary.json`'s `traces`; none when it has no summary yet).
fn traced(run_dir: &Path) -> Vec<u64> {
    let Ok(bytes) = std::fs::read(run_dir.join("summary.json")) else {
        return Vec::new();
    };
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap_or_default();
    v["traces"]
        .as_array()
        .map(|a| a.iter().filter_map(|t| t["instance"].as_u64()).collect())
        .unwrap_or_default()
}

/// The plots of a table of simulated instances in `out`; `exact`: the line of a `gains.json`;
/// `traced`: instances to mark (they have a trace in `traces/`).
fn write_instance_plots(
    cols: &Columns,
    table: &str,
    out: &Path,
    exact: Option<(f64, String)>,
    traced: &[u64],
) -> Result<Vec<String>> {
    let d = cols.col(D_MEASURE)?;
    let track = cols.col(TRACK_MAX_SETTLED)?;
    let ct = cols.max_of_prefix(C_TILDE_PREFIX);
    let ids = cols.col(super::sweep_table::INSTANCE)?;
    let is_traced: Vec<bool> = ids.iter().map(|&b| traced.contains(&(b as u64))).collect();
    let mark = |x: &[f64], y: &[f64]| -> Vec<(f64, f64)> {
        (0..x.len())
            .filter(|&r| is_traced[r] && x[r].is_finite() && y[r].is_finite())
            .map(|r| (x[r], y[r]))
            .collect()
    };
    let marked_label = "traced (traces/instance-ID)".to_string();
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
            lines.push(Series::reference(
                format!("C̃·D, {name} of max_i C̃_i = {c:.4}"),
                vec![0.0, dmax],
                vec![0.0, c * dmax],
            ));
        }
    }
    // the exact worst-case gain, when a `pdesync gains --out DIR` result is at hand
    if let Some((gamma, gains)) = &exact {
        lines.push(Series::reference(
            format!("γ·D, exact gain γ = max_i γ_i = {gamma:.4} for k = {gains}"),
            vec![0.0, dmax],
            vec![0.0, gamma * dmax],
        ));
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
            marked: mark(&d, &track),
            marked_label: marked_label.clone(),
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
    let left = points.iter().map(|p| p.0).fold(top, f64::min);
    write_figure(
        &out.join("gain_empirical_vs_theorem"),
        &[Panel::Scatter {
            title: "Empirical against theorem gain (Theorem 2)".into(),
            x_label: "theorem gain max_i C̃_i".into(),
            y_label: "empirical gain sup max_i track_i / D".into(),
            points,
            points_label: "instances".into(),
            lines: {
                let mut lines = vec![Series::reference(
                    "diagonal",
                    vec![0.0, top],
                    vec![0.0, top],
                )];
                // the exact gain of `gains --out DIR`'s gain vector, where it was computed
                if let Some((gamma, gains)) = &exact {
                    lines.push(Series::reference(
                        format!("exact gain γ = {gamma:.4} for k = {gains}"),
                        vec![left, top],
                        vec![*gamma, *gamma],
                    ));
                }
                lines
            },
            marked: {
                let gain: Vec<f64> = track
                    .iter()
                    .zip(&d)
                    .map(|(&t, &d)| if d > 0.0 { t / d } else { f64::NAN })
                    .collect();
                mark(&ct, &gain)
            },
            marked_label,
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
        let near = values.iter().filter(|&&v| v > 0.9).count();
        panels.push(Panel::Histogram {
            title: format!(
                "Theorem {name}: worst observed / (bound + tol) per instance ({near} above 0.9)"
            ),
            x_label: "observed / (bound + tol)   (> 1: violation)".into(),
            values,
            bins: 40,
            violation_at: Some(1.0),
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
        table,
        cols.rows()
    );
    write_atomic(&out.join("index.md"), index.as_bytes())?;
    files.push("index.md".into());
    Ok(files)
}

/// One input family's name and its exact gains gamma_i^family, per agent (rows sorted by k_1).
type Family = (&'static str, Vec<Vec<f64>>);

/// lambda and l of a sweep without cells, from the spec in its manifest (None where the
/// manifest or its scenario cannot be read: the gain curve then leaves the families out).
fn sweep_system(run_dir: &Path) -> Option<(f64, f64)> {
    let text = std::fs::read(run_dir.join("manifest.json")).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&text).ok()?;
    let spec = &v["spec"];
    let sc = crate::model::Scenario::with_overrides(
        spec["scenario"].as_str()?,
        spec["agents"].as_u64().map(|n| n as usize),
        spec["alpha"].as_f64(),
        spec["lambda"].as_f64(),
        spec["l"].as_f64(),
    )
    .ok()?;
    Some((sc.system.lambda, sc.system.l))
}

/// The plots of a gains table (`analysis = "gains"`) against the first gain k_1, on log axes:
/// per family (f, d0, d1) the largest exact gain max_i gamma_i^family per unit of the input
/// measure D (gamma_i^f = (lambda/2) G_i[f], gamma_i^d0 = G_i[d0], gamma_i^d1 = l G_i[d1];
/// gamma_i is the largest of the three) with Theorem 2's C̃_i; the conservatism C̃_i /
/// gamma_i^family per family; Theorem 3's pair bound against the exact synchronisation gain.
/// `system`: (lambda, l) of a sweep without cells (a cell's rows carry theirs).
fn write_gain_curve_plots(
    cols: &Columns,
    table: &str,
    out: &Path,
    system: Option<(f64, f64)>,
) -> Result<Vec<String>> {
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
    let line = |label: &str, y: Vec<f64>| Series::data(label, xs.clone(), y);
    let reference = |label: &str, y: Vec<f64>| Series::reference(label, xs.clone(), y);
    let (ct, gamma, ratio) = (
        per_agent(C_TILDE_PREFIX)?,
        per_agent(GAMMA_PREFIX)?,
        per_agent(RATIO_PREFIX)?,
    );
    // lambda and l per row: the cell's columns, else the sweep's
    let per_row = |name: &str, fallback: Option<f64>| -> Option<Vec<f64>> {
        if cols.has(name) {
            cols.col(name).ok().map(|v| sorted(&v))
        } else {
            fallback.map(|x| vec![x; xs.len()])
        }
    };
    let weights = per_row("lambda", system.map(|s| s.0)).zip(per_row("l", system.map(|s| s.1)));
    // per family: gamma_i^family per agent, as the gains module forms gamma_i (the same
    // products, so the family that attains gamma_i gives its bits)
    let families: Option<Vec<Family>> = weights
        .map(|(lambda, l)| -> Result<Vec<Family>> {
            let scaled = |prefix: &str, w: &dyn Fn(usize) -> f64| -> Result<Vec<Vec<f64>>> {
                Ok(per_agent(prefix)?
                    .into_iter()
                    .map(|g| g.iter().enumerate().map(|(r, &x)| w(r) * x).collect())
                    .collect())
            };
            Ok(vec![
                ("f", scaled("G_f_", &|r| lambda[r] / 2.0)?),
                ("d0", scaled("G_d0_", &|_| 1.0)?),
                ("d1", scaled("G_d1_", &|r| l[r])?),
            ])
        })
        .transpose()?;
    let mut gains = vec![
        reference("max_i C̃_i (Theorem 2)", fold(&ct, f64::max)),
        reference("min_i C̃_i", fold(&ct, f64::min)),
        line(
            "max_i gamma_i (exact, the largest family)",
            fold(&gamma, f64::max),
        ),
    ];
    let mut ratios = Vec::new();
    match &families {
        Some(families) => {
            for (name, g) in families {
                gains.push(line(&format!("max_i gamma_i^{name}"), fold(g, f64::max)));
                let r: Vec<Vec<f64>> = ct
                    .iter()
                    .zip(g)
                    .map(|(c, g)| c.iter().zip(g).map(|(c, g)| c / g).collect())
                    .collect();
                ratios.push(line(
                    &format!("max_i C̃_i / gamma_i^{name}"),
                    fold(&r, f64::max),
                ));
                ratios.push(line(
                    &format!("min_i C̃_i / gamma_i^{name}"),
                    fold(&r, f64::min),
                ));
            }
        }
        None => {
            gains.push(line("min_i gamma_i", fold(&gamma, f64::min)));
            ratios.push(line("max_i C̃_i / gamma_i", fold(&ratio, f64::max)));
            ratios.push(line("min_i C̃_i / gamma_i", fold(&ratio, f64::min)));
        }
    }
    let sync = vec![
        reference(
            "Theorem 3 bound per unit D",
            sorted(&cols.col("sync_bound")?),
        ),
        line(
            "exact synchronisation gain",
            sorted(&cols.col("sync_gamma")?),
        ),
        line("bound / exact gain", sorted(&cols.col("sync_ratio")?)),
    ];
    write_figure(
        &out.join("exact_gain_curve"),
        &[
            Panel::LogLines {
                title: "Exact worst-case tracking gains per family against Theorem 2's constant"
                    .into(),
                x_label: "gain k_1".into(),
                y_label: "gain per unit D".into(),
                series: gains,
            },
            Panel::LogLines {
                title: "Conservatism of Theorem 2 per family: C̃_i / gamma_i^family".into(),
                x_label: "gain k_1".into(),
                y_label: "C̃_i / gamma_i^family".into(),
                series: ratios,
            },
            Panel::LogLines {
                title: "Synchronisation: Theorem 3's bound against the exact gain".into(),
                x_label: "gain k_1".into(),
                y_label: "gain per unit D".into(),
                series: sync,
            },
        ],
        1000,
        400,
    )?;
    let index = format!(
        "# Gain curve\n\nFrom `{}` ({} gain vectors).\n\n![](exact_gain_curve.png)\n\n\
         Top: the exact worst-case gain of |u_i - u_ref| per unit of the theorems' input \
         measure D (sigma -> 0), computed from the discrete impulse responses, per input family \
         (gamma_i^f = (lambda/2) G_i[f], gamma_i^d0 = G_i[d0], gamma_i^d1 = l G_i[d1]; gamma_i is \
         the largest), and Theorem 2's constant C̃_i (dashed). Middle: C̃_i / gamma_i^family, how \
         conservative the theorem is for each family alone. Bottom: Theorem 3's pair bound \
         against the exact synchronisation gain.\n",
        table,
        cols.rows()
    );
    write_atomic(&out.join("index.md"), index.as_bytes())?;
    Ok(vec![
        "exact_gain_curve.png".into(),
        "exact_gain_curve.svg".into(),
        "index.md".into(),
    ])
}
