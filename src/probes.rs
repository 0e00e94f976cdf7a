//! Speed probes of internals that have no public handle: the CPU kernel's stages one by one
//! and its lane-wise theorem check. For `cargo bench --features probes --bench stages`
//! (`benches/stages.rs`); built only with the cargo feature `probes`, and not a stable API.

use crate::Precision;
use crate::error::Result;

/// The names of the step's stages, in `kernel_stages`' order.
pub const STAGES: [&str; 7] = crate::backend::cpu::kernel::probe::STAGES;

/// ns per instance-step of each stage of the CPU kernel's step at the paper's size (N = 5,
/// M = 100, 400 steps, A = 2, A0 = A1 = 3), one wide chunk on the calling thread, in the
/// kernel's instruction set (AVX-512 where the processor has it, unless `avx2`).
pub fn kernel_stages(precision: Precision, avx2: bool) -> Result<[f64; 7]> {
    crate::backend::cpu::kernel::probe::stages(precision, avx2)
}

/// ns per lane and step of the CPU kernel's lane-wise theorem check (64 lanes, N = 5,
/// 64 sigmas, observations decaying faster than the bounds), in the kernel's AVX2 path.
pub fn lane_check_observe() -> Result<f64> {
    crate::backend::cpu::lane_check::probe::observe_ns()
}
