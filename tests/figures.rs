//! `pdesync figures`: every file of every figure exists, the CSVs hold the simulation's numbers,
//! and the PNGs have the expected size and are not blank.

use pdesync::backend::cpu::run as cpu_run;
use pdesync::reports::figures::{CASES, FigureSettings, d_cases, f_cases};
use pdesync::{Batch, Grid, Instance, PhaseShifts, Precision, Scenario};
use std::path::Path;
use std::process::Command;

fn png_info(path: &Path) -> (u32, u32, f64) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bytes = &buf[..info.buffer_size()];
    let mean = bytes.iter().map(|&b| b as f64).sum::<f64>() / bytes.len() as f64;
    let var = bytes
        .iter()
        .map(|&b| (b as f64 - mean).powi(2))
        .sum::<f64>()
        / bytes.len() as f64;
    (info.width, info.height, var)
}

#[test]
fn figures_are_complete_and_hold_the_simulated_numbers() {
    let dir = std::env::temp_dir().join(format!("pdesync-figures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args([
            "figures",
            dir.to_str().unwrap(),
            "--grid",
            "20",
            "--dt",
            "0.002",
            "--t-end",
            "1",
            "--sample-every",
            "0.01",
            "--surface-every",
            "0.02",
            "-q",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let panels = [
        ("fig1", 2),
        ("fig2", 3),
        ("fig5", 5),
        ("fig6", 2),
        ("fig7", 2),
        ("fig8", 2),
    ];
    for (label, n) in panels {
        let (w, h, var) = png_info(&dir.join(format!("{label}.png")));
        assert_eq!((w, h), (900, 330 * n), "{label}");
        assert!(
            var > 100.0,
            "{label}.png looks blank (pixel variance {var})"
        );
        let svg = std::fs::read_to_string(dir.join(format!("{label}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("</svg>") && svg.len() > 10_000,
            "{label}.svg"
        );
    }
    for f in [
        "fig1_surface.csv",
        "fig1_norm.csv",
        "fig2.csv",
        "fig5.csv",
        "fig6.csv",
        "fig7.csv",
        "fig8.csv",
        "index.md",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let index = std::fs::read_to_string(dir.join("index.md")).unwrap();
    for (label, _) in panels {
        assert!(index.contains(&format!("`{label}`")) && index.contains(&format!("({label}.png)")));
    }
    assert!(index.contains("| A0=A1=5 | 1 | 1 | 0 | 5 | 5 |"));

    // the same simulations through the library
    let s = FigureSettings {
        grid: 20,
        dt: 0.002,
        t_end: 1.0,
        sample_every: 0.01,
        surface_every: 0.02,
        force: false,
    };
    let sc = Scenario::paper(5).unwrap();
    // one case alone, traced every `every` (with the field profiles when `fields`)
    let traced = |c: usize, every: f64, fields: bool| {
        let inst = Instance {
            gains: sc.gains.clone(),
            amplitudes: CASES[c].amplitudes,
            phases: PhaseShifts::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        };
        let grid = Grid::new(s.grid, s.dt, s.t_end).unwrap();
        let b = Batch::new(sc.clone(), grid, vec![inst])
            .unwrap()
            .with_trace(vec![0], every, fields)
            .unwrap();
        cpu_run(&b, Precision::F64, None).unwrap().traces.remove(0)
    };
    let run = |c: usize| traced(c, s.sample_every, false).samples;
    let read = |f: &str| {
        let mut rd = csv::Reader::from_path(dir.join(f)).unwrap();
        let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<Vec<f64>> = rd
            .records()
            .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
            .collect();
        (header, rows)
    };
    let (h6, r6) = read("fig6.csv");
    for &c in f_cases().iter().chain(&d_cases()[1..]) {
        let col = h6
            .iter()
            .position(|x| x == &format!("{}:track_max", CASES[c].name))
            .unwrap();
        let samples = run(c);
        assert_eq!(r6.len(), samples.len());
        for (row, snap) in r6.iter().zip(&samples) {
            assert_eq!(row[0], snap.t);
            assert_eq!(
                row[col],
                snap.track_max(),
                "fig6 {} at t = {}",
                CASES[c].name,
                snap.t
            );
        }
    }
    let (h2, r2) = read("fig2.csv");
    let c = f_cases()[2];
    let samples = run(c);
    for i in 0..5 {
        let col = h2
            .iter()
            .position(|x| x == &format!("{}:est_{}", CASES[c].name, i + 1))
            .unwrap();
        for (row, snap) in r2.iter().zip(&samples) {
            assert_eq!(row[col], snap.est[i]);
        }
    }
    // surfaces: u_1(x, t) of every fig5 case and u_ref(x, t) of fig1, from traced profiles
    let surface = |c: usize| traced(c, s.surface_every, true).fields;
    let m = s.grid;
    let mut rd = csv::Reader::from_path(dir.join("fig5.csv")).unwrap();
    let recs: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    let mut checked = 0;
    for &c in pdesync::reports::figures::surface_cases().iter() {
        let fields = surface(c);
        let rows: Vec<&csv::StringRecord> =
            recs.iter().filter(|r| &r[0] == CASES[c].name).collect();
        assert_eq!(rows.len(), fields.len() * (m + 1), "{}", CASES[c].name);
        for (k, row) in rows.iter().enumerate() {
            let (sample, j) = (&fields[k / (m + 1)], k % (m + 1));
            assert_eq!(row[1].parse::<f64>().unwrap(), sample.t);
            assert_eq!(
                row[3].parse::<f64>().unwrap(),
                sample.fields[(m + 1) + j],
                "u_1"
            );
            checked += 1;
        }
    }
    assert!(checked > 0);
    let (_, r1s) = read("fig1_surface.csv");
    let fields = surface(0);
    for (k, row) in r1s.iter().enumerate() {
        assert_eq!(row[2], fields[k / (m + 1)].fields[k % (m + 1)], "u_ref");
    }
    let (h8, r8) = read("fig8.csv");
    let col = h8
        .iter()
        .position(|x| x.ends_with(":J") && x.starts_with("all inputs 0"))
        .unwrap();
    let samples = run(pdesync::reports::figures::j_input_cases()[0]);
    for (row, snap) in r8.iter().zip(&samples) {
        assert_eq!(row[col], snap.j);
    }
}
