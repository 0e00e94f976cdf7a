//! The theorem constants against an independent computation: the proof's recursions
//! (eq-24 for the tracking errors, eq. `36` for the pairs) unrolled numerically.

mod common;

use common::TestRng;
use pdesync::GainRange;
use pdesync::theory::Constants;
use std::process::Command;

/// Unrolls X_i <= 1 + (k_i / l) X_{i-1} (cyclic) to its fixed point by iteration:
/// X = sum_n K^n 1, the smallest X the recursion allows; the proof's C_i for i < N.
fn recursion_fixed_point(gains: &[f64], l: f64) -> Vec<f64> {
    let n = gains.len();
    let mut x = vec![0.0; n];
    for _ in 0..10_000 {
        x = (0..n)
            .map(|i| 1.0 + gains[i] / l * x[(i + n - 1) % n])
            .collect();
    }
    x
}

/// Unrolls the pair recursion Y_ij <= a + (|k_i - k_j| / l) X + (k_j / l) Y_{i-1,j-1} N - 1
/// times: the coefficient of X is H_ij.
fn pair_coefficients(gains: &[f64], l: f64) -> Vec<Vec<f64>> {
    let n = gains.len();
    let dk = |i: usize, j: usize| (gains[i] - gains[j]).abs() / l;
    let mut h: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| dk(i, j)).collect()).collect();
    for _ in 0..n - 1 {
        h = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| dk(i, j) + gains[j] / l * h[(i + n - 1) % n][(j + n - 1) % n])
                    .collect()
            })
            .collect();
    }
    h
}

#[test]
fn constants_agree_with_the_unrolled_recursions() {
    let mut rng = TestRng(42);
    for case in 0..40 {
        let n = 2 + case % 7;
        let l = rng.range(0.2, 4.0);
        let gains: Vec<f64> = (0..n).map(|_| rng.range(0.01, 0.99) * l).collect();
        let c = Constants::new(&gains, l, GainRange::Proven).unwrap();
        let cal_n = gains.iter().product::<f64>() / l.powi(n as i32);
        assert!((c.cal_n - cal_n).abs() <= 1e-15 * cal_n.max(1.0));
        let x = recursion_fixed_point(&gains, l);
        let tol = 1e-12;
        for i in 0..n - 1 {
            assert!(
                (c.c[i] - x[i]).abs() <= tol * x[i],
                "case {case}: C_{} {} vs {}",
                i + 1,
                c.c[i],
                x[i]
            );
        }
        // the printed M_N carries an extra calN (DESIGN.md §5): C_N = X_N + calN / (1 - calN)
        let cn = x[n - 1] + cal_n / (1.0 - cal_n);
        assert!((c.c[n - 1] - cn).abs() <= tol * cn, "case {case}: C_N");
        for i in 0..n {
            let ct = 1.0 + gains[i] / l * c.c[(i + n - 1) % n];
            assert!((c.c_tilde[i] - ct).abs() <= tol * ct);
        }
        let mut h = pair_coefficients(&gains, l);
        // as with M_N, the printed H_{i,N} sums m = 1..j = N, one term beyond the N - 1 steps
        // of the recursion: calN |k_{i-N} - k_0| / l = calN |k_i - k_N| / l
        for (i, row) in h.iter_mut().enumerate() {
            row[n - 1] += cal_n * (gains[i] - gains[n - 1]).abs() / l;
        }
        for i in 0..n {
            for j in 0..n {
                assert!(
                    (c.h[i][j] - h[i][j]).abs() <= tol * h[i][j].max(1e-300),
                    "case {case}: H_{}{} {} vs {}",
                    i + 1,
                    j + 1,
                    c.h[i][j],
                    h[i][j]
                );
                let ht = gains[j] * h[(i + n - 1) % n][(j + n - 1) % n] / (l * (1.0 - cal_n))
                    + (gains[i] - gains[j]).abs() / l;
                assert!((c.h_tilde[i][j] - ht).abs() <= tol * ht.max(1e-300));
            }
        }
    }
}

fn pdesync(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pdesync"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn printed_table_matches_the_snapshot() {
    let out = pdesync(&["constants", "--gains", "0.1,0.2,0.3,0.4,0.5", "--l", "1"]);
    assert!(out.status.success());
    let expect = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/snapshots/constants_paper.txt"
    ))
    .unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), expect);
}

#[test]
fn json_has_the_documented_keys() {
    let out = pdesync(&["constants", "--gains", "0.1,0.2,0.3,0.4,0.5", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["calN", "M", "C", "C_tilde", "H", "H_tilde"] {
        assert!(v.get(key).is_some(), "{key}");
    }
    assert_eq!(v["C_tilde"].as_array().unwrap().len(), 5);
    assert_eq!(v["H_tilde"][4].as_array().unwrap().len(), 5);
}

#[test]
fn bad_gains_are_refused() {
    for args in [
        &["constants", "--gains", "0.1,1.2", "--l", "1"][..],
        &["constants", "--gains", "0.5"][..],
        &["constants", "--gains", "0.1,nan"][..],
        &["constants", "--gains", "0.1,0.2", "--l", "0"][..],
        &["constants"][..],
    ] {
        let out = pdesync(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("error"), "{args:?}: {stderr}");
    }
}

/// ln(k / l) summed with Neumaier's compensation, for the log-space reference.
fn log_sum(terms: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut c) = (0.0f64, 0.0f64);
    for x in terms {
        let t = s + x;
        c += if s.abs() >= x.abs() {
            (s - t) + x
        } else {
            (x - t) + s
        };
        s = t;
    }
    s + c
}

/// The printed H_{i,j} (0-based) straight from its definition, each term exp(ln ρ(j, m) +
/// ln a): Σ_{m=0}^{N-1} ρ(j, m) |k_{i-m} - k_{j-m}| / l, plus 𝒩 |k_i - k_N| / l for j = N.
fn h_log_space(gains: &[f64], l: f64, i: usize, j: usize) -> f64 {
    let n = gains.len();
    let lr: Vec<f64> = gains.iter().map(|k| (k / l).ln()).collect();
    let at = |p: usize, m: usize| (p + n * 2 - m % n) % n;
    let last = if j == n - 1 { n } else { n - 1 };
    let mut log_rho = 0.0;
    let mut terms = Vec::new();
    for m in 0..=last {
        let a = (gains[at(i, m)] - gains[at(j, m)]).abs() / l;
        if a > 0.0 {
            terms.push((log_rho + a.ln()).exp());
        }
        log_rho += lr[at(j, m)];
    }
    terms.sort_by(f64::total_cmp);
    terms.iter().sum()
}

#[test]
fn large_n_constants_are_finite_and_agree_with_log_space() {
    // N = 2000: prod k_i and l^N leave f64's range (the O(N^4) formulas gave 0/0 or inf/inf
    // for l != 1); ∏ k_i / l^N is representable for gains near l and underflows for small ones.
    let n = 2000;
    let mut rng = TestRng(2000);
    for (what, lo, hi) in [("near l", 0.998, 0.9995), ("small", 0.001, 0.01)] {
        for l in [1.0, 3.0, 0.25] {
            let gains: Vec<f64> = (0..n).map(|_| rng.range(lo, hi) * l).collect();
            let c = Constants::new(&gains, l, GainRange::Proven).unwrap();
            let lr: Vec<f64> = gains.iter().map(|k| (k / l).ln()).collect();
            let cal_n = log_sum(lr.iter().copied()).exp();
            // both sides round N times (log sums, sorted term sums; recursion): measured below 1e-13
            let tol = 1e-12;
            let rel = |got: f64, want: f64| (got - want).abs() <= tol * want.abs();
            assert!(c.cal_n.is_finite() && c.cal_n >= 0.0);
            assert!(
                rel(c.cal_n, cal_n),
                "{what} l {l}: calN {} vs {cal_n}",
                c.cal_n
            );
            if what == "near l" {
                assert!(c.cal_n > 0.05 && c.cal_n < 0.2, "{}", c.cal_n);
            } else {
                assert_eq!(c.cal_n, 0.0, "exp(-1e4) is below f64's range");
            }
            for i in 0..n {
                // M_i = Σ_{m=0}^{N-1} ρ(i, m) (+ 𝒩 for i = N), ρ(i, m) = exp(Σ_{r<m} ln(k_{i-r}/l))
                let last = if i == n - 1 { n } else { n - 1 };
                let mut log_rho = 0.0;
                let mut terms = Vec::with_capacity(n + 1);
                for m in 0..=last {
                    terms.push(f64::exp(log_rho));
                    log_rho += lr[(i + n - m % n) % n];
                }
                terms.sort_by(f64::total_cmp);
                let m: f64 = terms.iter().sum();
                assert!(
                    c.m[i].is_finite() && rel(c.m[i], m),
                    "{what} l {l}: M_{} {} vs {m}",
                    i + 1,
                    c.m[i]
                );
                let ci = m / (1.0 - cal_n);
                assert!(rel(c.c[i], ci), "{what} l {l}: C_{}", i + 1);
                assert!(c.c_tilde[i].is_finite() && c.c_tilde[i] >= 1.0);
            }
            for i in 0..n {
                let ct = 1.0 + gains[i] / l * c.c[(i + n - 1) % n];
                assert!(rel(c.c_tilde[i], ct), "{what} l {l}: C~_{}", i + 1);
            }
            assert!(
                c.h.iter()
                    .flatten()
                    .chain(c.h_tilde.iter().flatten())
                    .all(|v| v.is_finite() && *v >= 0.0)
            );
            for j in [0, 1, n / 2, n - 1] {
                for i in (0..n)
                    .step_by(97)
                    .chain([j, (j + 1) % n, (j + n - 1) % n, n - 1])
                {
                    let h = h_log_space(&gains, l, i, j);
                    if i == j {
                        assert_eq!(c.h[i][j], 0.0);
                    } else {
                        assert!(
                            rel(c.h[i][j], h),
                            "{what} l {l}: H_{},{} {} vs {h}",
                            i + 1,
                            j + 1,
                            c.h[i][j]
                        );
                    }
                    let (ip, jp) = ((i + 1) % n, (j + 1) % n);
                    let ht =
                        gains[jp] * h / (l * (1.0 - cal_n)) + (gains[ip] - gains[jp]).abs() / l;
                    assert!(
                        rel(c.h_tilde[ip][jp], ht),
                        "{what} l {l}: H~_{},{}",
                        ip + 1,
                        jp + 1
                    );
                }
            }
        }
    }
}
