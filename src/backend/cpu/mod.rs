//! CPU backend: rayon across chunks of L instances; each chunk runs the whole horizon with its
//! state in cache (for paper sizes about 100 KB in f32), so the run is compute-bound.
//!
//! The kernel is compiled three times: for AVX-512, for AVX2 and for the baseline target, and
//! the best one the processor supports is chosen at run time. All three do the same IEEE
//! operations in the same order (no fused multiply-add), so they give identical bits.

pub(crate) mod kernel;
mod lane_signals;

use super::shared::Shared;
use super::{Precision, Real};
use crate::batch::{Batch, BatchResult};
use crate::error::Result;
use kernel::{ChunkOutput, run_chunk};
use rayon::prelude::*;
use std::time::Instant;

/// Lanes (instances per chunk) for f32 and f64 in small batches: one 512-bit vector each.
pub const LANES_F32: usize = 16;
pub const LANES_F64: usize = 8;
/// Lanes of the wide chunks that batches with at least one wide chunk per worker thread use:
/// 256 bytes per field and node (four 512-bit or eight 256-bit vectors), so every recurrence
/// step along x has that many independent vector operations in flight. Measured on the 2-core
/// AVX2 host, B = 4096, A = 2, A0 = A1 = 3, interleaved: f32 1.31·10⁹ (16 lanes) → 1.65·10⁹
/// (64); f64 6.7·10⁸ (8 lanes) → 9.1·10⁸ (32). Lanes are independent, so the bits of an
/// instance do not depend on the chunk width (tests/precision.rs, tests/sweep.rs).
pub const WIDE_LANES_F32: usize = 64;
pub const WIDE_LANES_F64: usize = 32;

/// The largest state (Dirichlet-Robin and observer groups, 3N + 1 fields) of one wide chunk:
/// beyond it the narrow chunks are faster, because the chunks in flight (one per thread) no
/// longer share the cache. Measured on the 2-core AVX2 host (M = 100, A = 2, A0 = A1 = 3, check
/// on, B·N = 20 480, node-updates/s, narrow against wide; the chunks then also held f on the
/// grid, N more fields): N = 10 (0.8 MB wide) 2.10–2.19 vs 2.12–2.20·10⁹ in f32, 1.22–1.23 vs
/// 1.20–1.21·10⁹ in f64; N = 20 (1.6 MB) 2.16–2.19 vs 1.97–2.01 and 1.21–1.22 vs 1.09–1.10;
/// N = 50 (3.9 MB) 2.14 vs 1.50–1.55 and 1.12–1.21 vs 0.93–0.95. (Before the lane-block
/// kernel the narrow chunks were slower up to N = 50, and the limit was 4 MiB.)
pub const WIDE_CHUNK_MAX_BYTES: usize = 1 << 20;

/// The lanes a batch of `instances` runs with on `threads` worker threads, for instances of
/// `fields` fields (3N + 1) on `nodes` grid nodes (M + 1): wide chunks when every thread gets at
/// least one and a wide chunk's state fits [`WIDE_CHUNK_MAX_BYTES`], else one vector per chunk
/// (a single run does not pay for 31 duplicate lanes).
pub fn lanes_for(
    precision: Precision,
    instances: usize,
    threads: usize,
    fields: usize,
    nodes: usize,
) -> usize {
    let (narrow, wide, bytes) = match precision {
        Precision::F32 => (LANES_F32, WIDE_LANES_F32, 4),
        Precision::F64 => (LANES_F64, WIDE_LANES_F64, 8),
    };
    let wide_state = fields.saturating_mul(nodes).saturating_mul(wide * bytes);
    if instances >= wide * threads.max(1) && wide_state <= WIDE_CHUNK_MAX_BYTES {
        wide
    } else {
        narrow
    }
}

/// The instruction set the kernel will use on this processor.
pub fn isa() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return "avx2";
        }
    }
    "baseline"
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2")]
fn chunk_avx512<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L>(sh, batch, first, count)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L>(sh, batch, first, count)
}

fn chunk_baseline<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L>(sh, batch, first, count)
}

fn dispatch<R: Real, const L: usize>(
    isa: &str,
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: `isa` comes from `isa()`, which checked that the processor has the features.
        match isa {
            "avx512" => return unsafe { chunk_avx512::<R, L>(sh, batch, first, count) },
            "avx2" => return unsafe { chunk_avx2::<R, L>(sh, batch, first, count) },
            _ => {}
        }
    }
    let _ = isa;
    chunk_baseline::<R, L>(sh, batch, first, count)
}

/// Runs a batch on the CPU in the given precision (chunk width from [`lanes_for`]).
pub fn run(
    batch: &Batch,
    precision: Precision,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<BatchResult> {
    run_on_isa(batch, precision, progress, isa())
}

fn run_on_isa(
    batch: &Batch,
    precision: Precision,
    progress: Option<&(dyn Fn(usize) + Sync)>,
    isa_name: &'static str,
) -> Result<BatchResult> {
    let lanes = lanes_for(
        precision,
        batch.instances.len(),
        rayon::current_num_threads(),
        3 * batch.n_agents() + 1,
        batch.grid.m + 1,
    );
    match (precision, lanes) {
        (Precision::F32, WIDE_LANES_F32) => {
            run_on::<f32, WIDE_LANES_F32>(batch, progress, isa_name)
        }
        (Precision::F32, _) => run_on::<f32, LANES_F32>(batch, progress, isa_name),
        (Precision::F64, WIDE_LANES_F64) => {
            run_on::<f64, WIDE_LANES_F64>(batch, progress, isa_name)
        }
        (Precision::F64, _) => run_on::<f64, LANES_F64>(batch, progress, isa_name),
    }
}

/// Runs with an explicit instruction set ("avx512", "avx2" or "baseline"); for the tests that
/// check that every path gives the same bits. A set this CPU lacks (or an unknown name) is
/// refused, never silently replaced: `BatchResult::isa` is the set that ran.
pub fn run_with_isa(
    batch: &Batch,
    precision: Precision,
    isa_name: &'static str,
) -> Result<BatchResult> {
    let supported = match isa_name {
        "avx512" => isa() == "avx512",
        "avx2" => isa() != "baseline",
        "baseline" => true,
        _ => false,
    };
    if !supported {
        return Err(crate::Error::input(format!(
            "instruction set '{isa_name}' is not available on this cpu (it has {})",
            isa()
        )));
    }
    run_on_isa(batch, precision, None, isa_name)
}

fn run_on<R: Real, const L: usize>(
    batch: &Batch,
    progress: Option<&(dyn Fn(usize) + Sync)>,
    isa_name: &'static str,
) -> Result<BatchResult> {
    let start = Instant::now();
    // refuse what cannot be allocated before allocating it
    batch
        .footprint(R::PRECISION, L, rayon::current_num_threads())
        .check(
            "this batch",
            "--grid, the instances per run (--batch, a sweep's chunk) or --threads",
        )?;
    let shared = Shared::<R>::new(batch);
    let b = batch.instances.len();
    let chunks = b.div_ceil(L);
    // one task per chunk: chunks are long (milliseconds), so balance beats splitting overhead
    let outputs: Vec<Result<ChunkOutput>> = (0..chunks)
        .into_par_iter()
        .with_max_len(1)
        .map(|c| {
            let first = c * L;
            let count = L.min(b - first);
            let out = dispatch::<R, L>(isa_name, &shared, batch, first, count);
            if let Some(p) = progress {
                p(count);
            }
            out
        })
        .collect();
    let mut metrics = Vec::with_capacity(b);
    let mut traces = Vec::new();
    // chunks are in instance order, so the first error is that of the lowest instance
    for out in outputs {
        let out = out?;
        metrics.extend(out.metrics);
        traces.extend(out.traces);
    }
    traces.sort_by_key(|t| t.instance);
    Ok(BatchResult {
        metrics,
        traces,
        precision: R::PRECISION,
        lanes: L,
        isa: isa_name,
        threads: rayon::current_num_threads(),
        wall_s: start.elapsed().as_secs_f64(),
        backend: "cpu",
        adapter: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_chunks_only_when_every_thread_gets_one_that_fits_the_cache_budget() {
        let paper = (16, 101); // N = 5, M = 100: 413 KB per wide chunk
        for (p, narrow, wide) in [
            (Precision::F32, LANES_F32, WIDE_LANES_F32),
            (Precision::F64, LANES_F64, WIDE_LANES_F64),
        ] {
            assert_eq!(lanes_for(p, 4096, 2, paper.0, paper.1), wide);
            assert_eq!(lanes_for(p, 2 * wide, 2, paper.0, paper.1), wide);
            assert_eq!(lanes_for(p, 2 * wide - 1, 2, paper.0, paper.1), narrow);
            // N = 10 (0.8 MB) still wide, N = 20 (1.6 MB), 50 and 100 narrow, in both precisions
            assert_eq!(lanes_for(p, 4096, 2, 31, 101), wide);
            assert_eq!(lanes_for(p, 4096, 2, 61, 101), narrow);
            assert_eq!(lanes_for(p, 4096, 2, 151, 101), narrow);
            assert_eq!(lanes_for(p, 4096, 2, 301, 101), narrow);
            assert_eq!(lanes_for(p, 4096, 2, 601, 101), narrow);
            // the same state on a finer grid
            assert_eq!(lanes_for(p, 4096, 2, 16, 1601), narrow);
            assert_eq!(lanes_for(p, 4096, 2, usize::MAX, usize::MAX), narrow);
        }
    }
}
