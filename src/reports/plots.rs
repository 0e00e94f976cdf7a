//! Plot primitives on plotters: line panels, heatmaps with a colour bar, scatter panels and
//! histograms, stacked vertically into one figure written as PNG and SVG. Text uses the bundled
//! DejaVu Sans (assets/fonts), so no system font library is needed.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // the bundled font is valid; a failure here would be a build problem
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a line panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

#[derive(Clone, Debug)]
pub enum Panel {
    /// Lines with a legend.
    Lines {
        title: String,
        x_label: String,
        y_label: String,
        series: Vec<Series>,
    },
    /// Lines on a logarithmic y axis (values <= 0 are left out).
    LogLines {
        title: String,
        x_label: String,
        y_label: String,
        series: Vec<Series>,
    },
    /// `z[i][j]` over (x = `xs[i]`, y = `ys[j]`) as coloured cells, with a colour bar.
    Heat {
        title: String,
        x_label: String,
        y_label: String,
        xs: Vec<f64>,
        ys: Vec<f64>,
        z: Vec<Vec<f64>>,
        z_label: String,
    },
    /// Points, plus optional lines (e.g. a theorem line or the diagonal).
    Scatter {
        title: String,
        x_label: String,
        y_label: String,
        points: Vec<(f64, f64)>,
        points_label: String,
        lines: Vec<Series>,
        /// Points drawn again as black rings (e.g. the instances traced), with their label.
        marked: Vec<(f64, f64)>,
        marked_label: String,
    },
    /// A histogram of values over [lo, hi] in `bins` bins.
    Histogram {
        title: String,
        x_label: String,
        values: Vec<f64>,
        bins: usize,
    },
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

fn pad((lo, hi): (f64, f64)) -> (f64, f64) {
    let d = 0.05 * (hi - lo);
    (lo - d, hi + d)
}

fn draw_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Encode {
        path: PathBuf::from("figure"),
        message: format!("{e:?}"),
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws each series as a line with a legend entry, colours from `PALETTE` starting at `first`.
fn draw_lines<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    series: &[Series],
    first: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (k, s) in series.iter().enumerate() {
        let color = PALETTE[(k + first) % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                s.x.iter().copied().zip(s.y.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(draw_err)?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    Ok(())
}

/// The legend box.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(position)
        .draw()
        .map_err(draw_err)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 16);
    match panel {
        Panel::Lines {
            title,
            x_label,
            y_label,
            series,
        } => {
            let (x0, x1) = range(series.iter().flat_map(|s| s.x.iter().copied()));
            let (y0, y1) = pad(range(series.iter().flat_map(|s| s.y.iter().copied())));
            let mut chart = ChartBuilder::on(area)
                .caption(title, font)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(x_label.as_str())
                .y_desc(y_label.as_str())
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            draw_lines(&mut chart, series, 0)?;
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Panel::LogLines {
            title,
            x_label,
            y_label,
            series,
        } => {
            let positive = |s: &Series| -> Vec<(f64, f64)> {
                s.x.iter()
                    .copied()
                    .zip(s.y.iter().copied())
                    .filter(|&(x, y)| x.is_finite() && y.is_finite() && y > 0.0)
                    .collect()
            };
            let (x0, x1) = range(
                series
                    .iter()
                    .flat_map(|s| positive(s).into_iter().map(|p| p.0)),
            );
            let (y0, y1) = range(
                series
                    .iter()
                    .flat_map(|s| positive(s).into_iter().map(|p| p.1)),
            );
            let (y0, y1) = if y0 > 0.0 && y1 > y0 {
                (y0 / 1.25, y1 * 1.25)
            } else {
                (1e-3, 1.0)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(title, font)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(x_label.as_str())
                .y_desc(y_label.as_str())
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            for (k, s) in series.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(positive(s), color.stroke_width(2)))
                    .map_err(draw_err)?
                    .label(s.label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(draw_err)?;
        }
        Panel::Heat {
            title,
            x_label,
            y_label,
            xs,
            ys,
            z,
            z_label,
        } => {
            let (main, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(110));
            let (x0, x1) = range(xs.iter().copied());
            let (y0, y1) = range(ys.iter().copied());
            let (z0, z1) = range(z.iter().flat_map(|r| r.iter().copied()));
            let mut chart = ChartBuilder::on(&main)
                .caption(title, font)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(x_label.as_str())
                .y_desc(y_label.as_str())
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            // cell edges halfway between sample points
            let edges = |v: &[f64]| -> Vec<f64> {
                let mut e = Vec::with_capacity(v.len() + 1);
                e.push(v[0]);
                for w in v.windows(2) {
                    e.push(0.5 * (w[0] + w[1]));
                }
                e.push(v[v.len() - 1]);
                e
            };
            let (ex, ey) = (edges(xs), edges(ys));
            chart
                .draw_series(z.iter().enumerate().flat_map(|(i, row)| {
                    let (ex, ey) = (&ex, &ey);
                    row.iter().enumerate().map(move |(j, &v)| {
                        let c = ViridisRGB::get_color_normalized(v, z0, z1);
                        Rectangle::new([(ex[i], ey[j]), (ex[i + 1], ey[j + 1])], c.filled())
                    })
                }))
                .map_err(draw_err)?;
            let mut cb = ChartBuilder::on(&bar)
                .margin_top(40)
                .margin_bottom(50)
                .margin_right(10)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..1.0, z0..z1)
                .map_err(draw_err)?;
            cb.configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .y_desc(z_label.as_str())
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(draw_err)?;
            let steps = 100;
            cb.draw_series((0..steps).map(|k| {
                let a = z0 + (z1 - z0) * k as f64 / steps as f64;
                let b = z0 + (z1 - z0) * (k + 1) as f64 / steps as f64;
                Rectangle::new(
                    [(0.0, a), (1.0, b)],
                    ViridisRGB::get_color_normalized(a, z0, z1).filled(),
                )
            }))
            .map_err(draw_err)?;
        }
        Panel::Scatter {
            title,
            x_label,
            y_label,
            points,
            points_label,
            lines,
            marked,
            marked_label,
        } => {
            let (x0, x1) = pad(range(
                points
                    .iter()
                    .map(|p| p.0)
                    .chain(lines.iter().flat_map(|s| s.x.iter().copied())),
            ));
            let (y0, y1) = pad(range(
                points
                    .iter()
                    .map(|p| p.1)
                    .chain(lines.iter().flat_map(|s| s.y.iter().copied())),
            ));
            let mut chart = ChartBuilder::on(area)
                .caption(title, font)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(x_label.as_str())
                .y_desc(y_label.as_str())
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            let c = PALETTE[0];
            chart
                .draw_series(
                    points
                        .iter()
                        .map(|&p| Circle::new(p, 2, c.mix(0.5).filled())),
                )
                .map_err(draw_err)?
                .label(points_label.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
            draw_lines(&mut chart, lines, 3)?;
            if !marked.is_empty() {
                chart
                    .draw_series(
                        marked
                            .iter()
                            .map(|&p| Circle::new(p, 6, BLACK.stroke_width(2))),
                    )
                    .map_err(draw_err)?
                    .label(marked_label.as_str())
                    .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        Panel::Histogram {
            title,
            x_label,
            values,
            bins,
        } => {
            let (lo, hi) = range(values.iter().copied());
            let bins = (*bins).max(1);
            let width = (hi - lo) / bins as f64;
            let mut counts = vec![0u32; bins];
            for &v in values.iter().filter(|v| v.is_finite()) {
                counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
            }
            let top = counts.iter().copied().max().unwrap_or(1).max(1);
            let mut chart = ChartBuilder::on(area)
                .caption(title, font)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(lo..hi, 0u32..top + top / 10 + 1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(x_label.as_str())
                .y_desc("instances")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            chart
                .draw_series(counts.iter().enumerate().map(|(k, &c)| {
                    let a = lo + width * k as f64;
                    Rectangle::new([(a, 0), (a + width, c)], PALETTE[0].filled())
                }))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(draw_err)?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(draw_err)
}

/// Writes `stem.png` and `stem.svg`, panels stacked vertically, `width` pixels wide and
/// `panel_height` pixels per panel. Returns the two paths.
pub fn write_figure(
    stem: &Path,
    panels: &[Panel],
    width: u32,
    panel_height: u32,
) -> Result<[PathBuf; 2]> {
    register_font();
    let size = (width, panel_height * panels.len().max(1) as u32);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw_all(BitMapBackend::new(&png, size).into_drawing_area(), panels)
        .map_err(|e| rename(e, &png))?;
    draw_all(SVGBackend::new(&svg, size).into_drawing_area(), panels)
        .map_err(|e| rename(e, &svg))?;
    Ok([png, svg])
}

fn rename(e: Error, path: &Path) -> Error {
    match e {
        Error::Encode { message, .. } => Error::Encode {
            path: path.to_path_buf(),
            message,
        },
        other => other,
    }
}

/// The scaling study's figure: node-updates/s against log10 of each axis, one panel per axis,
/// one line per precision and theorem-check setting.
pub fn write_scaling_plot(
    stem: &Path,
    points: &[crate::bench::ScalingPoint],
) -> Result<[PathBuf; 2]> {
    let mut panels = Vec::new();
    for (axis, name) in [
        ("B", "batch size B"),
        ("M", "grid intervals M"),
        ("N", "agents N"),
        ("steps", "steps per run"),
    ] {
        let mut series = Vec::new();
        for precision in ["f32", "f64"] {
            for theorems in [true, false] {
                let pts: Vec<&crate::bench::ScalingPoint> = points
                    .iter()
                    .filter(|p| {
                        p.axis == axis && p.precision == precision && p.theorems == theorems
                    })
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                series.push(Series {
                    label: format!(
                        "{precision}, theorem check {}",
                        if theorems { "on" } else { "off" }
                    ),
                    x: pts.iter().map(|p| (p.value as f64).log10()).collect(),
                    // in 10^9: the axis' labels stay short enough to be read
                    y: pts.iter().map(|p| p.node_updates_per_s / 1e9).collect(),
                });
            }
        }
        if !series.is_empty() {
            panels.push(Panel::Lines {
                title: format!("Throughput against the {name}"),
                x_label: format!("log10 {axis}"),
                y_label: "node-updates/s (10^9)".into(),
                series,
            });
        }
    }
    write_figure(stem, &panels, 900, 320)
}
