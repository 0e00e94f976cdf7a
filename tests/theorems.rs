//! The on-the-fly check of Theorems 1-4: random instances give no violation, and the check can
//! fail (a test-only factor shrinks every bound).

mod common;

use common::{paper_batch, random_batch};
use pdesync::GainRange;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::theory::check::CheckSpec;
use pdesync::theory::{BoundData, Constants, InitialNorms, InputMeasures};
use pdesync::{Amplitudes, Precision};
use std::process::Command;

#[test]
fn random_gains_and_amplitudes_give_no_violation() {
    // 48 instances: gains in (0, 1), amplitudes over the paper's ranges, random phases
    let batch = random_batch(48, 2024, 100, 2.0);
    for precision in [Precision::F64, Precision::F32] {
        let res = cpu_run(&batch, precision, None).unwrap();
        for (b, m) in res.metrics.iter().enumerate() {
            let th = m.theorems.as_ref().expect("the check runs by default");
            for (k, o) in th.outcomes.iter().enumerate() {
                assert_eq!(
                    o.violations,
                    0,
                    "{precision:?} instance {b}: theorem {} {o:?}",
                    k + 1
                );
                assert!(o.worst_ratio_with_tol <= 1.0);
                assert!(o.worst_ratio > 0.0, "the check saw the errors");
            }
        }
    }
}

#[test]
fn shrunken_bounds_are_violated() {
    let mut batch = random_batch(8, 7, 60, 1.0);
    // random instances sit at 7 % to 100 % of their bounds: a factor 0.01 must break all four
    batch.theorems.as_mut().unwrap().bound_scale = 0.01;
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    for (b, m) in res.metrics.iter().enumerate() {
        let th = m.theorems.as_ref().unwrap();
        for (k, o) in th.outcomes.iter().enumerate() {
            assert!(
                o.violations > 0,
                "instance {b}: theorem {} found no violation: {o:?}",
                k + 1
            );
            assert!(o.worst_ratio_with_tol > 1.0);
        }
    }
}

#[test]
fn worst_ratio_is_observed_over_the_sigma_minimised_bound() {
    // Disturbance-free paper scenario, traced every step with the field profiles. Theorem 4's
    // bound is nearly attained there (J_i ~ 3||r|| + 2||q_i||). Recompute its bound at the worst
    // time independently: brute force over the whole sigma grid, initial norms from the traced
    // state at t0, input sups from the trace.
    let mut batch = paper_batch(Amplitudes::default(), 50, 1e-3, 4.0, 1e-3);
    batch.trace.fields = true;
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let th = res.metrics[0].theorems.as_ref().unwrap();
    let t4 = &th.outcomes[3];
    assert!(t4.worst_ratio > 0.9 && t4.worst_ratio < 1.0, "{t4:?}");
    assert_eq!(t4.violations, 0);
    let i = t4.worst_agent.unwrap() - 1;

    let sc = &batch.scenario;
    let (m, n) = (batch.grid.m, 5);
    let start = CheckSpec::default_start_step(batch.grid.h(), sc.system.alpha, batch.grid.dt);
    assert_eq!(start, 10, "25 h^2 / alpha = 0.01 = 10 dt at M = 50");
    let tr = &res.traces[0];
    let state = &tr.fields[start].fields;
    let field = |k: usize| state[k * (m + 1)..(k + 1) * (m + 1)].to_vec();
    let u: Vec<Vec<f64>> = (0..n).map(|k| field(1 + k)).collect();
    let v: Vec<Vec<f64>> = (0..n).map(|k| field(1 + n + k)).collect();
    let qh: Vec<Vec<f64>> = (0..n).map(|k| field(1 + 2 * n + k)).collect();
    let data = BoundData {
        lambda: sc.system.lambda,
        l: sc.system.l,
        constants: Constants::new(&batch.instances[0].gains, sc.system.l, GainRange::Proven)
            .unwrap(),
        initial: InitialNorms::new(&u, &v, &qh, &field(0)),
    };
    let upto: Vec<_> = tr
        .samples
        .iter()
        .filter(|s| s.t <= t4.worst_t + 1e-12)
        .collect();
    let at = upto.last().unwrap();
    let mut inp = InputMeasures {
        f: vec![0.0; 5],
        q: vec![0.0; 5],
        ..Default::default()
    };
    for s in &upto {
        inp.r = inp.r.max(s.inputs.r);
        for k in 0..5 {
            inp.q[k] = inp.q[k].max(s.inputs.q[k]);
        }
    }
    let t0 = tr.samples[start].t;
    let sigma = &batch.theorems.as_ref().unwrap().sigma.sigma;
    let lambda = sc.system.lambda;
    let bound = sigma
        .iter()
        .map(|&sg| data.theorem4(i, 1.0 / (lambda - sg), (-sg * (at.t - t0)).exp(), &inp))
        .fold(f64::INFINITY, f64::min);
    let ratio = at.closed_loop[i] / bound;
    assert!(
        (ratio - t4.worst_ratio).abs() < 1e-12,
        "{ratio} vs {}",
        t4.worst_ratio
    );

    // the asymptotic comparison uses the settled sups
    let a = &th.asymptotic[1];
    assert_eq!(a.observed, res.metrics[0].settled.track);
    assert_eq!(a.theorem_gain.as_ref().unwrap(), &data.constants.c_tilde);
}

fn pdesync(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn summary_has_one_entry_per_theorem() {
    let dir = std::env::temp_dir().join(format!("pdesync-theorems-{}", std::process::id()));
    let out = pdesync(&[
        "run",
        "--t-end",
        "0.5",
        "--grid",
        "30",
        "--A",
        "2",
        "-q",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for k in ["1", "2", "3", "4"] {
        let t = &s["theorems"][k];
        for key in ["worst_ratio", "worst_t", "violations", "asymptotic"] {
            assert!(t.get(key).is_some(), "theorem {k}: {key} missing in {t}");
        }
    }
    assert!(s["theorems"]["1"]["asymptotic"]["empirical_gain"].is_array());
    assert!(s["theorems"]["2"]["asymptotic"]["theorem_gain"].is_array());
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(
        m["parameters"]["theorem_check"]["sigma"]
            .as_array()
            .unwrap()
            .len(),
        64
    );
}

#[test]
fn bad_check_settings_are_refused() {
    for (args, msg) in [
        (&["--sigma-points", "0"][..], "at least one point"),
        (&["--sigma", "0,1"][..], "outside (0, lambda)"),
        (&["--sigma", "5"][..], "outside (0, lambda)"),
        (&["--sigma", "1,nan"][..], "outside (0, lambda)"),
        (&["--tol", "-1"][..], "tol must be"),
        (&["--tol", "inf"][..], "tol must be"),
        (&["--check-from-step", "0"][..], "at least 1"),
    ] {
        let mut all = vec![
            "run",
            "--t-end",
            "0.01",
            "-q",
            "--out",
            "/tmp/pdesync-never-written",
        ];
        all.extend_from_slice(args);
        let out = pdesync(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1);
        assert!(stderr.contains(msg), "{args:?}: {stderr}");
    }
}

#[test]
fn the_check_can_be_turned_off_or_started_later() {
    let dir = std::env::temp_dir().join(format!("pdesync-theorems-off-{}", std::process::id()));
    let run = |extra: &[&str]| {
        let mut args = vec![
            "run",
            "--t-end",
            "0.2",
            "--grid",
            "20",
            "-q",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = pdesync(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        s
    };
    assert!(run(&["--no-theorems"])["theorems"].is_null());
    // starting at step 150 of 200: the worst times lie in [0.15, 0.2]
    let s = run(&["--check-from-step", "150"]);
    for k in ["1", "2", "3", "4"] {
        let t = s["theorems"][k]["worst_t"].as_f64().unwrap();
        assert!(
            (0.15 - 1e-12..=0.2 + 1e-12).contains(&t),
            "theorem {k}: worst_t {t}"
        );
    }
}
