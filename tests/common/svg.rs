//! Reading the figures' SVG text (as plotters writes it) for the plot-style tests: lines, texts,
//! and the legends drawn beside the plots (`reports::plots`).

/// A `<polyline>`: its stroke colour ("#1F77B4") and points.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub stroke: String,
    pub points: Vec<(f64, f64)>,
}

/// A `<text>` element: position, anchor and content (entities decoded).
#[derive(Clone, Debug)]
pub struct Text {
    pub x: f64,
    pub y: f64,
    pub anchor: String,
    pub text: String,
}

/// One legend entry: its label and its sample's colour, dashed or solid.
#[derive(Clone, Debug)]
pub struct Entry {
    pub label: String,
    pub colour: String,
    pub dashed: bool,
    pub y: f64,
    /// The left end of its sample (the legend's left edge, near enough).
    pub x0: f64,
}

/// The colours of the reference class (`reports::plots::REFERENCE`).
pub const REFERENCE_COLOURS: [&str; 4] = ["#000000", "#696969", "#969696", "#373737"];

fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let end = tag[at..].find('"')?;
    Some(tag[at..at + end].to_string())
}

fn decode(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

pub fn lines(svg: &str) -> Vec<Line> {
    svg.split("<polyline")
        .skip(1)
        .filter_map(|rest| {
            let tag = &rest[..rest.find("/>")?];
            let points = attr(tag, "points")?
                .split_whitespace()
                .filter_map(|p| {
                    let (x, y) = p.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect();
            Some(Line {
                stroke: attr(tag, "stroke")?.to_uppercase(),
                points,
            })
        })
        .collect()
}

pub fn texts(svg: &str) -> Vec<Text> {
    svg.split("<text")
        .skip(1)
        .filter_map(|rest| {
            let open = rest.find('>')?;
            let close = rest.find("</text>")?;
            let tag = &rest[..open];
            Some(Text {
                x: attr(tag, "x")?.parse().ok()?,
                y: attr(tag, "y")?.parse().ok()?,
                anchor: attr(tag, "text-anchor").unwrap_or_default(),
                text: decode(&rest[open + 1..close]).trim().to_string(),
            })
        })
        .collect()
}

/// The legend entries: a label drawn 8 pixels right of a horizontal sample of at most 30
/// pixels (one line, or several dashes), at about its height.
pub fn legend(svg: &str) -> Vec<Entry> {
    let lines = lines(svg);
    let samples: Vec<&Line> = lines
        .iter()
        .filter(|l| {
            l.points.len() == 2
                && l.points[0].1 == l.points[1].1
                && (l.points[1].0 - l.points[0].0).abs() <= 30.0
        })
        .collect();
    let mut entries: Vec<Entry> = Vec::new();
    // the last entry's text: its x and the y of its last line (a long label wraps onto lines
    // of its own, 18 pixels apart, without a sample)
    let mut last: Option<(f64, f64)> = None;
    for t in texts(svg)
        .into_iter()
        .filter(|t| t.anchor.is_empty() || t.anchor == "start")
    {
        let mine: Vec<&&Line> = samples
            .iter()
            .filter(|l| {
                let (x0, x1, y) = (l.points[0].0, l.points[1].0, l.points[0].1);
                x0 >= t.x - 40.0 && x1 <= t.x - 7.0 && (y - t.y - 7.0).abs() <= 3.0
            })
            .collect();
        match (mine.first(), last) {
            (Some(first), _) => {
                entries.push(Entry {
                    label: t.text.clone(),
                    colour: first.stroke.clone(),
                    dashed: mine.len() > 1,
                    y: t.y,
                    x0: mine
                        .iter()
                        .map(|l| l.points[0].0)
                        .fold(f64::INFINITY, f64::min),
                });
                last = Some((t.x, t.y));
            }
            (None, Some((x, y))) if x == t.x && (t.y - y - 18.0).abs() <= 1.0 => {
                let e = entries.last_mut().expect("an entry before");
                e.label = format!("{} {}", e.label, t.text);
                last = Some((x, t.y));
            }
            _ => last = None,
        }
    }
    entries
}

/// The style rules of every panel of a figure of `panels` stacked panels `height` pixels
/// high: within a panel no two legend entries share a colour, the entries `reference` names
/// (bounds, tolerances, theorem constants, exact-gain lines) are dashed in a reference colour
/// and all others solid in another, the data's lines stay left of the legend, no
/// two data lines are the same, and (for `log_panels`) the y axis has at least three labelled
/// ticks. Returns the legend entries, panel by panel.
pub fn check_style(
    svg: &str,
    panels: usize,
    height: f64,
    log_panels: &[usize],
    reference: fn(&str) -> bool,
) -> Vec<Vec<Entry>> {
    let entries = legend(svg);
    let all_lines = lines(svg);
    let all_texts = texts(svg);
    let band = |y: f64| ((y / height).floor() as usize).min(panels - 1);
    let mut by_panel = vec![Vec::new(); panels];
    for e in entries {
        by_panel[band(e.y)].push(e);
    }
    for (p, entries) in by_panel.iter().enumerate() {
        for (k, a) in entries.iter().enumerate() {
            for b in &entries[k + 1..] {
                assert_ne!(
                    a.colour, b.colour,
                    "panel {p}: '{}' and '{}'",
                    a.label, b.label
                );
            }
            let grey = REFERENCE_COLOURS.contains(&a.colour.as_str());
            if reference(&a.label) {
                assert!(
                    grey && a.dashed,
                    "panel {p}: '{}' is not a reference: {a:?}",
                    a.label
                );
            } else {
                assert!(
                    !grey && !a.dashed,
                    "panel {p}: '{}' looks like a reference: {a:?}",
                    a.label
                );
            }
        }
        if let Some(left) = entries.iter().map(|e| e.x0).reduce(f64::min) {
            let in_panel = |l: &&Line| l.points.iter().all(|q| band(q.1) == p);
            let data: Vec<&Line> = all_lines
                .iter()
                .filter(in_panel)
                .filter(|l| l.points.iter().all(|q| q.0 < left - 1.0))
                .collect();
            for l in all_lines.iter().filter(in_panel) {
                let inside = l.points.iter().filter(|q| q.0 >= left - 1.0).count();
                assert!(
                    inside == 0 || inside == l.points.len(),
                    "panel {p}: a line crosses into the legend: {l:?}"
                );
            }
            let solid: Vec<&&Line> = data.iter().filter(|l| l.points.len() > 2).collect();
            for (k, a) in solid.iter().enumerate() {
                for b in &solid[k + 1..] {
                    assert!(
                        a.points != b.points,
                        "panel {p}: two lines with the same data"
                    );
                }
            }
        }
        if log_panels.contains(&p) {
            let ticks = all_texts
                .iter()
                .filter(|t| {
                    band(t.y) == p && t.anchor == "end" && t.text.trim().parse::<f64>().is_ok()
                })
                .count();
            assert!(
                ticks >= 3,
                "panel {p}: {ticks} labelled ticks on the log axis"
            );
        }
    }
    by_panel
}
