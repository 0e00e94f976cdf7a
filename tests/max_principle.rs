//! (c) The discrete maximum principle. The operators are M-matrices, so with zero inputs:
//! - ||u_ref|| and ||w_i|| = ||u_i - v_i|| (Dirichlet 0, homogeneous Robin) never grow;
//! - with w_i = qh_i = 0 initially the observer stays at rest and the tracking errors satisfy
//!   a Robin condition fed by k_i < l times a neighbour's boundary value, so
//!   max_i ||u_i - u_ref|| never grows either.
//! Checked at every step on random initial data. The tolerance 1e-12 relative is rounding
//! (a few ulps of the norms), far below any real growth.

mod common;

use common::*;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::signals::{Signal, Term};
use pdesync::{Batch, Grid, Precision};

fn random_profile(rng: &mut TestRng) -> Signal {
    let mut terms = Vec::new();
    for _ in 0..3 {
        let (a, kappa, phase) = (
            rng.range(-3.0, 3.0),
            rng.range(0.0, 12.0),
            rng.range(0.0, 6.3),
        );
        terms.push(Term::wave(a, kappa, 0.0, phase));
    }
    terms.push(Term::constant(rng.range(-1.0, 1.0)));
    Signal::new(terms)
}

fn assert_non_increasing(name: &str, values: &[f64]) {
    for (k, w) in values.windows(2).enumerate() {
        assert!(
            w[1] <= w[0] * (1.0 + 1e-12) + 1e-300,
            "{name} grew at step {}: {} -> {}",
            k + 1,
            w[0],
            w[1]
        );
    }
}

#[test]
fn zero_inputs_never_grow_the_max_norms() {
    let mut rng = TestRng(7);
    for case in 0..6 {
        let n = 2 + case % 4;
        let l = rng.range(0.3, 3.0);
        let params = (rng.range(0.1, 2.0), rng.range(0.01, 5.0), l);
        let mut sc = zero_input_scenario(
            n,
            params,
            Signal::zero(),
            Signal::zero(),
            Signal::zero(),
            random_profile(&mut rng),
        );
        // different random data per agent
        sc.initial.u = (0..n).map(|_| random_profile(&mut rng)).collect();
        sc.initial.v = (0..n).map(|_| random_profile(&mut rng)).collect();
        sc.initial.qh = (0..n).map(|_| random_profile(&mut rng)).collect();
        sc.gains = (0..n).map(|_| rng.range(0.01, 0.99) * l).collect();
        let inst = unit_instance(&sc);
        let m = [7, 20, 50][case % 3];
        let dt = [1e-3, 1e-2, 1e-4][case % 3];
        let grid = Grid::new(m, dt, 200.0 * dt).unwrap();
        let batch = Batch::new(sc.clone(), grid, vec![inst.clone()])
            .unwrap()
            .with_trace(vec![0], dt, true)
            .unwrap();
        let res = cpu_run(&batch, Precision::F64, None).unwrap();
        let tr = &res.traces[0];
        let uref: Vec<f64> = tr.samples.iter().map(|s| s.norm_uref).collect();
        assert!(
            uref[uref.len() - 1] < uref[0],
            "case {case}: the reference decays"
        );
        assert_non_increasing("||u_ref||", &uref);
        for i in 0..n {
            // ||w_i|| from the field profiles: u_i - v_i
            let w: Vec<f64> = tr
                .fields
                .iter()
                .map(|f| {
                    let u = &f.fields[(1 + i) * (m + 1)..(2 + i) * (m + 1)];
                    let v = &f.fields[(1 + n + i) * (m + 1)..(2 + n + i) * (m + 1)];
                    u.iter()
                        .zip(v)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max)
                })
                .collect();
            assert_non_increasing(&format!("case {case}: ||w_{}||", i + 1), &w[1..]);
        }

        // observer at rest: v = u and qh = 0 initially
        let mut rest = sc.clone();
        rest.initial.v = rest.initial.u.clone();
        rest.initial.qh = vec![Signal::zero(); n];
        let batch = Batch::new(rest, grid, vec![inst])
            .unwrap()
            .with_trace(vec![0], dt, false)
            .unwrap();
        let res = cpu_run(&batch, Precision::F64, None).unwrap();
        let track: Vec<f64> = res.traces[0]
            .samples
            .iter()
            .map(|s| s.track_max())
            .collect();
        // from step 1 on: at t = 0 the given data need not satisfy the boundary conditions
        assert_non_increasing(&format!("case {case}: max_i track_i"), &track[1..]);
        assert!(track[track.len() - 1] > 0.0 && track[track.len() - 1] < track[1]);
        assert!(
            res.traces[0]
                .samples
                .iter()
                .all(|s| s.norm_qh.iter().all(|&q| q == 0.0))
        );
    }
}
