//! The step's stages timed one by one (`crate::probes::kernel_stages`, for
//! `benches/stages.rs`): perf cannot tell the inlined stages apart.

use super::*;
use crate::discretisation::Grid;
use crate::model::Scenario;
use std::time::Instant;

/// The stages in the order of a step.
pub(crate) const STAGES: [&str; 7] = [
    "signals", "forward", "backward", "observer", "controls", "combine", "absorb",
];

/// ns per instance-step of each stage at the paper's size (N = 5, M = 100, 400 steps) with
/// A = 2, A0 = A1 = 3, one wide chunk (64 f32 lanes; 32 f64 lanes on the AVX-512 path, 16 on
/// AVX2: `backend::cpu::wide_lanes_on`) on this thread, in the kernel's instruction set
/// (`backend::cpu`'s AVX-512 path where the processor has it and `avx2` is false, else AVX2).
pub(crate) fn stages(precision: crate::Precision, avx2: bool) -> Result<[f64; 7]> {
    if !std::arch::is_x86_feature_detected!("avx2") {
        return Err(Error::Input(
            "the stage probe runs the kernel's AVX2 or AVX-512 path; this processor has neither"
                .into(),
        ));
    }
    let batch = paper_batch(64)?;
    let avx512 = crate::backend::cpu::isa() == "avx512" && !avx2;
    // SAFETY: each path runs only where the processor has its features (checked above)
    Ok(unsafe {
        match (precision, avx512) {
            (crate::Precision::F32, true) => stages_avx512::<f32, 64>(&batch),
            (crate::Precision::F32, false) => stages_avx2::<f32, 64>(&batch),
            (crate::Precision::F64, true) => stages_avx512::<f64, 32>(&batch),
            (crate::Precision::F64, false) => stages_avx2::<f64, 16>(&batch),
        }
    })
}

fn paper_batch(lanes: usize) -> Result<Batch> {
    let sc = Scenario::paper(5)?;
    let amplitudes = crate::model::Amplitudes {
        A: 2.0,
        A0: 3.0,
        A1: 3.0,
        ..Default::default()
    };
    let instances = (0..lanes)
        .map(|_| crate::model::Instance {
            gains: sc.gains.clone(),
            amplitudes,
            phases: Default::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect();
    Batch::new(sc, Grid::new(100, 1e-3, 0.4)?, instances)
}

#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn stages_avx512<R: Real, const L: usize>(batch: &Batch) -> [f64; 7] {
    stages_body::<R, L, { simd::AVX512 }>(batch)
}

#[target_feature(enable = "avx2,fma")]
fn stages_avx2<R: Real, const L: usize>(batch: &Batch) -> [f64; 7] {
    stages_body::<R, L, { simd::AVX2 }>(batch)
}

#[inline(always)]
fn stages_body<R: Real, const L: usize, const ISA: u8>(batch: &Batch) -> [f64; 7] {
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
        chunk.forward_dirichlet_robin::<ISA>();
        tick(1);
        chunk.backward_dirichlet_robin();
        tick(2);
        chunk.observer::<ISA>();
        tick(3);
        chunk.controls();
        tick(4);
        chunk.combine_and_observe::<ISA>(true);
        tick(5);
        chunk.absorb(true);
        tick(6);
    }
    ns.map(|x| x / (batch.grid.steps * L) as f64)
}
