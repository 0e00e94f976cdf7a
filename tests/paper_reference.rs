//! (b) The paper's scenario with D0 = D1 = 1, A = A0 = A1 = 0 against DESIGN.md §4, whose
//! values come from an independent method-of-lines solution on the same spatial grid.
//!
//! Tolerances:
//! - errors (est, track, sync at t = 10): the reference prints 3 significant digits, so it is
//!   known to half a unit of its last digit (5e-7 here). Backward Euler adds almost nothing to
//!   these errors (halving dt moves them by < 1e-8, measured), so we allow 5e-7 + 1e-7.
//! - J at t = 5 and 10: backward Euler's O(dt) error dominates (DESIGN.md: about 1.5e-3 at
//!   dt = 1e-3), so J(dt = 1e-3) must be within 1.5e-3, and the error must be first order:
//!   the Richardson extrapolation 2 J(dt/2) - J(dt) must land within 5e-5 of the reference
//!   (the O(dt^2) remainder, about 2e-5 from a dt, dt/2, dt/4 sequence, plus 5e-6 rounding).

mod common;

use common::{at, paper_batch};
use pdesync::backend::cpu::run as cpu_run;
use pdesync::{Amplitudes, Precision};

struct Reference {
    m: usize,
    est: f64,
    track: f64,
    sync: f64,
    j10: f64,
    j5: f64,
}

const REFERENCES: [Reference; 2] = [
    Reference {
        m: 100,
        est: 4.94e-4,
        track: 4.94e-4,
        sync: 4.18e-4,
        j10: 5.51844,
        j5: 4.90850,
    },
    Reference {
        m: 200,
        est: 1.24e-4,
        track: 1.24e-4,
        sync: 1.05e-4,
        j10: 5.51956,
        j5: 4.90959,
    },
];

const ERROR_TOL: f64 = 5e-7 + 1e-7;

fn check(reference: &Reference) {
    let run = |dt: f64| {
        let batch = paper_batch(Amplitudes::default(), reference.m, dt, 10.0, 0.5);
        cpu_run(&batch, Precision::F64, None).unwrap()
    };
    let coarse = run(1e-3);
    let fine = run(5e-4);
    let (c10, c5) = (at(&coarse, 10.0), at(&coarse, 5.0));
    let (f10, f5) = (at(&fine, 10.0), at(&fine, 5.0));
    let m = reference.m;
    for (name, got, want) in [
        ("max est", c10.est_max(), reference.est),
        ("max track", c10.track_max(), reference.track),
        ("sync", c10.sync, reference.sync),
    ] {
        assert!(
            (got - want).abs() <= ERROR_TOL,
            "M = {m}: {name}(10) = {got:e}, reference {want:e}"
        );
    }
    for (name, c, f, want) in [
        ("J(10)", c10.j, f10.j, reference.j10),
        ("J(5)", c5.j, f5.j, reference.j5),
    ] {
        assert!(
            (c - want).abs() <= 1.5e-3,
            "M = {m}: {name} = {c}, reference {want}"
        );
        let extrapolated = 2.0 * f - c;
        assert!(
            (extrapolated - want).abs() <= 5e-5,
            "M = {m}: {name} extrapolated {extrapolated}, reference {want} (dt: {c}, dt/2: {f})"
        );
    }
}

#[test]
fn matches_design_reference_at_m100() {
    check(&REFERENCES[0]);
}

#[test]
fn matches_design_reference_at_m200() {
    check(&REFERENCES[1]);
}

#[test]
fn last_snapshot_and_sups_agree_with_the_trace() {
    let batch = paper_batch(Amplitudes::default(), 50, 1e-3, 2.0, 1e-3);
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let m = &res.metrics[0];
    let samples = &res.traces[0].samples;
    assert_eq!(samples.len(), 2001);
    assert_eq!(&m.last, samples.last().unwrap());
    // sup over [0, T] and over [t_settle = 1, T] recomputed from the every-step trace
    let sup = |from: f64, f: &dyn Fn(&pdesync::metrics::Snapshot) -> f64| {
        samples
            .iter()
            .filter(|s| s.t >= from - 1e-12)
            .map(f)
            .fold(0.0, f64::max)
    };
    assert_eq!(m.sup.sync, sup(0.0, &|s| s.sync));
    assert_eq!(m.sup.j, sup(0.0, &|s| s.j));
    assert_eq!(m.settled.sync, sup(1.0, &|s| s.sync));
    for i in 0..5 {
        assert_eq!(m.sup.track[i], sup(0.0, &|s| s.track[i]));
        assert_eq!(m.settled.est[i], sup(1.0, &|s| s.est[i]));
        assert_eq!(m.inputs.q[i], sup(0.0, &|s| s.inputs.q[i]));
    }
    // at t = 0 the metrics use the initial data as given: est_i(0) = |q_i(0) - qh_i(x=0, 0)|
    let q0 = [0.0, 0.5, 0.0, 1.0, 0.5 * 1f64.sin()];
    for i in 0..5 {
        assert!((samples[0].est[i] - q0[i]).abs() < 1e-15);
    }
}
