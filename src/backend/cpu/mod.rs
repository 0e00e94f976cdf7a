//! CPU backend: rayon across chunks of L instances; each chunk runs the whole horizon with its
//! state in the core's L2 cache (for paper sizes 427 KB per wide chunk, in either precision, its
//! rows padded to an odd number of cache lines: `kernel::node_stride`).
//!
//! The kernel is compiled three times: for AVX-512 (with FMA), for AVX2 with FMA and for the
//! baseline target, and the best one the processor supports is chosen at run time. All three do
//! the same IEEE operations in the same order, so they give identical bits: the recurrences are
//! written as fused multiply-adds (`Real::mul_add`), one instruction on the first two and a
//! library call on the baseline; the AVX-512 path's max-abs (`vrange`) gives the bits of the
//! others' abs and max for finite values; the AVX2 path's running maxima and minima in memory
//! are x86 `max`/`min` with plain stores (`kernel::raise_stored`: the compiler's own masked
//! stores are microcoded on AMD's Zen), with the same bits. Each is an instantiation of the
//! kernel's const `ISA` (`kernel::simd`).

pub(crate) mod kernel;
pub(crate) mod lane_check;
mod lane_signals;

use super::shared::Shared;
use super::{Precision, Real};
use crate::batch::{Batch, BatchResult};
use crate::error::Result;
use kernel::{ChunkOutput, run_chunk, simd};
use rayon::prelude::*;
use std::time::Instant;

/// Lanes (instances per chunk) for f32 and f64 in small batches: one 512-bit vector each.
pub const LANES_F32: usize = 16;
pub const LANES_F64: usize = 8;
/// Lanes of the wide chunks that batches with at least one wide chunk per worker thread use:
/// 256 bytes per field and node (four 512-bit or eight 256-bit vectors), so every recurrence
/// step along x has that many independent vector operations in flight (docs/benchmarks-log.md,
/// "Measurements behind the CPU backend's constants"). Lanes are independent, so the bits of an
/// instance do not depend on the chunk width (tests/precision.rs, tests/sweep.rs).
/// f64 takes [`WIDE_LANES_F64`] on the AVX-512 path only ([`wide_lanes`]).
pub const WIDE_LANES_F32: usize = 64;
pub const WIDE_LANES_F64: usize = 32;
/// The f64 wide chunks everywhere but on the AVX-512 path: 128 bytes per field and node (four
/// 256-bit vectors), half the state of [`WIDE_LANES_F64`]'s in L2, which ran the paper-sized
/// batch faster on the AVX2 host (docs/benchmarks-log.md, "f64 chunks of 16 lanes",
/// 2026-12-22). f32 keeps 64 lanes there: 32 were slower.
pub const WIDE_LANES_F64_AVX2: usize = 16;

/// The wide chunks' lanes in `precision` on the instruction set `isa` (`isa()`'s names).
pub fn wide_lanes_on(precision: Precision, isa: &str) -> usize {
    match (precision, isa) {
        (Precision::F32, _) => WIDE_LANES_F32,
        (Precision::F64, "avx512") => WIDE_LANES_F64,
        (Precision::F64, _) => WIDE_LANES_F64_AVX2,
    }
}

/// The wide chunks' lanes in `precision` on this processor ([`wide_lanes_on`] of [`isa`]).
pub fn wide_lanes(precision: Precision) -> usize {
    wide_lanes_on(precision, isa())
}

/// The largest state (Dirichlet-Robin and observer groups, 3N + 1 fields) of one wide chunk
/// where the L2 cache per core is unknown or smaller: beyond it the narrow chunks are faster,
/// because the chunks in flight (one per thread) no longer share the cache (measured on the
/// 2-core AVX2 host: docs/benchmarks-log.md, "Measurements behind the CPU backend's constants").
pub const WIDE_CHUNK_MAX_BYTES: usize = 1 << 20;

/// The largest wide-chunk state on this machine: a thread's share of an L2 cache (its size over
/// the logical CPUs that share it) where that is larger than [`WIDE_CHUNK_MAX_BYTES`] (Linux:
/// sysfs; elsewhere the constant): on a 2-core AVX-512 Xeon with 2 MiB of L2 per core the wide
/// chunks were faster up to about the L2 size, against about half of it on the AVX2 host
/// (docs/benchmarks-log.md, "Measurements behind the CPU backend's constants"). The chunk width
/// never changes an instance's bits.
pub fn wide_chunk_max_bytes() -> usize {
    static BYTES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *BYTES.get_or_init(|| {
        l2_per_core().map_or(WIDE_CHUNK_MAX_BYTES, |l2| l2.max(WIDE_CHUNK_MAX_BYTES))
    })
}

/// cpu0's share of its level-2 data or unified cache (the size over the logical CPUs that
/// share it: SMT siblings each run a chunk), from Linux sysfs.
fn l2_per_core() -> Option<usize> {
    let dir = std::fs::read_dir("/sys/devices/system/cpu/cpu0/cache").ok()?;
    dir.flatten().find_map(|entry| {
        let read = |name: &str| std::fs::read_to_string(entry.path().join(name)).ok();
        let level = read("level")?;
        let kind = read("type")?;
        if level.trim() != "2" || kind.trim() == "Instruction" {
            return None;
        }
        let size = parse_cache_size(&read("size")?)?;
        let sharers = read("shared_cpu_list")
            .and_then(|l| count_cpus(&l))
            .unwrap_or(1);
        Some(size / sharers.max(1))
    })
}

/// The number of CPUs in a sysfs CPU list ("0", "0-1", "0,64", "0-3,8-11").
fn count_cpus(list: &str) -> Option<usize> {
    list.trim().split(',').try_fold(0usize, |n, part| {
        let count = match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (
                    a.trim().parse::<usize>().ok()?,
                    b.trim().parse::<usize>().ok()?,
                );
                b.checked_sub(a)? + 1
            }
            None => part.trim().parse::<usize>().map(|_| 1).ok()?,
        };
        n.checked_add(count)
    })
}

/// A sysfs cache size ("2048K", "1M", "512") in bytes.
fn parse_cache_size(text: &str) -> Option<usize> {
    let t = text.trim();
    let (digits, unit) = match t.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((at, _)) => t.split_at(at),
        None => (t, ""),
    };
    let scale = match unit {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        _ => return None,
    };
    digits.parse::<usize>().ok()?.checked_mul(scale)
}

/// The lanes a batch of `instances` runs with on `threads` worker threads, for instances of
/// `fields` fields (3N + 1) on `nodes` grid nodes (M + 1): wide chunks when every thread gets at
/// least one and a wide chunk's state fits [`wide_chunk_max_bytes`], else one vector per chunk
/// (a single run does not pay for 31 duplicate lanes).
pub fn lanes_for(
    precision: Precision,
    instances: usize,
    threads: usize,
    fields: usize,
    nodes: usize,
) -> usize {
    lanes_on(precision, isa(), instances, threads, fields, nodes)
}

/// [`lanes_for`] on the instruction set `isa`.
fn lanes_on(
    precision: Precision,
    isa: &str,
    instances: usize,
    threads: usize,
    fields: usize,
    nodes: usize,
) -> usize {
    let narrow = match precision {
        Precision::F32 => LANES_F32,
        Precision::F64 => LANES_F64,
    };
    match lanes_within(
        precision,
        instances,
        threads,
        fields,
        nodes,
        wide_chunk_max_bytes(),
    ) {
        n if n == narrow => narrow,
        _ => wide_lanes_on(precision, isa),
    }
}

/// [`lanes_for`] with the wide chunks' state limited to `max_bytes`, for 256-byte-wide chunks
/// (`WIDE_LANES_F32`, `WIDE_LANES_F64`): where this picks them, `lanes_on` runs the
/// instruction set's wide width (the same batches as before `WIDE_LANES_F64_AVX2`).
fn lanes_within(
    precision: Precision,
    instances: usize,
    threads: usize,
    fields: usize,
    nodes: usize,
    max_bytes: usize,
) -> usize {
    let (narrow, wide, bytes) = match precision {
        Precision::F32 => (LANES_F32, WIDE_LANES_F32, 4),
        Precision::F64 => (LANES_F64, WIDE_LANES_F64, 8),
    };
    let wide_state = fields.saturating_mul(nodes).saturating_mul(wide * bytes);
    if instances >= wide * threads.max(1) && wide_state <= max_bytes {
        wide
    } else {
        narrow
    }
}

/// The instruction set the kernel will use on this processor: "avx512" (AVX-512 F, VL and
/// DQ: every AVX-512 processor but the Xeon Phi), else "avx2" (with FMA, as every AVX2
/// processor since 2013), else "baseline". The kernel's fused multiply-adds give the same bits
/// on every path (on "baseline" x86 they are library calls, slower).
pub fn isa() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        let fma = std::arch::is_x86_feature_detected!("fma");
        if fma
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
        {
            return "avx512";
        }
        if fma && std::arch::is_x86_feature_detected!("avx2") {
            return "avx2";
        }
    }
    "baseline"
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn chunk_avx512<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L, { simd::AVX512 }>(sh, batch, first, count)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn chunk_avx2<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L, { simd::AVX2 }>(sh, batch, first, count)
}

fn chunk_baseline<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    run_chunk::<R, L, { simd::BASELINE }>(sh, batch, first, count)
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
    let lanes = lanes_on(
        precision,
        isa_name,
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
        (Precision::F64, WIDE_LANES_F64_AVX2) => {
            run_on::<f64, WIDE_LANES_F64_AVX2>(batch, progress, isa_name)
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
            crate::batch::cancel::check(batch.cancel.as_ref())?;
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
        let paper = (16, 101); // N = 5, M = 100: 413 KB per 256-byte-wide chunk
        for (p, narrow, wide) in [
            (Precision::F32, LANES_F32, WIDE_LANES_F32),
            (Precision::F64, LANES_F64, WIDE_LANES_F64),
        ] {
            let lanes = |b, fields, nodes, max| lanes_within(p, b, 2, fields, nodes, max);
            for max in [WIDE_CHUNK_MAX_BYTES, 2 << 20] {
                assert_eq!(lanes(4096, paper.0, paper.1, max), wide);
                assert_eq!(lanes(2 * wide, paper.0, paper.1, max), wide);
                assert_eq!(lanes(2 * wide - 1, paper.0, paper.1, max), narrow);
                // N = 10 (0.8 MB) wide; N = 50 (3.9 MB) and 100 narrow
                assert_eq!(lanes(4096, 31, 101, max), wide);
                assert_eq!(lanes(4096, 151, 101, max), narrow);
                assert_eq!(lanes(4096, 301, 101, max), narrow);
                assert_eq!(lanes(4096, 601, 101, max), narrow);
                assert_eq!(lanes(4096, usize::MAX, usize::MAX, max), narrow);
            }
            // N = 20 (1.6 MB), or N = 5 on M = 400: narrow within 1 MiB, wide within 2 MiB
            assert_eq!(lanes(4096, 61, 101, WIDE_CHUNK_MAX_BYTES), narrow);
            assert_eq!(lanes(4096, 61, 101, 2 << 20), wide);
            assert_eq!(lanes(4096, 16, 401, WIDE_CHUNK_MAX_BYTES), narrow);
            assert_eq!(lanes(4096, 16, 401, 2 << 20), wide);
            // M = 800 (3.3 MB) narrow in both
            assert_eq!(lanes(4096, 16, 801, 2 << 20), narrow);
            // what the machine gives is one of the two
            assert!(wide_chunk_max_bytes() >= WIDE_CHUNK_MAX_BYTES);
            let n = lanes_for(p, 4096, 2, 61, 101);
            assert!(n == wide_lanes(p) || n == narrow);
        }
    }

    #[test]
    fn f64_chunks_are_half_as_wide_off_the_avx512_path() {
        assert_eq!(wide_lanes_on(Precision::F64, "avx512"), WIDE_LANES_F64);
        for isa in ["avx2", "baseline"] {
            assert_eq!(wide_lanes_on(Precision::F64, isa), WIDE_LANES_F64_AVX2);
            assert_eq!(lanes_on(Precision::F64, isa, 4096, 2, 16, 101), 16);
            // the same batches as 32-lane chunks before: narrow below 32 instances per thread
            // or beyond the cache budget (N = 50)
            assert_eq!(lanes_on(Precision::F64, isa, 63, 2, 16, 101), LANES_F64);
            assert_eq!(lanes_on(Precision::F64, isa, 4096, 2, 151, 101), LANES_F64);
        }
        for isa in ["avx512", "avx2", "baseline"] {
            assert_eq!(wide_lanes_on(Precision::F32, isa), WIDE_LANES_F32);
        }
    }

    #[test]
    fn cache_sizes_and_cpu_lists_as_sysfs_writes_them() {
        assert_eq!(parse_cache_size("2048K\n"), Some(2 << 20));
        assert_eq!(parse_cache_size("1M"), Some(1 << 20));
        assert_eq!(parse_cache_size("512"), Some(512));
        assert_eq!(parse_cache_size(" 48K "), Some(48 << 10));
        assert_eq!(parse_cache_size("K"), None);
        assert_eq!(parse_cache_size("12Q"), None);
        assert_eq!(parse_cache_size(""), None);
        assert_eq!(parse_cache_size("99999999999999999999G"), None);
        assert_eq!(count_cpus("0\n"), Some(1));
        assert_eq!(count_cpus("0-1"), Some(2));
        assert_eq!(count_cpus("0,64"), Some(2));
        assert_eq!(count_cpus("0-3,8-11"), Some(8));
        assert_eq!(count_cpus("3-1"), None);
        assert_eq!(count_cpus("a"), None);
    }
}
