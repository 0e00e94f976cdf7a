use super::*;
use crate::discretisation::Grid;
use crate::model::Scenario;
use std::time::Instant;

const STAGES: [&str; 7] = [
    "signals", "forward", "backward", "observer", "controls", "combine", "absorb",
];

/// The step's stages timed one by one, ns per instance-step each, in the kernel's
/// instruction set (`backend::cpu`'s AVX-512 path where the processor has it, else AVX2);
/// `NODES` times the node-by-node combination (the reference) instead of the lane blocks.
fn stages<R: Real, const L: usize, const NODES: bool>(batch: &Batch) -> [f64; 7] {
    // SAFETY: each path runs only where the processor has its features
    let avx2 = std::env::var("PDESYNC_STAGES_ISA").is_ok_and(|v| v == "avx2");
    unsafe {
        if crate::backend::cpu::isa() == "avx512" && !avx2 {
            stages_avx512::<R, L, NODES>(batch)
        } else {
            stages_avx2::<R, L, NODES>(batch)
        }
    }
}

#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn stages_avx512<R: Real, const L: usize, const NODES: bool>(batch: &Batch) -> [f64; 7] {
    stages_body::<R, L, NODES, true>(batch)
}

#[target_feature(enable = "avx2,fma")]
fn stages_avx2<R: Real, const L: usize, const NODES: bool>(batch: &Batch) -> [f64; 7] {
    stages_body::<R, L, NODES, false>(batch)
}

#[inline(always)]
fn stages_body<R: Real, const L: usize, const NODES: bool, const DQ: bool>(
    batch: &Batch,
) -> [f64; 7] {
    let sh = Shared::<R>::new(batch);
    let mut chunk = Chunk::<R, L>::new(&sh, batch, 0, L);
    chunk.eval_signals(0.0, 0);
    let mut ns = [0.0; 7];
    for step in 1..=batch.grid.steps {
        let mut lap = Instant::now();
        let mut tick = |k: usize| {
            let now = Instant::now();
            ns[k] += (now - lap).as_nanos() as f64;
            lap = now;
        };
        chunk.eval_signals(step as f64 * sh.t0_dt, step);
        tick(0);
        chunk.forward_dirichlet_robin::<DQ>();
        tick(1);
        chunk.backward_dirichlet_robin();
        tick(2);
        chunk.observer();
        tick(3);
        chunk.controls();
        tick(4);
        if NODES {
            reference::combine_and_observe_nodes(&mut chunk, true);
        } else {
            chunk.combine_and_observe::<DQ>(true);
        }
        tick(5);
        chunk.absorb(true);
        tick(6);
    }
    ns.map(|x| x / (batch.grid.steps * L) as f64)
}

/// Not a test: `cargo test --release --lib kernel_stages_speed -- --ignored --nocapture`
/// (`PDESYNC_STAGES_ISA=avx2` times the AVX2 path on a processor with AVX-512;
/// `PDESYNC_STAGES_REPS=8` prints each stage's minimum over 8 repetitions, default 3)
/// prints the cost of each stage of the step at the paper's size with A = 2, A0 = A1 = 3
/// (wide chunks, one thread; for profiling: perf cannot tell the inlined stages apart).
#[test]
#[ignore]
fn kernel_stages_speed() {
    assert!(std::arch::is_x86_feature_detected!("avx2"));
    let sc = Scenario::paper(5).unwrap();
    let amplitudes = crate::model::Amplitudes {
        A: 2.0,
        A0: 3.0,
        A1: 3.0,
        ..Default::default()
    };
    let instances = (0..64)
        .map(|_| crate::model::Instance {
            gains: sc.gains.clone(),
            amplitudes,
            phases: Default::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect();
    let grid = Grid::new(100, 1e-3, 0.4).unwrap();
    let batch = Batch::new(sc, grid, instances, None, false).unwrap();
    let reps: usize = std::env::var("PDESYNC_STAGES_REPS").map_or(3, |v| v.parse().unwrap());
    for _ in 0..3 {
        let mut runs = [[f64::INFINITY; 7]; 4];
        for _ in 0..reps {
            let now = [
                stages::<f32, 64, false>(&batch),
                stages::<f32, 64, true>(&batch),
                stages::<f64, 32, false>(&batch),
                stages::<f64, 32, true>(&batch),
            ];
            for (r, n) in runs.iter_mut().zip(now) {
                for (a, b) in r.iter_mut().zip(n) {
                    *a = a.min(b);
                }
            }
        }
        println!(
            "ns per instance-step: f32 (64 lanes) lane-block and node-walk combine, f64 (32 lanes) the same"
        );
        for (k, name) in STAGES.iter().enumerate() {
            let row = runs.map(|r| format!("{:8.1}", r[k])).join(" ");
            println!("{name:>9} {row}");
        }
        let total = runs
            .map(|r| format!("{:8.1}", r.iter().sum::<f64>()))
            .join(" ");
        println!("{:>9} {total}", "total");
    }
}
