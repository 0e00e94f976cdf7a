//! Structure sweeps (`[structure]`, docs/sweeps.md): cells over N, α, λ, l, M, dt and T. Every
//! row equals `pdesync run` for its parameters; draws depend only on (seed, cell, index in the
//! cell); the tables do not depend on chunking; shards merge; the GPU agrees within the parity
//! tolerance with one compile per shape; the exact gains converge in h².

mod common;

use common::sweeps::{dir, ok, pdesync, stderr, sweep, write_named};
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;

/// grid ∈ {40, 80} × alpha ∈ {1, 2} × lambda ∈ {3, 5}: eight cells of two instances, random
/// gains and amplitudes, f64 on the CPU.
const STRUCTURE: &str = r#"
instances = 2
chunk = 1
seed = 5
t_end = 0.5
precision = "f64"
backend = "cpu"

[amplitudes]
A = { dist = "uniform", low = 0, high = 2 }
A1 = { dist = "uniform", low = 0, high = 2 }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }

[structure]
grid = { dist = "choice", values = [40, 80] }
alpha = { dist = "choice", values = [1, 2] }
lambda = { dist = "grid", low = 3, high = 5, points = 2 }
"#;

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(out: &Path) -> Table {
        let mut rd = csv::Reader::from_path(out.join("instances.csv")).unwrap();
        let header = rd.headers().unwrap().iter().map(String::from).collect();
        let rows = rd
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        Table { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    fn get(&self, row: usize, name: &str) -> &str {
        &self.rows[row][self.col(name)]
    }
    fn num(&self, row: usize, name: &str) -> f64 {
        self.get(row, name).parse().unwrap()
    }
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// `pdesync run` for row `r` of a structure table: its cell's parameters, gains and amplitudes.
fn run_like(t: &Table, r: usize, out: &Path, precision: &str) -> Value {
    let n = t.num(r, "agents") as usize;
    let gains: Vec<&str> = (1..=n).map(|i| t.get(r, &format!("k_{i}"))).collect();
    let mut cmd = pdesync();
    cmd.arg("run")
        .arg("--out")
        .arg(out)
        .args(["--quiet", "--no-plot"]);
    for (flag, col) in [
        ("--agents", "agents"),
        ("--alpha", "alpha"),
        ("--lambda", "lambda"),
        ("--l", "l"),
        ("--grid", "grid"),
        ("--dt", "dt"),
        ("--t-end", "t_end"),
        ("--D0", "D0"),
        ("--D1", "D1"),
        ("--A", "A"),
        ("--A0", "A0"),
        ("--A1", "A1"),
    ] {
        cmd.arg(flag).arg(t.get(r, col));
    }
    cmd.arg("--gains").arg(gains.join(","));
    cmd.args(["--precision", precision, "--backend", "cpu"]);
    ok(&cmd.output().unwrap());
    json(&out.join("summary.json"))
}

/// Row `r` against `run`'s summary: every sup, settled sup and final value, every C̃_i, and per
/// theorem the violations and the worst ratios, exactly (the CPU kernel's lanes are
/// independent: an instance gives the same bits alone or in a batch).
fn assert_row_is_the_run(t: &Table, r: usize, s: &Value) {
    let n = t.num(r, "agents") as usize;
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let same = |name: &str, v: f64| {
        let x = t.num(r, name);
        assert!(
            x == v || (x.is_nan() && v.is_nan()),
            "row {r}, {name}: sweep {x}, run {v}"
        );
    };
    for (w, key) in [
        ("sup", "sup"),
        ("settled", "settled_sup"),
        ("final", "final"),
    ] {
        for m in ["track_max", "est_max", "sync", "J"] {
            same(&format!("{m}_{w}"), f(&s[key][m]));
        }
    }
    for i in 1..=n {
        same(
            &format!("track_{i}_settled"),
            f(&s["settled_sup"]["track"][i - 1]),
        );
        same(
            &format!("C_tilde_{i}"),
            f(&s["theorems"]["2"]["asymptotic"]["theorem_gain"][i - 1]),
        );
    }
    for k in 1..=4 {
        let th = &s["theorems"][k.to_string()];
        same(&format!("t{k}_violations"), f(&th["violations"]));
        same(
            &format!("t{k}_worst_ratio_with_tol"),
            f(&th["worst_ratio_with_tol"]),
        );
        same(&format!("t{k}_worst_ratio"), f(&th["worst_ratio"]));
    }
}

#[test]
fn every_row_of_a_structure_sweep_is_the_run_of_its_cell() {
    let d = dir("structure-run");
    let spec = write_named(&d, "structure.toml", STRUCTURE);
    let out = d.join("out");
    ok(&sweep(&spec, &out, &[], None));
    let t = Table::read(&out);
    assert_eq!(t.rows.len(), 16);
    assert_eq!(
        t.header[..9],
        [
            "instance", "cell", "agents", "alpha", "lambda", "l", "grid", "dt", "t_end"
        ]
    );
    // cells in product order, the first key (alpha, in the order of the keys) fastest; rows
    // cell-major, ids 0..16
    let cells: Vec<(f64, f64, f64)> = (0..8)
        .map(|c| {
            let r = 2 * c;
            assert_eq!(t.num(r, "cell"), c as f64);
            (t.num(r, "alpha"), t.num(r, "lambda"), t.num(r, "grid"))
        })
        .collect();
    assert_eq!(
        cells,
        vec![
            (1.0, 3.0, 40.0),
            (2.0, 3.0, 40.0),
            (1.0, 5.0, 40.0),
            (2.0, 5.0, 40.0),
            (1.0, 3.0, 80.0),
            (2.0, 3.0, 80.0),
            (1.0, 5.0, 80.0),
            (2.0, 5.0, 80.0),
        ]
    );
    for r in 0..16 {
        assert_eq!(t.num(r, "instance"), r as f64);
        let s = run_like(&t, r, &d.join(format!("run-{r}")), "f64");
        assert_row_is_the_run(&t, r, &s);
    }
    // the theorem constants are those of each cell: C̃ depends on alpha and lambda
    assert_ne!(t.get(0, "C_tilde_1"), t.get(2, "C_tilde_1"));
    // summary.json: overall and per cell, the cells' counts adding up
    let s = json(&out.join("summary.json"));
    assert_eq!(s["instances"], 16);
    let cs = s["cells"].as_array().unwrap();
    assert_eq!(cs.len(), 8);
    for (c, cell) in cs.iter().enumerate() {
        assert_eq!(cell["cell"], c);
        assert_eq!(cell["instances"], 2);
        assert_eq!(cell["parameters"]["grid"], cells[c].2 as u64);
        let max = cell["columns"]["track_max_sup"]["max"].as_f64().unwrap();
        let rows = [
            t.num(2 * c, "track_max_sup"),
            t.num(2 * c + 1, "track_max_sup"),
        ];
        assert_eq!(max, rows[0].max(rows[1]));
    }
    // the plots: every cell's in plots/cell-K, all cells together, an index linking them
    for c in 0..8 {
        assert!(
            out.join(format!("plots/cell-{c:04}/track_vs_D.svg"))
                .exists()
        );
    }
    assert!(out.join("plots/track_vs_D.svg").exists());
    let index = std::fs::read_to_string(out.join("plots/index.md")).unwrap();
    assert!(index.contains("[cell 7](cell-0007/index.md)"), "{index}");
}

#[test]
fn draws_depend_on_seed_cell_and_index_and_tables_not_on_chunking() {
    let d = dir("structure-draws");
    let spec = write_named(&d, "structure.toml", STRUCTURE);
    let (a, b, c) = (d.join("a"), d.join("b"), d.join("c"));
    ok(&sweep(
        &spec,
        &a,
        &["--set", "instances=3", "--set", "chunk=2"],
        None,
    ));
    ok(&sweep(
        &spec,
        &b,
        &["--set", "instances=3", "--set", "chunk=64"],
        Some("1"),
    ));
    let read = |p: &Path| std::fs::read(p.join("instances.csv")).unwrap();
    assert_eq!(
        read(&a),
        read(&b),
        "chunking or threads changed a structure table"
    );
    // a larger sweep: the first 3 instances of every cell are those of the smaller one (all
    // columns but the global id, which is cell-major)
    ok(&sweep(&spec, &c, &["--set", "instances=5"], None));
    let (small, large) = (Table::read(&a), Table::read(&c));
    for cell in 0..8 {
        for j in 0..3 {
            let (x, y) = (&small.rows[3 * cell + j], &large.rows[5 * cell + j]);
            assert_eq!(x[1..], y[1..], "cell {cell}, instance {j}");
        }
    }
    // cell 0 draws what the plain sweep of its parameters draws (same parameters, same bits)
    let plain = "alpha = 1\nlambda = 3\ngrid = 40\n".to_string()
        + STRUCTURE.split("[structure]").next().unwrap();
    let plain = plain.replacen("instances = 2", "instances = 3", 1);
    let p = d.join("plain");
    ok(&sweep(
        &write_named(&d, "plain.toml", &plain),
        &p,
        &[],
        None,
    ));
    let plain = Table::read(&p);
    for j in 0..3 {
        for (k, name) in plain.header.iter().enumerate() {
            assert_eq!(plain.rows[j][k], small.get(j, name), "instance {j}, {name}");
        }
    }
}

#[test]
fn cells_with_fewer_agents_leave_the_other_agents_empty() {
    let d = dir("structure-agents");
    let text = STRUCTURE.replace(
        "[structure]\n",
        "[structure]\nagents = { dist = \"choice\", values = [3, 5] }\n",
    );
    let text = text
        .replace(
            "grid = { dist = \"choice\", values = [40, 80] }",
            "grid = { dist = \"fixed\", value = 30 }",
        )
        .replace(
            "lambda = { dist = \"grid\", low = 3, high = 5, points = 2 }\n",
            "",
        );
    let out = d.join("out");
    ok(&sweep(
        &write_named(&d, "agents.toml", &text),
        &out,
        &[],
        None,
    ));
    let t = Table::read(&out);
    assert_eq!(t.rows.len(), 8);
    for r in 0..8 {
        let n = t.num(r, "agents") as usize;
        assert_eq!(n, if (r / 2) % 2 == 0 { 3 } else { 5 });
        for i in 1..=5 {
            for col in [
                format!("k_{i}"),
                format!("C_tilde_{i}"),
                format!("track_{i}_settled"),
            ] {
                assert_eq!(t.get(r, &col).is_empty(), i > n, "row {r}, {col}");
            }
        }
        let s = run_like(&t, r, &d.join(format!("run-{r}")), "f64");
        assert_row_is_the_run(&t, r, &s);
    }
}

#[test]
fn structure_specs_are_refused_naming_the_key_or_the_cell_and_multi_cell_sweeps_do_not_grow() {
    let d = dir("structure-refusals");
    for (text, expected) in [
        (
            STRUCTURE.replace(
                "lambda = { dist = \"grid\", low = 3, high = 5, points = 2 }",
                "lambda = { dist = \"uniform\", low = 3, high = 5 }",
            ),
            "structure.lambda: must be a finite distribution (fixed, choice or grid), got uniform",
        ),
        (
            STRUCTURE.replace("backend = \"cpu\"", "backend = \"cpu\"\ngrid = 30"),
            "structure.grid: 'grid' is also given at the top level",
        ),
        (
            STRUCTURE.replace(
                "[structure]\n",
                "[structure]\nl = { dist = \"choice\", values = [1, 0.5] }\n",
            ),
            "cell 4 (N = 5, alpha = 1, lambda = 3, l = 0.5, M = 40, dt = 0.001, T = 0.5): gains.shared",
        ),
        (
            STRUCTURE.replace("t_end = 0.5\n", "").replace(
                "[structure]\n",
                "[structure]\nt_end = { dist = \"choice\", values = [0.5, 0.0005] }\n",
            ),
            "cell 8",
        ),
    ] {
        let out = d.join("never");
        let o = sweep(&write_named(&d, "bad.toml", &text), &out, &[], None);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(expected), "{}", stderr(&o));
        assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
        assert!(!out.exists());
    }
    // growing a sweep of several cells would move every cell's ids: refused, nothing changed
    let spec = write_named(&d, "structure.toml", STRUCTURE);
    let out = d.join("out");
    ok(&sweep(&spec, &out, &[], None));
    let before = common::sweeps::snapshot(&out);
    let o = sweep(&spec, &out, &["--resume", "--set", "instances=3"], None);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("structure sweep of 8 cells, which cannot grow"),
        "{}",
        stderr(&o)
    );
    assert_eq!(common::sweeps::snapshot(&out), before);
    // gains --out into a structure sweep: refused (its plots draw no single exact gain)
    let o = pdesync()
        .args(["gains", "--grid", "40", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("holds a structure sweep (cells over alpha, lambda, grid)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(common::sweeps::snapshot(&out), before);
    // the same spec resumes (nothing to do) to the same tables
    ok(&sweep(&spec, &out, &["--resume"], None));
    assert_eq!(
        common::sweeps::snapshot(&out).get(Path::new("instances.csv")),
        before.get(Path::new("instances.csv"))
    );
}

#[test]
fn a_dry_run_lists_the_cells_and_shards_merge_to_the_unsharded_tables() {
    let d = dir("structure-plan");
    let spec = write_named(&d, "structure.toml", STRUCTURE);
    let o = pdesync()
        .args(["sweep", "--dry-run", "--json", "--out"])
        .arg(d.join("none"))
        .arg(&spec)
        .output()
        .unwrap();
    ok(&o);
    let plan: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(plan["instances"], 16);
    assert_eq!(plan["chunks"], 16);
    let cells = plan["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 8);
    // node-updates: 2 instances x 16 fields x M x 500 steps per cell
    let nu: f64 = cells
        .iter()
        .map(|c| c["node_updates"].as_f64().unwrap())
        .sum();
    assert_eq!(nu, 4.0 * 2.0 * 16.0 * (40.0 + 80.0) * 500.0);
    assert_eq!(plan["node_updates"].as_f64().unwrap(), nu);
    assert_eq!(cells[5]["first_chunk"], 10);
    assert!(!d.join("none").exists());
    let o = pdesync()
        .args(["sweep", "--dry-run"])
        .arg(&spec)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("16 instances in 8 cells of 2"), "{text}");
    assert!(
        text.contains("cell 7: N = 5, alpha = 2, lambda = 5, l = 1, M = 80"),
        "{text}"
    );

    let whole = d.join("whole");
    ok(&sweep(&spec, &whole, &[], None));
    let sharded = d.join("sharded");
    for i in 0..3 {
        ok(&sweep(
            &spec,
            &sharded,
            &["--shard", &format!("{i}/3")],
            None,
        ));
    }
    ok(&pdesync()
        .arg("merge")
        .arg(&sharded)
        .arg("--quiet")
        .output()
        .unwrap());
    for f in ["instances.csv", "summary.json"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(sharded.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn a_gpu_structure_sweep_matches_the_cpu_with_one_compile_per_shape() {
    let d = dir("structure-gpu");
    let text = STRUCTURE.replace("precision = \"f64\"", "precision = \"f32\"");
    let spec = write_named(&d, "structure.toml", &text);
    let cpu = d.join("cpu");
    ok(&sweep(&spec, &cpu, &[], None));
    let gpu = d.join("gpu");
    let o = sweep(&spec, &gpu, &["--set", "backend=gpu"], None);
    if !o.status.success() {
        assert!(
            stderr(&o).contains("no adapter")
                && std::env::var("PDESYNC_REQUIRE_GPU").map_or(true, |v| v != "1"),
            "{}",
            stderr(&o)
        );
        eprintln!("no GPU adapter: GPU structure sweep test skipped");
        return;
    }
    let m = json(&gpu.join("manifest.json"));
    // 16 chunks of 8 cells: at most one compile per cell (the shader of a shape is cached)
    let compiles = m["gpu"]["shader_compiles"].as_u64().unwrap();
    assert!((1..=8).contains(&compiles), "{}", m["gpu"]);
    let (g, c) = (Table::read(&gpu), Table::read(&cpu));
    assert_eq!(g.header, c.header);
    let first_metric = c.col("track_max_sup");
    for r in 0..g.rows.len() {
        assert_eq!(
            g.rows[r][..first_metric],
            c.rows[r][..first_metric],
            "row {r}"
        );
        // the parity tolerance of tests/gpu.rs: 1e-5 of the instance's sup of J
        let scale = c.num(r, "J_sup").max(1.0);
        for (k, name) in c.header.iter().enumerate().skip(first_metric) {
            if name.ends_with("_violations") {
                assert_eq!(g.rows[r][k], c.rows[r][k], "row {r}, {name}");
            }
            let metric =
                !(name.contains("ratio") || name.contains("worst_t") || name.contains("gain"));
            if let (true, Ok(p), Ok(q)) = (
                metric,
                g.rows[r][k].parse::<f64>(),
                c.rows[r][k].parse::<f64>(),
            ) {
                assert!((p - q).abs() <= 1e-5 * scale, "row {r}, {name}: {p} vs {q}");
            }
        }
    }
}

#[test]
fn exact_gains_over_a_grid_structure_converge_in_h_squared() {
    // analysis = "gains" with grid ∈ {20, 40, 80}: the per-family exact gains of agent 1 (k =
    // 0.3 for every agent) converge at second order in h, so successive differences shrink by
    // about 4 (measured: 3.99 for d1, 3.75 for f, whose ratio is 3.30 from M = 10 on: not yet
    // asymptotic there); dt is fixed, so its error cancels in the differences
    let d = dir("structure-gains");
    let spec = write_named(
        &d,
        "gains.toml",
        "analysis = \"gains\"\ninstances = 1\n[gains]\ncommon = { dist = \"fixed\", value = 0.3 }\n[structure]\ngrid = { dist = \"choice\", values = [20, 40, 80] }\n",
    );
    let out = d.join("out");
    ok(&sweep(&spec, &out, &[], None));
    let t = Table::read(&out);
    assert_eq!(t.rows.len(), 3);
    let mut ratios = HashMap::new();
    for family in ["G_d1_1", "G_f_1"] {
        let g: Vec<f64> = (0..3).map(|r| t.num(r, family)).collect();
        let ratio = (g[0] - g[1]) / (g[1] - g[2]);
        ratios.insert(family, ratio);
        eprintln!("{family}: {g:?}, ratio of differences {ratio:.3}");
    }
    for (family, ratio) in &ratios {
        assert!((3.5..4.5).contains(ratio), "{family}: ratio {ratio}");
    }
    // a plot per cell, no gain curve mixing the cells
    for c in 0..3 {
        assert!(
            out.join(format!("plots/cell-{c:04}/exact_gain_curve.svg"))
                .exists()
        );
    }
    assert!(!out.join("plots/exact_gain_curve.svg").exists());
}

/// A plain sweep with `[trace]`: the worst 2 by Theorem 2's ratio and instance 0 listed.
const TRACED: &str = r#"
instances = 12
chunk = 5
seed = 3
t_end = 1
grid = 30
precision = "f64"
backend = "cpu"

[amplitudes]
A = { dist = "uniform", low = 0, high = 3 }
A1 = { dist = "uniform", low = 0, high = 3 }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }

[trace]
worst = 2
instances = [0, 7]
sample_every = 0.02
"#;

/// The worst instances by a column are traced, bit for bit the run `pdesync run` does for their
/// parameters (trace.csv byte for byte, summary.json equal); in a structure sweep too.
#[test]
fn worst_cases_are_traced_as_pdesync_run_traces_them() {
    let d = dir("structure-traces");
    for (name, text) in [
        ("plain", TRACED.to_string()),
        (
            "cells",
            TRACED.replace("grid = 30\n", "")
                + "\n[structure]\ngrid = { dist = \"choice\", values = [20, 30] }\n",
        ),
    ] {
        let spec = write_named(&d, &format!("{name}.toml"), &text);
        let out = d.join(name);
        ok(&sweep(&spec, &out, &[], None));
        let t = Table::read(&out);
        let s = json(&out.join("summary.json"));
        let traces = s["traces"].as_array().unwrap();
        // the two largest t2 ratios (ties: lower id), then the listed ids not among them
        let col = "t2_worst_ratio_with_tol";
        let mut ranked: Vec<(f64, usize)> = (0..t.rows.len()).map(|r| (t.num(r, col), r)).collect();
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut want: Vec<u64> = ranked[..2].iter().map(|&(_, r)| r as u64).collect();
        for id in [0, 7] {
            if !want.contains(&id) {
                want.push(id);
            }
        }
        let got: Vec<u64> = traces
            .iter()
            .map(|x| x["instance"].as_u64().unwrap())
            .collect();
        assert_eq!(got, want, "{name}");
        assert_eq!(traces[0]["value"].as_f64().unwrap(), ranked[0].0);
        for x in traces {
            let b = x["instance"].as_u64().unwrap() as usize;
            let traced = out.join(x["dir"].as_str().unwrap());
            assert!(traced.join("trace.png").exists());
            let mine = traced.join("trace.csv");
            let run = d.join(format!("{name}-run-{b}"));
            let mut cmd = pdesync();
            cmd.arg("run")
                .arg("--out")
                .arg(&run)
                .args(["--quiet", "--no-plot"]);
            cmd.args([
                "--sample-every",
                "0.02",
                "--precision",
                "f64",
                "--backend",
                "cpu",
            ]);
            for (flag, c) in [("--grid", "grid"), ("--A", "A"), ("--A1", "A1")] {
                let v = if t.header.iter().any(|h| h == c) {
                    t.get(b, c).to_string()
                } else {
                    "30".to_string()
                };
                cmd.arg(flag).arg(v);
            }
            let gains: Vec<&str> = (1..=5).map(|i| t.get(b, &format!("k_{i}"))).collect();
            cmd.arg("--gains")
                .arg(gains.join(","))
                .args(["--t-end", "1"]);
            ok(&cmd.output().unwrap());
            assert_eq!(
                std::fs::read(&mine).unwrap(),
                std::fs::read(run.join("trace.csv")).unwrap(),
                "{name}: instance {b}'s trace differs from pdesync run's"
            );
            assert_eq!(
                json(&traced.join("summary.json")),
                json(&run.join("summary.json")),
                "{name}: instance {b}"
            );
            // and the trace reproduces the sweep's row
            let ts = json(&traced.join("summary.json"));
            assert_eq!(
                ts["theorems"]["2"]["worst_ratio_with_tol"]
                    .as_f64()
                    .unwrap(),
                t.num(b, col)
            );
        }
    }
    // a [trace] by a column the table lacks is refused before anything runs
    let o = sweep(
        &write_named(
            &d,
            "bad.toml",
            &TRACED.replace("worst = 2", "worst = 2\nby = \"t2_ratio\""),
        ),
        &d.join("never"),
        &[],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("trace.by: 't2_ratio' is not a column of the table"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("never").exists());
    // the traces may change on --resume (the parts do not depend on them); the directories of
    // the instances no longer picked go, each with a warning (issue 29: no stale traces beside
    // the summary's index)
    let out = d.join("plain");
    let traced_dirs = || {
        let mut v: Vec<String> = std::fs::read_dir(out.join("traces"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    let before = traced_dirs();
    assert!(before.len() >= 3, "{before:?}");
    let o = sweep(
        &write_named(&d, "plain.toml", TRACED),
        &out,
        &[
            "--resume",
            "--set",
            "trace.worst=1",
            "--set",
            "trace.instances=[3]",
        ],
        None,
    );
    ok(&o);
    let s = json(&out.join("summary.json"));
    let listed: Vec<String> = s["traces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            t["dir"]
                .as_str()
                .unwrap()
                .trim_start_matches("traces/")
                .to_string()
        })
        .collect();
    assert_eq!(listed.len(), 2);
    assert!(out.join("traces/instance-000003/trace.csv").exists());
    let mut want = listed.clone();
    want.sort();
    assert_eq!(traced_dirs(), want, "only the listed traces remain");
    let removed = before.iter().filter(|b| !listed.contains(b)).count();
    assert!(removed >= 1);
    assert_eq!(
        stderr(&o)
            .matches("warning: removed the trace of instance")
            .count(),
        removed,
        "{}",
        stderr(&o)
    );
    // a [trace] dropped from the spec leaves no trace behind
    let o = sweep(
        &write_named(&d, "untraced.toml", TRACED.split("[trace]").next().unwrap()),
        &out,
        &["--resume"],
        None,
    );
    ok(&o);
    assert!(traced_dirs().is_empty());
    assert!(
        json(&out.join("summary.json"))["traces"]
            .as_array()
            .is_none_or(|t| t.is_empty())
    );
}

/// Issue 29 item 2: `inputs = "file.csv"` applies the `run --inputs` table to every instance,
/// scaled by its `[amplitudes] inputs` draw. In f64 an instance with factor s runs bit for bit
/// as `pdesync run --inputs` of the table with every value multiplied by s (the kernel forms
/// x · s where the scaled table holds the rounded product x · s: the same number).
#[test]
fn tabulated_inputs_scaled_per_instance_run_as_pdesync_run_with_the_scaled_table() {
    let d = dir("sweep-inputs");
    let rows = [
        (0.0, 0.5, -1.0, 2.0),
        (0.1, -0.25, 1.5, 0.0),
        (0.23, 1.0, -2.0, 1.0),
    ];
    let table = |s: f64| {
        let mut t = String::from("t,d0_1,d1_2,f_3\n");
        for (time, a, b, c) in rows {
            t += &format!("{time},{},{},{}\n", a * s, b * s, c * s);
        }
        t
    };
    std::fs::write(d.join("recorded.csv"), table(1.0)).unwrap();
    let spec = write_named(
        &d,
        "inputs.toml",
        r#"scenario = "paper"
instances = 4
seed = 11
grid = 20
t_end = 0.4
precision = "f64"
backend = "cpu"
inputs = "recorded.csv"

[amplitudes]
A = { dist = "uniform", low = 0, high = 2 }
inputs = { dist = "uniform", low = 0, high = 3 }

[trace]
instances = [0, 1, 2, 3]
sample_every = 0.02
"#,
    );
    let out = d.join("out");
    ok(&sweep(&spec, &out, &[], None));
    let t = Table::read(&out);
    let scales: Vec<f64> = (0..4).map(|b| t.num(b, "inputs_scale")).collect();
    assert!(
        scales.iter().all(|&s| (0.0..3.0).contains(&s)),
        "{scales:?}"
    );
    assert!(
        scales.windows(2).all(|w| w[0] != w[1]),
        "drawn per instance"
    );
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(
        manifest["spec"]["inputs_crc32"].as_str().unwrap().len(),
        8,
        "the table's checksum joins the spec"
    );
    for (b, &s) in scales.iter().enumerate() {
        let scaled = d.join(format!("scaled-{b}.csv"));
        std::fs::write(&scaled, table(s)).unwrap();
        let run = d.join(format!("run-{b}"));
        let mut cmd = pdesync();
        cmd.arg("run")
            .arg("--out")
            .arg(&run)
            .args(["--quiet", "--no-plot"]);
        cmd.args([
            "--grid",
            "20",
            "--t-end",
            "0.4",
            "--precision",
            "f64",
            "--backend",
            "cpu",
        ]);
        cmd.args(["--sample-every", "0.02", "--A", t.get(b, "A")]);
        cmd.arg("--inputs").arg(&scaled);
        ok(&cmd.output().unwrap());
        let traced = out.join(format!("traces/instance-{b:06}"));
        assert_eq!(
            std::fs::read(traced.join("trace.csv")).unwrap(),
            std::fs::read(run.join("trace.csv")).unwrap(),
            "instance {b} (factor {s}): the sweep's trace differs from the run's"
        );
        assert_eq!(
            json(&traced.join("summary.json")),
            json(&run.join("summary.json"))
        );
        assert_eq!(
            json(&traced.join("manifest.json"))["parameters"]["inputs_scale"].as_f64(),
            Some(s)
        );
    }
    // a changed table is refused on --resume, naming the checksum
    std::fs::write(d.join("recorded.csv"), table(2.0)).unwrap();
    let o = sweep(&spec, &out, &["--resume"], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("inputs_crc32"), "{}", stderr(&o));
    // a factor without a table, and a table the grid cannot take, are refused
    let o = sweep(
        &write_named(
            &d,
            "no-table.toml",
            "instances = 2\n[amplitudes]\ninputs = { dist = \"fixed\", value = 2 }\n",
        ),
        &d.join("never"),
        &[],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("amplitudes.inputs"), "{}", stderr(&o));
    let o = sweep(
        &spec,
        &d.join("missing"),
        &["--set", "inputs=\"nowhere.csv\""],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nowhere.csv"), "{}", stderr(&o));
}
