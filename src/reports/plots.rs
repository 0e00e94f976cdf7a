//! Plot primitives on plotters: line panels, heatmaps with a colour bar, scatter panels and
//! histograms, stacked vertically into one figure written as PNG and SVG. Text uses the bundled
//! DejaVu Sans (assets/fonts), so no system font library is needed.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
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

/// What a line shows. Data (the run's or the sweep's quantities) take the categorical palette;
/// references the data are judged against (a theorem's bound, a tolerance, an exact gain, a
/// diagonal) are dark and dashed and never take a data colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Class {
    #[default]
    Data,
    Reference,
}

/// One line of a line panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub class: Class,
}

impl Series {
    /// A data line.
    pub fn data(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series {
            label: label.into(),
            x,
            y,
            class: Class::Data,
        }
    }

    /// A reference line (bound, tolerance, exact gain, diagonal).
    pub fn reference(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series {
            class: Class::Reference,
            ..Series::data(label, x, y)
        }
    }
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
    /// Measured points joined by lines on a logarithmic x axis labelled with the values
    /// (points with x <= 0 are left out), the y axis linear.
    LogXLines {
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
    /// A histogram of values over [lo, hi] in `bins` bins; with `violation_at`, over
    /// [min(0, lo), max(1.05 violation_at, hi)] with a reference line there.
    Histogram {
        title: String,
        x_label: String,
        values: Vec<f64>,
        bins: usize,
        violation_at: Option<f64>,
    },
}

/// The data palette (Tableau 10 without its grey), in order; beyond it, hues spread by the
/// golden angle (`data_colour`).
pub const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The reference styles in order: a dark grey or black, and a dash (length, gap in pixels).
/// None of these colours is a data colour.
pub const REFERENCE: [(RGBColor, i32, i32); 4] = [
    (RGBColor(0, 0, 0), 10, 5),
    (RGBColor(105, 105, 105), 4, 4),
    (RGBColor(150, 150, 150), 7, 4),
    (RGBColor(55, 55, 55), 16, 5),
];

/// The colour of the k-th data series of a panel.
pub fn data_colour(k: usize) -> RGBColor {
    match PALETTE.get(k) {
        Some(&c) => c,
        None => {
            let hue = (k as f64 * 0.618_033_988_75).fract();
            let (r, g, b) = HSLColor(hue, 0.7, 0.45).rgb();
            RGBColor(r, g, b)
        }
    }
}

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

/// How one line is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Look {
    colour: RGBColor,
    /// Dash length and gap in pixels (references); None: solid.
    dash: Option<(i32, i32)>,
}

/// The looks of a panel's lines: data in palette order, references in `REFERENCE` order.
fn looks(series: &[Series]) -> Vec<Look> {
    let (mut data, mut refs) = (0, 0);
    series
        .iter()
        .map(|s| match s.class {
            Class::Data => {
                data += 1;
                Look {
                    colour: data_colour(data - 1),
                    dash: None,
                }
            }
            Class::Reference => {
                refs += 1;
                let (colour, on, off) = REFERENCE[(refs - 1) % REFERENCE.len()];
                Look {
                    colour,
                    dash: Some((on, off)),
                }
            }
        })
        .collect()
}

/// Series with the same class and the same points (bit for bit) drawn once, under one legend
/// entry that names them all ("Theorem 2 bound, max over agents = min over agents").
pub fn merge_identical(series: &[Series]) -> Vec<Series> {
    let same = |a: &Series, b: &Series| {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        a.class == b.class && bits(&a.x) == bits(&b.x) && bits(&a.y) == bits(&b.y)
    };
    let mut out: Vec<Series> = Vec::new();
    for s in series {
        match out.iter_mut().find(|o| same(o, s)) {
            Some(o) => o.label = join_labels(&o.label, &s.label),
            None => out.push(s.clone()),
        }
    }
    out
}

/// "p, a" and "p, b" as "p, a = b"; labels without a common leading part joined with " = ".
fn join_labels(a: &str, b: &str) -> String {
    let common = a
        .char_indices()
        .zip(b.chars())
        .take_while(|((_, x), y)| x == y)
        .map(|((i, x), _)| i + x.len_utf8())
        .last()
        .unwrap_or(0);
    // back to the end of the last whole word the two share
    let cut = a[..common].rfind([' ', ',']).map_or(0, |i| i + 1);
    let cut = if a[..cut].trim().is_empty() { 0 } else { cut };
    format!("{} = {}", a, b[cut..].trim_start())
}

/// Text as the bundled font can show it: a combining tilde (as in C̃) is spelt "~" after its
/// letter, where the font would draw it beside the letter.
pub fn plot_text(s: &str) -> String {
    s.replace('\u{303}', "~")
}

/// `log_ticks` of positive data with a margin of 15 % either side, or a default axis where
/// there are none.
fn data_log_ticks(values: impl Iterator<Item = f64>) -> (f64, f64, Vec<f64>, Vec<f64>) {
    let mut values = values.peekable();
    if values.peek().is_none() {
        return log_ticks(1e-3, 1.0);
    }
    let (lo, hi) = range(values);
    log_ticks(lo / 1.15, hi * 1.15)
}

/// The labelled ticks of a log axis over [lo, hi] and its minor ticks: every decade where the
/// data span three or more (every second or third past ten), else 1, 2 and 5 times each
/// decade, the range widened to the nearest such ticks until at least three are labelled.
/// Returns the axis range and the two tick lists.
pub fn log_ticks(lo: f64, hi: f64) -> (f64, f64, Vec<f64>, Vec<f64>) {
    let (lo, hi) = if lo > 0.0 && hi >= lo && hi.is_finite() {
        (lo, hi)
    } else {
        (1e-3, 1.0)
    };
    let value = |m: u32, k: i32| -> f64 { format!("{m}e{k}").parse().unwrap_or(f64::NAN) };
    let (k0, k1) = (lo.log10().floor() as i32 - 1, hi.log10().ceil() as i32 + 1);
    let within = |v: f64, a: f64, b: f64| v >= a * (1.0 - 1e-12) && v <= b * (1.0 + 1e-12);
    let decades = (hi / lo).log10();
    if decades >= 3.0 {
        let every = (decades / 10.0).ceil().max(1.0) as i32;
        let major: Vec<f64> = (k0..=k1)
            .filter(|k| k.rem_euclid(every) == 0)
            .map(|k| value(1, k))
            .filter(|&v| within(v, lo, hi))
            .collect();
        let minor: Vec<f64> = (k0..=k1)
            .flat_map(|k| {
                let ms: &[u32] = if decades <= 6.0 {
                    &[1, 2, 3, 4, 5, 6, 7, 8, 9]
                } else {
                    &[1]
                };
                ms.iter().map(move |&m| value(m, k))
            })
            .filter(|&v| within(v, lo, hi) && !major.contains(&v))
            .collect();
        return (lo, hi, major, minor);
    }
    let candidates: Vec<f64> = (k0 - 1..=k1 + 1)
        .flat_map(|k| [1, 2, 5].map(|m| value(m, k)))
        .collect();
    let (mut a, mut b) = (lo, hi);
    let labelled = |a: f64, b: f64| candidates.iter().filter(|&&v| within(v, a, b)).count();
    while labelled(a, b) < 3 {
        let below = candidates.iter().rev().find(|&&v| v < a * (1.0 - 1e-12));
        let above = candidates.iter().find(|&&v| v > b * (1.0 + 1e-12));
        match (below, above) {
            (Some(&d), Some(&u)) if (a / d) <= (u / b) => a = d,
            (_, Some(&u)) => b = u,
            (Some(&d), None) => a = d,
            (None, None) => break,
        }
    }
    let major: Vec<f64> = candidates
        .iter()
        .copied()
        .filter(|&v| within(v, a, b))
        .collect();
    let minor: Vec<f64> = (k0 - 1..=k1 + 1)
        .flat_map(|k| (1..=9).map(move |m| value(m, k)))
        .filter(|&v| within(v, a, b) && !major.contains(&v))
        .collect();
    (a, b, major, minor)
}

/// A tick label: plain decimals from 0.001 to 10^5, else "2e-7".
pub fn tick_label(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        let s = format!("{v}");
        if s.len() <= 8 {
            return s;
        }
        return format!("{v:.4}");
    }
    let s = format!("{v:e}");
    s
}

/// One entry of a legend.
struct Entry {
    label: String,
    marker: Marker,
}

enum Marker {
    Line(Look),
    Dot(RGBColor),
    Ring,
}

/// Pixels per character of the legend's 13-pixel font, about (DejaVu Sans averages 0.55 em).
const LEGEND_CHAR_PX: f64 = 7.4;
const LEGEND_ROW_PX: i32 = 18;

/// The panel's body split into the plot and, on its right, the legend (outside the data, as
/// wide as its longest label needs, at most 45 % of the panel; longer labels wrap).
fn split_for_legend<DB: DrawingBackend>(
    body: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    longest: usize,
) -> (DrawingArea<DB, Shift>, Option<DrawingArea<DB, Shift>>) {
    if entries.is_empty() {
        return (body.clone(), None);
    }
    let w = body.dim_in_pixel().0 as f64;
    let longest = longest as f64;
    let legend_w = (56.0 + LEGEND_CHAR_PX * longest).clamp(140.0, 0.45 * w);
    let (plot, legend) = body.split_horizontally((w - legend_w) as i32);
    (plot, Some(legend))
}

/// Lines of at most `chars` characters, broken at spaces.
fn wrap(label: &str, chars: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in label.split(' ') {
        if !cur.is_empty() && cur.chars().count() + 1 + word.chars().count() > chars {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    lines.push(cur);
    lines
}

/// The legend, top to bottom from the plot's top, each entry's sample on the left.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[Entry]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let chars = ((area.dim_in_pixel().0 as f64 - 56.0) / LEGEND_CHAR_PX).max(10.0) as usize;
    let style = TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK);
    let mut y = 20;
    for e in entries {
        let mid = y + LEGEND_ROW_PX / 2;
        match e.marker {
            Marker::Line(look) => {
                let stroke = look.colour.stroke_width(2);
                match look.dash {
                    None => area
                        .draw(&PathElement::new(vec![(10, mid), (40, mid)], stroke))
                        .map_err(draw_err)?,
                    Some((on, off)) => {
                        let mut x = 10;
                        while x < 40 {
                            let end = (x + on.min(8)).min(40);
                            area.draw(&PathElement::new(vec![(x, mid), (end, mid)], stroke))
                                .map_err(draw_err)?;
                            x = end + off.min(5);
                        }
                    }
                }
            }
            Marker::Dot(c) => area
                .draw(&Circle::new((25, mid), 3, c.filled()))
                .map_err(draw_err)?,
            Marker::Ring => area
                .draw(&Circle::new((25, mid), 5, BLACK.stroke_width(2)))
                .map_err(draw_err)?,
        }
        for line in wrap(&e.label, chars) {
            area.draw(&Text::new(line, (48, y + 2), style.clone()))
                .map_err(draw_err)?;
            y += LEGEND_ROW_PX;
        }
        y += 2;
    }
    Ok(())
}

/// Draws one line in its look (non-finite points left out).
fn draw_line<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'_, DB, CT>,
    points: Vec<(f64, f64)>,
    look: Look,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let stroke = look.colour.stroke_width(2);
    match look.dash {
        None => chart
            .draw_series(LineSeries::new(points, stroke))
            .map(|_| ())
            .map_err(draw_err),
        Some((on, off)) => chart
            .draw_series(DashedLineSeries::new(points, on, off, stroke))
            .map(|_| ())
            .map_err(draw_err),
    }
}

fn finite_points(s: &Series, positive: bool) -> Vec<(f64, f64)> {
    s.x.iter()
        .copied()
        .zip(s.y.iter().copied())
        .filter(|&(x, y)| x.is_finite() && y.is_finite() && (!positive || y > 0.0))
        .collect()
}

/// Identical series merged, each remaining one's look and legend entry (the line panels).
fn line_looks(series: &[Series]) -> (Vec<Series>, Vec<Look>, Vec<Entry>) {
    let series = merge_identical(series);
    let looks = looks(&series);
    let entries = line_entries(&series, &looks);
    (series, looks, entries)
}

/// The legend entries of merged lines with their looks.
fn line_entries(series: &[Series], looks: &[Look]) -> Vec<Entry> {
    series
        .iter()
        .zip(looks)
        .map(|(s, &look)| Entry {
            label: plot_text(&s.label),
            marker: Marker::Line(look),
        })
        .collect()
}

const TITLE_FONT: (&str, u32) = ("sans-serif", 16);

/// The longest legend label of a panel, in characters (every panel of a figure gets the
/// legend width of the longest, so that their plots line up).
fn longest_label(panel: &Panel) -> usize {
    let chars = |s: &str| plot_text(s).chars().count();
    let of = |series: &[Series]| {
        merge_identical(series)
            .iter()
            .map(|s| chars(&s.label))
            .max()
    };
    match panel {
        Panel::Lines { series, .. }
        | Panel::LogXLines { series, .. }
        | Panel::LogLines { series, .. } => of(series).unwrap_or(0),
        Panel::Scatter {
            points_label,
            lines,
            marked,
            marked_label,
            ..
        } => {
            let marked = if marked.is_empty() {
                0
            } else {
                chars(marked_label)
            };
            chars(points_label).max(of(lines).unwrap_or(0)).max(marked)
        }
        Panel::Histogram { violation_at, .. } => {
            violation_at.map_or(0, |at| violation_label(at).chars().count())
        }
        Panel::Heat { .. } => 0,
    }
}

fn violation_label(at: f64) -> String {
    format!("{} (a violation above)", tick_label(at))
}

/// Whether every value is positive and they span at least `decades` decades.
fn spans_decades(v: impl Iterator<Item = f64>, decades: f64) -> bool {
    let (mut lo, mut hi, mut any) = (f64::INFINITY, 0.0f64, false);
    for x in v.filter(|x| x.is_finite()) {
        if x <= 0.0 {
            return false;
        }
        (lo, hi, any) = (lo.min(x), hi.max(x), true);
    }
    any && hi / lo >= 10f64.powf(decades)
}

/// A scatter panel's contents, drawn on whichever axes (`on`).
struct Scattered<'a> {
    x_label: &'a str,
    y_label: &'a str,
    points: &'a [(f64, f64)],
    lines: &'a [Series],
    looks: &'a [Look],
    marked: &'a [(f64, f64)],
    colour: RGBColor,
}

impl Scattered<'_> {
    /// Draws on axes `x` and `y` (linear ranges or log ranges with their ticks; `log` says
    /// which). On a log axis the lines are sampled geometrically (straight lines of the data
    /// plane, through the origin or not, drawn as the curves they are there) and values <= 0
    /// are left out.
    fn on<DB, X, Y>(
        &self,
        plot: &DrawingArea<DB, Shift>,
        x: X,
        y: Y,
        log: (bool, bool),
    ) -> Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(plot)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x, y)
            .map_err(draw_err)?;
        let xr = chart.x_range();
        let fmt = |v: &f64| tick_label(*v);
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(plot_text(self.x_label))
            .y_desc(plot_text(self.y_label))
            .label_style(("sans-serif", 13));
        if log.0 {
            mesh.x_label_formatter(&fmt);
        }
        if log.1 {
            mesh.y_label_formatter(&fmt);
        }
        mesh.draw().map_err(draw_err)?;
        let keep = |&(a, b): &(f64, f64)| {
            a.is_finite() && b.is_finite() && (!log.0 || a > 0.0) && (!log.1 || b > 0.0)
        };
        let c = self.colour;
        chart
            .draw_series(
                self.points
                    .iter()
                    .copied()
                    .filter(keep)
                    .map(|p| Circle::new(p, 2, c.mix(0.5).filled())),
            )
            .map_err(draw_err)?;
        for (s, &look) in self.lines.iter().zip(self.looks) {
            let pts = if log.0 || log.1 {
                sampled(s, (xr.start, xr.end), log.0)
            } else {
                finite_points(s, false)
            };
            draw_line(&mut chart, pts.into_iter().filter(keep).collect(), look)?;
        }
        if !self.marked.is_empty() {
            chart
                .draw_series(
                    self.marked
                        .iter()
                        .copied()
                        .filter(keep)
                        .map(|p| Circle::new(p, 6, BLACK.stroke_width(2))),
                )
                .map_err(draw_err)?;
        }
        Ok(())
    }
}

/// A polyline's segments at 64 points each, geometrically spaced in x on a log x axis (from
/// the axis' left end where a segment starts at x <= 0), linearly otherwise.
fn sampled(s: &Series, (lo, _hi): (f64, f64), log_x: bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for k in 1..s.x.len().min(s.y.len()) {
        let (x0, y0, x1, y1) = (s.x[k - 1], s.y[k - 1], s.x[k], s.y[k]);
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            continue;
        }
        let at = |x: f64| {
            if x1 == x0 {
                y0
            } else {
                y0 + (y1 - y0) * (x - x0) / (x1 - x0)
            }
        };
        for i in 0..64 {
            let t = i as f64 / 63.0;
            let x = if log_x {
                let (a, b) = (x0.max(lo), x1.max(lo));
                if a <= 0.0 || b <= 0.0 {
                    continue;
                }
                a * (b / a).powf(t)
            } else {
                x0 + (x1 - x0) * t
            };
            out.push((x, at(x)));
        }
    }
    out
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    longest: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let titled = |title: &str| -> Result<DrawingArea<DB, Shift>> {
        area.titled(&plot_text(title), TITLE_FONT).map_err(draw_err)
    };
    match panel {
        Panel::Lines {
            title,
            x_label,
            y_label,
            series,
        } => {
            let (series, looks, entries) = line_looks(series);
            let (plot, legend) = split_for_legend(&titled(title)?, &entries, longest);
            let (x0, x1) = range(series.iter().flat_map(|s| s.x.iter().copied()));
            let (y0, y1) = pad(range(series.iter().flat_map(|s| s.y.iter().copied())));
            let mut chart = ChartBuilder::on(&plot)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(plot_text(x_label))
                .y_desc(plot_text(y_label))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            for (s, &look) in series.iter().zip(&looks) {
                draw_line(&mut chart, finite_points(s, false), look)?;
            }
            if let Some(legend) = legend {
                draw_legend(&legend, &entries)?;
            }
        }
        Panel::LogXLines {
            title,
            x_label,
            y_label,
            series,
        } => {
            let (series, looks, entries) = line_looks(series);
            let (plot, legend) = split_for_legend(&titled(title)?, &entries, longest);
            let points: Vec<Vec<(f64, f64)>> = series
                .iter()
                .map(|s| {
                    let mut p = finite_points(s, false);
                    p.retain(|&(x, _)| x > 0.0);
                    p
                })
                .collect();
            let (x0, x1, major, minor) = data_log_ticks(points.iter().flatten().map(|p| p.0));
            let x_axis = (x0..x1)
                .log_scale()
                .with_key_points(major)
                .with_light_points(minor);
            // from zero where the values are positive (rates): a cut axis would make a few
            // percent look like a factor
            let (y0, y1) = pad(range(points.iter().flatten().map(|p| p.1)));
            let y0 = if y0 > 0.0 { 0.0 } else { y0 };
            let mut chart = ChartBuilder::on(&plot)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x_axis, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(plot_text(x_label))
                .y_desc(plot_text(y_label))
                .x_label_formatter(&|v| tick_label(*v))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            for (p, &look) in points.into_iter().zip(&looks) {
                // each measurement marked: the lines between them are not measured
                chart
                    .draw_series(p.iter().map(|&xy| Circle::new(xy, 3, look.colour.filled())))
                    .map_err(draw_err)?;
                draw_line(&mut chart, p, look)?;
            }
            if let Some(legend) = legend {
                draw_legend(&legend, &entries)?;
            }
        }
        Panel::LogLines {
            title,
            x_label,
            y_label,
            series,
        } => {
            let (series, looks, entries) = line_looks(series);
            let (plot, legend) = split_for_legend(&titled(title)?, &entries, longest);
            let points: Vec<Vec<(f64, f64)>> =
                series.iter().map(|s| finite_points(s, true)).collect();
            let (x0, x1) = range(points.iter().flatten().map(|p| p.0));
            let (y0, y1, major, minor) = data_log_ticks(points.iter().flatten().map(|p| p.1));
            let y_axis = (y0..y1)
                .log_scale()
                .with_key_points(major)
                .with_light_points(minor);
            let mut chart = ChartBuilder::on(&plot)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y_axis)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(plot_text(x_label))
                .y_desc(plot_text(y_label))
                .y_label_formatter(&|v| tick_label(*v))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            for (p, &look) in points.into_iter().zip(&looks) {
                draw_line(&mut chart, p, look)?;
            }
            if let Some(legend) = legend {
                draw_legend(&legend, &entries)?;
            }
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
            let body = titled(title)?;
            let (main, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(110));
            let (x0, x1) = range(xs.iter().copied());
            let (y0, y1) = range(ys.iter().copied());
            let (z0, z1) = range(z.iter().flat_map(|r| r.iter().copied()));
            let mut chart = ChartBuilder::on(&main)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(plot_text(x_label))
                .y_desc(plot_text(y_label))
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
                .margin_top(20)
                .margin_bottom(50)
                .margin_right(10)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..1.0, z0..z1)
                .map_err(draw_err)?;
            cb.configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .y_desc(plot_text(z_label))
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
            let lines = merge_identical(lines);
            let looks = looks(&lines);
            let c = data_colour(0);
            let mut entries = vec![Entry {
                label: plot_text(points_label),
                marker: Marker::Dot(c),
            }];
            entries.extend(line_entries(&lines, &looks));
            if !marked.is_empty() {
                entries.push(Entry {
                    label: plot_text(marked_label),
                    marker: Marker::Ring,
                });
            }
            let body = titled(title)?;
            let (plot, legend) = split_for_legend(&body, &entries, longest);
            let xs = || {
                points
                    .iter()
                    .map(|p| p.0)
                    .chain(lines.iter().flat_map(|s| s.x.iter().copied()))
            };
            let ys = || {
                points
                    .iter()
                    .map(|p| p.1)
                    .chain(lines.iter().flat_map(|s| s.y.iter().copied()))
            };
            // a log axis where the points span two decades or more (all positive)
            let log_x = spans_decades(points.iter().map(|p| p.0), 2.0);
            let log_y = spans_decades(points.iter().map(|p| p.1), 2.0);
            let lin = |v: (f64, f64)| {
                let (a, b) = pad(v);
                a..b
            };
            let log = |v: &mut dyn Iterator<Item = f64>| {
                let (lo, hi) = range(v.filter(|x| *x > 0.0));
                let (a, b, major, minor) = log_ticks(lo / 1.15, hi * 1.15);
                (a..b)
                    .log_scale()
                    .with_key_points(major)
                    .with_light_points(minor)
            };
            let drawn = Scattered {
                x_label,
                y_label,
                points,
                lines: &lines,
                looks: &looks,
                marked,
                colour: c,
            };
            match (log_x, log_y) {
                (false, false) => {
                    drawn.on(&plot, lin(range(xs())), lin(range(ys())), (false, false))
                }
                (true, false) => drawn.on(&plot, log(&mut xs()), lin(range(ys())), (true, false)),
                (false, true) => drawn.on(&plot, lin(range(xs())), log(&mut ys()), (false, true)),
                (true, true) => drawn.on(&plot, log(&mut xs()), log(&mut ys()), (true, true)),
            }?;
            if let Some(legend) = legend {
                draw_legend(&legend, &entries)?;
            }
        }
        Panel::Histogram {
            title,
            x_label,
            values,
            bins,
            violation_at,
        } => {
            let (mut lo, mut hi) = range(values.iter().copied());
            // a tightness histogram spans [0, max(1.05, data)]: the margin to 1 is visible
            if let Some(at) = *violation_at {
                lo = lo.min(0.0);
                hi = hi.max(1.05 * at);
            }
            let bins = (*bins).max(1);
            let width = (hi - lo) / bins as f64;
            let mut counts = vec![0u32; bins];
            for &v in values.iter().filter(|v| v.is_finite()) {
                counts[(((v - lo) / width).max(0.0) as usize).min(bins - 1)] += 1;
            }
            let top = counts.iter().copied().max().unwrap_or(1).max(1);
            let entries: Vec<Entry> = violation_at
                .iter()
                .map(|&at| {
                    let (colour, on, off) = REFERENCE[0];
                    Entry {
                        label: violation_label(at),
                        marker: Marker::Line(Look {
                            colour,
                            dash: Some((on, off)),
                        }),
                    }
                })
                .collect();
            let body = titled(title)?;
            let (plot, legend) = split_for_legend(&body, &entries, longest);
            let mut chart = ChartBuilder::on(&plot)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(lo..hi, 0u32..top + top / 10 + 1)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(plot_text(x_label))
                .y_desc("instances")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            chart
                .draw_series(counts.iter().enumerate().map(|(k, &c)| {
                    let a = lo + width * k as f64;
                    Rectangle::new([(a, 0), (a + width, c)], data_colour(0).filled())
                }))
                .map_err(draw_err)?;
            if let Some(at) = *violation_at {
                let (colour, on, off) = REFERENCE[0];
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(at, 0), (at, top + top / 10 + 1)],
                        on,
                        off,
                        colour.stroke_width(2),
                    ))
                    .map_err(draw_err)?;
            }
            if let Some(legend) = legend {
                draw_legend(&legend, &entries)?;
            }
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
    let longest = panels.iter().map(longest_label).max().unwrap_or(0);
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel, longest)?;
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

/// The scaling study's figure: node-updates/s against each axis on a logarithmic scale labelled
/// with the axis' values, one panel per axis, one line per precision and theorem-check setting,
/// each measured point marked.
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
                series.push(Series::data(
                    format!(
                        "{precision}, theorem check {}",
                        if theorems { "on" } else { "off" }
                    ),
                    pts.iter().map(|p| p.value as f64).collect(),
                    // in 10^9: the axis' labels stay short enough to be read
                    pts.iter().map(|p| p.node_updates_per_s / 1e9).collect(),
                ));
            }
        }
        if !series.is_empty() {
            panels.push(Panel::LogXLines {
                title: format!("Throughput against the {name}"),
                x_label: format!("{axis} (logarithmic scale)"),
                y_label: "node-updates/s (10^9)".into(),
                series,
            });
        }
    }
    write_figure(stem, &panels, 900, 320)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Labelled ticks of the axis (the values), after `log_ticks`.
    fn labelled(lo: f64, hi: f64) -> Vec<f64> {
        let (a, b, major, minor) = log_ticks(lo, hi);
        assert!(a <= lo && b >= hi, "the range only widens");
        assert!(major.iter().all(|&v| v >= a && v <= b));
        assert!(minor.iter().all(|v| !major.contains(v)));
        major
    }

    #[test]
    fn log_axes_label_every_decade_or_one_two_five_and_at_least_three_ticks() {
        // five decades: one label per decade
        assert_eq!(labelled(2e-4, 30.0), vec![1e-3, 1e-2, 1e-1, 1.0, 10.0]);
        // less than three: 1, 2 and 5 per decade
        assert_eq!(labelled(0.15, 12.0), vec![0.2, 0.5, 1.0, 2.0, 5.0, 10.0]);
        // within one 1-2-5 interval (a constant gain of 1): widened to three labels
        let one = labelled(0.95, 1.05);
        assert!(one.len() >= 3 && one.contains(&1.0), "{one:?}");
        // thirty decades: every third
        let many = labelled(1e-20, 1e10);
        assert!(many.len() >= 10 && many.len() <= 11, "{many:?}");
        // no data: a default axis, still labelled
        assert!(labelled(1e-3, 1.0).len() >= 3);
        assert_eq!(log_ticks(-1.0, 0.0).2.len(), 4);
    }

    #[test]
    fn the_scaling_figure_labels_its_axes_with_the_values_from_zero_throughput() {
        let point = |axis, value: usize, rate: f64| crate::bench::ScalingPoint {
            axis,
            value,
            precision: "f32",
            theorems: true,
            batch: 4096,
            grid: 100,
            agents: 5,
            steps: 200,
            node_updates_per_s: rate,
            wall_s: 1.0,
        };
        // B over four decades, rates between 4 and 5 (10^9)
        let points = vec![
            point("B", 16, 4.0e9),
            point("B", 1024, 4.5e9),
            point("B", 65536, 5.0e9),
        ];
        let dir = std::env::temp_dir().join(format!("pdesync-logx-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let [_, svg] = write_scaling_plot(&dir.join("s"), &points).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        let labels: Vec<&str> = text
            .split("</text>")
            .filter_map(|t| t.rsplit('>').next())
            .map(str::trim)
            .collect();
        // the x axis in B's values, one label per decade (not log10 B: 1.5, 2.0, ...)
        for v in ["100", "1000", "10000"] {
            assert!(labels.contains(&v), "no tick {v} in {labels:?}");
        }
        assert!(!text.contains("log10"));
        // the y axis from 0: a 25 % difference drawn as such, not as a full-height climb
        assert!(
            labels.contains(&"0.0") || labels.contains(&"0"),
            "{labels:?}"
        );
    }

    #[test]
    fn tick_labels_are_short_decimals_or_exponents() {
        assert_eq!(tick_label(0.001), "0.001");
        assert_eq!(tick_label(20.0), "20");
        assert_eq!(tick_label(5e-7), "5e-7");
        assert_eq!(tick_label(1e12), "1e12");
    }

    #[test]
    fn identical_series_merge_into_one_entry_naming_both() {
        let x = vec![0.0, 1.0];
        let series = [
            Series::reference(
                "Theorem 2 bound, max over agents",
                x.clone(),
                vec![1.0, 2.0],
            ),
            Series::reference(
                "Theorem 2 bound, min over agents",
                x.clone(),
                vec![1.0, 2.0],
            ),
            Series::data("agent 1", x.clone(), vec![1.0, 2.0]),
            Series::data("agent 2", x.clone(), vec![1.0, 2.5]),
        ];
        let merged = merge_identical(&series);
        let labels: Vec<&str> = merged.iter().map(|s| s.label.as_str()).collect();
        // a data line with a reference's values stays apart: it is another kind of thing
        assert_eq!(
            labels,
            [
                "Theorem 2 bound, max over agents = min over agents",
                "agent 1",
                "agent 2"
            ]
        );
        assert_eq!(join_labels("sync", "J"), "sync = J");
    }

    #[test]
    fn data_and_references_never_share_a_colour() {
        let x = vec![0.0];
        let mut series: Vec<Series> = (0..14)
            .map(|i| Series::data(format!("{i}"), x.clone(), vec![i as f64]))
            .collect();
        series.extend((0..4).map(|i| Series::reference(format!("r{i}"), x.clone(), vec![0.0])));
        let looks = looks(&series);
        for (k, a) in looks.iter().enumerate() {
            for b in &looks[k + 1..] {
                assert_ne!(a.colour, b.colour);
            }
            let reference = REFERENCE.iter().any(|r| r.0 == a.colour);
            assert_eq!(reference, a.dash.is_some());
        }
        assert_eq!(plot_text("max_i C\u{303}_i"), "max_i C~_i");
    }

    #[test]
    fn scatters_spanning_two_decades_get_log_axes_with_their_lines_sampled() {
        assert!(spans_decades([0.01, 0.5, 3.0].into_iter(), 2.0));
        assert!(!spans_decades([0.1, 5.0].into_iter(), 2.0));
        assert!(
            !spans_decades([0.0, 0.01, 30.0].into_iter(), 2.0),
            "a zero stays linear"
        );
        // y = 2x from the origin: on a log x axis from 0.01, sampled from there, on the line
        let line = Series::reference("2x", vec![0.0, 10.0], vec![0.0, 20.0]);
        let pts = sampled(&line, (0.01, 10.0), true);
        assert_eq!(pts.len(), 64);
        assert!((pts[0].0 - 0.01).abs() < 1e-15 && (pts[63].0 - 10.0).abs() < 1e-12);
        assert!(
            pts.iter()
                .all(|&(x, y)| (y - 2.0 * x).abs() <= 1e-12 * y.max(1.0))
        );
        // drawn: the log axis labels its decades
        let dir = std::env::temp_dir().join(format!("pdesync-scatter-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let points: Vec<(f64, f64)> = (0..40)
            .map(|k| (0.01 * 1.2f64.powi(k), 1.0 + k as f64))
            .collect();
        let [_, svg] = write_figure(
            &dir.join("s"),
            &[Panel::Scatter {
                title: "t".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                points,
                points_label: "points".into(),
                lines: vec![line],
                marked: vec![],
                marked_label: String::new(),
            }],
            800,
            500,
        )
        .unwrap();
        let svg = std::fs::read_to_string(svg).unwrap();
        for tick in [">0.01<", ">0.1<", ">1<", ">10<"] {
            assert!(svg.replace(['\n', ' '], "").contains(tick), "{tick}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
