//! Exact worst-case gains (`pdesync::gains`): the certificate reaches G through the production
//! kernel, G[d0] at x = 0 is 1, positive loops equal their stationary (DC) gain, the gains
//! converge as O(h²) and do not depend on dt where the loop is positive, a sign-changing loop has
//! an l1 gain above its DC gain, and the theorems' constants bound the exact gains.

use pdesync::gains::{GainsReport, GainsSpec, compute};
use pdesync::model::SystemParams;

fn spec(n: usize, gains: &[f64], m: usize, dt: f64) -> GainsSpec {
    let system = SystemParams {
        n_agents: n,
        alpha: 1.0,
        lambda: 5.0,
        l: 1.0,
    };
    GainsSpec::new(system, gains.to_vec(), m, dt)
}

fn gains(s: &GainsSpec) -> GainsReport {
    compute(s).unwrap()
}

#[test]
fn the_worst_case_input_attains_every_family_gain_through_the_simulation() {
    let mut s = spec(3, &[0.2, 0.5, 0.8], 24, 2e-3);
    s.certify = true;
    let r = gains(&s);
    let certs = r.certificate.as_ref().unwrap();
    assert_eq!(certs.len(), 3);
    for c in certs {
        // the impulse engine and the CPU kernel are two implementations of one scheme: they
        // agree to rounding over the horizon's sum (1e-9 is the bar; we see ~1e-14)
        assert!(c.rel_error <= 1e-9, "{c:?}");
        assert!(c.ok);
        assert!(c.attained > 0.0);
    }
    assert!(r.tail <= pdesync::gains::TAIL_LIMIT, "{}", r.tail);
}

#[test]
fn d0_reaches_x0_with_gain_exactly_one() {
    // u_i(0) = q + U0_i = d0_i - qh_i(0), and d0 never reaches the observer: the kernel at x = 0
    // is 1 in the first step and 0 after, and the discrete maximum principle keeps the interior
    // below it
    let r = gains(&spec(4, &[0.1, 0.4, 0.6, 0.9], 30, 1e-3));
    for i in 0..4 {
        assert_eq!(r.tracking.G.d0[i], 1.0);
        assert_eq!(r.tracking.node.d0[i], 0);
    }
    // and the pair (a, b) sees d0_a - d0_b at x = 0: 2
    assert_eq!(r.synchronisation.G.d0, 2.0);
}

#[test]
fn a_positive_loop_has_its_dc_gain() {
    let r = gains(&spec(5, &[0.1, 0.2, 0.3, 0.4, 0.5], 40, 1e-3));
    assert!(r.positive, "min kernel {}", r.min_kernel);
    // l1 sum over a horizon whose tail is below 1e-8 against the stationary solve
    assert!(
        r.steady_state.max_rel_difference <= 2.0 * pdesync::gains::TAIL_LIMIT,
        "{}",
        r.steady_state.max_rel_difference
    );
}

#[test]
fn gains_converge_as_h_squared_and_do_not_depend_on_dt_when_positive() {
    let g = |m: usize, dt: f64| gains(&spec(2, &[0.3, 0.6], m, dt));
    let (a, b, c) = (g(50, 2e-3), g(100, 2e-3), g(200, 2e-3));
    let order = |x: f64, y: f64, z: f64| (x - y).abs() / (y - z).abs();
    for i in 0..2 {
        for (name, ratio) in [
            (
                "G[f]",
                order(a.tracking.G.f[i], b.tracking.G.f[i], c.tracking.G.f[i]),
            ),
            (
                "G[d1]",
                order(a.tracking.G.d1[i], b.tracking.G.d1[i], c.tracking.G.d1[i]),
            ),
            (
                "estimation",
                order(a.estimation.G[i], b.estimation.G[i], c.estimation.G[i]),
            ),
        ] {
            // second order in space: halving h divides the difference by 4 (measured 3.9-4.0)
            assert!(
                (3.5..4.5).contains(&ratio),
                "{name} agent {i}: ratio {ratio}"
            );
        }
    }
    // positive: the l1 gain is the DC gain of the semi-discrete loop, which has no dt in it; a
    // different dt changes only the horizon's tail (< 1e-8) and rounding
    let d = g(100, 1e-3);
    assert!(b.positive && d.positive);
    for i in 0..2 {
        for (x, y) in [
            (b.tracking.G.f[i], d.tracking.G.f[i]),
            (b.tracking.G.d1[i], d.tracking.G.d1[i]),
            (b.estimation.G[i], d.estimation.G[i]),
        ] {
            assert!((x - y).abs() <= 2e-8 * x, "{x} vs {y}");
        }
    }
}

#[test]
fn a_sign_changing_loop_has_an_l1_gain_above_its_dc_gain() {
    // r = alpha dt / h^2 = 0.01: the one-sided output derivative (-3, 4, -1) / 2h feeds the
    // observer a kernel that changes sign, so constant inputs are not the worst case
    let r = gains(&spec(3, &[0.2, 0.5, 0.8], 10, 1e-4));
    assert!(!r.positive && r.min_kernel < 0.0, "{}", r.min_kernel);
    let dc = &r.steady_state.G;
    let mut above = 0.0f64;
    for i in 0..3 {
        for (l1, dc) in [
            (r.tracking.G.f[i], dc.f[i]),
            (r.tracking.G.d0[i], dc.d0[i]),
            (r.tracking.G.d1[i], dc.d1[i]),
            (r.estimation.G[i], r.steady_state.estimation[i]),
        ] {
            // an l1 norm is never below the modulus of the sum (minus the horizon's tail)
            assert!(l1 >= dc * (1.0 - 1e-8), "{l1} < {dc}");
            above = above.max((l1 - dc) / dc);
        }
    }
    // the sign change is in qh_i(0) (measured: estimation 0.18345 against DC 0.18262), which is
    // also u_i(0) = U0_i; the tracking maxima sit at interior nodes whose kernels stay >= 0
    assert!(above > 1e-3, "l1 gain only {above} above the DC gain");
    assert!(r.estimation.min_kernel < 0.0);
}

#[test]
fn the_theorem_constants_bound_the_exact_gains() {
    // Theorems 1-3 as σ -> 0 against the exact gains of the paper's loop (a coarse grid: the
    // exact gains converge from below, h^2 close)
    let r = gains(&spec(5, &[0.1, 0.2, 0.3, 0.4, 0.5], 40, 1e-3));
    for i in 0..5 {
        assert!(r.tracking.ratio[i] >= 1.0, "agent {i}: {:?}", r.tracking);
        assert!(
            r.estimation.G[i] <= r.estimation.bound,
            "{:?}",
            r.estimation
        );
    }
    assert!(r.synchronisation.ratio >= 1.0, "{:?}", r.synchronisation);
    // and the tightest is the first agent's (C~_1 = 1.1775 against gamma = 1)
    assert!((r.tracking.ratio[0] - 1.177533).abs() < 1e-5);
}

#[test]
fn bad_specs_are_refused_with_the_reason() {
    let e = compute(&spec(3, &[0.2, 0.5], 20, 1e-3))
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected 3 gains"), "{e}");
    let e = compute(&spec(2, &[0.2, 1.5], 20, 1e-3))
        .unwrap_err()
        .to_string();
    assert!(e.contains("outside (0, l)"), "{e}");
    let e = compute(&spec(2, &[0.2, 0.5], 20, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("dt"), "{e}");
    let mut s = spec(2, &[0.2, 0.5], 20, 1e-3);
    s.horizon = Some(-1.0);
    let e = compute(&s).unwrap_err().to_string();
    assert!(e.contains("horizon"), "{e}");
    // a horizon too short for the gains to converge is reported, not hidden
    s.horizon = Some(0.05);
    let r = compute(&s).unwrap();
    assert!(r.tail > pdesync::gains::TAIL_LIMIT);
    assert!(
        r.warnings.iter().any(|w| w.contains("raise --horizon")),
        "{:?}",
        r.warnings
    );
}

#[test]
fn the_cli_prints_and_writes_the_documented_json() {
    let dir = std::env::temp_dir().join(format!("pdesync-gains-{}", std::process::id()));
    // one problem for the JSON and for the printed table
    let problem = [
        "gains",
        "--agents",
        "3",
        "--gains",
        "0.2,0.5,0.8",
        "--grid",
        "16",
        "--dt",
        "2e-3",
    ];
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(problem)
        .args(["--certify", "--json", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("gains.json")).unwrap()).unwrap();
    assert_eq!(printed["tracking"], written["tracking"]);
    for key in [
        "/tracking/G/f",
        "/tracking/G/d0",
        "/tracking/G/d1",
        "/tracking/gamma",
        "/tracking/argmax",
        "/tracking/C_tilde",
        "/tracking/ratio",
        "/synchronisation/G/f",
        "/synchronisation/gamma",
        "/synchronisation/worst_pair",
        "/synchronisation/bound",
        "/estimation/G",
        "/estimation/bound",
        "/min_kernel",
        "/tail",
        "/certificate",
        "/horizon",
        "/parameters/gains",
        "/parameters/system/lambda",
    ] {
        assert!(printed.pointer(key).is_some(), "missing {key}");
    }
    assert_eq!(printed["tracking"]["gamma"].as_array().unwrap().len(), 3);
    assert_eq!(printed["certificate"][0]["ok"], true);
    let _ = std::fs::remove_dir_all(&dir);

    // the printout's table: a row per agent with each family's gain and Theorem 2's bound over
    // it, the JSON's values to the printed digits
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(problem)
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let header = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some("i") && l.contains("C~/f"))
        .expect("a per-family header");
    let names: Vec<&str> = header.split_whitespace().collect();
    for name in ["G[f]", "G[d0]", "G[d1]", "C~/f", "C~/d0", "C~/d1"] {
        assert!(names.contains(&name), "{header}");
    }
    let t = &printed["tracking"];
    for i in 0..3 {
        let row: Vec<&str> = text
            .lines()
            .map(str::split_whitespace)
            .map(|w| w.collect::<Vec<_>>())
            .find(|w| w.first() == Some(&format!("{}", i + 1).as_str()) && w.len() >= 12)
            .unwrap_or_else(|| panic!("no row for agent {}: {text}", i + 1));
        let cell = |name: &str| -> f64 {
            // "at" spans two words ("d0 x0"), so the columns after it shift by one
            let k = names.iter().position(|n| *n == name).unwrap();
            let at = names.iter().position(|n| *n == "at").unwrap();
            row[if k > at { k + 1 } else { k }].parse().unwrap()
        };
        for (col, family) in [("G[f]", "f"), ("G[d0]", "d0"), ("G[d1]", "d1")] {
            let v = t["G"][family][i].as_f64().unwrap();
            assert!((cell(col) - v).abs() <= 1e-6 * v.abs(), "{col}, agent {i}");
        }
        for (col, family) in [("C~/f", "f"), ("C~/d0", "d0"), ("C~/d1", "d1")] {
            let v = t["ratio_family"][family][i].as_f64().unwrap();
            assert!(
                (cell(col) - v).abs() <= 1e-4 * v.abs().max(1.0),
                "{col}, agent {i}"
            );
        }
    }
}

mod common;

#[test]
fn a_gains_sweep_writes_one_row_per_gain_vector_equal_to_compute_and_resumes() {
    use common::sweeps::{dir, ok, sweep, write_spec};
    use pdesync::sweep::{Sweep, SweepSpec};
    let text = "scenario = \"paper\"\nagents = 3\nanalysis = \"gains\"\ninstances = 5\nchunk = 2\ngrid = 12\ndt = 2e-3\n\n[gains]\ncommon = { dist = \"grid\", low = 0.2, high = 0.9, points = 5 }\n";
    let d = dir("gains");
    let spec_file = write_spec(&d, text);
    let out = d.join("run");
    ok(&sweep(&spec_file, &out, &[], None));
    let csv = std::fs::read_to_string(out.join("instances.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header,
        pdesync::reports::gains_table::columns(3)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>()
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 5);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (b, row) in rows.iter().enumerate() {
        // a common gain: every agent has the grid point b
        let k = 0.2 + 0.7 * b as f64 / 4.0;
        for i in 1..=3 {
            assert!((row[col(&format!("k_{i}"))] - k).abs() < 1e-12);
        }
        // the row is what the library computes for that gain vector
        let r = compute(&GainsSpec {
            gains: vec![row[col("k_1")]; 3],
            ..spec(3, &[0.0; 3], 12, 2e-3)
        })
        .unwrap();
        for i in 0..3 {
            assert_eq!(row[col(&format!("gamma_{}", i + 1))], r.tracking.gamma[i]);
            assert_eq!(row[col(&format!("G_d1_{}", i + 1))], r.tracking.G.d1[i]);
            assert_eq!(
                row[col(&format!("C_tilde_{}", i + 1))],
                r.tracking.C_tilde[i]
            );
        }
        assert_eq!(row[col("sync_bound")], r.synchronisation.bound);
    }
    assert!(out.join("plots/exact_gain_curve.png").exists());
    // per family the largest exact gain and the conservatism, Theorem 2's constant and
    // Theorem 3's bound as references, on log axes with labelled ticks
    let svg = std::fs::read_to_string(out.join("plots/exact_gain_curve.svg")).unwrap();
    let panels = common::svg::check_style(&svg, 3, 400.0, &[0, 1, 2], |l| {
        l.contains("(Theorem 2)") || l == "min_i C~_i" || l.contains("bound per unit D")
    });
    let has = |p: usize, s: &str| panels[p].iter().any(|e| e.label.contains(s));
    for fam in ["f", "d0", "d1"] {
        assert!(has(0, &format!("gamma_i^{fam}")), "{panels:?}");
        assert!(has(1, &format!("max_i C~_i / gamma_i^{fam}")), "{panels:?}");
        assert!(has(1, &format!("min_i C~_i / gamma_i^{fam}")), "{panels:?}");
    }
    assert!(has(0, "(Theorem 2)") && has(2, "Theorem 3 bound") && has(2, "synchronisation gain"));
    // a lost part is recomputed on resume, to the same table
    std::fs::remove_file(out.join("chunks/part-000001.csv")).unwrap();
    let s = Sweep::new(SweepSpec::parse(text, &[], "spec").unwrap(), &out).unwrap();
    let outcome = s.run(true, &|_| {}).unwrap();
    assert_eq!(outcome.chunks_run, 1);
    assert_eq!(
        std::fs::read_to_string(out.join("instances.csv")).unwrap(),
        csv
    );
    // a horizon belongs to the gains analysis only
    let e = SweepSpec::parse("instances = 2\nhorizon = 1.0\n", &[], "spec")
        .and_then(|s| Sweep::new(s, d.join("x")).map(|_| ()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("horizon"), "{e}");
}

#[test]
fn a_sweep_plot_draws_the_exact_gain_beside_the_theorem_line() {
    use common::sweeps::{SPEC, dir, ok, pdesync, sweep, write_spec};
    let d = dir("gains-line");
    let spec_file = write_spec(&d, SPEC);
    let out = d.join("run");
    ok(&sweep(&spec_file, &out, &["--no-plot"], None));
    ok(&pdesync()
        .args(["gains", "--grid", "24", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    ok(&pdesync().arg("plot").arg(&out).output().unwrap());
    let svg = std::fs::read_to_string(out.join("plots/track_vs_D.svg")).unwrap();
    assert!(svg.contains("exact gain"), "no exact gain line in the plot");
    assert!(
        svg.contains("(0.1, 0.2, 0.3, 0.4, 0.5)"),
        "the line names its gains"
    );
    // and the empirical-against-theorem scatter its level, a reference beside the diagonal
    let svg = std::fs::read_to_string(out.join("plots/gain_empirical_vs_theorem.svg")).unwrap();
    let panels = common::svg::check_style(&svg, 1, 600.0, &[], |l| {
        l == "diagonal" || l.starts_with("exact gain")
    });
    assert!(
        panels[0]
            .iter()
            .any(|e| e.label.starts_with("exact gain γ =")),
        "{panels:?}"
    );
}
