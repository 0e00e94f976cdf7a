//! Tabulated inputs (`Batch::with_inputs`, `run --inputs`): a table of the values a closed-form
//! signal takes gives the same run, bit for bit in f64; hold intervals equal their per-step
//! expansion; bad tables are refused with the reason.

use pdesync::backend::cpu::run as cpu_run;
use pdesync::signals::table::{Channel, InputTable};
use pdesync::signals::{Signal, Term};
use pdesync::{Amplitudes, Batch, Grid, Instance, Precision, Scenario};

const M: usize = 40;
const DT: f64 = 2e-3;
const T_END: f64 = 0.3;
const KAPPA: f64 = 2.0;

/// The paper's system with signals whose kernel evaluation is exact to tabulate:
/// d0_i = sin 10t, d1_i = 0.1 t, f_1 = 0.8 (uniform), f_2 = sin(kappa x + 10 t) (a wave).
fn scenario() -> Scenario {
    let mut sc = Scenario::paper(3).unwrap();
    let n = sc.system.n_agents;
    sc.signals.d0 = vec![Signal::new(vec![Term::sin(1.0, 10.0, 0.0)]); n];
    sc.signals.d1 = vec![Signal::new(vec![Term::ramp(0.1)]); n];
    sc.signals.f = vec![Signal::zero(); n];
    sc.signals.f[0] = Signal::new(vec![Term::constant(0.8)]);
    sc.signals.f[1] = Signal::new(vec![Term::wave(1.0, KAPPA, 10.0, 0.0)]);
    sc
}

fn batch(amplitude: f64) -> Batch {
    let sc = scenario();
    let inst = Instance {
        gains: sc.gains.clone(),
        amplitudes: Amplitudes {
            D0: 1.0,
            D1: 1.0,
            A: amplitude,
            A0: amplitude,
            A1: amplitude,
        },
        phases: Default::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    Batch::new(sc, Grid::new(M, DT, T_END).unwrap(), vec![inst])
        .unwrap()
        .with_trace(vec![0], 0.05, true)
        .unwrap()
}

/// The closed-form signals of `scenario()` at t_n = n dt, as the kernel evaluates them: a sine
/// of phase 0 is `(omega t).sin()`, the wave `cos(10t) sin(kappa x) + sin(10t) cos(kappa x)`.
fn table() -> InputTable {
    let steps = (T_END / DT).round() as usize;
    let grid = Grid::new(M, DT, T_END).unwrap();
    let t = |n: usize| n as f64 * DT;
    let mut columns = Vec::new();
    for i in 0..3 {
        columns.push((
            Channel::D0(i),
            (0..=steps).map(|n| (10.0 * t(n)).sin()).collect(),
        ));
        columns.push((Channel::D1(i), (0..=steps).map(|n| 0.1 * t(n)).collect()));
    }
    columns.push((Channel::F(0), vec![0.8; steps + 1]));
    for j in 0..=M {
        let (s, c) = ((KAPPA * grid.x(j)).sin(), (KAPPA * grid.x(j)).cos());
        let values = (0..=steps)
            .map(|n| (10.0 * t(n)).cos() * s + (10.0 * t(n)).sin() * c)
            .collect();
        columns.push((Channel::FNode(1, j), values));
    }
    InputTable::per_step(columns, "closed forms").unwrap()
}

#[test]
fn tabulated_closed_forms_give_the_same_bits_in_f64() {
    let closed = cpu_run(&batch(1.0), Precision::F64, None).unwrap();
    let tabulated = batch(0.0).with_inputs(&table()).unwrap();
    let tab = cpu_run(&tabulated, Precision::F64, None).unwrap();
    assert_eq!(closed.metrics, tab.metrics);
    // (Debug text: the bounds before the check starts are NaN, which == would call unequal)
    assert_eq!(format!("{:?}", closed.traces), format!("{:?}", tab.traces));
    // and the inputs did something: without them the run differs
    let none = cpu_run(&batch(0.0), Precision::F64, None).unwrap();
    assert_ne!(none.metrics[0].last.track, tab.metrics[0].last.track);
    assert!(
        tab.metrics[0].inputs.d1[0] > 0.029,
        "{:?}",
        tab.metrics[0].inputs
    );
}

#[test]
fn hold_intervals_equal_their_per_step_expansion() {
    // d0_2 = 1 on [0, 0.1), -2 on [0.1, 0.2), 0.5 after; the same as one row per step
    let held =
        InputTable::from_csv_reader("t,d0_2\n0,1\n0.1,-2\n0.2,0.5\n".as_bytes(), "held").unwrap();
    let steps = (T_END / DT).round() as usize;
    let per_step: Vec<f64> = (0..=steps)
        .map(|n| match n {
            n if n < 50 => 1.0,
            n if n < 100 => -2.0,
            _ => 0.5,
        })
        .collect();
    let expanded = InputTable::per_step(vec![(Channel::D0(1), per_step)], "expanded").unwrap();
    let a = cpu_run(
        &batch(0.0).with_inputs(&held).unwrap(),
        Precision::F64,
        None,
    )
    .unwrap();
    let b = cpu_run(
        &batch(0.0).with_inputs(&expanded).unwrap(),
        Precision::F64,
        None,
    )
    .unwrap();
    assert_eq!(a.metrics, b.metrics);
    assert_eq!(a.metrics[0].inputs.d0[1], 2.0);
}

#[test]
fn tables_that_do_not_fit_the_run_are_refused() {
    let short = InputTable::per_step(vec![(Channel::D0(0), vec![0.0; 10])], "short.csv").unwrap();
    let e = batch(0.0).with_inputs(&short).unwrap_err().to_string();
    assert!(
        e.contains("short.csv") && e.contains("151 rows for 150 steps"),
        "{e}"
    );
    let wide = InputTable::per_step(vec![(Channel::D1(3), vec![0.0; 151])], "wide.csv").unwrap();
    let e = batch(0.0).with_inputs(&wide).unwrap_err().to_string();
    assert!(e.contains("agent 4 of a network of 3"), "{e}");
}

#[test]
fn run_inputs_reads_a_csv_and_says_what_is_wrong() {
    let dir = std::env::temp_dir().join(format!("pdesync-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("d.csv");
    std::fs::write(&csv, "t,d0_1,d1_2\n0,0.5,0\n0.05,0,1\n").unwrap();
    // a short run of the paper's scenario with the table, into dir/out
    let run = |out: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_pdesync"))
            .args([
                "run",
                "--t-end",
                "0.1",
                "--grid",
                "20",
                "--no-plot",
                "--quiet",
            ])
            .arg("--inputs")
            .arg(&csv)
            .arg("--out")
            .arg(dir.join(out))
            .output()
            .unwrap()
    };
    let out = run("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap())
            .unwrap();
    let manifest = std::fs::read_to_string(dir.join("run/manifest.json")).unwrap();
    assert!(manifest.contains("d.csv"), "the manifest names the table");
    // d1_2 = 1 from t = 0.05 on: its running sup is exactly 1 (A1 = 0: nothing else in d1)
    let text = summary.to_string();
    assert!(text.contains("\"d1\":[0.0,1.0"), "{text}");

    std::fs::write(&csv, "t,d0_1\n0,nan\n").unwrap();
    let out = run("run2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("row 1, column 'd0_1': 'nan' is not a finite number"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Tabulated f per node is the one kind of input only the CPU backend takes: the batch says so
/// (`Batch::cpu_only`, with the table's name), `auto` then picks the CPU without opening a
/// device (`Engine::select_for`), and per-step values alone leave every backend open.
#[test]
fn f_per_node_is_routed_to_the_cpu() {
    use pdesync::{BackendChoice, Engine};
    let per_node = batch(0.0).with_inputs(&table()).unwrap();
    let why = per_node.cpu_only().expect("f per node is cpu only");
    assert!(
        why.contains("per node") && why.contains("'closed forms'"),
        "{why}"
    );
    let (engine, notice) =
        Engine::select_for(BackendChoice::Auto, None, Precision::F32, true).unwrap();
    assert_eq!((engine.name(), notice), ("cpu", None));
    let res = pdesync::simulate(&per_node, Precision::F32, None).unwrap();
    assert_eq!(res.backend, "cpu");

    let steps = (T_END / DT).round() as usize;
    let per_step =
        InputTable::per_step(vec![(Channel::F(0), vec![0.5; steps + 1])], "per step").unwrap();
    assert_eq!(batch(0.0).with_inputs(&per_step).unwrap().cpu_only(), None);
    assert_eq!(batch(1.0).cpu_only(), None);
}
