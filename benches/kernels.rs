//! Micro-benchmarks: one factored tridiagonal solve, and whole batches over a few steps.
//! `cargo bench` runs them; `pdesync bench` is the throughput figure recorded in
//! docs/benchmarks-log.md.

use pdesync::backend::cpu::run as cpu_run;
use pdesync::discretisation::{Grid, Operators};
use pdesync::model::PhaseShifts;
use pdesync::{Amplitudes, Batch, Instance, Precision, Scenario};

fn main() {
    divan::main();
}

#[divan::bench(args = [100, 200, 400])]
fn thomas_dirichlet_robin(bencher: divan::Bencher, m: usize) {
    let grid = Grid::new(m, 1e-3, 1.0).unwrap();
    let ops = Operators::new(1.0, 5.0, 1.0, &grid);
    let rhs: Vec<f64> = (0..=m).map(|j| (j as f64 * 0.1).sin()).collect();
    bencher.bench(|| ops.dr_solve(divan::black_box(&rhs), 1.0, 0.5));
}

#[divan::bench(args = [100, 200, 400])]
fn thomas_neumann_robin(bencher: divan::Bencher, m: usize) {
    let grid = Grid::new(m, 1e-3, 1.0).unwrap();
    let ops = Operators::new(1.0, 5.0, 1.0, &grid);
    let rhs: Vec<f64> = (0..=m).map(|j| (j as f64 * 0.1).sin()).collect();
    bencher.bench(|| ops.nr_solve(divan::black_box(&rhs), 0.3));
}

/// B paper instances (all disturbances on) over 20 steps at M = 100.
fn paper_batch(b: usize) -> Batch {
    let sc = Scenario::paper(5).unwrap();
    let inst = Instance {
        gains: sc.gains.clone(),
        amplitudes: Amplitudes {
            D0: 1.0,
            D1: 1.0,
            A: 2.0,
            A0: 3.0,
            A1: 3.0,
        },
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    Batch::new(sc, Grid::new(100, 1e-3, 0.02).unwrap(), vec![inst; b]).unwrap()
}

#[divan::bench(args = [16, 256, 4096], sample_count = 10)]
fn batch_20_steps_f32(bencher: divan::Bencher, b: usize) {
    let batch = paper_batch(b);
    bencher
        .counter(divan::counter::ItemsCount::new(
            batch.node_updates_per_step() * 20,
        ))
        .bench(|| cpu_run(&batch, Precision::F32, None).unwrap());
}

#[divan::bench(args = [8, 256, 4096], sample_count = 10)]
fn batch_20_steps_f64(bencher: divan::Bencher, b: usize) {
    let batch = paper_batch(b);
    bencher
        .counter(divan::counter::ItemsCount::new(
            batch.node_updates_per_step() * 20,
        ))
        .bench(|| cpu_run(&batch, Precision::F64, None).unwrap());
}
