//! The closed-loop step of DESIGN.md §2 for a chunk of L instances at once (SIMD lanes =
//! instances). Every field value is a pack `[R; L]`; the layout is node-major, then field, then
//! lane, so each sweep advances all fields of all lanes of one node together: the recurrences
//! along x are independent across fields and lanes, which hides their latency and vectorises.
//! The combination with the metrics folds running maxima along x and goes lane block by lane
//! block instead (64 bytes of lanes, one agent at a time), so the maxima stay in registers along
//! x (`combine_and_observe_blocks`). The source f is formed node by node inside the forward
//! sweep (`sources`), never stored on the grid.
//!
//! Fields of the Dirichlet-Robin group (F = 2N + 1 per node): 0 = u_ref, 1..=N = u_i,
//! N+1..=2N = w_i. Deviation from DESIGN.md, same mathematics: instead of v_i the kernel carries
//! w_i = u_i - v_i (the paper's eq. `w=u-v`), which satisfies w_t = alpha w_xx - lambda w + f,
//! w(0) = q, w_x(1) = -l w(1) and so needs no control terms. The observer input
//! y_i - yv_i = w_x(0) is then read off w directly (no cancellation between two large fields,
//! which matters in f32), and only the N plants need the phi/psi combination; v_i = u_i - w_i
//! enters the metrics only. The observer group holds qh_i, N per node.
//!
//! One file per stage of the step, in its order, each an `impl Chunk` block: `signals` (the
//! signals at t), `source` (f formed inside the forward sweep of u_i and w_i), `dirichlet_robin`
//! (the other forward eliminations and the back substitution), `observer` (qh_i and the
//! boundary controls), `combine` (u_i from the controls, the norms and errors along x),
//! `metrics` (the running sups, the input measures, snapshots, the initial norms). `driver`
//! runs a chunk from its initial state to its results; the state and the helpers every stage
//! uses are here.

use super::super::Real;
use super::super::shared::{Shared, Wave};
use super::super::sweeps;
use super::lane_check::{InputSups, LaneCheck, LaneMeasures, LaneObservation};
use super::lane_signals::{LaneSignal, LaneWave};
use crate::aligned::{self, Aligned};
use crate::batch::{Batch, Cancel, cancel};
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, Inputs, InstanceMetrics, Snapshot, Sups, Trace};
use crate::model::Instance;
use crate::signals::Signal;
use crate::signals::noise::{NoiseSpec, unit_signed};
use crate::theory::check::TheoremCheck;
use crate::theory::{BoundData, Constants, InitialNorms, InputMeasures};

mod combine;
mod dirichlet_robin;
mod driver;
mod metrics;
mod observer;
#[cfg(all(feature = "probes", target_arch = "x86_64"))]
pub(crate) mod probe;
#[cfg(test)]
mod reference;
mod signals;
mod source;
#[cfg(test)]
mod tests;

pub(crate) use driver::run_chunk;
use metrics::*;
use signals::*;
use source::*;

/// The instruction set a kernel instance is compiled for, its const parameter `ISA`: the
/// stages pick instructions by it where the compiler's own choice is slow or inexact
/// (`raise_abs`, `raise_stored`). `backend::cpu` runs each only where `isa()` found it.
pub(crate) mod simd {
    /// Plain Rust loops, whatever the processor (x86 without AVX2 and FMA, other targets).
    pub(crate) const BASELINE: u8 = 0;
    /// AVX2 and FMA.
    pub(crate) const AVX2: u8 = 1;
    /// AVX-512 F, VL and DQ (with AVX2 and FMA).
    pub(crate) const AVX512: u8 = 2;
}

/// Results of one chunk.
pub(crate) struct ChunkOutput {
    pub metrics: Vec<InstanceMetrics>,
    pub traces: Vec<Trace>,
}

/// The kernel's arrays, aligned to cache lines (`crate::aligned`).
type Lanes<R> = Aligned<R>;

/// `len` zeros, aligned.
fn aligned_zeros<R: Real>(len: usize) -> Lanes<R> {
    aligned::filled(len, R::ZERO)
}

/// Running maxima of one observation pass; per agent and lane (index i * L + lane) or per lane.
struct Observed<R> {
    track: Lanes<R>,
    norm_u: Lanes<R>,
    norm_v: Lanes<R>,
    norm_qh: Lanes<R>,
    norm_uref: Lanes<R>,
    sync: Lanes<R>,
    est: Lanes<R>,
    closed_loop: Lanes<R>,
    j: Lanes<R>,
}

/// Running sups of the observables, per agent and lane or per lane, kept in the kernel's
/// precision (a max is exact in any precision) and converted once at the end.
struct LaneSups<R> {
    track: Lanes<R>,
    est: Lanes<R>,
    closed_loop: Lanes<R>,
    sync: Lanes<R>,
    j: Lanes<R>,
}

/// Running sups of the inputs |r|, |q_i|, max_j |f_i|, |d0_i|, |d1_i|.
struct LaneInputs<R> {
    r: Lanes<R>,
    q: Lanes<R>,
    f: Lanes<R>,
    d0: Lanes<R>,
    d1: Lanes<R>,
    /// max_{i,j} of |f_i - f_j| (over nodes), |d0_i - d0_j|, |d1_i - d1_j|, per lane
    f_spread: Lanes<R>,
    d0_spread: Lanes<R>,
    d1_spread: Lanes<R>,
}

/// The random disturbance term of L lanes (see `crate::signals::noise`).
struct LaneNoise<R, const L: usize> {
    spec: NoiseSpec,
    /// Global instance ids (the counter's first two words).
    ids: [u64; L],
    d0: [f64; L],
    d1: [f64; L],
    f: [f64; L],
    /// The hold interval whose values `values` holds.
    interval: Option<u32>,
    /// a e of d0, d1, f (3 blocks of N L, lane-fastest), drawn once per hold interval.
    values: Lanes<R>,
}

/// The state and scratch of L instances. Every array is flat and lane-fastest: a per-agent
/// quantity is indexed `i * L + lane`, a field value `j * dr_row + field * L + lane`
/// (`qh_row` in the observer group; rows padded, `node_stride`). All hot loops
/// run over contiguous ranges of such arrays, which the compiler turns into full-width vector
/// instructions (loops over `[R; L]` packs were vectorised across packs, with gathers).
struct Chunk<'a, R: Real, const L: usize> {
    sh: &'a Shared<R>,
    count: usize,
    /// Dirichlet-Robin group: F = 2N + 1 fields per node (u_ref, u_1..u_N, w_1..w_N), node j
    /// at `j * dr_row`.
    dr: Lanes<R>,
    /// Observer group: N fields per node, node j at `j * qh_row`.
    qh: Lanes<R>,
    /// Elements from one node to the next in `dr` and `qh` (`node_stride`).
    dr_row: usize,
    qh_row: usize,
    gains: Lanes<R>,
    lane_signals: LaneSignals<L>,
    /// The bounded random disturbance term, when some lane has one.
    noise: Option<LaneNoise<R, L>>,
    // signals at the current time (f: x-independent part and wave coefficients)
    r: Lanes<R>,
    q: Lanes<R>,
    d0: Lanes<R>,
    d1: Lanes<R>,
    f_const: Lanes<R>,
    f_sin: Lanes<R>,
    f_cos: Lanes<R>,
    /// max_j |f_i| in this step, per agent and lane.
    f_max: Lanes<R>,
    /// max over nodes of max_i f_i - min_i f_i in this step, per lane.
    f_spread: Lanes<R>,
    /// The max and min over agents of f at every node for one lane block (`forward_walks`).
    f_hi: Lanes<R>,
    f_lo: Lanes<R>,
    has_f: bool,
    /// The row of the tabulated inputs the current step uses.
    tab_row: usize,
    /// Each lane's factor of the tabulated inputs (`Instance::inputs_scale`; 1 keeps the
    /// tabulated values' bits: x · 1 = x).
    tab_scale: Lanes<R>,
    // controls and the boundary cycle
    u0: Lanes<R>,
    u1: Lanes<R>,
    z: Lanes<R>,
    cyc_b: Lanes<R>,
    obs: Observed<R>,
    sup: LaneSups<R>,
    settled: LaneSups<R>,
    inputs: LaneInputs<R>,
    snap: Snapshot,
}

/// Elements from one node's row of a group of `fields` fields of L lanes to the next: the
/// fields, plus one cache line of zeros where they fill an even number of lines. A lane block's
/// values at successive nodes then fall into every set of the L1 cache: with rows of 44 lines
/// (64 f32 or 32 f64 lanes, N = 5) a walk along x used 16 of a 32 KiB L1's 64 sets
/// (44 = 4 · 11), a quarter of its capacity (docs/benchmarks-log.md, "padded rows", 2026-12-22).
fn node_stride<R: Real, const L: usize>(fields: usize) -> usize {
    let line = 64 / size_of::<R>();
    let elems = fields * L;
    if elems.is_multiple_of(line) && (elems / line).is_multiple_of(2) {
        elems + line
    } else {
        elems
    }
}

#[inline(always)]
fn max<R: Real>(a: R, b: R) -> R {
    a.max(b)
}

#[inline(always)]
fn min<R: Real>(a: R, b: R) -> R {
    a.min(b)
}

/// `acc` raised to `x` where `x` is larger. Where `acc` is not NaN, the value of IEEE maxNum
/// (`max`): a NaN `x` is ignored, and a tie keeps `acc` (so a running sup started at +0 never
/// turns -0); but one vector instruction (x86 `max` has these semantics) where `max` costs
/// three. A NaN state never gets this far unreported (`non_finite_lane`).
/// (Used in the lane-block loops over `[R; V]` registers; in loops over slices the compiler
/// did not vectorise this form.)
#[inline(always)]
fn raise<R: Real>(acc: R, x: R) -> R {
    if x > acc { x } else { acc }
}

/// `acc` lowered to `x` where `x` is smaller (see `raise`).
#[inline(always)]
fn lower<R: Real>(acc: R, x: R) -> R {
    if x < acc { x } else { acc }
}

/// `acc = max(acc, |x|)` lane by lane, for accumulators that are never negative (`raise` of
/// the absolute value). On the AVX-512 path (`simd::AVX512`) one AVX-512DQ instruction per
/// vector does both (`Real::raise_abs_dq`), where abs and max were two: the same bits for
/// finite x. Blocks of less than a vector (f32 blocks of 8, never run on that path) take the
/// two.
#[inline(always)]
fn raise_abs<R: Real, const V: usize, const ISA: u8>(acc: &mut [R; V], x: [R; V]) {
    #[cfg(target_arch = "x86_64")]
    if ISA == simd::AVX512 && (V * size_of::<R>()).is_multiple_of(64) {
        // SAFETY: ISA is AVX512 on the AVX-512 path only (`backend::cpu::isa`), which runs
        // where the processor has AVX-512DQ; the tests set it only where the processor has it
        unsafe { R::raise_abs_dq(acc, &x) };
        return;
    }
    for v in 0..V {
        acc[v] = raise(acc[v], x[v].abs());
    }
}

/// `acc = raise(acc, x)` lane by lane, for an accumulator that lives in memory (a row of
/// scratch, a slot of the chunk's state) rather than in registers. On the AVX2 path as x86
/// `max` and a plain store (`Real::raise_avx`, the same bits): the compiler turns
/// `*acc = raise(*acc, x)` into a compare and an AVX `vmaskmov` store of x where it is larger,
/// which AMD's Zen cores run microcoded, slowly enough to dominate the spread rows of the
/// forward walks (docs/benchmarks-log.md, 2026-12-21). AVX-512's
/// masked stores are fast; there, and on the baseline path, the plain loop.
#[inline(always)]
fn raise_stored<R: Real, const V: usize, const ISA: u8>(acc: &mut [R; V], x: [R; V]) {
    #[cfg(target_arch = "x86_64")]
    if ISA == simd::AVX2 && (V * size_of::<R>()).is_multiple_of(32) {
        // SAFETY: ISA is AVX2 on the AVX2 path only (`backend::cpu::isa`), which runs where the
        // processor has AVX2; the tests set it only where the processor has it
        unsafe { R::raise_avx(acc, &x) };
        return;
    }
    let mut a = *acc;
    for v in 0..V {
        a[v] = raise(a[v], x[v]);
    }
    *acc = a;
}

/// `acc = lower(acc, x)` lane by lane, for an accumulator in memory (see `raise_stored`).
#[inline(always)]
fn lower_stored<R: Real, const V: usize, const ISA: u8>(acc: &mut [R; V], x: [R; V]) {
    #[cfg(target_arch = "x86_64")]
    if ISA == simd::AVX2 && (V * size_of::<R>()).is_multiple_of(32) {
        // SAFETY: as in `raise_stored`
        unsafe { R::lower_avx(acc, &x) };
        return;
    }
    let mut a = *acc;
    for v in 0..V {
        a[v] = lower(a[v], x[v]);
    }
    *acc = a;
}

/// `acc = max(acc, |x|)` lane by lane (`raise_abs`), for an accumulator in memory (see
/// `raise_stored`): on the AVX2 path `raise_stored` of |x|.
#[inline(always)]
fn raise_abs_stored<R: Real, const V: usize, const ISA: u8>(acc: &mut [R; V], x: [R; V]) {
    if ISA == simd::AVX2 {
        let mut ax = x;
        for v in 0..V {
            ax[v] = x[v].abs();
        }
        raise_stored::<R, V, ISA>(acc, ax);
        return;
    }
    let mut a = *acc;
    raise_abs::<R, V, ISA>(&mut a, x);
    *acc = a;
}

/// `cur += a * prev`, element by element, fused (one rounding): `backend::sweeps`.
#[inline(always)]
fn add_scaled<R: Real>(cur: &mut [R], prev: &[R], a: R) {
    sweeps::add_scaled::<R, true>(cur, prev, a)
}

/// `cur = p * cur + s * next`, element by element (one backward Thomas step), the first
/// product fused into the sum: `backend::sweeps`.
#[inline(always)]
fn back_substitute<R: Real>(cur: &mut [R], next: &[R], p: R, s: R) {
    sweeps::back_substitute::<R, true>(cur, next, p, s)
}

/// Rows j to j + 4 of rows `stride` apart in `v`, the first `width` elements of each: four
/// rows a node-major sweep updates in one pass and the one below or above them.
#[inline(always)]
fn five_rows<R>(v: &mut [R], j: usize, stride: usize, width: usize) -> [&mut [R]; 5] {
    let (r0, rest) = v[j * stride..].split_at_mut(stride);
    let (r1, rest) = rest.split_at_mut(stride);
    let (r2, rest) = rest.split_at_mut(stride);
    let (r3, r4) = rest.split_at_mut(stride);
    [
        &mut r0[..width],
        &mut r1[..width],
        &mut r2[..width],
        &mut r3[..width],
        &mut r4[..width],
    ]
}

/// The forward elimination `row_j += m_j row_{j-1}` for j = 1..=M over the first `width`
/// elements of rows `stride` apart in `v` (`m` indexed by node, M + 1 of them). Four rows at a
/// time, block by block (`forward4`), the rest one by one (`add_scaled`).
#[inline(always)]
fn sweep_forward<R: Real>(v: &mut [R], stride: usize, width: usize, m: &[R]) {
    let last = m.len() - 1;
    let mut j = 1;
    while j + 3 <= last {
        let [prev, r0, r1, r2, r3] = five_rows(v, j - 1, stride, width);
        let ms = [m[j], m[j + 1], m[j + 2], m[j + 3]];
        if size_of::<R>() == 4 {
            forward4::<R, 16>(prev, (r0, r1, r2), r3, ms);
        } else {
            forward4::<R, 8>(prev, (r0, r1, r2), r3, ms);
        }
        j += 4;
    }
    for j in j..=last {
        let (before, after) = v.split_at_mut(j * stride);
        add_scaled(&mut after[..width], &before[(j - 1) * stride..], m[j]);
    }
}

/// `add_scaled` of four successive rows from `prev` up (`m` indexed from the lowest), block by
/// block, so that each block's value stays in registers from one row to the next: a load of
/// the previous row per block and row fewer, and a loop over blocks a quarter as long
/// (docs/benchmarks-log.md, 2026-12-22). The same operations in the same order: the same bits.
#[inline(always)]
fn forward4<R: Real, const V: usize>(
    prev: &[R],
    (r0, r1, r2): (&mut [R], &mut [R], &mut [R]),
    r3: &mut [R],
    m: [R; 4],
) {
    assert!(prev.len().is_multiple_of(V), "whole lane blocks");
    let rows = r0
        .chunks_exact_mut(V)
        .zip(r1.chunks_exact_mut(V))
        .zip(r2.chunks_exact_mut(V).zip(r3.chunks_exact_mut(V)));
    for (((c0, c1), (c2, c3)), x) in rows.zip(prev.chunks_exact(V)) {
        let mut p: [R; V] = x.try_into().expect("one block");
        for (c, k) in [(c0, 0), (c1, 1), (c2, 2), (c3, 3)] {
            let mut v: [R; V] = (&*c).try_into().expect("one block");
            for l in 0..V {
                v[l] = m[k].mul_add(p[l], v[l]);
            }
            c.copy_from_slice(&v);
            p = v;
        }
    }
}

/// The back substitution `row_j = p_j row_j + s_j row_{j+1}` for j = M - 1 down to `first`
/// over the first `width` elements of rows `stride` apart in `v` (row M already scaled; `p`,
/// `s` indexed by node). Four rows at a time from the top (`back4`), the rest one by one.
#[inline(always)]
fn sweep_back<R: Real>(v: &mut [R], stride: usize, width: usize, p: &[R], s: &[R], first: usize) {
    let mut j = p.len() - 1;
    while j >= first + 4 {
        j -= 4;
        let [r0, r1, r2, r3, next] = five_rows(v, j, stride, width);
        let (ps, ss) = (
            [p[j], p[j + 1], p[j + 2], p[j + 3]],
            [s[j], s[j + 1], s[j + 2], s[j + 3]],
        );
        if size_of::<R>() == 4 {
            back4::<R, 16, { simd::BASELINE }, false>((r3, r2, r1, r0), next, ps, ss, &mut []);
        } else {
            back4::<R, 8, { simd::BASELINE }, false>((r3, r2, r1, r0), next, ps, ss, &mut []);
        }
    }
    for j in (first..j).rev() {
        let (before, after) = v.split_at_mut((j + 1) * stride);
        back_substitute(&mut before[j * stride..], &after[..width], p[j], s[j]);
    }
}

/// `back_substitute` of four successive rows from the top one down (row j, j - 1, j - 2,
/// j - 3; `p`/`s` indexed from the lowest), block by block, each block's value in registers
/// from one row to the next (see `forward4`). The same operations in the same order. With
/// `NORM` (the observer), each block's running max |x| in `norm` is raised from all four rows
/// in registers and stored once (`back_substitute_norm` four times, the same bits): a load and
/// a store of `norm` per four nodes where there were one of each per node
/// (docs/benchmarks-log.md, 2026-12-22).
/// Without `NORM`, `norm` is not touched and `ISA` does not matter.
#[inline(always)]
fn back4<R: Real, const V: usize, const ISA: u8, const NORM: bool>(
    (r3, r2, r1, r0): (&mut [R], &mut [R], &mut [R], &mut [R]),
    next: &[R],
    p: [R; 4],
    s: [R; 4],
    norm: &mut [R],
) {
    assert!(next.len().is_multiple_of(V), "whole lane blocks");
    let rows = r3
        .chunks_exact_mut(V)
        .zip(r2.chunks_exact_mut(V))
        .zip(r1.chunks_exact_mut(V).zip(r0.chunks_exact_mut(V)));
    let blocks = rows.zip(next.chunks_exact(V));
    if NORM {
        assert!(norm.len() == next.len(), "a norm per lane");
        for ((((c3, c2), (c1, c0)), x), a) in blocks.zip(norm.chunks_exact_mut(V)) {
            let mut acc: [R; V] = (&*a).try_into().expect("one block");
            back_block4::<R, V, ISA, true>([c3, c2, c1, c0], x, p, s, &mut acc);
            a.copy_from_slice(&acc);
        }
    } else {
        for (((c3, c2), (c1, c0)), x) in blocks {
            let mut unused = [R::ZERO; V];
            back_block4::<R, V, ISA, false>([c3, c2, c1, c0], x, p, s, &mut unused);
        }
    }
}

/// One lane block of `back4`: rows j down to j - 3 from the block `x` of row j + 1, with
/// `NORM` each result raised into `acc`.
#[inline(always)]
fn back_block4<R: Real, const V: usize, const ISA: u8, const NORM: bool>(
    rows: [&mut [R]; 4],
    x: &[R],
    p: [R; 4],
    s: [R; 4],
    acc: &mut [R; V],
) {
    let mut nx: [R; V] = x.try_into().expect("one block");
    for (c, k) in rows.into_iter().zip([3, 2, 1, 0]) {
        let mut v: [R; V] = (&*c).try_into().expect("one block");
        for l in 0..V {
            v[l] = p[k].mul_add(v[l], s[k] * nx[l]);
        }
        c.copy_from_slice(&v);
        if NORM {
            raise_abs::<R, V, ISA>(acc, v);
        }
        nx = v;
    }
}

/// `acc = max(acc, |v|)` over rows of whole lane blocks (`raise_abs_stored`, 64 bytes at a
/// time), for running norms in memory along x.
#[inline(always)]
fn fold_abs_stored<R: Real, const ISA: u8>(acc: &mut [R], v: &[R]) {
    if size_of::<R>() == 4 {
        fold_abs_blocks::<R, 16, ISA>(acc, v)
    } else {
        fold_abs_blocks::<R, 8, ISA>(acc, v)
    }
}

#[inline(always)]
fn fold_abs_blocks<R: Real, const V: usize, const ISA: u8>(acc: &mut [R], v: &[R]) {
    assert!(
        acc.len() == v.len() && acc.len().is_multiple_of(V),
        "whole lane blocks"
    );
    for (a, x) in acc.chunks_exact_mut(V).zip(v.chunks_exact(V)) {
        let a: &mut [R; V] = a.try_into().expect("one block");
        raise_abs_stored::<R, V, ISA>(a, x.try_into().expect("one block"));
    }
}

/// `acc = max(acc, |v|)`, element by element.
#[inline(always)]
fn fold_abs<R: Real>(acc: &mut [R], v: &[R]) {
    for (a, &x) in acc.iter_mut().zip(v) {
        *a = max(*a, x.abs());
    }
}

/// `acc = max(acc, v)`, element by element.
#[inline(always)]
fn fold_max<R: Real>(acc: &mut [R], v: &[R]) {
    for (a, &x) in acc.iter_mut().zip(v) {
        *a = max(*a, x);
    }
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    fn new(sh: &'a Shared<R>, batch: &'a Batch, first: usize, count: usize) -> Self {
        let (n, m) = (sh.n, sh.m);
        let zeros = |k: usize| aligned_zeros::<R>(k * L);
        let (dr_row, qh_row) = (node_stride::<R, L>(2 * n + 1), node_stride::<R, L>(n));
        let mut dr = aligned_zeros::<R>((m + 1) * dr_row);
        let mut qh = aligned_zeros::<R>((m + 1) * qh_row);
        let fill = |v: &mut [R], at: usize, x: f64| v[at..at + L].fill(R::of(x));
        for j in 0..=m {
            fill(&mut dr, j * dr_row, sh.init_uref[j]);
            for i in 0..n {
                fill(&mut dr, j * dr_row + (1 + i) * L, sh.init_u[i][j]);
                fill(&mut dr, j * dr_row + (1 + n + i) * L, sh.init_w[i][j]);
                fill(&mut qh, j * qh_row + i * L, sh.init_qh[i][j]);
            }
        }
        let mut gains = zeros(n);
        for lane in 0..L {
            let inst = &batch.instances[first + lane.min(count - 1)];
            for i in 0..n {
                gains[i * L + lane] = R::of(inst.gains[i]);
            }
        }
        let f_terms = !sh.waves.is_empty() || sh.f_time.iter().any(|s| !s.terms.is_empty());
        let in_chunk = || (first..first + count).map(|b| &batch.instances[b]);
        let has_f = (f_terms && in_chunk().any(|i| i.amplitudes.A != 0.0))
            || in_chunk().any(|i| i.noise.f != 0.0)
            || sh.inputs.as_ref().is_some_and(|t| t.has_f());
        let nw = sh.waves.len();
        let lane_of = |lane: usize| first + lane.min(count - 1);
        let lanes: [&Instance; L] = std::array::from_fn(|lane| &batch.instances[lane_of(lane)]);
        let noise = in_chunk().any(|i| !i.noise.is_zero()).then(|| LaneNoise {
            spec: batch.noise,
            ids: std::array::from_fn(|lane| batch.first_id + lane_of(lane) as u64),
            d0: std::array::from_fn(|lane| lanes[lane].noise.d0),
            d1: std::array::from_fn(|lane| lanes[lane].noise.d1),
            f: std::array::from_fn(|lane| lanes[lane].noise.f),
            interval: None,
            values: aligned_zeros(3 * n * L),
        });
        let lane_signals = LaneSignals::new(sh, batch, &lanes);
        let mut tab_scale = zeros(1);
        for (lane, inst) in lanes.iter().enumerate() {
            tab_scale[lane] = R::of(inst.inputs_scale);
        }
        Chunk {
            sh,
            count,
            dr,
            qh,
            dr_row,
            qh_row,
            gains,
            lane_signals,
            noise,
            r: zeros(1),
            q: zeros(n),
            d0: zeros(n),
            d1: zeros(n),
            f_const: zeros(n),
            f_sin: zeros(nw),
            f_cos: zeros(nw),
            f_max: zeros(n),
            has_f,
            tab_row: 0,
            tab_scale,
            u0: zeros(n),
            u1: zeros(n),
            z: zeros(n),
            cyc_b: zeros(n),
            obs: Observed {
                track: zeros(n),
                norm_u: zeros(n),
                norm_v: zeros(n),
                norm_qh: zeros(n),
                norm_uref: zeros(1),
                sync: zeros(1),
                est: zeros(n),
                closed_loop: zeros(n),
                j: zeros(1),
            },
            sup: LaneSups::new(n, L),
            settled: LaneSups::new(n, L),
            inputs: LaneInputs {
                r: zeros(1),
                q: zeros(n),
                f: zeros(n),
                d0: zeros(n),
                d1: zeros(n),
                f_spread: zeros(1),
                d0_spread: zeros(1),
                d1_spread: zeros(1),
            },
            f_spread: zeros(1),
            f_hi: aligned_zeros(if has_f { (m + 1) * WALK_BLOCK } else { 0 }),
            f_lo: aligned_zeros(if has_f { (m + 1) * WALK_BLOCK } else { 0 }),
            snap: Snapshot::zeros(n),
        }
    }

    /// One step n -> n+1 at t' = t_{n+1}.
    #[inline(always)]
    fn step<const ISA: u8>(&mut self, t: f64, step: usize) {
        self.eval_signals(t, step);
        self.forward_dirichlet_robin::<ISA>();
        self.backward_dirichlet_robin();
        self.observer::<ISA>();
        self.controls();
        self.combine_and_observe::<ISA>(true);
    }
}
