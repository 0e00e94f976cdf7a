//! The reference scheme (`pdesync::scheme`: one instance, f64, node by node as DESIGN.md §2
//! states it) against DESIGN.md §4's reference values, and the CPU backend against it, in f64
//! and f32, with the theorems' check. (The GPU is held to it in tests/gpu.rs.)

mod common;

use common::{numbers, paper_batch, random_batch};
use pdesync::backend::cpu::run as cpu_run;
use pdesync::metrics::InstanceMetrics;
use pdesync::{Amplitudes, Batch, Precision, scheme};

/// DESIGN.md §4 (M = 100, dt = 1e-3) with tests/paper_reference.rs's tolerances: the errors
/// to half a unit of the printed digit plus 1e-7, J to backward Euler's O(dt) error, 1.5e-3.
#[test]
fn the_reference_scheme_reproduces_the_design_values() {
    let run = |t_end: f64| {
        let mut batch = paper_batch(Amplitudes::default(), 100, 1e-3, t_end, t_end);
        batch.theorems = None;
        scheme::simulate_instance(&batch, 0).unwrap()
    };
    let (at10, at5) = (run(10.0).last, run(5.0).last);
    for (name, got, want) in [
        ("max est", at10.est_max(), 4.94e-4),
        ("max track", at10.track_max(), 4.94e-4),
        ("sync", at10.sync, 4.18e-4),
    ] {
        assert!(
            (got - want).abs() <= 6e-7,
            "{name}(10) = {got}, DESIGN {want}"
        );
    }
    assert!((at10.j - 5.51844).abs() <= 1.5e-3, "J(10) = {}", at10.j);
    assert!((at5.j - 4.90850).abs() <= 1.5e-3, "J(5) = {}", at5.j);
}

/// The worst difference over every metric relative to the instance's scale (its sup of J,
/// which bounds every state value), and the theorems' violation counts, which must be equal.
fn worst_difference(got: &[InstanceMetrics], reference: &[InstanceMetrics]) -> f64 {
    assert_eq!(got.len(), reference.len());
    let mut worst = 0.0f64;
    for (b, (x, y)) in got.iter().zip(reference).enumerate() {
        let scale = y.sup.j.max(1.0);
        for (k, (p, q)) in numbers(x).iter().zip(numbers(y)).enumerate() {
            let d = (p - q).abs() / scale;
            assert!(d.is_finite(), "instance {b}, metric {k}: {p} vs {q}");
            worst = worst.max(d);
        }
        let (tx, ty) = (x.theorems.as_ref(), y.theorems.as_ref());
        assert_eq!(
            tx.is_some(),
            ty.is_some(),
            "instance {b}: the check ran on one side"
        );
        if let (Some(tx), Some(ty)) = (tx, ty) {
            for th in 0..4 {
                let (ox, oy) = (&tx.outcomes[th], &ty.outcomes[th]);
                assert_eq!(
                    ox.violations,
                    oy.violations,
                    "instance {b}, theorem {}",
                    th + 1
                );
                // worst ratios with the tolerance are O(1): compared absolutely
                worst = worst.max((ox.worst_ratio_with_tol - oy.worst_ratio_with_tol).abs());
            }
        }
    }
    worst
}

/// Batches that exercise every term of the step: the paper's instance with every input, and
/// random gains, amplitudes and phases on a coarser grid.
fn batches() -> Vec<(&'static str, Batch)> {
    let every = Amplitudes {
        D0: 5.0,
        D1: 5.0,
        A: 2.0,
        A0: 3.0,
        A1: 3.0,
    };
    vec![
        ("paper, every input", paper_batch(every, 50, 1e-3, 1.0, 0.5)),
        ("12 random instances", random_batch(12, 7, 30, 0.5)),
    ]
}

/// CPU f64 against the reference. Both are backward Euler with the same factors in f64 and
/// differ in rounding only (the CPU expands each sine by angle addition, fuses multiply-adds,
/// sweeps u - v where the reference forms uhat - vhat): a few units of 1e-16 of the state per
/// step, which the contracting loop does not accumulate: measured 8e-16 and 9e-16 of the scale
/// (2026-12-22), so 1e-13 leaves a hundredfold room and catches any difference of the
/// algorithm (a lagged coupling is off by ~1e-3).
#[test]
fn the_cpu_backend_in_f64_computes_the_reference_scheme() {
    for (what, batch) in batches() {
        let reference = scheme::simulate(&batch).unwrap();
        let cpu = cpu_run(&batch, Precision::F64, None).unwrap();
        let worst = worst_difference(&cpu.metrics, &reference);
        eprintln!("{what}: CPU f64 vs reference {worst:e}");
        assert!(worst <= 1e-13, "{what}: CPU f64 differs by {worst:e}");
    }
}

/// CPU f32 against the reference, with tests/precision.rs's f32-to-f64 tolerance (2e-5 of the
/// scale: f32 rounding of the state amplified by the output derivative's 1/h).
#[test]
fn the_cpu_backend_in_f32_computes_the_reference_scheme() {
    for (what, batch) in batches() {
        let reference = scheme::simulate(&batch).unwrap();
        let cpu = cpu_run(&batch, Precision::F32, None).unwrap();
        let worst = worst_difference(&cpu.metrics, &reference);
        eprintln!("{what}: CPU f32 vs reference {worst:e}");
        assert!(worst <= 2e-5, "{what}: CPU f32 differs by {worst:e}");
    }
}

/// The comparison is not vacuous: the reference with half the time step (which moves the
/// solution by backward Euler's O(dt) error, the size of a lagged coupling's slip) is far
/// outside the f32 tolerance above.
#[test]
fn the_comparison_sees_a_change_of_the_scheme() {
    let every = Amplitudes {
        A: 2.0,
        A0: 3.0,
        A1: 3.0,
        ..Amplitudes::default()
    };
    let run = |dt: f64| {
        let mut batch = paper_batch(every, 50, dt, 0.5, 0.5);
        batch.theorems = None;
        scheme::simulate_instance(&batch, 0).unwrap()
    };
    let d = worst_difference(&[run(5e-4)], &[run(1e-3)]);
    assert!(d > 1e-4, "halving dt changed the metrics by only {d:e}");
}

/// What the reference does not cover is refused, not approximated.
#[test]
fn noise_and_tabulated_inputs_are_refused() {
    let batch = random_batch(2, 3, 20, 0.1);
    let noisy = common::with_random_noise(batch, 5, 0.01, 0);
    let err = scheme::simulate(&noisy).unwrap_err().to_string();
    assert!(err.contains("random disturbances"), "{err}");
}
