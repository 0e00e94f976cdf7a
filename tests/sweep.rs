//! `pdesync sweep`: determinism across chunking and threads, resumption after an interruption,
//! and bad specs that leave existing results untouched.

use std::path::Path;
use std::process::Command;

mod common;
use common::sweeps::{SPEC, dir, ok, pdesync, snapshot, sweep, write_named, write_spec};

#[test]
fn results_do_not_depend_on_chunking_or_threads() {
    let d = dir("determinism");
    let spec = write_spec(&d, SPEC);
    let runs = [
        ("c7", &["--set", "chunk=7", "--jsonl"][..], Some("2")),
        ("c64", &["--set", "chunk=64"][..], Some("1")),
        ("c1", &["--set", "chunk=1"][..], Some("2")),
    ];
    let mut tables = Vec::new();
    for (name, extra, threads) in runs {
        let out = d.join(name);
        ok(&sweep(&spec, &out, extra, threads));
        tables.push(std::fs::read(out.join("instances.csv")).unwrap());
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(s["instances"], 40);
        assert_eq!(s["columns"]["D1"]["count"], 40);
        for k in ["1", "2", "3", "4"] {
            assert_eq!(s["violations"][k], 0, "theorem {k}");
        }
    }
    assert_eq!(tables[0], tables[1]);
    assert_eq!(tables[0], tables[2]);
    // JSON Lines: one object per row of the CSV, with the same numbers
    let jsonl = std::fs::read_to_string(d.join("c7").join("instances.jsonl")).unwrap();
    let mut rd = csv::Reader::from_reader(tables[0].as_slice());
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(jsonl.lines().count(), rows.len());
    for (line, row) in jsonl.lines().zip(&rows) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for (h, field) in header.iter().zip(row.iter()) {
            match field.parse::<f64>() {
                Ok(x) => assert_eq!(v[h].as_f64().unwrap(), x, "{h}"),
                Err(_) => assert!(v[h].is_null(), "{h}"),
            }
        }
    }
    // the sweep drew its plots
    for f in [
        "track_vs_D.png",
        "gain_empirical_vs_theorem.png",
        "tightness.png",
        "tightness.svg",
        "index.md",
    ] {
        let p = d.join("c7").join("plots").join(f);
        let min = if f.ends_with(".md") { 200 } else { 5000 };
        assert!(
            std::fs::metadata(&p)
                .map(|m| m.len() > min)
                .unwrap_or(false),
            "{}",
            p.display()
        );
    }
    // the tightness histograms reach past 1, where a labelled line marks a violation, and
    // count the instances near it; the scatter's references are dashed, apart from the data
    let plots = d.join("c7").join("plots");
    let svg = std::fs::read_to_string(plots.join("tightness.svg")).unwrap();
    let panels = common::svg::check_style(&svg, 4, 300.0, &[], |l| l.contains("violation"));
    for p in &panels {
        assert!(
            p.iter().any(|e| e.label == "1 (a violation above)"),
            "{panels:?}"
        );
    }
    assert_eq!(svg.matches(" above 0.9)").count(), 4);
    // the line at 1: vertical black dashes in every panel
    let vertical_in = |p: usize| {
        common::svg::lines(&svg).iter().any(|l| {
            l.stroke == "#000000"
                && l.points.len() == 2
                && l.points[0].0 == l.points[1].0
                && l.points.iter().all(|q| (q.1 / 300.0).floor() as usize == p)
        })
    };
    assert!(
        (0..4).all(vertical_in),
        "a violation line in every histogram"
    );
    let svg = std::fs::read_to_string(plots.join("track_vs_D.svg")).unwrap();
    let panels = common::svg::check_style(&svg, 1, 600.0, &[], |l| l.contains("·D"));
    assert!(
        panels[0].iter().any(|e| e.label.starts_with("C~")),
        "{panels:?}"
    );
    assert!(
        !svg.contains('\u{303}'),
        "a combining tilde the font draws beside its letter"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(["plot"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no instances.csv"));
    let text = String::from_utf8(tables[0].clone()).unwrap();
    assert_eq!(text.lines().count(), 41);
    assert!(text.starts_with("instance,D0,D1,A,A0,A1,k_1,"));
    // --json prints the summary that summary.json holds
    let out = d.join("json");
    let o = sweep(&spec, &out, &["--json", "--no-plot"], None);
    ok(&o);
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    // a prefix of a longer sweep is the same instances
    let out = d.join("longer");
    ok(&sweep(&spec, &out, &["--set", "instances=50"], None));
    let longer = String::from_utf8(std::fs::read(out.join("instances.csv")).unwrap()).unwrap();
    assert!(longer.starts_with(&text));
}

#[test]
fn an_interrupted_sweep_resumes_to_the_same_tables() {
    let d = dir("resume");
    // 30 chunks of about 10 ms each on one thread: the kill lands mid-sweep
    let spec = write_spec(
        &d,
        &SPEC
            .replace("instances = 40", "instances = 240")
            .replace("t_end = 0.3", "t_end = 2"),
    );
    let whole = d.join("whole");
    ok(&sweep(&spec, &whole, &["--set", "chunk=8"], None));

    // SIGKILL once some chunks are written
    let cut = d.join("cut");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&cut)
        .args(["--quiet", "--set", "chunk=8"])
        .env("RAYON_NUM_THREADS", "1")
        .spawn()
        .unwrap();
    let parts = cut.join("chunks");
    let t0 = std::time::Instant::now();
    loop {
        let n = std::fs::read_dir(&parts)
            .map(|r| {
                r.filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "json")
                })
                .count()
            })
            .unwrap_or(0);
        // a part is finished once its record (written atomically, after the part) exists:
        // counting the csv files raced with the record of the third one
        if n >= 3 || t0.elapsed().as_secs() > 60 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !cut.join("instances.csv").exists(),
        "the sweep finished before it was killed"
    );
    // no half-written part survives: every part file parses to 8 rows
    for e in std::fs::read_dir(&parts).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "csv") {
            assert_eq!(
                std::fs::read_to_string(&p).unwrap().lines().count(),
                9,
                "{}",
                p.display()
            );
        }
    }
    // a fresh run into the same directory is refused; --resume continues
    let again = sweep(&spec, &cut, &["--set", "chunk=8"], None);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    ok(&sweep(&spec, &cut, &["--set", "chunk=8", "--resume"], None));
    assert_eq!(
        std::fs::read(cut.join("instances.csv")).unwrap(),
        std::fs::read(whole.join("instances.csv")).unwrap()
    );
    assert_eq!(
        std::fs::read(cut.join("summary.json")).unwrap(),
        std::fs::read(whole.join("summary.json")).unwrap()
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cut.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["complete"], true);
    assert_eq!(m["seed"], "11");
    assert!(m["timings"]["chunks_resumed"].as_u64().unwrap() >= 3);
}

#[test]
fn bad_specs_are_refused_and_leave_results_untouched() {
    let d = dir("bad");
    let spec = write_spec(&d, SPEC);
    let out = d.join("run");
    ok(&sweep(&spec, &out, &[], None));
    let before = snapshot(&out);
    let cases: &[(&str, &str)] = &[
        ("bogus = 1", "bogus"),
        (
            "[amplitudes]\nD0 = { dist = \"fixed\", value = -1 }",
            "amplitudes.D0",
        ),
        (
            "[amplitudes]\nD0 = { dist = \"uniform\", low = 3, high = 1 }",
            "amplitudes.D0",
        ),
        (
            "[gains]\nper_agent = [{ dist = \"fixed\", value = 0.1 }]",
            "gains.per_agent",
        ),
    ];
    for (extra, key) in cases {
        // each case appended to a spec without the sections it redefines
        let base = SPEC.split("[amplitudes]").next().unwrap();
        let bad = write_named(&d, "bad.toml", &format!("{base}\n{extra}\n"));
        for resume in [false, true] {
            let args: &[&str] = if resume { &["--resume"] } else { &[] };
            let o = sweep(&bad, &out, args, None);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{extra}: {stderr}");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
            assert!(
                stderr.contains(key),
                "{extra}: expected '{key}' in {stderr}"
            );
        }
    }
    for (set, key) in [
        ("instances=0", "instances"),
        (
            "gains.shared={dist=\"uniform\",low=0.5,high=1.5}",
            "gains.shared",
        ),
        ("noise.d0={dist=\"fixed\",value=-1}", "noise.d0"),
        ("noise.hold=0.0015", "noise.hold"),
        ("noise.bogus=1", "bogus"),
    ] {
        let o = sweep(&spec, &d.join("other"), &["--set", set], None);
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains(key));
    }
    // resume against a different (valid) spec
    let o = sweep(&spec, &out, &["--resume", "--set", "seed=12"], None);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr.contains("different spec") && stderr.contains("seed"),
        "{stderr}"
    );
    // a missing spec file names the file
    let o = sweep(&d.join("nope.toml"), &out, &[], None);
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.toml"));
    assert_eq!(snapshot(&out), before, "existing results were changed");
}

#[test]
fn shards_merge_to_the_unsharded_tables() {
    let d = dir("shards");
    let spec = write_spec(&d, SPEC);
    let whole = d.join("whole");
    ok(&sweep(
        &spec,
        &whole,
        &["--set", "chunk=6", "--no-plot"],
        None,
    ));
    let split = d.join("split");
    // shard 0 from the flag, shard 2 from a Slurm job array's environment
    ok(&sweep(
        &spec,
        &split,
        &["--set", "chunk=6", "--shard", "0/3"],
        None,
    ));
    let merge = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_pdesync"))
            .arg("merge")
            .arg(&split)
            .arg("--quiet")
            .args(extra)
            .output()
            .unwrap()
    };
    // a shard is missing: refused, nothing merged
    let o = merge(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("shard 1/3 is missing"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!split.join("instances.csv").exists());
    ok(&Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&split)
        .args(["--quiet", "--set", "chunk=6"])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap());
    ok(&sweep(
        &spec,
        &split,
        &["--set", "chunk=6", "--shard", "1/3"],
        None,
    ));
    ok(&merge(&["--no-plot"]));
    assert_eq!(
        std::fs::read(split.join("instances.csv")).unwrap(),
        std::fs::read(whole.join("instances.csv")).unwrap()
    );
    assert_eq!(
        std::fs::read(split.join("summary.json")).unwrap(),
        std::fs::read(whole.join("summary.json")).unwrap()
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(split.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["shards"], 3);
    assert_eq!(m["complete"], true);
    assert_eq!(m["shard_backends"].as_array().map(|v| v.len()), Some(1));

    // shards that resolved different backends are merged with a warning, and recorded
    let shard1 = std::fs::read_dir(split.join("shards"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().contains("shard-00001"))
        .unwrap();
    let mut sm: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&shard1).unwrap()).unwrap();
    sm["backend"]["name"] = "gpu".into();
    sm["backend"]["adapter"] = "Some GPU".into();
    std::fs::write(&shard1, serde_json::to_vec(&sm).unwrap()).unwrap();
    let o = merge(&["--no-plot"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("different backends"));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(split.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["shard_backends"].as_array().map(|v| v.len()), Some(2));
    assert!(m["shard_backends"].to_string().contains("gpu (Some GPU)"));

    // a shard index at or above the count, and a shard with another spec
    for shard in ["3/3", "1/0", "x"] {
        let o = sweep(&spec, &d.join("bad"), &["--shard", shard], None);
        assert_eq!(o.status.code(), Some(2), "{shard}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"));
    }
    let other = d.join("other");
    ok(&sweep(
        &spec,
        &other,
        &["--set", "chunk=6", "--shard", "0/2"],
        None,
    ));
    ok(&sweep(
        &spec,
        &other,
        &["--set", "chunk=6", "--set", "seed=99", "--shard", "1/2"],
        None,
    ));
    let o = Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .arg("merge")
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("disagrees"));
}

#[test]
fn a_gpu_sweep_matches_the_cpu_sweep() {
    // Without an adapter `--set backend=gpu` must fail cleanly; with one (CI: llvmpipe), the GPU
    // table has the same parameters, tables identical across chunk sizes, and metrics within
    // the parity tolerance of tests/gpu.rs (1e-5 of the instance's sup of J).
    let d = dir("gpu");
    let spec = write_spec(&d, SPEC);
    let cpu = d.join("cpu");
    ok(&sweep(&spec, &cpu, &[], None));
    let g7 = d.join("g7");
    let out = sweep(
        &spec,
        &g7,
        &["--set", "backend=gpu", "--set", "chunk=7"],
        None,
    );
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("no adapter")
                && std::env::var("PDESYNC_REQUIRE_GPU").map_or(true, |v| v != "1"),
            "{err}"
        );
        eprintln!("no GPU adapter: GPU sweep test skipped");
        return;
    }
    let g64 = d.join("g64");
    ok(&sweep(
        &spec,
        &g64,
        &["--set", "backend=gpu", "--set", "chunk=64"],
        None,
    ));
    let table = |p: &Path| std::fs::read(p.join("instances.csv")).unwrap();
    assert_eq!(table(&g7), table(&g64));
    // 8 chunks, one shader compile (the pipelines are cached on the device), each chunk timed
    let g5 = d.join("g5");
    ok(&sweep(
        &spec,
        &g5,
        &["--set", "backend=gpu", "--set", "chunk=5"],
        None,
    ));
    assert_eq!(table(&g5), table(&g64));
    let m5: serde_json::Value =
        serde_json::from_slice(&std::fs::read(g5.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m5["gpu"]["shader_compiles"], 1, "{}", m5["gpu"]);
    // and one set of buffers (created for the first chunk, reused by the other seven)
    assert_eq!(m5["gpu"]["buffer_sets"], 1, "{}", m5["gpu"]);
    // and one device (issue 33: the context is built once per process)
    assert_eq!(m5["gpu"]["device_creations"], 1, "{}", m5["gpu"]);
    assert_eq!(m5["timings"]["chunk_s"].as_array().unwrap().len(), 8);
    eprintln!(
        "gpu sweep of 8 chunks: compile {} s, chunks {}",
        m5["gpu"]["compile_s"], m5["timings"]["chunk_s"]
    );
    // the spec key gpu_kernel: the on-chip variant, also compiled once, the same table (both
    // variants give the same bits on llvmpipe; tests/gpu.rs); a bad value is refused
    assert_eq!(m5["gpu"]["kernel"]["kernel"], "global");
    let o5 = d.join("o5");
    ok(&sweep(
        &spec,
        &o5,
        &[
            "--set",
            "backend=gpu",
            "--set",
            "chunk=5",
            "--set",
            "gpu_kernel=onchip",
        ],
        None,
    ));
    let mo: serde_json::Value =
        serde_json::from_slice(&std::fs::read(o5.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(mo["gpu"]["shader_compiles"], 1, "{}", mo["gpu"]);
    assert_eq!(mo["gpu"]["buffer_sets"], 1, "{}", mo["gpu"]);
    assert_eq!(mo["gpu"]["kernel"]["kernel"], "onchip", "{}", mo["gpu"]);
    assert_eq!(table(&o5), table(&g64));
    let bad = sweep(
        &spec,
        &d.join("bad"),
        &["--set", "backend=gpu", "--set", "gpu_kernel=shared"],
        None,
    );
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("unknown variant `shared`, expected one of `auto`, `global`, `onchip`")
            && err.contains("in `gpu_kernel`"),
        "{err}"
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(g7.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["backend"]["name"], "gpu");
    let read = |p: &Path| {
        let bytes = table(p);
        let mut rd = csv::Reader::from_reader(bytes.as_slice());
        let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<Vec<String>> = rd
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        (header, rows)
    };
    let ((hg, rg), (hc, rc)) = (read(&g7), read(&cpu));
    assert_eq!(hg, hc);
    let col = |name: &str| hc.iter().position(|h| h == name).unwrap();
    let j_sup = col("J_sup");
    let first_metric = col("track_max_sup");
    for (b, (x, y)) in rg.iter().zip(&rc).enumerate() {
        // parameters: the same strings (drawn on the host from (seed, instance))
        assert_eq!(x[..first_metric], y[..first_metric], "instance {b}");
        let scale = y[j_sup].parse::<f64>().unwrap().max(1.0);
        for (k, name) in hc.iter().enumerate().skip(first_metric) {
            if name.ends_with("_violations") {
                assert_eq!(x[k], y[k], "instance {b}, {name}");
            }
            // metrics, not ratios (a ratio of two h^2 residuals is ill-conditioned) or times
            let metric =
                !(name.contains("ratio") || name.contains("worst_t") || name.contains("gain"));
            if let (true, Ok(p), Ok(q)) = (metric, x[k].parse::<f64>(), y[k].parse::<f64>()) {
                assert!(
                    (p - q).abs() <= 1e-5 * scale,
                    "instance {b}, {name}: {p} vs {q}"
                );
            }
        }
    }
}

/// `--parquet` writes the same table as the CSV: same columns, the same f64 bits, null where the
/// CSV field is empty; one row group per chunk. The same from `merge --parquet`.
#[cfg(feature = "parquet")]
#[test]
fn the_parquet_table_equals_the_csv() {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let d = dir("parquet");
    let spec = write_spec(&d, SPEC);
    let out = d.join("run");
    ok(&sweep(
        &spec,
        &out,
        &["--set", "chunk=7", "--parquet", "--no-plot"],
        None,
    ));
    let check = |path: &Path, csv_path: &Path| {
        let mut rd = csv::Reader::from_path(csv_path).unwrap();
        let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
        let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
        assert_eq!(
            reader.metadata().num_row_groups(),
            6,
            "40 instances in chunks of 7"
        );
        let mut n = 0;
        for (row, want) in reader.get_row_iter(None).unwrap().zip(&rows) {
            let row = row.unwrap();
            let fields: Vec<(&String, &Field)> = row.get_column_iter().collect();
            assert_eq!(fields.len(), header.len());
            for ((name, field), (h, v)) in fields.iter().zip(header.iter().zip(want.iter())) {
                assert_eq!(*name, h);
                match field {
                    Field::Long(x) => assert_eq!(x.to_string(), v, "{h}"),
                    Field::Double(x) => {
                        assert_eq!(x.to_bits(), v.parse::<f64>().unwrap().to_bits(), "{h}")
                    }
                    Field::Null => assert!(v.is_empty(), "{h}: null vs '{v}'"),
                    other => panic!("{h}: unexpected {other:?}"),
                }
            }
            n += 1;
        }
        assert_eq!(n, rows.len());
    };
    check(&out.join("instances.parquet"), &out.join("instances.csv"));
    // the merge of a sharded run writes it too
    let sharded = d.join("sharded");
    for i in 0..2 {
        let shard = format!("{i}/2");
        ok(&sweep(
            &spec,
            &sharded,
            &["--set", "chunk=7", "--shard", &shard],
            None,
        ));
    }
    let o = Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(["merge", "--quiet", "--no-plot", "--parquet"])
        .arg(&sharded)
        .output()
        .unwrap();
    ok(&o);
    check(
        &sharded.join("instances.parquet"),
        &out.join("instances.csv"),
    );
}

#[cfg(not(feature = "parquet"))]
#[test]
fn parquet_without_the_feature_is_refused_before_anything_runs() {
    let d = dir("no-parquet");
    let spec = write_spec(&d, SPEC);
    let out = d.join("run");
    let o = sweep(&spec, &out, &["--parquet"], None);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--features parquet"));
    assert!(!out.exists());
}

/// `--dry-run` writes nothing and shows the instances the sweep runs: its first instance's
/// parameters equal the table row of instance 0; with a shard and finished chunks it counts them.
#[test]
fn a_dry_run_writes_nothing_and_shows_what_would_run() {
    let d = dir("dry");
    let spec = write_spec(&d, SPEC);
    let out = d.join("run");
    let o = sweep(
        &spec,
        &out,
        &["--dry-run", "--json", "--set", "chunk=7"],
        None,
    );
    ok(&o);
    assert!(!out.exists(), "a dry run wrote {}", out.display());
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(plan["instances"], 40);
    assert_eq!(plan["chunks"], 6);
    assert_eq!(plan["chunks_already_finished"], 0);
    ok(&sweep(
        &spec,
        &out,
        &["--set", "chunk=7", "--no-plot"],
        None,
    ));
    let mut rd = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let row0 = rd.records().next().unwrap().unwrap();
    let col = |name: &str| -> f64 {
        row0[header.iter().position(|h| h == name).unwrap()]
            .parse()
            .unwrap()
    };
    let inst = &plan["first_instances"][0];
    assert_eq!(inst["gains"][0].as_f64().unwrap(), col("k_1"));
    assert_eq!(inst["amplitudes"]["D1"].as_f64().unwrap(), col("D1"));
    assert_eq!(inst["noise"]["d0"].as_f64().unwrap(), col("noise_d0"));
    assert_eq!(inst["phases"]["q"].as_f64().unwrap(), col("phase_q"));
    let before = snapshot(&out);
    let o = sweep(
        &spec,
        &out,
        &["--dry-run", "--json", "--set", "chunk=7", "--shard", "1/2"],
        None,
    );
    ok(&o);
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(plan["shard_chunks"], 3);
    assert_eq!(plan["shard_instances"], 7 + 7 + 5);
    assert_eq!(plan["chunks_already_finished"], 3);
    assert_eq!(snapshot(&out), before);
}

#[test]
fn sigint_and_sigterm_stop_a_sweep_with_one_line_and_exit_130_and_resume_continues() {
    let d = dir("signal");
    // 30 chunks of about 10 ms each on one thread: the signal lands mid-sweep
    let spec = write_spec(
        &d,
        &SPEC
            .replace("instances = 40", "instances = 240")
            .replace("t_end = 0.3", "t_end = 2"),
    );
    let whole = d.join("whole");
    ok(&sweep(&spec, &whole, &["--set", "chunk=8"], None));
    for signal in ["INT", "TERM"] {
        let cut = d.join(format!("cut-{signal}"));
        let child = Command::new(env!("CARGO_BIN_EXE_pdesync"))
            .arg("sweep")
            .arg(&spec)
            .arg("--out")
            .arg(&cut)
            .args(["--quiet", "--set", "chunk=8"])
            .env("RAYON_NUM_THREADS", "1")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let records = || {
            std::fs::read_dir(cut.join("chunks")).map_or(0, |r| {
                r.filter(|e| {
                    let p = e.as_ref().unwrap().path();
                    p.extension().is_some_and(|x| x == "json")
                })
                .count()
            })
        };
        let t0 = std::time::Instant::now();
        while records() < 3 && t0.elapsed().as_secs() < 60 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let sent = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !cut.join("instances.csv").exists(),
            "the sweep finished before SIG{signal}"
        );
        assert_eq!(out.status.code(), Some(130), "SIG{signal}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        let finished = records();
        assert_eq!(
            stderr.trim_end(),
            format!("interrupted: {finished} of 30 chunks finished; --resume continues"),
        );
        ok(&sweep(&spec, &cut, &["--set", "chunk=8", "--resume"], None));
        for f in ["instances.csv", "summary.json"] {
            assert_eq!(
                std::fs::read(cut.join(f)).unwrap(),
                std::fs::read(whole.join(f)).unwrap(),
                "SIG{signal}: {f}"
            );
        }
    }
}

#[test]
fn a_resume_with_nothing_to_resume_creates_nothing() {
    let d = dir("nothing-to-resume");
    let spec = write_spec(&d, SPEC);
    for target in [d.join("missing"), d.join("empty")] {
        if target.ends_with("empty") {
            std::fs::create_dir_all(&target).unwrap();
        }
        let o = sweep(&spec, &target, &["--resume"], None);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("no sweep to resume"), "{stderr}");
        if target.ends_with("empty") {
            assert_eq!(std::fs::read_dir(&target).unwrap().count(), 0, "{stderr}");
        } else {
            assert!(!target.exists(), "{stderr}");
        }
    }
}

#[test]
fn negative_amplitudes_are_refused_by_run_and_sweep_in_short_numbers() {
    let d = dir("negative");
    let base = SPEC.split("[amplitudes]").next().unwrap();
    let bad = write_named(
        &d,
        "neg.toml",
        &format!("{base}\n[amplitudes]\nA1 = {{ dist = \"fixed\", value = -3 }}\n"),
    );
    let o = sweep(&bad, &d.join("out"), &[], None);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("amplitudes.A1") && stderr.contains("[0, inf)"),
        "{stderr}"
    );
    assert!(!stderr.contains("e308"), "{stderr}");
    let o = pdesync()
        .args(["run", "--A1", "-3", "--t-end", "0.01", "--no-plot", "--out"])
        .arg(d.join("run"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("A1 must be >= 0, got -3"), "{stderr}");
}

#[test]
fn a_sweep_grows_on_resume_to_a_fresh_runs_tables_and_other_changes_are_refused_by_key() {
    let d = dir("grow");
    let spec = write_spec(&d, SPEC);
    let set = |n: u64| {
        [
            "--set".to_string(),
            format!("instances={n}"),
            "--set".into(),
            "chunk=64".into(),
        ]
    };
    let fresh = d.join("fresh");
    ok(&sweep(
        &spec,
        &fresh,
        &set(250).each_ref().map(|s| s.as_str()),
        None,
    ));
    // 100 instances in chunks of 64: chunk 1 holds 36, the old end inside it
    let grown = d.join("grown");
    ok(&sweep(
        &spec,
        &grown,
        &set(100).each_ref().map(|s| s.as_str()),
        None,
    ));
    let part0 = std::fs::read(grown.join("chunks").join("part-000000.csv")).unwrap();
    let mut args: Vec<String> = set(250).to_vec();
    args.push("--resume".into());
    let o = sweep(
        &spec,
        &grown,
        &args.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        None,
    );
    ok(&o);
    for f in ["instances.csv", "summary.json"] {
        assert_eq!(
            std::fs::read(grown.join(f)).unwrap(),
            std::fs::read(fresh.join(f)).unwrap(),
            "{f}"
        );
    }
    // chunk 0 was kept as it was; chunks 1 (partial), 2 and 3 ran
    assert_eq!(
        std::fs::read(grown.join("chunks").join("part-000000.csv")).unwrap(),
        part0
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(grown.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["grown_from_instances"], 100);
    assert_eq!(m["timings"]["chunks_resumed"], 1);
    assert_eq!(m["timings"]["chunks_run"], 3);
    assert_eq!(m["spec"]["instances"], 250);
    assert_eq!(m["complete"], true);

    // any other change is refused, naming every differing key, and changes nothing
    let before = snapshot(&grown);
    let changed = write_named(
        &d,
        "changed.toml",
        &SPEC
            .replace("high = 5", "high = 4")
            .replace("seed = 11", "seed = 12"),
    );
    let o = sweep(
        &changed,
        &grown,
        &args.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        None,
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("amplitudes.D1.high: 5 -> 4") && stderr.contains("seed: 11 -> 12"),
        "{stderr}"
    );
    assert!(stderr.contains("--out a new directory"), "{stderr}");
    // and a sweep does not shrink
    let o = sweep(
        &spec,
        &grown,
        &["--set", "instances=200", "--set", "chunk=64", "--resume"],
        None,
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("instances: 250 -> 200"), "{stderr}");
    assert_eq!(snapshot(&grown), before);
}

#[test]
fn run_sweep_and_gains_refuse_a_directory_of_another_kind_and_change_nothing() {
    let d = dir("kinds");
    let spec = write_spec(&d, SPEC);
    let swept = d.join("swept");
    ok(&sweep(&spec, &swept, &["--no-plot"], None));
    let ran = d.join("ran");
    ok(&pdesync()
        .args(["run", "--t-end", "0.01", "--no-plot", "--quiet", "--out"])
        .arg(&ran)
        .output()
        .unwrap());
    let (before_sweep, before_run) = (snapshot(&swept), snapshot(&ran));
    let refused = |o: std::process::Output, what: &str| {
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(what), "expected '{what}' in {stderr}");
    };
    // a run into a sweep's directory (it used to replace summary.json and manifest.json)
    refused(
        pdesync()
            .args(["run", "--t-end", "0.01", "--no-plot", "--out"])
            .arg(&swept)
            .output()
            .unwrap(),
        "holds the output of 'pdesync sweep'",
    );
    // a sweep into a run's directory, fresh or resumed
    refused(
        sweep(&spec, &ran, &[], None),
        "holds the output of 'pdesync run'",
    );
    refused(
        sweep(&spec, &ran, &["--resume"], None),
        "holds the output of 'pdesync run'",
    );
    // exact gains for another system or grid than the sweep's
    refused(
        pdesync()
            .args(["gains", "--alpha", "2", "--grid", "20", "--out"])
            .arg(&swept)
            .output()
            .unwrap(),
        "alpha = 1 there, 2 here, grid = 24 there, 20 here",
    );
    assert_eq!(snapshot(&swept), before_sweep);
    assert_eq!(snapshot(&ran), before_run);
    // the same kind again is the command's own business: a run replaces a run's files
    ok(&pdesync()
        .args(["run", "--t-end", "0.01", "--no-plot", "--quiet", "--out"])
        .arg(&ran)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(ran.join(".pdesync-kind")).unwrap(),
        "run\n"
    );
    assert_eq!(
        std::fs::read_to_string(swept.join(".pdesync-kind")).unwrap(),
        "sweep\n"
    );

    // every kind records itself and refuses the others: exact gains, the figures, a scaling
    // study (refused before it runs), and a directory pdesync did not write
    let gains = d.join("gains");
    ok(&pdesync()
        .args(["gains", "--grid", "10", "--out"])
        .arg(&gains)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(gains.join(".pdesync-kind")).unwrap(),
        "gains\n"
    );
    let foreign = d.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    let run_into = |dir: &Path, extra: &[&str]| {
        pdesync()
            .args(["run", "--t-end", "0.01", "--no-plot", "--quiet", "--out"])
            .arg(dir)
            .args(extra)
            .output()
            .unwrap()
    };
    let before_gains = snapshot(&gains);
    refused(
        run_into(&gains, &[]),
        "holds the output of 'pdesync gains'; a run would mix its files with it: choose another --out, or --force",
    );
    refused(
        pdesync()
            .args(["figures", "--quiet"])
            .arg(&ran)
            .output()
            .unwrap(),
        "holds the output of 'pdesync run'; the figures would mix",
    );
    refused(
        pdesync()
            .args(["bench", "--scaling", "--out"])
            .arg(&gains)
            .output()
            .unwrap(),
        "holds the output of 'pdesync gains'; a scaling study would mix",
    );
    refused(
        pdesync()
            .args(["gains", "--grid", "10", "--out"])
            .arg(&ran)
            .output()
            .unwrap(),
        "holds the output of 'pdesync run'; exact gains would mix",
    );
    refused(
        run_into(&foreign, &[]),
        "is not empty (notes.txt) and was not written by pdesync",
    );
    refused(
        sweep(&spec, &foreign, &[], None),
        "is not empty (notes.txt) and was not written by pdesync; a sweep would mix its files with them: choose another --out",
    );
    assert_eq!(snapshot(&gains), before_gains);
    assert_eq!(std::fs::read(foreign.join("notes.txt")).unwrap(), b"mine");
    assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1);
    // --force writes there anyway, keeping the other files, but never into a sweep's directory
    ok(&run_into(&foreign, &["--force"]));
    assert!(foreign.join("trace.csv").exists() && foreign.join("notes.txt").exists());
    ok(&run_into(&gains, &["--force"]));
    refused(run_into(&swept, &["--force"]), "is never written there");
    assert_eq!(snapshot(&swept), before_sweep);
}
