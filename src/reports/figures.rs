//! The paper's Section 6 figures (LaTeX labels fig1, fig2, fig5, fig6, fig7, fig8, rendered as
//! Figures 1-6), regenerated from simulations, each as PNG, SVG and the CSV behind it, with an
//! index. Where the paper leaves a case's amplitudes implicit, the choice is taken from its
//! stated sets (D0, D1 in {0,1,3,5}, A in {0,2,4}, A0, A1 in {0,3,5}) and written in the index.

use super::plots::{Panel, Series, write_figure};
use super::write_atomic;
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, Snapshot, Trace};
use crate::model::{Amplitudes, Instance, PhaseShifts, Scenario};
use crate::{Batch, Grid, Precision, simulate};
use std::fmt::Write as _;
use std::path::Path;

/// Grid and sampling of the figure runs.
#[derive(Clone, Copy, Debug)]
pub struct FigureSettings {
    pub grid: usize,
    pub dt: f64,
    pub t_end: f64,
    /// Interval of the time series.
    pub sample_every: f64,
    /// Interval of the surfaces u(x, t).
    pub surface_every: f64,
    /// Write into a directory that holds another command's output or files pdesync did not
    /// write (never a sweep's).
    pub force: bool,
}

impl Default for FigureSettings {
    fn default() -> Self {
        FigureSettings {
            grid: 100,
            dt: 1e-3,
            t_end: 10.0,
            sample_every: 0.01,
            surface_every: 0.05,
            force: false,
        }
    }
}

/// One simulated case: a name and its amplitudes (paper gains and phases).
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    pub name: &'static str,
    pub amplitudes: Amplitudes,
}

const fn amps(d0: f64, d1: f64, a: f64, a0: f64, a1: f64) -> Amplitudes {
    Amplitudes {
        D0: d0,
        D1: d1,
        A: a,
        A0: a0,
        A1: a1,
    }
}

/// Every case any figure uses.
pub const CASES: [Case; 8] = [
    Case {
        name: "no disturbance",
        amplitudes: amps(1.0, 1.0, 0.0, 0.0, 0.0),
    },
    Case {
        name: "A=2",
        amplitudes: amps(1.0, 1.0, 2.0, 0.0, 0.0),
    },
    Case {
        name: "A=4",
        amplitudes: amps(1.0, 1.0, 4.0, 0.0, 0.0),
    },
    Case {
        name: "A0=A1=3",
        amplitudes: amps(1.0, 1.0, 0.0, 3.0, 3.0),
    },
    Case {
        name: "A0=A1=5",
        amplitudes: amps(1.0, 1.0, 0.0, 5.0, 5.0),
    },
    Case {
        name: "all inputs 0",
        amplitudes: amps(0.0, 0.0, 0.0, 0.0, 0.0),
    },
    Case {
        name: "D0=D1=3, A0=A1=5",
        amplitudes: amps(3.0, 3.0, 0.0, 5.0, 5.0),
    },
    Case {
        name: "D0=D1=5, A0=A1=5",
        amplitudes: amps(5.0, 5.0, 0.0, 5.0, 5.0),
    },
];

fn case(name: &str) -> usize {
    CASES
        .iter()
        .position(|c| c.name == name)
        .expect("a known case")
}

/// The cases of each panel of each figure.
pub fn f_cases() -> [usize; 3] {
    [case("no disturbance"), case("A=2"), case("A=4")]
}
pub fn d_cases() -> [usize; 3] {
    [case("no disturbance"), case("A0=A1=3"), case("A0=A1=5")]
}
pub fn j_input_cases() -> [usize; 4] {
    [
        case("all inputs 0"),
        case("A0=A1=3"),
        case("D0=D1=3, A0=A1=5"),
        case("D0=D1=5, A0=A1=5"),
    ]
}
pub fn surface_cases() -> [usize; 5] {
    [
        case("no disturbance"),
        case("A=4"),
        case("A=2"),
        case("A0=A1=5"),
        case("A0=A1=3"),
    ]
}

/// The simulations behind the figures: every case traced every `sample_every` (metrics), and
/// the surface cases every `surface_every` (field profiles).
pub struct FigureRuns {
    pub settings: FigureSettings,
    pub series: Vec<Trace>,
    pub surfaces: Vec<Trace>,
}

fn batch(cases: &[usize], s: &FigureSettings, every: f64, fields: bool) -> Result<Batch> {
    let sc = Scenario::paper(5)?;
    let instances: Vec<Instance> = cases
        .iter()
        .map(|&c| Instance {
            gains: sc.gains.clone(),
            amplitudes: CASES[c].amplitudes,
            phases: PhaseShifts::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect();
    let n = instances.len();
    let mut b = Batch::new(sc, Grid::new(s.grid, s.dt, s.t_end)?, instances)?.with_trace(
        (0..n).collect(),
        every,
        fields,
    )?;
    b.theorems = None;
    Ok(b)
}

impl FigureRuns {
    pub fn simulate(settings: FigureSettings) -> Result<FigureRuns> {
        let all: Vec<usize> = (0..CASES.len()).collect();
        let series = simulate(
            &batch(&all, &settings, settings.sample_every, false)?,
            Precision::F64,
            None,
        )?
        .traces;
        let surf = surface_cases();
        let surfaces = simulate(
            &batch(&surf, &settings, settings.surface_every, true)?,
            Precision::F64,
            None,
        )?
        .traces;
        Ok(FigureRuns {
            settings,
            series,
            surfaces,
        })
    }

    fn samples(&self, c: usize) -> &[Snapshot] {
        &self.series[c].samples
    }

    fn surface(&self, c: usize) -> &[FieldSample] {
        let k = surface_cases()
            .iter()
            .position(|&s| s == c)
            .expect("a surface case");
        &self.surfaces[k].fields
    }
}

/// One figure as written: its label, the paper's number, caption, cases and files.
pub struct FigureRecord {
    pub label: &'static str,
    pub number: usize,
    pub caption: String,
    pub cases: Vec<usize>,
    pub files: Vec<String>,
}

fn csv_table(header: &[String], rows: impl Iterator<Item = Vec<f64>>) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let enc = |e: csv::Error| Error::Encode {
        path: "figure csv".into(),
        message: e.to_string(),
    };
    w.write_record(header).map_err(enc)?;
    for r in rows {
        w.write_record(r.iter().map(|v| v.to_string()))
            .map_err(enc)?;
    }
    w.into_inner().map_err(|e| Error::Encode {
        path: "figure csv".into(),
        message: e.to_string(),
    })
}

/// A wide time-series table: t, then `case:metric` columns.
fn series_csv(
    runs: &FigureRuns,
    cases: &[usize],
    metrics: &[(&str, &dyn Fn(&Snapshot) -> f64)],
) -> Result<Vec<u8>> {
    let mut header = vec!["t".to_string()];
    for &c in cases {
        for (m, _) in metrics {
            header.push(format!("{}:{m}", CASES[c].name));
        }
    }
    let len = runs.samples(cases[0]).len();
    csv_table(
        &header,
        (0..len).map(|k| {
            let mut row = vec![runs.samples(cases[0])[k].t];
            for &c in cases {
                for (_, f) in metrics {
                    row.push(f(&runs.samples(c)[k]));
                }
            }
            row
        }),
    )
}

fn lines(runs: &FigureRuns, cases: &[usize], f: &dyn Fn(&Snapshot) -> f64) -> Vec<Series> {
    cases
        .iter()
        .map(|&c| {
            Series::data(
                CASES[c].name,
                runs.samples(c).iter().map(|s| s.t).collect(),
                runs.samples(c).iter().map(f).collect(),
            )
        })
        .collect()
}

/// Field `k` (0 = u_ref, 1 = u_1, ...) of a surface case as a heat panel, at most 51 x-points.
fn heat(
    runs: &FigureRuns,
    c: usize,
    k: usize,
    title: String,
    z_label: &str,
) -> (Panel, Vec<Vec<f64>>) {
    let m = runs.settings.grid;
    let stride = m.div_ceil(50).max(1);
    let js: Vec<usize> = (0..=m).step_by(stride).collect();
    let surf = runs.surface(c);
    let z: Vec<Vec<f64>> = surf
        .iter()
        .map(|s| js.iter().map(|&j| s.fields[k * (m + 1) + j]).collect())
        .collect();
    let panel = Panel::Heat {
        title,
        x_label: "t".into(),
        y_label: "x".into(),
        xs: surf.iter().map(|s| s.t).collect(),
        ys: js.iter().map(|&j| j as f64 / m as f64).collect(),
        z: z.clone(),
        z_label: z_label.into(),
    };
    (panel, z)
}

/// Long table case, t, x, value of a surface field (all x of the grid).
fn surface_csv(runs: &FigureRuns, cases: &[usize], k: usize, name: &str) -> Result<Vec<u8>> {
    let m = runs.settings.grid;
    let mut header = vec!["case".to_string(), "t".into(), "x".into(), name.into()];
    if cases.len() == 1 {
        header.remove(0);
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let enc = |e: csv::Error| Error::Encode {
        path: "figure csv".into(),
        message: e.to_string(),
    };
    w.write_record(&header).map_err(enc)?;
    for &c in cases {
        for s in runs.surface(c) {
            for j in 0..=m {
                let mut rec = vec![
                    s.t.to_string(),
                    (j as f64 / m as f64).to_string(),
                    s.fields[k * (m + 1) + j].to_string(),
                ];
                if cases.len() > 1 {
                    rec.insert(0, CASES[c].name.to_string());
                }
                w.write_record(rec).map_err(enc)?;
            }
        }
    }
    w.into_inner().map_err(|e| Error::Encode {
        path: "figure csv".into(),
        message: e.to_string(),
    })
}

/// Simulates and writes every figure into `dir`, with `index.md`. Returns what was written.
pub fn write_paper_figures(dir: &Path, settings: FigureSettings) -> Result<Vec<FigureRecord>> {
    super::dir_kind::check_dir(dir, "figures", settings.force)?;
    super::prepare_dir(dir)?;
    super::dir_kind::mark_dir(dir, "figures")?;
    let runs = FigureRuns::simulate(settings)?;
    let mut out = Vec::new();
    let (width, h) = (900, 330);
    let name = |f: &str| f.to_string();
    let save = |file: &str, bytes: Vec<u8>| write_atomic(&dir.join(file), &bytes);
    let figure = |stem: &str, panels: &[Panel]| write_figure(&dir.join(stem), panels, width, h);

    // fig1: u_ref(x, t) and its max norm, D0 = 1
    let base = case("no disturbance");
    let (p_heat, _) = heat(&runs, base, 0, "u_ref(x, t), D0 = 1".into(), "u_ref");
    let p_norm = Panel::Lines {
        title: "||u_ref(., t)||, D0 = 1".into(),
        x_label: "t".into(),
        y_label: "||u_ref||".into(),
        series: lines(&runs, &[base], &|s| s.norm_uref),
    };
    figure("fig1", &[p_heat, p_norm])?;
    save("fig1_surface.csv", surface_csv(&runs, &[base], 0, "u_ref")?)?;
    save(
        "fig1_norm.csv",
        series_csv(&runs, &[base], &[("norm_uref", &|s| s.norm_uref)])?,
    )?;
    out.push(FigureRecord {
        label: "fig1",
        number: 1,
        caption: "Evolution of u_ref(x,t) (top) and ||u_ref(.,t)|| (bottom) for the reference system, D0 = 1.".into(),
        cases: vec![base],
        files: ["fig1.png", "fig1.svg", "fig1_surface.csv", "fig1_norm.csv"].map(name).to_vec(),
    });

    // fig2: estimation errors for A = 0, 2, 4 (D1 = 1)
    let fc = f_cases();
    let panels: Vec<Panel> = fc
        .iter()
        .map(|&c| Panel::Lines {
            title: format!(
                "|q_i(t) - qh_i(0,t)|, D1 = 1, A = {}",
                CASES[c].amplitudes.A
            ),
            x_label: "t".into(),
            y_label: "estimation error".into(),
            series: (0..5)
                .map(|i| {
                    Series::data(
                        format!("i = {}", i + 1),
                        runs.samples(c).iter().map(|s| s.t).collect(),
                        runs.samples(c).iter().map(|s| s.est[i]).collect(),
                    )
                })
                .collect(),
        })
        .collect();
    figure("fig2", &panels)?;
    let est: Vec<(String, Box<dyn Fn(&Snapshot) -> f64>)> = (0..5)
        .map(|i| {
            (
                format!("est_{}", i + 1),
                Box::new(move |s: &Snapshot| s.est[i]) as Box<dyn Fn(&Snapshot) -> f64>,
            )
        })
        .collect();
    let est_refs: Vec<(&str, &dyn Fn(&Snapshot) -> f64)> =
        est.iter().map(|(n, f)| (n.as_str(), f.as_ref())).collect();
    save("fig2.csv", series_csv(&runs, &fc, &est_refs)?)?;
    out.push(FigureRecord {
        label: "fig2",
        number: 2,
        caption: "Estimation errors |q_i(t) - qh_i(0,t)| with D1 = 1: A = 0 (top), A = 2 (middle), A = 4 (bottom).".into(),
        cases: fc.to_vec(),
        files: ["fig2.png", "fig2.svg", "fig2.csv"].map(name).to_vec(),
    });

    // fig5: u_1(x, t) under different disturbances, D0 = D1 = 1
    let sc5 = surface_cases();
    let panels: Vec<Panel> = sc5
        .iter()
        .map(|&c| heat(&runs, c, 1, format!("u_1(x, t), {}", CASES[c].name), "u_1").0)
        .collect();
    figure("fig5", &panels)?;
    save("fig5.csv", surface_csv(&runs, &sc5, 1, "u_1")?)?;
    out.push(FigureRecord {
        label: "fig5",
        number: 3,
        caption:
            "Evolution of u_1(x,t) for the first agent with different f, d0, d1 when D0 = D1 = 1."
                .into(),
        cases: sc5.to_vec(),
        files: ["fig5.png", "fig5.svg", "fig5.csv"].map(name).to_vec(),
    });

    // fig6, fig7: max tracking and synchronisation errors, f cases (top) and d0/d1 cases (bottom)
    let dc = d_cases();
    for (label, number, what, f) in [
        (
            "fig6",
            4,
            "max_i ||u_i - u_ref||",
            &(|s: &Snapshot| s.track_max()) as &dyn Fn(&Snapshot) -> f64,
        ),
        ("fig7", 5, "max_ij ||u_i - u_j||", &|s: &Snapshot| s.sync),
    ] {
        let panels = [
            Panel::Lines {
                title: format!("{what}, D1 = 1, different f"),
                x_label: "t".into(),
                y_label: what.into(),
                series: lines(&runs, &fc, f),
            },
            Panel::Lines {
                title: format!("{what}, D1 = 1, different d0, d1"),
                x_label: "t".into(),
                y_label: what.into(),
                series: lines(&runs, &dc, f),
            },
        ];
        figure(label, &panels)?;
        let metric = if label == "fig6" { "track_max" } else { "sync" };
        let cases: Vec<usize> = fc.iter().chain(&dc[1..]).copied().collect();
        save(
            &format!("{label}.csv"),
            series_csv(&runs, &cases, &[(metric, f)])?,
        )?;
        out.push(FigureRecord {
            label,
            number,
            caption: format!(
                "Evolution of {what} with different f (top) and d0, d1 (bottom) when D1 = 1."
            ),
            cases,
            files: [
                format!("{label}.png"),
                format!("{label}.svg"),
                format!("{label}.csv"),
            ]
            .to_vec(),
        });
    }

    // fig8: J(t), f cases (top) and d0, d1, r, q cases (bottom)
    let jc = j_input_cases();
    let jf = |s: &Snapshot| s.j;
    let panels = [
        Panel::Lines {
            title: "J(t), different f".into(),
            x_label: "t".into(),
            y_label: "J".into(),
            series: lines(&runs, &fc, &jf),
        },
        Panel::Lines {
            title: "J(t), different d0, d1, r, q".into(),
            x_label: "t".into(),
            y_label: "J".into(),
            series: lines(&runs, &jc, &jf),
        },
    ];
    figure("fig8", &panels)?;
    let cases: Vec<usize> = fc.iter().chain(&jc).copied().collect();
    save("fig8.csv", series_csv(&runs, &cases, &[("J", &jf)])?)?;
    out.push(FigureRecord {
        label: "fig8",
        number: 6,
        caption: "Evolution of J(t) = max_i (||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||) with different f (top) and d0, d1, r, q (bottom).".into(),
        cases,
        files: ["fig8.png", "fig8.svg", "fig8.csv"].map(name).to_vec(),
    });

    save("index.md", index(&out, &settings).into_bytes())?;
    Ok(out)
}

fn index(figs: &[FigureRecord], s: &FigureSettings) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# The paper's Section 6 figures, regenerated by pdesync\n"
    );
    let _ = writeln!(
        t,
        "Paper scenario (N = 5, alpha = 1, lambda = 5, l = 1, k = 0.1..0.5, its signals and initial data), \
         M = {}, dt = {}, T = {}, f64; time series every {}, surfaces every {}. Each figure has a PNG, an SVG \
         and the CSV of the plotted numbers.\n",
        s.grid, s.dt, s.t_end, s.sample_every, s.surface_every
    );
    let _ = writeln!(
        t,
        "Where the paper does not say which amplitudes a case uses, they are chosen from its stated sets \
         (D0, D1 in {{0,1,3,5}}, A in {{0,2,4}}, A0, A1 in {{0,3,5}}); every case is listed with its amplitudes.\n"
    );
    for f in figs {
        let _ = writeln!(
            t,
            "## Figure {} (`{}`)\n\n{}\n",
            f.number, f.label, f.caption
        );
        let _ = writeln!(
            t,
            "| case | D0 | D1 | A | A0 | A1 |\n| --- | --- | --- | --- | --- | --- |"
        );
        for &c in &f.cases {
            let a = CASES[c].amplitudes;
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} | {} | {} |",
                CASES[c].name, a.D0, a.D1, a.A, a.A0, a.A1
            );
        }
        let _ = writeln!(t, "\n![{}]({})\n", f.label, f.files[0]);
        let _ = writeln!(
            t,
            "Files: {}\n",
            f.files
                .iter()
                .map(|x| format!("`{x}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    t
}
