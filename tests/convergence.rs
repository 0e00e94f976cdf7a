//! (a) The exact eigenmode solutions of DESIGN.md §4 converge at first order in dt and second
//! order in h. Orders are measured from three refinements and asserted within ±0.2.
//!
//! Closed loop: with zero inputs, u_i(x,0) = u_ref(x,0) = sin(mu x), v_i = u_i and qh_i = 0,
//! the observer sees w = u - v = 0, so qh stays 0, U0 = 0 and U1 = k(u_{i-1}(1) - u_ref(1)) = 0:
//! every agent follows u = e^{-(alpha mu^2 + lambda) t} sin(mu x), mu cos mu + l sin mu = 0.
//! Observer: with w = 0 and qh(x,0) = cos(nu x), nu tan nu = l, qh = e^{-(alpha nu^2 + lambda) t}
//! cos(nu x) solves the Neumann-Robin problem, whatever the plants do.

mod common;

use common::*;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::signals::Signal;
use pdesync::{Batch, Grid, Precision};

const ALPHA: f64 = 1.0;
const LAMBDA: f64 = 1.0;
const L: f64 = 1.0;
const T: f64 = 0.5;

fn mu() -> f64 {
    // first positive root of mu cos mu + l sin mu = 0, in (pi/2, pi)
    let mu = newton(
        |m| m * m.cos() + L * m.sin(),
        |m| m.cos() - m * m.sin() + L * m.cos(),
        2.0,
    );
    assert!(
        (mu - 2.0287578381).abs() < 1e-9,
        "DESIGN.md's root for l = 1: {mu}"
    );
    mu
}

fn nu() -> f64 {
    newton(|v| v * v.tan() - L, |v| v.tan() + v / v.cos().powi(2), 0.8)
}

/// Max-norm errors at T of (u_1 against the plant eigenmode, qh_1 against the observer mode).
fn errors(m: usize, dt: f64) -> (f64, f64) {
    let (mu, nu) = (mu(), nu());
    let n = 3;
    // run 1: the synchronised plant mode
    let mode = sine(1.0, mu, 0.0);
    let sc = zero_input_scenario(
        n,
        (ALPHA, LAMBDA, L),
        mode.clone(),
        mode.clone(),
        Signal::zero(),
        mode,
    );
    let inst = unit_instance(&sc);
    let grid = Grid::new(m, dt, T).unwrap();
    let batch = Batch::new(sc, grid, vec![inst.clone()])
        .unwrap()
        .with_trace(vec![0], T, true)
        .unwrap();
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let last = res.traces[0].fields.last().unwrap();
    assert!((last.t - T).abs() < 1e-12);
    let decay_u = (-(ALPHA * mu * mu + LAMBDA) * T).exp();
    // field layout: u_ref, u_1, ..., each M+1 values
    let u1 = &last.fields[(m + 1)..2 * (m + 1)];
    let eu = (0..=m)
        .map(|j| (u1[j] - decay_u * (mu * grid.x(j)).sin()).abs())
        .fold(0.0, f64::max);

    // run 2: the observer mode, with w = 0
    let zero = Signal::zero();
    let sc = zero_input_scenario(
        n,
        (ALPHA, LAMBDA, L),
        zero.clone(),
        zero.clone(),
        sine(1.0, nu, std::f64::consts::FRAC_PI_2),
        zero,
    );
    let batch = Batch::new(sc, grid, vec![inst])
        .unwrap()
        .with_trace(vec![0], T, true)
        .unwrap();
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let last = res.traces[0].fields.last().unwrap();
    let decay_q = (-(ALPHA * nu * nu + LAMBDA) * T).exp();
    let qh1 = &last.fields[(2 * n + 1) * (m + 1)..(2 * n + 2) * (m + 1)];
    let eq = (0..=m)
        .map(|j| (qh1[j] - decay_q * (nu * grid.x(j)).cos()).abs())
        .fold(0.0, f64::max);
    (eu, eq)
}

fn orders(e: &[f64]) -> Vec<f64> {
    e.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

#[test]
fn first_order_in_time() {
    // M = 400: the spatial error (~1e-6 relative) is far below the temporal one (~1e-2).
    let runs: Vec<(f64, f64)> = [0.02, 0.01, 0.005]
        .iter()
        .map(|&dt| errors(400, dt))
        .collect();
    let (eu, eq): (Vec<f64>, Vec<f64>) = runs.into_iter().unzip();
    for (name, e) in [("plant", eu), ("observer", eq)] {
        eprintln!("{name}: errors {e:?} orders {:?}", orders(&e));
        for p in orders(&e) {
            assert!(
                (p - 1.0).abs() <= 0.2,
                "{name}: order in dt {p} (errors {e:?})"
            );
        }
    }
}

#[test]
fn second_order_in_space() {
    // dt = 2e-6: the temporal error (~1e-5 relative) is far below the spatial one at M = 32.
    let runs: Vec<(f64, f64)> = [8, 16, 32].iter().map(|&m| errors(m, 2e-6)).collect();
    let (eu, eq): (Vec<f64>, Vec<f64>) = runs.into_iter().unzip();
    for (name, e) in [("plant", eu), ("observer", eq)] {
        eprintln!("{name}: errors {e:?} orders {:?}", orders(&e));
        for p in orders(&e) {
            assert!(
                (p - 2.0).abs() <= 0.2,
                "{name}: order in h {p} (errors {e:?})"
            );
        }
    }
}
