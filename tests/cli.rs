//! (e) The command line: bad input gives one clear line on stderr and exit code 2, never a
//! panic; a good run writes the documented files.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

fn pdesync(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pdesync-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Runs `pdesync run` with short settings plus `args`, and checks the failure.
fn assert_refused(args: &[&str], expect_in_message: &str) {
    let out_dir = scratch_dir("refused");
    let out_s = out_dir.to_str().unwrap().to_string();
    let mut all = vec![
        "run", "--t-end", "0.05", "--grid", "10", "--quiet", "--out", &out_s,
    ];
    all.extend_from_slice(args);
    let out = pdesync(&all);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: stderr {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {stderr}"
    );
    assert!(stderr.starts_with("error: "), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    assert!(
        stderr.contains(expect_in_message),
        "{args:?}: expected '{expect_in_message}' in: {stderr}"
    );
}

#[test]
fn bad_input_is_refused_with_one_line_and_exit_code_2() {
    let cases: &[(&[&str], &str)] = &[
        (&["--agents", "1"], "at least 2 agents"),
        (&["--threads", "0"], "--threads must be at least 1"),
        (&["--gains", "0.1,0.2"], "expected 5 gains"),
        (&["--gains", "0.1,0.2,0.3,0.4,1.5"], "outside (0, l)"),
        (&["--gains", "0.1,0.2,0,0.4,0.5"], "outside (0, l)"),
        (&["--l", "0.3"], "outside (0, l)"),
        (&["--alpha", "0"], "alpha must be > 0"),
        (&["--lambda", "-1"], "lambda must be > 0"),
        (&["--l", "0"], "l must be > 0"),
        (&["--grid", "2"], "at least 3"),
        (&["--dt", "0"], "dt must be > 0"),
        (&["--dt", "-0.001"], "dt must be > 0"),
        (&["--t-end", "0"], "t-end must be > 0"),
        (&["--t-end", "0.0005"], "shorter than one step"),
        (&["--t-end", "0.0505"], "whole number of steps"),
        (&["--t-settle", "0.05"], "t-settle"),
        (&["--t-settle", "-1"], "t-settle"),
        (&["--sample-every", "0.0015"], "sample-every"),
        (&["--sample-every", "0"], "sample-every"),
        (&["--D0", "nan"], "D0 must be finite"),
        (&["--A1", "inf"], "A1 must be finite"),
        (&["--alpha", "inf"], "alpha must be finite"),
        (&["--gains", "0.1,nan,0.3,0.4,0.5"], "k2 must be finite"),
        (&["--scenario", "nope"], "unknown scenario 'nope'"),
        (&["--noise-d0", "-1"], "noise d0 must be >= 0"),
        (&["--noise-f", "nan"], "noise f must be finite"),
        (&["--noise-d1", "1", "--noise-hold", "0.0015"], "noise hold"),
        (&["--grid", "abc"], "invalid value"),
        (&["--precision", "f16"], "invalid value"),
        (&["--no-such-flag"], "unexpected argument"),
        // overflow: in f32, r = 1e39 sin(10 t) exceeds the largest float (3.4e38) once
        // sin(10 t) > 0.34, first at t = 0.035
        (
            &["--precision", "f32", "--D0", "1e39"],
            "instance 0: the state became non-finite at t = 0.035",
        ),
    ];
    for (args, msg) in cases {
        assert_refused(args, msg);
    }
}

#[test]
fn an_unwritable_output_directory_is_refused() {
    let dir = scratch_dir("file");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let target = file.join("sub");
    let out = pdesync(&["run", "--t-end", "0.01", "--out", target.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.starts_with("error: cannot write"), "{stderr}");
}

/// A file that cannot be read says so (not "cannot write"), naming the file, on one line.
#[test]
fn a_missing_input_file_is_reported_as_a_read() {
    let dir = scratch_dir("missing");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("absent.toml");
    let table = dir.join("absent.csv");
    for args in [
        vec!["sweep", spec.to_str().unwrap()],
        vec![
            "run",
            "--t-end",
            "0.01",
            "--inputs",
            table.to_str().unwrap(),
        ],
    ] {
        let out = pdesync(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        let name = args.last().unwrap();
        assert!(
            stderr.starts_with(&format!("error: cannot read '{name}'")),
            "{stderr}"
        );
    }
}

#[test]
fn unproven_gains_run_when_allowed_and_are_recorded() {
    let dir = scratch_dir("unproven");
    let out = pdesync(&[
        "run",
        "--t-end",
        "0.1",
        "--grid",
        "20",
        "--quiet",
        "--allow-unproven",
        "--gains",
        "0.1,0.2,0.3,0.4,1.2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["parameters"]["allow_unproven"], true);
    assert_eq!(manifest["parameters"]["gains"][4], 1.2);
}

#[test]
fn run_writes_trace_summary_and_manifest() {
    let dir = scratch_dir("good");
    let out = pdesync(&[
        "run",
        "--t-end",
        "1",
        "--sample-every",
        "0.1",
        "--A",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("max_i track_i") && stdout.contains("wrote"),
        "{stdout}"
    );

    let mut reader = csv::Reader::from_path(dir.join("trace.csv")).unwrap();
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let mut expect: Vec<String> = ["t", "track_max", "est_max", "sync", "J"]
        .map(String::from)
        .to_vec();
    expect.extend((1..=5).map(|i| format!("track_{i}")));
    expect.extend((1..=5).map(|i| format!("est_{i}")));
    // then each theorem's bound at the sample (the check is on by default) and the tolerance
    expect.extend((1..=5).map(|i| format!("t1_bound_{i}")));
    expect.extend((1..=5).map(|i| format!("t2_bound_{i}")));
    expect.push("t3_bound".into());
    expect.extend((1..=5).map(|i| format!("t4_bound_{i}")));
    expect.push("tol".into());
    assert_eq!(header, expect);
    // empty fields (before the check starts, at t = 0) read as NaN
    let rows: Vec<Vec<f64>> = reader
        .records()
        .map(|r| {
            r.unwrap()
                .iter()
                .map(|v| {
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    assert!(rows[0][15].is_nan(), "no bound at t = 0");
    for row in &rows[1..] {
        // the run has no violation, so every sample lies under bound + tol
        let tol = row[31];
        for i in 0..5 {
            assert!(
                row[10 + i] <= row[15 + i] + tol,
                "Theorem 1, agent {i}: {row:?}"
            );
            assert!(
                row[5 + i] <= row[20 + i] + tol,
                "Theorem 2, agent {i}: {row:?}"
            );
        }
        assert!(row[3] <= row[25] + tol, "Theorem 3: {row:?}");
        assert!(tol > 0.0);
    }
    assert_eq!(rows.len(), 11, "t = 0, 0.1, ..., 1");
    for row in &rows {
        let track_max = row[5..10].iter().copied().fold(0.0, f64::max);
        let est_max = row[10..15].iter().copied().fold(0.0, f64::max);
        assert_eq!(row[1], track_max);
        assert_eq!(row[2], est_max);
    }
    assert!((rows[10][0] - 1.0).abs() < 1e-12);

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["final"]["J"].as_f64().unwrap(), rows[10][4]);
    assert!(summary["sup"]["J"].as_f64().unwrap() >= rows.iter().map(|r| r[4]).fold(0.0, f64::max));
    assert!(summary["input_sups"]["f"][0].as_f64().unwrap() > 0.0);

    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["parameters"]["A"], 2.0);
    assert_eq!(manifest["parameters"]["steps"], 1000);
    assert_eq!(manifest["backend"]["name"], "cpu");
    assert_eq!(manifest["backend"]["requested"], "auto");
    assert_eq!(manifest["pdesync_version"], env!("CARGO_PKG_VERSION"));

    // the run's plot, a decodable PNG of three panels, and its SVG; `plot DIR` redraws them
    let png_size = |p: &std::path::Path| {
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
        let info = decoder.read_info().unwrap();
        (info.info().width, info.info().height)
    };
    assert_eq!(png_size(&dir.join("trace.png")), (1250, 960));
    let svg = std::fs::read_to_string(dir.join("trace.svg")).unwrap();
    assert!(svg.contains("Tracking errors") && svg.contains("agent 5"));
    common::svg::check_style(&svg, 3, 320.0, &[0, 1, 2], bound_or_tol);
    std::fs::remove_file(dir.join("trace.png")).unwrap();
    let out = pdesync(&["plot", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(png_size(&dir.join("trace.png")), (1250, 960));
    // --no-plot draws nothing
    let bare = scratch_dir("no-plot");
    let out = pdesync(&[
        "run",
        "--t-end",
        "0.1",
        "--grid",
        "10",
        "--quiet",
        "--no-plot",
        "--out",
        bare.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(bare.join("trace.csv").exists() && !bare.join("trace.png").exists());
}

/// The references of a run's plot: the theorems' bounds and the tolerance.
fn bound_or_tol(label: &str) -> bool {
    label.contains("bound") || label.starts_with("tol")
}

/// trace.svg of the paper's run and of one with a large boundary disturbance (--A1 3) in the
/// figures' style (`common::svg::check_style`: distinct colours per panel, bounds and the
/// tolerance dashed in the reference colours and named as what they are, legends beside the
/// data, three or more labelled ticks on every log axis), every agent and every theorem's
/// bound in a legend.
#[test]
fn the_run_plot_keeps_references_apart_from_data_and_legends_off_the_data() {
    for (name, extra) in [("paper", vec![]), ("a1", vec!["--A1", "3"])] {
        let dir = scratch_dir(&format!("style-{name}"));
        let mut args = vec![
            "run",
            "--t-end",
            "3",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend(extra);
        let out = pdesync(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let svg = std::fs::read_to_string(dir.join("trace.svg")).unwrap();
        let panels = common::svg::check_style(&svg, 3, 320.0, &[0, 1, 2], bound_or_tol);
        let labels: Vec<Vec<&str>> = panels
            .iter()
            .map(|p| p.iter().map(|e| e.label.as_str()).collect())
            .collect();
        for (p, theorem) in [(0, "Theorem 2 bound"), (1, "Theorem 1 bound")] {
            assert!(
                (1..=5).all(|i| labels[p].contains(&format!("agent {i}").as_str())),
                "{name}: {labels:?}"
            );
            assert!(
                labels[p].iter().any(|l| l.starts_with(theorem)),
                "{name}: {labels:?}"
            );
            assert!(
                labels[p].iter().any(|l| l.starts_with("tol")),
                "{name}: {labels:?}"
            );
        }
        for bound in ["Theorem 3 bound", "Theorem 4 bound", "tol"] {
            assert!(
                labels[2].iter().any(|l| l.starts_with(bound)),
                "{name}: {labels:?}"
            );
        }
        assert!(
            !svg.contains("(log)"),
            "an axis labelled by its scale alone"
        );
    }
}

#[test]
fn bench_json_has_the_documented_keys() {
    let out = pdesync(&[
        "bench", "--batch", "40", "--t-end", "0.01", "--grid", "20", "--repeat", "1", "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "node_updates_per_s",
        "instance_steps_per_s",
        "backend",
        "precision",
        "batch",
        "grid",
        "steps",
        "wall_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["batch"], 40);
    assert_eq!(v["steps"], 10);
    let wall = v["wall_s"].as_f64().unwrap();
    let expect = 40.0 * 16.0 * 20.0 * 10.0 / wall;
    assert!((v["node_updates_per_s"].as_f64().unwrap() / expect - 1.0).abs() < 1e-9);
}

/// `bench --random-phases --random-amplitudes` says so in its JSON (with the seed), runs,
/// and is refused with one line beside `--scaling` (whose points keep their instances alike).
#[test]
fn bench_varies_phases_and_amplitudes_on_request() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "--batch",
            "40",
            "--t-end",
            "0.01",
            "--grid",
            "20",
            "--repeat",
            "1",
            "--json",
            "--A",
            "2",
            "--backend",
            "cpu",
        ];
        args.extend_from_slice(extra);
        pdesync(&args)
    };
    let out = run(&["--random-phases", "--random-amplitudes", "--seed", "7"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["random_phases"], true);
    assert_eq!(v["random_amplitudes"], true);
    assert_eq!(v["seed"], 7);
    let out = run(&[]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (v["random_phases"].clone(), v["random_amplitudes"].clone()),
        (false.into(), false.into())
    );
    let out = pdesync(&["bench", "--scaling", "--random-phases"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--random-phases"), "{err}");
}

/// True when wgpu finds an adapter (always in CI, where `.ci/run` installs llvmpipe and sets
/// PDESYNC_REQUIRE_GPU=1, which makes its absence a failure).
fn adapter_present() -> bool {
    let out = pdesync(&["adapters", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let list: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json list");
    let present = !list.as_array().expect("an array").is_empty();
    for a in list.as_array().unwrap() {
        // what the on-chip kernel's choice reads (gpu::kernel::onchip_capacity)
        assert!(
            a["max_compute_workgroup_storage_size"].as_u64().unwrap() > 0,
            "{a}"
        );
        assert!(
            a["max_compute_invocations_per_workgroup"].as_u64().unwrap() > 0,
            "{a}"
        );
        assert!(a["timestamp_query"].is_boolean(), "{a}");
    }
    if !present {
        assert!(
            std::env::var("PDESYNC_REQUIRE_GPU").map_or(true, |v| v != "1"),
            "PDESYNC_REQUIRE_GPU=1 but wgpu finds no adapter"
        );
        eprintln!("no GPU adapter: GPU CLI test skipped");
    }
    present
}

#[test]
fn run_on_the_gpu_backend_records_the_adapter() {
    // f64 on the gpu is refused whether or not an adapter exists
    assert_refused(&["--backend", "gpu"], "the gpu backend computes in f32");
    assert_refused(
        &[
            "--backend",
            "gpu",
            "--precision",
            "f32",
            "--adapter",
            "no-such-card",
        ],
        "no adapter matches 'no-such-card'",
    );
    if !adapter_present() {
        return;
    }
    let dir = scratch_dir("gpu-run");
    let d = dir.to_str().unwrap();
    let out = pdesync(&[
        "run",
        "--backend",
        "gpu",
        "--precision",
        "f32",
        "--t-end",
        "0.2",
        "--grid",
        "20",
        "--quiet",
        "--out",
        d,
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["backend"]["name"], "gpu");
    assert!(
        manifest["backend"]["adapter"]["name"]
            .as_str()
            .unwrap()
            .len()
            > 1
    );
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(
        trace.lines().count(),
        1 + 21,
        "header + t = 0, 0.01, ..., 0.2"
    );

    // both kernel variants (auto is global on llvmpipe)
    for (flag, variant) in [
        ("auto", "global"),
        ("global", "global"),
        ("onchip", "onchip"),
    ] {
        let out = pdesync(&[
            "bench",
            "--backend",
            "gpu",
            "--gpu-kernel",
            flag,
            "--agents",
            "2",
            "--batch",
            "70",
            "--t-end",
            "0.02",
            "--grid",
            "10",
            "--repeat",
            "1",
            "--json",
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let b: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(b["backend"], "gpu");
        assert!(b["adapter"]["name"].is_string());
        assert!(b["node_updates_per_s"].as_f64().unwrap() > 0.0);
        assert!(b["kernel_bytes_per_s"].as_f64().unwrap() > 0.0);
        // issue 12's honest figures: the kernel's own rate (two horizons), the host's share,
        // the one compile, the kernel's global traffic per node-update and the variant
        for key in [
            "kernel_node_updates_per_s",
            "compile_s",
            "bytes_per_node_update",
        ] {
            assert!(b[key].as_f64().unwrap() > 0.0, "{key}: {}", b[key]);
        }
        assert!(b["host_s"].as_f64().unwrap() >= 0.0);
        assert_eq!(b["shader_compiles"], 1);
        assert_eq!(b["gpu_kernel"], variant);
        // the kernel's rate from the device's clock (llvmpipe has timestamp queries) or from
        // two horizons; with timestamps the device time is part of the same (longer) run's
        // wall, so its rate exceeds that run's end-to-end rate
        let timing = b["kernel_timing"].as_str().unwrap();
        assert!(["timestamps", "two_horizons"].contains(&timing), "{timing}");
        if timing == "timestamps" {
            let k = b["kernel_node_updates_per_s"].as_f64().unwrap();
            let long_wall = b["two_horizons_wall_s"][1].as_f64().unwrap();
            let e = 2.0 * b["node_updates"].as_f64().unwrap() / long_wall;
            assert!(k > e, "kernel {k} vs end to end {e} of the same run");
        }
        // 40 steps of the longer horizon in one dispatch (N = 2 keeps llvmpipe's loop budget
        // above them): the on-chip variant reads and writes the state once per dispatch
        // (< 2 B per node-update), the global one every step
        let bytes = b["bytes_per_node_update"].as_f64().unwrap();
        assert_eq!(b["steps_per_dispatch"], 40, "{b}");
        if variant == "onchip" {
            assert!(bytes <= 2.0, "{bytes}");
            assert!(b["instances_per_workgroup"].as_u64().unwrap() >= 1);
        } else {
            assert!(bytes > 20.0, "{bytes}");
            assert_eq!(b["instances_per_workgroup"], 64);
        }
    }
}

/// `--noise-*`: the random term reaches the inputs the run reports, the manifest records it,
/// and the same seed gives the same run while another seed gives another.
#[test]
fn run_with_a_random_disturbance_records_it() {
    let run = |seed: &str, name: &str| -> (serde_json::Value, serde_json::Value) {
        let dir = scratch_dir(name);
        let out = pdesync(&[
            "run",
            "--t-end",
            "0.2",
            "--grid",
            "20",
            "--quiet",
            "--noise-d1",
            "2",
            "--noise-hold",
            "0.01",
            "--seed",
            seed,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let read = |f: &str| -> serde_json::Value {
            serde_json::from_slice(&std::fs::read(dir.join(f)).unwrap()).unwrap()
        };
        (read("summary.json"), read("manifest.json"))
    };
    let (s1, m1) = run("5", "noise-a");
    let (s2, _) = run("5", "noise-b");
    let (s3, _) = run("6", "noise-c");
    let noise = &m1["parameters"]["noise"];
    assert_eq!(noise["d1"], 2.0);
    assert_eq!(noise["hold_steps"], 10);
    assert_eq!(noise["seed"], "5");
    // d1 has no other term here (A1 = 0): its sup is the largest |2 e| of 21 draws
    let d1 = s1["input_sups"]["d1"].as_array().unwrap();
    assert!(
        d1.iter().all(|v| (0.5..2.0).contains(&v.as_f64().unwrap())),
        "{d1:?}"
    );
    assert_eq!(s1["sup"], s2["sup"]);
    assert_ne!(s1["sup"], s3["sup"]);
}

#[test]
fn figures_take_out_like_run_and_sweep() {
    // --out and the positional form write the same figures; both at once is refused
    let quick = [
        "--grid",
        "6",
        "--dt",
        "0.01",
        "--t-end",
        "0.1",
        "--sample-every",
        "0.05",
        "--surface-every",
        "0.05",
        "--quiet",
    ];
    let a = scratch_dir("figures-out");
    let b = scratch_dir("figures-positional");
    let mut args = vec!["figures", "--out", a.to_str().unwrap()];
    args.extend(quick);
    assert!(pdesync(&args).status.success());
    let mut args = vec!["figures", b.to_str().unwrap()];
    args.extend(quick);
    assert!(pdesync(&args).status.success());
    for f in ["index.md", "fig6.csv", "fig8.csv"] {
        let read = |d: &PathBuf| std::fs::read(d.join(f)).unwrap();
        assert_eq!(read(&a), read(&b), "{f}");
    }
    let o = pdesync(&["figures", b.to_str().unwrap(), "--out", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_run_too_large_for_the_memory_is_refused_before_it_allocates() {
    // M = 10^8: about 160 GB of state and operators, more than any CI machine has
    assert_refused(&["--grid", "100000000", "--t-end", "0.001"], "needs about");
    // under an address-space limit (ulimit -v, in KiB) a run that would fit the machine but not
    // the limit is refused naming the limit, instead of aborting in the allocator
    let exe = env!("CARGO_BIN_EXE_pdesync");
    let dir = scratch_dir("ulimit");
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 2000000 && exec '{exe}' run --grid 3000000 --t-end 0.001 --no-plot --quiet --out '{}'",
            dir.display()
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("ulimit -v") && stderr.contains("lower --grid"),
        "{stderr}"
    );
    assert!(!stderr.contains("memory allocation"), "{stderr}");
    // the gains engine declares its memory too
    let out = pdesync(&["gains", "--grid", "100000"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("needs about"), "{stderr}");
}

#[test]
fn a_dry_run_prints_the_memory_of_a_chunk() {
    let out = pdesync(&[
        "sweep",
        "examples/sweeps/paper_amplitudes.toml",
        "--dry-run",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("memory per chunk"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains("chunk state") && line.contains("available"),
        "{line}"
    );
}

/// Every example spec parses and validates (its tables, its cells, a recorded inputs file
/// beside it), from the repository root as the README runs them.
#[test]
fn every_example_sweep_spec_passes_its_dry_run() {
    let mut specs: Vec<_> = std::fs::read_dir("examples/sweeps")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    specs.sort();
    assert!(specs.len() >= 8, "{specs:?}");
    for spec in specs {
        let out = pdesync(&["sweep", spec.to_str().unwrap(), "--dry-run"]);
        assert!(
            out.status.success(),
            "{}: {}",
            spec.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn threads_is_a_flag_of_every_command_and_is_recorded() {
    // before the subcommand or after it; the run's manifest says what it ran on
    for args in [
        &["--threads", "1", "run"][..],
        &["run", "--threads", "1"][..],
    ] {
        let dir = scratch_dir("threads");
        let out_s = dir.to_str().unwrap().to_string();
        let mut all = args.to_vec();
        all.extend_from_slice(&["--t-end", "0.05", "--grid", "10", "--quiet", "--no-plot"]);
        all.extend_from_slice(&["--backend", "cpu", "--out", &out_s]);
        let out = pdesync(&all);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(manifest["cpu"]["threads"], 1, "{args:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
    let out = pdesync(&[
        "bench",
        "--threads",
        "1",
        "--batch",
        "64",
        "--t-end",
        "0.01",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bench: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(bench["threads"], 1);
}

#[test]
fn the_paper_runs_theorem_table_leads_with_the_deciding_ratio_and_hides_meaningless_ones() {
    let dir = scratch_dir("table");
    let out = pdesync(&["run", "--no-plot", "--out", dir.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let header = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("theorem check"))
        .unwrap_or_else(|| panic!("no theorem table in {stdout}"));
    let cols: Vec<&str> = header.split_whitespace().collect();
    assert_eq!(
        &cols[2..],
        &[
            "obs/(bound+tol)",
            "violations",
            "obs/bound",
            "at",
            "t",
            "asymptotic"
        ]
    );
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .filter(|l| {
            let t = l.trim_start();
            ["1 (", "2 (", "3 (", "4 ("]
                .iter()
                .any(|p| t.starts_with(p))
        })
        .map(|l| l.split(')').nth(1).unwrap().split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 4, "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let mut dashes = 0;
    for (k, row) in rows.iter().enumerate() {
        // the deciding ratio: at most 1 in the paper's run (it has no violation)
        let deciding: f64 = row[0].parse().unwrap();
        assert!(deciding <= 1.0, "theorem {}: {row:?}", k + 1);
        assert_eq!(row[1], "0");
        let th = &summary["theorems"][(k + 1).to_string()];
        // obs/bound: shown where at most 1, else a dash (its value is in the JSON)
        if th["worst_ratio"].as_f64().unwrap() > 1.0 {
            assert_eq!(row[2], "\u{2013}", "theorem {}: {row:?}", k + 1);
            dashes += 1;
        } else {
            let shown: f64 = row[2].parse().unwrap();
            assert!(shown <= 1.0);
        }
    }
    // the paper's run has Theorem 1's 8.29e17 (the bound decays to 0 at the O(h^2) residual)
    assert!(dashes >= 1, "{stdout}");
    assert!(
        stdout.contains("the ratio measures the residual"),
        "{stdout}"
    );
}
