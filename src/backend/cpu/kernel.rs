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

use super::super::Real;
use super::super::shared::{Shared, Wave};
use super::lane_signals::{LaneSignal, LaneWave};
use crate::aligned::{self, Aligned};
use crate::batch::{Batch, Cancel, cancel};
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, Inputs, InstanceMetrics, Snapshot, Sups, Trace};
use crate::model::Instance;
use crate::signals::Signal;
use crate::signals::noise::{NoiseSpec, unit_signed};
use crate::theory::check::{CheckSpec, TheoremCheck};
use crate::theory::lanes::{LaneCheck, LaneMeasures, LaneObservation};
use crate::theory::{BoundData, Constants, InitialNorms, InputMeasures};

/// Results of one chunk.
pub(crate) struct ChunkOutput {
    pub metrics: Vec<InstanceMetrics>,
    pub traces: Vec<Trace>,
}

/// Every signal of the chunk, per family and agent, with the lanes' amplitudes and phases.
struct LaneSignals<const L: usize> {
    r: LaneSignal<L>,
    q: Vec<LaneSignal<L>>,
    d0: Vec<LaneSignal<L>>,
    d1: Vec<LaneSignal<L>>,
    /// The x-independent part of each f_i.
    f: Vec<LaneSignal<L>>,
    waves: Vec<LaneWave<L>>,
}

impl<const L: usize> LaneSignals<L> {
    fn new<R>(sh: &Shared<R>, batch: &Batch, lanes: &[&Instance; L]) -> Self {
        let per_lane =
            |get: &dyn Fn(&Instance) -> f64| -> [f64; L] { std::array::from_fn(|l| get(lanes[l])) };
        let sig = &batch.scenario.signals;
        let family =
            |signals: &[Signal], amp: &dyn Fn(&Instance) -> f64, ph: &dyn Fn(&Instance) -> f64| {
                signals
                    .iter()
                    .map(|s| LaneSignal::new(s, per_lane(amp), per_lane(ph)))
                    .collect::<Vec<_>>()
            };
        LaneSignals {
            r: LaneSignal::new(
                &sig.r,
                per_lane(&|i| i.amplitudes.D0),
                per_lane(&|i| i.phases.r),
            ),
            q: family(&sig.q, &|i| i.amplitudes.D1, &|i| i.phases.q),
            d0: family(&sig.d0, &|i| i.amplitudes.A0, &|i| i.phases.d0),
            d1: family(&sig.d1, &|i| i.amplitudes.A1, &|i| i.phases.d1),
            f: family(&sh.f_time, &|i| i.amplitudes.A, &|i| i.phases.f),
            waves: sh
                .waves
                .iter()
                .map(|w| {
                    LaneWave::new(
                        w.amp,
                        w.omega,
                        w.phase,
                        per_lane(&|i| i.amplitudes.A),
                        per_lane(&|i| i.phases.f),
                    )
                })
                .collect(),
        }
    }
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

impl<R: Real> LaneSups<R> {
    fn new(n: usize, lanes: usize) -> Self {
        LaneSups {
            track: aligned_zeros(n * lanes),
            est: aligned_zeros(n * lanes),
            closed_loop: aligned_zeros(n * lanes),
            sync: aligned_zeros(lanes),
            j: aligned_zeros(lanes),
        }
    }

    #[inline(always)]
    fn absorb(&mut self, o: &Observed<R>) {
        fold_max(&mut self.track, &o.track);
        fold_max(&mut self.est, &o.est);
        fold_max(&mut self.closed_loop, &o.closed_loop);
        fold_max(&mut self.sync, &o.sync);
        fold_max(&mut self.j, &o.j);
    }

    fn lane(&self, lane: usize, lanes: usize) -> Sups {
        let pick = |v: &[R]| lane_values(v, lane, lanes);
        Sups {
            track: pick(&self.track),
            est: pick(&self.est),
            closed_loop: pick(&self.closed_loop),
            sync: self.sync[lane].f64(),
            j: self.j[lane].f64(),
        }
    }
}

/// One lane's entries of a per-agent array (index i * lanes + lane), in f64.
fn lane_values<R: Real>(v: &[R], lane: usize, lanes: usize) -> Vec<f64> {
    v.iter()
        .skip(lane)
        .step_by(lanes)
        .map(|x| x.f64())
        .collect()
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

impl<R: Real> LaneInputs<R> {
    fn lane(&self, lane: usize, lanes: usize) -> Inputs {
        let pick = |v: &[R]| lane_values(v, lane, lanes);
        Inputs {
            r: self.r[lane].f64(),
            q: pick(&self.q),
            f: pick(&self.f),
            d0: pick(&self.d0),
            d1: pick(&self.d1),
        }
    }

    /// The running sups of every lane as the theorems' bounds use them (`measures` for all
    /// lanes at once, columns as the kernel's).
    #[inline(always)]
    fn measures_lanes<const L: usize>(&self, out: &mut LaneMeasures) {
        let n = self.f.len() / L;
        for (o, &x) in out.f.iter_mut().zip(self.f.iter()) {
            *o = x.f64();
        }
        for (o, &x) in out.q.iter_mut().zip(self.q.iter()) {
            *o = x.f64();
        }
        let (mut f_max, mut d0_max, mut d1_max) = ([0.0; L], [0.0; L], [0.0; L]);
        for i in 0..n {
            for lane in 0..L {
                let k = i * L + lane;
                f_max[lane] = f64::max(f_max[lane], out.f[k]);
                d0_max[lane] = f64::max(d0_max[lane], self.d0[k].f64());
                d1_max[lane] = f64::max(d1_max[lane], self.d1[k].f64());
            }
        }
        for lane in 0..L {
            out.r[lane] = self.r[lane].f64();
            out.f_spread[lane] = self.f_spread[lane].f64();
            out.d0_spread[lane] = self.d0_spread[lane].f64();
            out.d1_spread[lane] = self.d1_spread[lane].f64();
        }
        out.f_max.copy_from_slice(&f_max);
        out.d0_max.copy_from_slice(&d0_max);
        out.d1_max.copy_from_slice(&d1_max);
    }

    /// The running sups of one lane as the theorems' bounds use them.
    fn measures(&self, lane: usize, lanes: usize, out: &mut InputMeasures) {
        let n = out.f.len();
        out.r = self.r[lane].f64();
        out.f_max = 0.0;
        out.d0_max = 0.0;
        out.d1_max = 0.0;
        for i in 0..n {
            let k = i * lanes + lane;
            out.f[i] = self.f[k].f64();
            out.q[i] = self.q[k].f64();
            out.f_max = out.f_max.max(out.f[i]);
            out.d0_max = out.d0_max.max(self.d0[k].f64());
            out.d1_max = out.d1_max.max(self.d1[k].f64());
        }
        out.f_spread = self.f_spread[lane].f64();
        out.d0_spread = self.d0_spread[lane].f64();
        out.d1_spread = self.d1_spread[lane].f64();
    }
}

/// max_i v_i - min_i v_i per lane, for a per-agent array (index i * L + lane).
#[inline(always)]
fn spread<R: Real, const L: usize>(v: &[R]) -> [R; L] {
    let mut hi: [R; L] = v[..L].try_into().expect("one pack");
    let mut lo = hi;
    for c in v.chunks_exact(L) {
        let c: &[R; L] = c.try_into().expect("one pack");
        for lane in 0..L {
            hi[lane] = max(hi[lane], c[lane]);
            lo[lane] = min(lo[lane], c[lane]);
        }
    }
    std::array::from_fn(|lane| hi[lane] - lo[lane])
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
/// quantity is indexed `i * L + lane`, a field value `(j * F + field) * L + lane`. All hot loops
/// run over contiguous ranges of such arrays, which the compiler turns into full-width vector
/// instructions (loops over `[R; L]` packs were vectorised across packs, with gathers).
struct Chunk<'a, R: Real, const L: usize> {
    sh: &'a Shared<R>,
    count: usize,
    /// Dirichlet-Robin group: F = 2N + 1 fields per node (u_ref, u_1..u_N, w_1..w_N).
    dr: Lanes<R>,
    /// Observer group: N fields per node.
    qh: Lanes<R>,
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
    /// f_i on the whole grid at the current time (node-major as the state: index
    /// `j * N * L + i * L + lane`; empty where no lane has a source), for the reference
    /// `source_table` only: the steps form f node by node inside the sweep (`sources`).
    #[cfg(test)]
    source: Lanes<R>,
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
/// the absolute value). With `DQ` (the AVX-512 path) one AVX-512DQ instruction per vector does
/// both (`Real::raise_abs_dq`), where abs and max were two: the same bits for finite x. Blocks
/// of less than a vector (f32 blocks of 8, never run on that path) take the two.
#[inline(always)]
fn raise_abs<R: Real, const V: usize, const DQ: bool>(acc: &mut [R; V], x: [R; V]) {
    #[cfg(target_arch = "x86_64")]
    if DQ && (V * size_of::<R>()).is_multiple_of(64) {
        // SAFETY: DQ is set on the AVX-512 path only (`backend::cpu::isa`), which runs where
        // the processor has AVX-512DQ; the tests set it only where the processor has it
        unsafe { R::raise_abs_dq(acc, &x) };
        return;
    }
    for v in 0..V {
        acc[v] = raise(acc[v], x[v].abs());
    }
}

/// `cur += a * prev`, element by element, fused (one rounding).
#[inline(always)]
fn add_scaled<R: Real>(cur: &mut [R], prev: &[R], a: R) {
    for (c, &p) in cur.iter_mut().zip(prev) {
        *c = a.mul_add(p, *c);
    }
}

/// `cur = p * cur + s * next`, element by element (one backward Thomas step), the first
/// product fused into the sum.
#[inline(always)]
fn back_substitute<R: Real>(cur: &mut [R], next: &[R], p: R, s: R) {
    let n = cur.len().min(next.len());
    let (cur, next) = (&mut cur[..n], &next[..n]);
    for k in 0..n {
        cur[k] = p.mul_add(cur[k], s * next[k]);
    }
}

/// Forward step of u_i and w_i with the source: `cu = (cu + dt src) + m pu`, the same for w,
/// as `fma(m, pu, fma(dt, src, cu))`: with src = 0 the no-source step's `fma(m, pu, cu)`, so
/// that a lane whose f is 0 gets the same bits in a chunk with f as in one without (the GPU
/// twin keeps `(cu + m pu) + dt src`, where this also holds under any contraction). The
/// previous node's value enters the last operation only: one fused latency per node.
#[cfg(test)]
fn forward_with_source<R: Real>(
    cu: &mut [R],
    cw: &mut [R],
    pu: &[R],
    pw: &[R],
    src: &[R],
    dt: R,
    m: R,
) {
    for ((((cu, cw), &pu), &pw), &f) in cu.iter_mut().zip(cw.iter_mut()).zip(pu).zip(pw).zip(src) {
        *cu = m.mul_add(pu, dt.mul_add(f, *cu));
        *cw = m.mul_add(pw, dt.mul_add(f, *cw));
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

/// est_i = |q_i - qh_i(0)| and J_i = ||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||, J = max_i J_i.
#[inline(always)]
fn errors_and_closed_loop<R: Real, const L: usize>(o: &mut Observed<R>, q: &[R], qh0: &[R]) {
    for ((e, &a), &b) in o.est.iter_mut().zip(q).zip(qh0) {
        *e = (a - b).abs();
    }
    let nuref: &[R; L] = o.norm_uref[..].try_into().expect("one pack");
    let j: &mut [R; L] = (&mut o.j[..]).try_into().expect("one pack");
    *j = [R::ZERO; L];
    for (((cl, nu), nv), nq) in o
        .closed_loop
        .chunks_exact_mut(L)
        .zip(o.norm_u.chunks_exact(L))
        .zip(o.norm_v.chunks_exact(L))
        .zip(o.norm_qh.chunks_exact(L))
    {
        for lane in 0..L {
            cl[lane] = nu[lane] + nuref[lane] + nv[lane] + nq[lane];
            j[lane] = max(j[lane], cl[lane]);
        }
    }
}

/// Observer input and first forward row: `qh0 -= 2rh (4 w1 - 3 q - w2) / (2h)`.
#[inline(always)]
fn observer_input<R: Real>(qh0: &mut [R], w1: &[R], w2: &[R], q: &[R], two_rh: R, inv_2h: R) {
    let (three, four) = (R::of(3.0), R::of(4.0));
    for (((y, &a), &b), &c) in qh0.iter_mut().zip(w1).zip(w2).zip(q) {
        let g0 = (four * a - three * c - b) * inv_2h;
        *y = *y - two_rh * g0;
    }
}

/// `u += U0 phi_j + U1 psi_j`.
#[cfg(test)]
#[inline(always)]
fn apply_controls<R: Real>(u: &mut [R], u0: &[R], u1: &[R], phi: R, psi: R) {
    for ((u, &a), &b) in u.iter_mut().zip(u0).zip(u1) {
        *u = a.mul_add(phi, b.mul_add(psi, *u));
    }
}

/// Running norms of u_i, v_i = u_i - w_i and qh_i at one node.
#[cfg(test)]
#[inline(always)]
fn fold_norms<R: Real>(nu: &mut [R], nv: &mut [R], nq: &mut [R], u: &[R], w: &[R], qh: &[R]) {
    for (((((nu, nv), nq), &u), &w), &q) in nu
        .iter_mut()
        .zip(nv.iter_mut())
        .zip(nq.iter_mut())
        .zip(u)
        .zip(w)
        .zip(qh)
    {
        *nu = max(*nu, u.abs());
        *nv = max(*nv, (u - w).abs());
        *nq = max(*nq, q.abs());
    }
}

/// Tracking errors and the spread max_i u_i - min_i u_i at one node; updates sync and the
/// reference norm.
#[cfg(test)]
#[inline(always)]
fn fold_track_sync<R: Real, const L: usize>(
    track: &mut [R],
    sync: &mut [R],
    norm_uref: &mut [R],
    u: &[R],
    uref: &[R],
) {
    let uref: &[R; L] = uref.try_into().expect("one pack");
    let mut umax: [R; L] = u[..L].try_into().expect("one pack");
    let mut umin = umax;
    for (tr, ui) in track.chunks_exact_mut(L).zip(u.chunks_exact(L)) {
        let tr: &mut [R; L] = tr.try_into().expect("one pack");
        let ui: &[R; L] = ui.try_into().expect("one pack");
        for lane in 0..L {
            tr[lane] = max(tr[lane], (ui[lane] - uref[lane]).abs());
            umax[lane] = max(umax[lane], ui[lane]);
            umin[lane] = min(umin[lane], ui[lane]);
        }
    }
    for lane in 0..L {
        norm_uref[lane] = max(norm_uref[lane], uref[lane].abs());
        sync[lane] = max(sync[lane], umax[lane] - umin[lane]);
    }
}

/// One forward Thomas step of a block with the source, `fma(m, prev, fma(dt, f, cur))` lane by
/// lane (`forward_with_source`'s expression), for both forward sweeps with f.
#[inline(always)]
fn forward_step<R: Real, const V: usize>(
    cur: [R; V],
    prev: [R; V],
    f: [R; V],
    dt: R,
    m: R,
) -> [R; V] {
    let mut out = cur;
    for v in 0..V {
        out[v] = m.mul_add(prev[v], dt.mul_add(f[v], cur[v]));
    }
    out
}

/// Lanes per block of `Chunk::forward_walks`: one 512-bit vector of f32, two of f64.
const WALK_BLOCK: usize = 16;

/// f_i at node j for a block of V lanes, formed in registers (`AgentWalk`): a trait, not a
/// closure, because closures were compiled apart from the kernel's instruction set and called.
trait SourceAt<R, const V: usize> {
    fn at(&self, j: usize) -> [R; V];
}

/// f without waves: f_const.
struct Flat<R, const V: usize>([R; V]);

impl<R: Real, const V: usize> SourceAt<R, V> for Flat<R, V> {
    #[inline(always)]
    fn at(&self, _: usize) -> [R; V] {
        self.0
    }
}

/// One wave: f_const + (fs sin kx + fc cos kx), the time factors in registers.
struct OneWave<'s, R, const V: usize> {
    f0: [R; V],
    fs: [R; V],
    fc: [R; V],
    sin: &'s [R],
    cos: &'s [R],
}

impl<R: Real, const V: usize> SourceAt<R, V> for OneWave<'_, R, V> {
    #[inline(always)]
    fn at(&self, j: usize) -> [R; V] {
        let (s, c) = (self.sin[j], self.cos[j]);
        let mut f = self.f0;
        for v in 0..V {
            f[v] += self.fs[v] * s + self.fc[v] * c;
        }
        f
    }
}

/// Any number of waves, in order, the time factors read from the chunk's arrays at each node.
struct Waves<'s, R, const V: usize> {
    f0: [R; V],
    waves: &'s [Wave<R>],
    /// The waves' time factors, wave w's block at `w * lanes`.
    f_sin: &'s [R],
    f_cos: &'s [R],
    lanes: usize,
}

impl<R: Real, const V: usize> SourceAt<R, V> for Waves<'_, R, V> {
    #[inline(always)]
    fn at(&self, j: usize) -> [R; V] {
        let mut f = self.f0;
        for (w, wave) in self.waves.iter().enumerate() {
            let (s, c) = (wave.sin_kx[j], wave.cos_kx[j]);
            let at = w * self.lanes;
            let fs: &[R; V] = self.f_sin[at..at + V].try_into().expect("one block");
            let fc: &[R; V] = self.f_cos[at..at + V].try_into().expect("one block");
            for v in 0..V {
                f[v] += fs[v] * s + fc[v] * c;
            }
        }
        f
    }
}

/// One agent's forward sweep with the source along x, for one block of V lanes
/// (`Chunk::forward_walks`): u_i and w_i from node 1 to M, the previous node's values in
/// registers, f formed at each node, its running |f| in `fm`, and the max and min over agents
/// at each node in `hi`/`lo` (started by the first agent, closed into `spread` by the last).
struct AgentWalk<'s, R, const V: usize> {
    row: usize,
    /// The block's offsets of u_i and w_i in a row of the Dirichlet-Robin group.
    at_u: usize,
    at_w: usize,
    dt: R,
    dr_m: &'s [R],
}

impl<R: Real, const V: usize> AgentWalk<'_, R, V> {
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn run<const DQ: bool, const FIRST: bool, const LAST: bool>(
        &self,
        dr: &mut [R],
        form: &impl SourceAt<R, V>,
        fm: &mut [R; V],
        hi: &mut [R],
        lo: &mut [R],
        spread: &mut [R; V],
    ) {
        let (row, at_u, at_w, dt) = (self.row, self.at_u, self.at_w, self.dt);
        let block = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
        let (mut pu, mut pw) = (block(dr, at_u), block(dr, at_w));
        let extremes = hi.chunks_exact_mut(V).zip(lo.chunks_exact_mut(V));
        for (j, ((node, &mj), (h, l))) in dr
            .chunks_exact_mut(row)
            .zip(self.dr_m)
            .zip(extremes)
            .enumerate()
        {
            let f = form.at(j);
            raise_abs::<R, V, DQ>(fm, f);
            let (h, l): (&mut [R; V], &mut [R; V]) = (
                h.try_into().expect("one block"),
                l.try_into().expect("one block"),
            );
            if FIRST && LAST {
                // one agent: no spread (it stays 0, as max_i f_i - min_i f_i would)
            } else if FIRST {
                (*h, *l) = (f, f);
            } else {
                let (mut a, mut b) = (*h, *l);
                for v in 0..V {
                    a[v] = raise(a[v], f[v]);
                    b[v] = lower(b[v], f[v]);
                }
                if LAST {
                    for v in 0..V {
                        spread[v] = raise(spread[v], a[v] - b[v]);
                    }
                } else {
                    (*h, *l) = (a, b);
                }
            }
            if j > 0 {
                let u = forward_step(block(node, at_u), pu, f, dt, mj);
                let w = forward_step(block(node, at_w), pw, f, dt, mj);
                node[at_u..at_u + V].copy_from_slice(&u);
                node[at_w..at_w + V].copy_from_slice(&w);
                (pu, pw) = (u, w);
            }
        }
    }
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    fn new(sh: &'a Shared<R>, batch: &'a Batch, first: usize, count: usize) -> Self {
        let (n, m) = (sh.n, sh.m);
        let nf = 2 * n + 1;
        let zeros = |k: usize| aligned_zeros::<R>(k * L);
        let mut dr = zeros((m + 1) * nf);
        let mut qh = zeros((m + 1) * n);
        let fill = |v: &mut [R], at: usize, x: f64| v[at * L..(at + 1) * L].fill(R::of(x));
        for j in 0..=m {
            fill(&mut dr, j * nf, sh.init_uref[j]);
            for i in 0..n {
                fill(&mut dr, j * nf + 1 + i, sh.init_u[i][j]);
                fill(&mut dr, j * nf + 1 + n + i, sh.init_w[i][j]);
                fill(&mut qh, j * n + i, sh.init_qh[i][j]);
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
            #[cfg(test)]
            source: if has_f { zeros((m + 1) * n) } else { zeros(0) },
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

    /// Evaluates every signal at time t = step dt for every lane (in f64, then rounded), adds
    /// the tabulated inputs of the step (rounded, the same for every lane), then adds the
    /// random term a e (a and e rounded, one product in R: the GPU's operations; drawn once per
    /// hold interval).
    /// Families with a zero amplitude are skipped.
    #[inline(always)]
    fn eval_signals(&mut self, t: f64, step: usize) {
        let n = self.sh.n;
        let ls = &self.lane_signals;
        ls.r.eval(t, &mut self.r);
        for i in 0..n {
            let at = i * L..(i + 1) * L;
            ls.q[i].eval(t, &mut self.q[at.clone()]);
            ls.d0[i].eval(t, &mut self.d0[at.clone()]);
            ls.d1[i].eval(t, &mut self.d1[at.clone()]);
            if self.has_f {
                ls.f[i].eval(t, &mut self.f_const[at]);
            }
        }
        if self.has_f {
            for (w, wave) in ls.waves.iter().enumerate() {
                let at = w * L..(w + 1) * L;
                let (fs, fc) = (&mut self.f_sin[at.clone()], &mut self.f_cos[at]);
                wave.eval(t, fs, fc);
            }
        }
        let sh = self.sh;
        if let Some(tab) = sh.inputs.as_deref() {
            let row = tab.row_of_step[step] as usize;
            self.tab_row = row;
            let scale = &self.tab_scale;
            let add = |dst: &mut [R], values: &Option<Vec<f64>>| {
                if let Some(v) = values {
                    for i in 0..n {
                        let x = R::of(v[row * n + i]);
                        for lane in 0..L {
                            dst[i * L + lane] += x * scale[lane];
                        }
                    }
                }
            };
            add(&mut self.d0, &tab.d0);
            add(&mut self.d1, &tab.d1);
            if self.has_f {
                add(&mut self.f_const, &tab.f);
            }
        }
        if let Some(nz) = self.noise.as_mut() {
            let nl = n * L;
            let interval = nz.spec.interval(step);
            if nz.interval != Some(interval) {
                nz.interval = Some(interval);
                for i in 0..n {
                    for lane in 0..L {
                        let w = nz.spec.words(nz.ids[lane], i, interval);
                        let k = i * L + lane;
                        let draw = |a: f64, w: u32| R::of(a) * R::of(unit_signed(w));
                        nz.values[k] = draw(nz.d0[lane], w[0]);
                        nz.values[nl + k] = draw(nz.d1[lane], w[1]);
                        nz.values[2 * nl + k] = draw(nz.f[lane], w[2]);
                    }
                }
            }
            for k in 0..nl {
                self.d0[k] += nz.values[k];
                self.d1[k] += nz.values[nl + k];
                if self.has_f {
                    self.f_const[k] += nz.values[2 * nl + k];
                }
            }
        }
    }

    /// f_i at node j for every agent and lane into `src`; folds |f_i| into `f_max` and the
    /// spread into `f_spread` (node by node: the reference `source_table` is tested against).
    #[cfg(test)]
    fn source_at(&mut self, j: usize, src: &mut [R]) {
        let tab = self.sh.inputs.as_deref();
        let f_node = tab.and_then(|t| t.f_node.as_deref().map(|v| (v, t.nodes)));
        for i in 0..self.sh.n {
            let mut acc: [R; L] = self.f_const[i * L..(i + 1) * L]
                .try_into()
                .expect("one pack");
            let (start, end) = self.sh.wave_range[i];
            for w in start..end {
                let wave = &self.sh.waves[w];
                let (s, c) = (wave.sin_kx[j], wave.cos_kx[j]);
                let fs: [R; L] = self.f_sin[w * L..(w + 1) * L].try_into().expect("one pack");
                let fc: [R; L] = self.f_cos[w * L..(w + 1) * L].try_into().expect("one pack");
                for lane in 0..L {
                    acc[lane] += fs[lane] * s + fc[lane] * c;
                }
            }
            if let Some((v, nodes)) = f_node {
                let x = R::of(v[(self.tab_row * self.sh.n + i) * nodes + j]);
                for lane in 0..L {
                    acc[lane] += x * self.tab_scale[lane];
                }
            }
            src[i * L..(i + 1) * L].copy_from_slice(&acc);
        }
        fold_abs(&mut self.f_max, src);
        let sp = spread::<R, L>(src);
        fold_max(&mut self.f_spread, &sp);
    }

    /// f_i on the whole grid into `source`, with max_j |f_i| in `f_max` and max_j of the spread
    /// max_i f_i - min_i f_i in `f_spread`, lane block by lane block (64 bytes): for one agent
    /// and block the walk along x keeps the time factors and the running |f_i| in registers.
    /// The steps used it until the sweep formed f itself (`sources`); it stays as the reference
    /// that `sources` is tested against (and is tested against `source_at`). The same
    /// operations on the same values: f_const + (fs sin + fc cos) per wave in order, then the
    /// tabulated value; maxima in another order, which is exact.
    #[cfg(test)]
    fn source_table(&mut self) {
        if size_of::<R>() == 4 && L % 16 == 0 {
            self.source_table_blocks::<16>()
        } else {
            self.source_table_blocks::<8>()
        }
    }

    #[cfg(test)]
    fn source_table_blocks<const V: usize>(&mut self) {
        assert!(L % V == 0, "lane blocks tile the chunk");
        let sh = self.sh;
        let (n, m) = (sh.n, sh.m);
        let nl = n * L;
        let tab = sh.inputs.as_deref();
        let f_node = tab.and_then(|t| t.f_node.as_deref().map(|v| (v, t.nodes)));
        let table = &mut self.source[..(m + 1) * nl];
        let pack = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
        for i in 0..n {
            let (start, end) = sh.wave_range[i];
            let tabulated = f_node.map(|(v, nodes)| {
                let at = (self.tab_row * n + i) * nodes;
                &v[at..at + m + 1]
            });
            for lb in (0..L).step_by(V) {
                let k = i * L + lb;
                let f0 = pack(&self.f_const, k);
                if start == end {
                    for node in table.chunks_exact_mut(nl) {
                        node[k..k + V].copy_from_slice(&f0);
                    }
                }
                for w in start..end {
                    let wave = &sh.waves[w];
                    let (fs, fc) = (pack(&self.f_sin, w * L + lb), pack(&self.f_cos, w * L + lb));
                    let kx = wave.sin_kx[..=m].iter().zip(&wave.cos_kx[..=m]);
                    for (node, (&s, &c)) in table.chunks_exact_mut(nl).zip(kx) {
                        let slot: &mut [R; V] =
                            (&mut node[k..][..V]).try_into().expect("one block");
                        let mut f = if w == start { f0 } else { *slot };
                        for v in 0..V {
                            f[v] += fs[v] * s + fc[v] * c;
                        }
                        *slot = f;
                    }
                }
                let mut f_max = [R::ZERO; V];
                for (j, node) in table.chunks_exact_mut(nl).enumerate() {
                    let slot: &mut [R; V] = (&mut node[k..][..V]).try_into().expect("one block");
                    if let Some(x) = tabulated {
                        let x = R::of(x[j]);
                        let scale = pack(&self.tab_scale, lb);
                        for v in 0..V {
                            slot[v] += x * scale[v];
                        }
                    }
                    for v in 0..V {
                        f_max[v] = raise(f_max[v], slot[v].abs());
                    }
                }
                self.f_max[k..k + V].copy_from_slice(&f_max);
            }
        }
        for lb in (0..L).step_by(V) {
            let mut f_spread = [R::ZERO; V];
            for node in table.chunks_exact(nl) {
                let mut hi = pack(node, lb);
                let mut lo = hi;
                for i in 1..n {
                    let f = pack(node, i * L + lb);
                    for v in 0..V {
                        hi[v] = raise(hi[v], f[v]);
                        lo[v] = lower(lo[v], f[v]);
                    }
                }
                for v in 0..V {
                    f_spread[v] = raise(f_spread[v], hi[v] - lo[v]);
                }
            }
            self.f_spread[lb..lb + V].copy_from_slice(&f_spread);
        }
    }

    /// max_j |f_i(x_j)| over the whole grid (t = 0 only; steps fuse it into the sweep).
    fn f_max_on_grid(&mut self) {
        self.f_max.fill(R::ZERO);
        self.f_spread.fill(R::ZERO);
        if self.has_f {
            self.sources::<false, false>();
        }
    }

    /// f_i on the grid, node by node, with its running |f_i| in `f_max` and the spread
    /// max_i f_i - min_i f_i in `f_spread`; with `SWEEP`, each node's f_i goes straight into
    /// the forward sweep of u_i and w_i at that node (u_ref's sweep beside it), so f is never
    /// stored. Per node and agent, the lane block of f is formed in registers from the small
    /// per-agent arrays (f_const, the waves' time factors, `f_max`); blocks of the whole chunk
    /// in f32, 32 lanes in f64. The steps use it where f has a tabulated part on the grid
    /// (else the agent walks, `forward_walks`), and at t = 0 without `SWEEP`. The same
    /// operations on the same values as the table and the sweep through it (tested bit for
    /// bit): f = f + (fs sin + fc cos) from f_const per wave in order (not fused, so that a
    /// table of the same closed form gives the same bits, tests/inputs.rs), then the
    /// tabulated value; `fma(m, pu, fma(dt, f, cu))` for u and w.
    #[inline(always)]
    fn sources<const SWEEP: bool, const DQ: bool>(&mut self) {
        let tabulated = self
            .sh
            .inputs
            .as_deref()
            .is_some_and(|t| t.f_node.is_some());
        if tabulated {
            self.sources_tab::<SWEEP, true, DQ>()
        } else {
            self.sources_tab::<SWEEP, false, DQ>()
        }
    }

    /// `sources` with `TAB` = whether f has a tabulated part on the grid, fixed at compile
    /// time: with a branch on it inside the block, LLVM kept the f64 block of f in memory
    /// (stored whole, then reloaded in pieces: one reload took 9.5 % of an f64 run's samples).
    #[inline(always)]
    fn sources_tab<const SWEEP: bool, const TAB: bool, const DQ: bool>(&mut self) {
        if size_of::<R>() == 4 {
            self.sources_blocks::<L, SWEEP, TAB, DQ>()
        } else if L.is_multiple_of(32) {
            self.sources_blocks::<32, SWEEP, TAB, DQ>()
        } else {
            self.sources_blocks::<8, SWEEP, TAB, DQ>()
        }
    }

    #[inline(always)]
    fn sources_blocks<const V: usize, const SWEEP: bool, const TAB: bool, const DQ: bool>(
        &mut self,
    ) {
        assert!(L.is_multiple_of(V), "lane blocks tile the chunk");
        let sh = self.sh;
        let (n, m) = (sh.n, sh.m);
        let (nl, row) = (n * L, (2 * n + 1) * L);
        let (f_node, nodes) = match sh.inputs.as_deref() {
            Some(t) if TAB => (t.f_node.as_deref().expect("a tabulated f"), t.nodes),
            _ => (&[][..], 0),
        };
        let tab_row = self.tab_row;
        let tab_scale = &self.tab_scale[..];
        let pack = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
        let dt = sh.dt;
        let (f_const, f_sin, f_cos) = (&self.f_const[..nl], &self.f_sin[..], &self.f_cos[..]);
        let (f_max, f_spread) = (&mut self.f_max[..nl], &mut self.f_spread[..L]);
        let dr = &mut self.dr[..(m + 1) * row];
        for j in 0..=m {
            let mj = sh.dr_m[j];
            let (before, after) = dr.split_at_mut(j * row);
            let cur = &mut after[..row];
            let prev = if SWEEP && j > 0 {
                let prev = &before[(j - 1) * row..][..row];
                add_scaled(&mut cur[..L], &prev[..L], mj);
                prev
            } else {
                &[][..]
            };
            for lb in (0..L).step_by(V) {
                let (mut hi, mut lo) = ([R::ZERO; V], [R::ZERO; V]);
                for i in 0..n {
                    let k = i * L + lb;
                    let mut f = pack(f_const, k);
                    let (start, end) = sh.wave_range[i];
                    for w in start..end {
                        let wave = &sh.waves[w];
                        let (s, c) = (wave.sin_kx[j], wave.cos_kx[j]);
                        let (fs, fc) = (pack(f_sin, w * L + lb), pack(f_cos, w * L + lb));
                        for v in 0..V {
                            f[v] += fs[v] * s + fc[v] * c;
                        }
                    }
                    if TAB {
                        let x = R::of(f_node[(tab_row * n + i) * nodes + j]);
                        let scale = pack(tab_scale, lb);
                        for v in 0..V {
                            f[v] += x * scale[v];
                        }
                    }
                    // on a copy: in place, the f64 loop was left scalar
                    let fm: &mut [R; V] = (&mut f_max[k..][..V]).try_into().expect("one block");
                    let mut acc = *fm;
                    raise_abs::<R, V, DQ>(&mut acc, f);
                    *fm = acc;
                    if i == 0 {
                        (hi, lo) = (f, f);
                    } else {
                        for v in 0..V {
                            hi[v] = raise(hi[v], f[v]);
                            lo[v] = lower(lo[v], f[v]);
                        }
                    }
                    if SWEEP && j > 0 {
                        let (at_u, at_w) = (L + k, L + nl + k);
                        let (pu, pw) = (pack(prev, at_u), pack(prev, at_w));
                        let u = forward_step(pack(cur, at_u), pu, f, dt, mj);
                        let w = forward_step(pack(cur, at_w), pw, f, dt, mj);
                        cur[at_u..at_u + V].copy_from_slice(&u);
                        cur[at_w..at_w + V].copy_from_slice(&w);
                    }
                }
                let sp: &mut [R; V] = (&mut f_spread[lb..][..V]).try_into().expect("one block");
                let mut acc = *sp;
                for v in 0..V {
                    acc[v] = raise(acc[v], hi[v] - lo[v]);
                }
                *sp = acc;
            }
        }
    }

    /// The forward sweep with the source (f without a tabulated part on the grid) agent by
    /// agent along x, one block of `WALK_BLOCK` lanes at a time (`AgentWalk`): the agent's time
    /// factors, its running |f_i| and the previous node's u_i and w_i stay in registers, and
    /// only the max and min over agents at each node wait in `f_hi`/`f_lo` (2 (M + 1) rows of
    /// 64 or 128 bytes, in L1). The same operations on the same values as `sources` (tested bit
    /// for bit): f, |f|, the spread and `fma(m, prev, fma(dt, f, cur))` per node, lane by lane;
    /// only the order of independent lanes and agents changed. u_ref's sweep is the plain one.
    #[inline(always)]
    fn forward_walks<const DQ: bool>(&mut self) {
        if L >= WALK_BLOCK {
            self.forward_walks_blocks::<WALK_BLOCK, DQ>()
        } else {
            self.forward_walks_blocks::<8, DQ>()
        }
    }

    #[inline(always)]
    fn forward_walks_blocks<const V: usize, const DQ: bool>(&mut self) {
        assert!(
            L.is_multiple_of(V) && V <= WALK_BLOCK,
            "lane blocks tile the chunk"
        );
        let sh = self.sh;
        let (n, m) = (sh.n, sh.m);
        let (nl, row) = (n * L, (2 * n + 1) * L);
        let dr = &mut self.dr[..(m + 1) * row];
        for j in 1..=m {
            let (before, after) = dr.split_at_mut(j * row);
            add_scaled(&mut after[..L], &before[(j - 1) * row..][..L], sh.dr_m[j]);
        }
        let (hi, lo) = (&mut self.f_hi[..(m + 1) * V], &mut self.f_lo[..(m + 1) * V]);
        let block = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
        for lb in (0..L).step_by(V) {
            let mut spread = [R::ZERO; V];
            for i in 0..n {
                let k = i * L + lb;
                let walk = AgentWalk {
                    row,
                    at_u: L + k,
                    at_w: L + nl + k,
                    dt: sh.dt,
                    dr_m: &sh.dr_m[..=m],
                };
                let mut fm = block(&self.f_max, k);
                let f0 = block(&self.f_const, k);
                let (start, end) = sh.wave_range[i];
                macro_rules! go {
                    ($form:expr) => {
                        match (i == 0, i == n - 1) {
                            (true, true) => {
                                walk.run::<DQ, true, true>(dr, &$form, &mut fm, hi, lo, &mut spread)
                            }
                            (true, false) => walk.run::<DQ, true, false>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                            (false, true) => walk.run::<DQ, false, true>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                            (false, false) => walk.run::<DQ, false, false>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                        }
                    };
                }
                if end == start {
                    go!(Flat(f0));
                } else if end == start + 1 {
                    let wave = &sh.waves[start];
                    let at = start * L + lb;
                    go!(OneWave {
                        f0,
                        fs: block(&self.f_sin, at),
                        fc: block(&self.f_cos, at),
                        sin: &wave.sin_kx[..=m],
                        cos: &wave.cos_kx[..=m],
                    });
                } else {
                    go!(Waves {
                        f0,
                        waves: &sh.waves[start..end],
                        f_sin: &self.f_sin[start * L + lb..],
                        f_cos: &self.f_cos[start * L + lb..],
                        lanes: L,
                    });
                }
                self.f_max[k..k + V].copy_from_slice(&fm);
            }
            let sp: &mut [R; V] = (&mut self.f_spread[lb..][..V])
                .try_into()
                .expect("one block");
            for v in 0..V {
                sp[v] = raise(sp[v], spread[v]);
            }
        }
    }

    /// The Dirichlet values of the particular parts in row 0 (r for u_ref, q_i for u_i and w_i)
    /// and this step's source maxima reset, before a forward sweep.
    #[inline(always)]
    fn start_forward(&mut self) {
        let nl = self.sh.n * L;
        self.dr[..L].copy_from_slice(&self.r);
        self.dr[L..L + nl].copy_from_slice(&self.q);
        self.dr[L + nl..L + 2 * nl].copy_from_slice(&self.q);
        self.f_max.fill(R::ZERO);
        self.f_spread.fill(R::ZERO);
    }

    /// Steps 1-2: forward sweep of u_ref (Dirichlet r), u_i and w_i (Dirichlet q_i, source f_i);
    /// the Robin fluxes of these particular parts are zero.
    #[inline(always)]
    fn forward_dirichlet_robin<const DQ: bool>(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        self.start_forward();
        if self.has_f {
            let tabulated = self
                .sh
                .inputs
                .as_deref()
                .is_some_and(|t| t.f_node.is_some());
            if tabulated {
                self.sources::<true, DQ>();
            } else {
                self.forward_walks::<DQ>();
            }
            return;
        }
        for j in 1..=m {
            let mj = self.sh.dr_m[j];
            let (before, after) = self.dr.split_at_mut(j * row);
            add_scaled(&mut after[..row], &before[(j - 1) * row..], mj);
        }
    }

    /// `forward_dirichlet_robin` through the table of f on the grid (`source_table`, then the
    /// sweep reads it): the reference the sweeps that form f as they go (`forward_walks`,
    /// `sources`) are tested against.
    #[cfg(test)]
    fn forward_dirichlet_robin_table(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let nl = n * L;
        self.start_forward();
        if self.has_f {
            self.source_table();
        }
        let dt = self.sh.dt;
        for j in 1..=m {
            let mj = self.sh.dr_m[j];
            let (before, after) = self.dr.split_at_mut(j * row);
            let prev = &before[(j - 1) * row..];
            let cur = &mut after[..row];
            if self.has_f {
                add_scaled(&mut cur[..L], &prev[..L], mj);
                let (cu, cw) = cur[L..].split_at_mut(nl);
                let (pu, pw) = prev[L..].split_at(nl);
                let src = &self.source[j * nl..(j + 1) * nl];
                forward_with_source(cu, cw, pu, pw, src, dt, mj);
            } else {
                add_scaled(cur, prev, mj);
            }
        }
    }

    /// Backward sweep of the whole Dirichlet-Robin group.
    #[inline(always)]
    fn backward_dirichlet_robin(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let pm = self.sh.dr_p[m];
        for c in &mut self.dr[m * row..(m + 1) * row] {
            *c *= pm;
        }
        for j in (1..m).rev() {
            let (before, after) = self.dr.split_at_mut((j + 1) * row);
            back_substitute(
                &mut before[j * row..],
                &after[..row],
                self.sh.dr_p[j],
                self.sh.dr_s[j],
            );
        }
    }

    /// Step 3: observer input g0_i = w_x(0) (second-order formula, w_i(0) = q_i) and the
    /// Neumann-Robin solve of qh_i.
    #[inline(always)]
    fn observer(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let nl = n * L;
        let (two_rh, inv_2h) = (self.sh.two_rh, self.sh.inv_2h);
        let w1 = &self.dr[row + L + nl..2 * row];
        let w2 = &self.dr[2 * row + L + nl..3 * row];
        observer_input(&mut self.qh[..nl], w1, w2, &self.q, two_rh, inv_2h);
        for j in 1..=m {
            let (before, after) = self.qh.split_at_mut(j * nl);
            add_scaled(&mut after[..nl], &before[(j - 1) * nl..], self.sh.nr_m[j]);
        }
        let pm = self.sh.nr_p[m];
        for c in &mut self.qh[m * nl..(m + 1) * nl] {
            *c *= pm;
        }
        for j in (0..m).rev() {
            let (before, after) = self.qh.split_at_mut((j + 1) * nl);
            back_substitute(
                &mut before[j * nl..],
                &after[..nl],
                self.sh.nr_p[j],
                self.sh.nr_s[j],
            );
        }
    }

    /// Steps 4-5: U0_i, then the boundary values z_i = u_i(1) from the cycle
    /// z_i = a_i + b_i z_{i-1}, solved in O(N), then U1_i (eq. `control lawv`).
    #[inline(always)]
    fn controls(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let nl = n * L;
        let (phi_m, psi_m) = (self.sh.phi[m], self.sh.psi[m]);
        let last = &self.dr[m * row..(m + 1) * row];
        let (uref_m, uhat_m) = (&last[..L], &last[L..L + nl]);
        let one = R::of(1.0);
        for k in 0..nl {
            self.u0[k] = self.r[k % L] - self.qh[k] + self.d0[k];
        }
        // Unroll the cycle once: z_i = A_i + B_i z_N, A in z, B in cyc_b.
        for i in 0..n {
            for lane in 0..L {
                let k = i * L + lane;
                let g = self.gains[k];
                let a = uhat_m[k] + self.u0[k] * phi_m + psi_m * (self.d1[k] - g * uref_m[lane]);
                let b = psi_m * g;
                if i == 0 {
                    self.z[k] = a;
                    self.cyc_b[k] = b;
                } else {
                    self.z[k] = a + b * self.z[k - L];
                    self.cyc_b[k] = b * self.cyc_b[k - L];
                }
            }
        }
        let lastk = (n - 1) * L;
        for lane in 0..L {
            self.z[lastk + lane] = self.z[lastk + lane] / (one - self.cyc_b[lastk + lane]);
        }
        for i in 0..n - 1 {
            for lane in 0..L {
                let k = i * L + lane;
                self.z[k] = self.z[k] + self.cyc_b[k] * self.z[lastk + lane];
            }
        }
        for i in 0..n {
            let prev = if i == 0 { n - 1 } else { i - 1 };
            for lane in 0..L {
                let k = i * L + lane;
                self.u1[k] = self.gains[k] * (self.z[prev * L + lane] - uref_m[lane]) + self.d1[k];
            }
        }
    }

    /// Step 6 and the metrics in one pass: u_i = uhat_i + U0_i phi + U1_i psi (phi_0 = 1 and
    /// psi_0 = 0 give u_i(0) = q_i + U0_i), then the max norms over j = 0..M.
    /// Without controls it only observes (used at t = 0).
    /// Lane blocks (`combine_and_observe_blocks`) of 256 bytes in f32 (a wide chunk's 64 lanes)
    /// and 128 bytes in f64 (16 lanes), else of the whole narrow chunk: each walk along x then
    /// has 4 (f32) or 2 (f64) 512-bit vectors per running norm, independent operations to
    /// overlap, where one vector per norm left the walk waiting on each maximum in turn.
    /// Measured (`kernel_stages_speed`, one thread, 64 f32 or 32 f64 lanes, aligned arrays,
    /// ns per instance-step; docs/BENCHMARKS.md): AVX-512 f32 239–312 (16 lanes) → 156–166
    /// (64), f64 464–511 (8) → 313–361 (16; 32 lanes: 318–334); the AVX2 path f32 209–260 for
    /// 16 and 215–238 for 64 lanes, f64 408–531 (8) → 410–414 (16).
    #[inline(always)]
    fn combine_and_observe<const DQ: bool>(&mut self, apply_controls: bool) {
        if size_of::<R>() == 4 && L.is_multiple_of(64) {
            self.combine_and_observe_blocks::<64, DQ>(apply_controls)
        } else if L.is_multiple_of(16) {
            self.combine_and_observe_blocks::<16, DQ>(apply_controls)
        } else {
            self.combine_and_observe_blocks::<8, DQ>(apply_controls)
        }
    }

    /// `combine_and_observe` node by node, over whole rows (the reference the lane blocks are
    /// tested against).
    #[cfg(test)]
    #[inline(always)]
    fn combine_and_observe_nodes(&mut self, apply_controls: bool) {
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let nl = n * L;
        let o = &mut self.obs;
        for v in [
            &mut o.track,
            &mut o.norm_u,
            &mut o.norm_v,
            &mut o.norm_qh,
            &mut o.norm_uref,
            &mut o.sync,
        ] {
            v.fill(R::ZERO);
        }
        for j in 0..=m {
            let (phi, psi) = (self.sh.phi[j], self.sh.psi[j]);
            let (uref, rest) = self.dr[j * row..(j + 1) * row].split_at_mut(L);
            let (u, w) = rest.split_at_mut(nl);
            if apply_controls {
                self::apply_controls(u, &self.u0, &self.u1, phi, psi);
            }
            let qh = &self.qh[j * nl..(j + 1) * nl];
            fold_norms(&mut o.norm_u, &mut o.norm_v, &mut o.norm_qh, u, w, qh);
            fold_track_sync::<R, L>(&mut o.track, &mut o.sync, &mut o.norm_uref, u, uref);
        }
        errors_and_closed_loop::<R, L>(o, &self.q, &self.qh[..nl]);
    }

    /// `combine_and_observe` lane block by lane block: for V lanes and one agent the
    /// walk along x keeps the control coefficients and the four running norms in registers and
    /// touches u_i, w_i, qh_i and u_ref once per node (the node-major walk loads and stores every
    /// accumulator at every node). The same operations on the same values; a max is exact in
    /// any order, so the bits are those of the node-major walk.
    #[inline(always)]
    fn combine_and_observe_blocks<const V: usize, const DQ: bool>(&mut self, apply_controls: bool) {
        assert!(L % V == 0, "lane blocks tile the chunk");
        let (n, m) = (self.sh.n, self.sh.m);
        let row = (2 * n + 1) * L;
        let nl = n * L;
        let (phi, psi) = (&self.sh.phi[..=m], &self.sh.psi[..=m]);
        let dr = &mut self.dr[..(m + 1) * row];
        let qh = &self.qh[..(m + 1) * nl];
        let o = &mut self.obs;
        let pack = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
        for lb in (0..L).step_by(V) {
            for i in 0..n {
                let k = i * L + lb;
                let (u0, u1) = (pack(&self.u0, k), pack(&self.u1, k));
                let (mut nu, mut nv, mut nq, mut tr) =
                    ([R::ZERO; V], [R::ZERO; V], [R::ZERO; V], [R::ZERO; V]);
                // node by node, rows and coefficients as iterators (no index arithmetic or
                // bounds checks on the state in the loop)
                let (at_w, at_u) = ((1 + n + i) * L + lb, (1 + i) * L + lb);
                for ((node, qh_node), (&phi, &psi)) in dr
                    .chunks_exact_mut(row)
                    .zip(qh.chunks_exact(nl))
                    .zip(phi.iter().zip(psi))
                {
                    let uref: [R; V] = node[lb..][..V].try_into().expect("one block");
                    let w: [R; V] = node[at_w..][..V].try_into().expect("one block");
                    let q: [R; V] = qh_node[k..][..V].try_into().expect("one block");
                    let slot: &mut [R; V] = (&mut node[at_u..][..V]).try_into().expect("one block");
                    let mut u = *slot;
                    if apply_controls {
                        for v in 0..V {
                            u[v] = u0[v].mul_add(phi, u1[v].mul_add(psi, u[v]));
                        }
                    }
                    let (mut v_i, mut e_i) = ([R::ZERO; V], [R::ZERO; V]);
                    for v in 0..V {
                        (v_i[v], e_i[v]) = (u[v] - w[v], u[v] - uref[v]);
                    }
                    raise_abs::<R, V, DQ>(&mut nu, u);
                    raise_abs::<R, V, DQ>(&mut nv, v_i);
                    raise_abs::<R, V, DQ>(&mut nq, q);
                    raise_abs::<R, V, DQ>(&mut tr, e_i);
                    *slot = u;
                }
                o.norm_u[k..k + V].copy_from_slice(&nu);
                o.norm_v[k..k + V].copy_from_slice(&nv);
                o.norm_qh[k..k + V].copy_from_slice(&nq);
                o.track[k..k + V].copy_from_slice(&tr);
            }
            let (mut sync, mut nuref) = ([R::ZERO; V], [R::ZERO; V]);
            for j in 0..=m {
                let base = j * row;
                let uref = pack(dr, base + lb);
                let mut hi = pack(dr, base + L + lb);
                let mut lo = hi;
                for i in 1..n {
                    let u = pack(dr, base + (1 + i) * L + lb);
                    for v in 0..V {
                        hi[v] = raise(hi[v], u[v]);
                        lo[v] = lower(lo[v], u[v]);
                    }
                }
                for v in 0..V {
                    nuref[v] = raise(nuref[v], uref[v].abs());
                    sync[v] = raise(sync[v], hi[v] - lo[v]);
                }
            }
            o.sync[lb..lb + V].copy_from_slice(&sync);
            o.norm_uref[lb..lb + V].copy_from_slice(&nuref);
        }
        errors_and_closed_loop::<R, L>(o, &self.q, &self.qh[..nl]);
    }

    /// Folds this step's observations and inputs into the running sups.
    #[inline(always)]
    fn absorb(&mut self, settled: bool) {
        self.sup.absorb(&self.obs);
        if settled {
            self.settled.absorb(&self.obs);
        }
        let inp = &mut self.inputs;
        fold_abs(&mut inp.r, &self.r);
        fold_abs(&mut inp.q, &self.q);
        fold_max(&mut inp.f, &self.f_max);
        fold_abs(&mut inp.d0, &self.d0);
        fold_abs(&mut inp.d1, &self.d1);
        fold_max(&mut inp.f_spread, &self.f_spread);
        fold_max(&mut inp.d0_spread, &spread::<R, L>(&self.d0));
        fold_max(&mut inp.d1_spread, &spread::<R, L>(&self.d1));
    }

    /// One step n -> n+1 at t' = t_{n+1}.
    #[inline(always)]
    fn step<const DQ: bool>(&mut self, t: f64, step: usize) {
        self.eval_signals(t, step);
        self.forward_dirichlet_robin::<DQ>();
        self.backward_dirichlet_robin();
        self.observer();
        self.controls();
        self.combine_and_observe::<DQ>(true);
    }

    /// The first lane whose boundary values or controls are not finite. Any non-finite value
    /// reaches z, U0 and qh(0) within the step: each solve is dense (the inverse of an
    /// irreducible M-matrix is positive), so one bad node spoils its whole field.
    fn non_finite_lane(&self) -> Option<usize> {
        // one branch-free pass first (the padding lanes repeat the chunk's last instance, so
        // they are non-finite only with it); the search by lane only when something is
        let nl = self.sh.n * L;
        let (z, u0, qh) = (&self.z[..nl], &self.u0[..nl], &self.qh[..nl]);
        let any = z
            .iter()
            .zip(u0)
            .zip(qh)
            .fold(false, |bad, ((&z, &u0), &qh)| {
                bad | !(z + u0 + qh).is_finite()
            });
        if !any {
            return None;
        }
        (0..self.count).find(|&lane| {
            (0..self.sh.n).any(|i| {
                let k = i * L + lane;
                !(self.z[k] + self.u0[k] + self.qh[k]).is_finite()
            })
        })
    }

    /// Copies the observations of one lane into the snapshot buffer.
    fn snapshot(&mut self, lane: usize, t: f64) {
        let o = &self.obs;
        let s = &mut self.snap;
        s.t = t;
        s.norm_uref = o.norm_uref[lane].f64();
        s.sync = o.sync[lane].f64();
        s.j = o.j[lane].f64();
        s.inputs.r = self.r[lane].abs().f64();
        for i in 0..self.sh.n {
            let k = i * L + lane;
            s.track[i] = o.track[k].f64();
            s.est[i] = o.est[k].f64();
            s.norm_u[i] = o.norm_u[k].f64();
            s.norm_v[i] = o.norm_v[k].f64();
            s.norm_qh[i] = o.norm_qh[k].f64();
            s.closed_loop[i] = o.closed_loop[k].f64();
            s.inputs.q[i] = self.q[k].abs().f64();
            s.inputs.f[i] = self.f_max[k].f64();
            s.inputs.d0[i] = self.d0[k].abs().f64();
            s.inputs.d1[i] = self.d1[k].abs().f64();
        }
    }

    /// The norms of every lane's current state, as initial data of the theorems' bounds:
    /// `InitialNorms::new` of each lane's profiles (`initial_norms`), the same bits (the same
    /// f64 values, maxima in any order; the spreads as there), in one pass over the chunk's
    /// state instead of copying out and folding each lane's (3N + 1)(M + 1) values. The state
    /// is finite here (`non_finite_lane` comes first), so the maxima need not skip NaN
    /// (`raise`, `lower`: one vector instruction instead of three). Blocks of V lanes, one
    /// vector of f64 each: 4 on the AVX2 path, 8 on the AVX-512 one.
    #[inline(always)]
    fn initial_norms_lanes<const V: usize>(&self) -> Vec<InitialNorms> {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let mut q_tilde = vec![0.0; n * L];
        let (mut track, mut u_max, mut v_max, mut qh_max) =
            ([0.0; L], [0.0; L], [0.0; L], [0.0; L]);
        let (mut uref_max, mut sync, mut q_tilde_sync) = ([0.0; L], [0.0; L], [0.0; L]);
        // blocks of V lanes (one vector of f64) over the whole state, their maxima in
        // registers: over whole rows of L lanes they went through memory at every agent and
        // node (1.2 % of a 200-step run)
        assert!(L.is_multiple_of(V), "lane blocks tile the chunk");
        let spread = |hi: f64, lo: f64| if hi >= lo { hi - lo } else { 0.0 };
        for b in (0..L).step_by(V) {
            let (mut tr, mut um, mut vm, mut qm) = ([0.0; V], [0.0; V], [0.0; V], [0.0; V]);
            let (mut rm, mut sy, mut qs) = ([0.0; V], [0.0; V], [0.0; V]);
            for j in 0..=m {
                let row = &self.dr[j * nf * L..(j + 1) * nf * L];
                let qh_row = &self.qh[j * n * L..(j + 1) * n * L];
                let pick = |v: &[R], at: usize| -> [R; V] {
                    v[at * L + b..at * L + b + V].try_into().expect("one block")
                };
                let uref = pick(row, 0).map(R::f64);
                for w in 0..V {
                    rm[w] = raise(rm[w], uref[w].abs());
                }
                let (mut u_hi, mut u_lo) = ([f64::NEG_INFINITY; V], [f64::INFINITY; V]);
                let (mut q_hi, mut q_lo) = ([f64::NEG_INFINITY; V], [f64::INFINITY; V]);
                for i in 0..n {
                    let (ur, wr, qr) = (pick(row, 1 + i), pick(row, 1 + n + i), pick(qh_row, i));
                    let qt_max = &mut q_tilde[i * L + b..i * L + b + V];
                    for w in 0..V {
                        let (u, v, qh) = (ur[w].f64(), (ur[w] - wr[w]).f64(), qr[w].f64());
                        let qt = u - v - qh;
                        qt_max[w] = raise(qt_max[w], qt.abs());
                        tr[w] = raise(tr[w], (u - uref[w]).abs());
                        um[w] = raise(um[w], u.abs());
                        vm[w] = raise(vm[w], v.abs());
                        qm[w] = raise(qm[w], qh.abs());
                        (u_hi[w], u_lo[w]) = (raise(u_hi[w], u), lower(u_lo[w], u));
                        (q_hi[w], q_lo[w]) = (raise(q_hi[w], qt), lower(q_lo[w], qt));
                    }
                }
                for w in 0..V {
                    sy[w] = raise(sy[w], spread(u_hi[w], u_lo[w]));
                    qs[w] = raise(qs[w], spread(q_hi[w], q_lo[w]));
                }
            }
            let lanes = b..b + V;
            track[lanes.clone()].copy_from_slice(&tr);
            u_max[lanes.clone()].copy_from_slice(&um);
            v_max[lanes.clone()].copy_from_slice(&vm);
            qh_max[lanes.clone()].copy_from_slice(&qm);
            uref_max[lanes.clone()].copy_from_slice(&rm);
            sync[lanes.clone()].copy_from_slice(&sy);
            q_tilde_sync[lanes].copy_from_slice(&qs);
        }
        (0..L)
            .map(|lane| {
                let q_tilde: Vec<f64> = (0..n).map(|i| q_tilde[i * L + lane]).collect();
                InitialNorms {
                    q_tilde_max: q_tilde.iter().fold(0.0, |a: f64, &b| a.max(b)),
                    q_tilde,
                    track_max: track[lane],
                    sync_max: sync[lane],
                    q_tilde_sync_max: q_tilde_sync[lane],
                    u_max: u_max[lane],
                    uref: uref_max[lane],
                    v_max: v_max[lane],
                    qh_max: qh_max[lane],
                }
            })
            .collect()
    }

    /// The norms of one lane's current state, as initial data of the theorems' bounds (the
    /// reference `initial_norms_lanes` is tested against).
    #[cfg(test)]
    fn initial_norms(&self, lane: usize) -> InitialNorms {
        let (n, m) = (self.sh.n, self.sh.m);
        let f = self.field_sample(lane, 0.0).fields;
        let field = |k: usize| f[k * (m + 1)..(k + 1) * (m + 1)].to_vec();
        let u: Vec<Vec<f64>> = (0..n).map(|i| field(1 + i)).collect();
        let v: Vec<Vec<f64>> = (0..n).map(|i| field(1 + n + i)).collect();
        let qh: Vec<Vec<f64>> = (0..n).map(|i| field(1 + 2 * n + i)).collect();
        InitialNorms::new(&u, &v, &qh, &field(0))
    }

    /// Profiles of u_ref, u_i, v_i = u_i - w_i and qh_i of one lane.
    fn field_sample(&self, lane: usize, t: f64) -> FieldSample {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let at = |j: usize, f: usize| self.dr[(j * nf + f) * L + lane];
        let mut fields = Vec::with_capacity((3 * n + 1) * (m + 1));
        fields.extend((0..=m).map(|j| at(j, 0).f64()));
        for i in 0..n {
            fields.extend((0..=m).map(|j| at(j, 1 + i).f64()));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| (at(j, 1 + i) - at(j, 1 + n + i)).f64()));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| self.qh[(j * n + i) * L + lane].f64()));
        }
        FieldSample { t, fields }
    }
}

/// Runs instances `first..first + count` (count <= L) over the whole horizon; `DQ`: the
/// processor has AVX-512DQ and the caller is compiled for it (see `raise_abs`).
#[inline(always)]
pub(crate) fn run_chunk<R: Real, const L: usize, const DQ: bool>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    debug_assert!(count >= 1 && count <= L);
    let n = sh.n;
    let steps = batch.grid.steps;
    let mut chunk = Chunk::<R, L>::new(sh, batch, first, count);
    let tr = &batch.trace;
    let traced: Vec<(usize, usize)> = tr
        .instances
        .iter()
        .filter(|&&b| b >= first && b < first + count && tr.every > 0)
        .map(|&b| b - first)
        .enumerate()
        .map(|(k, lane)| (lane, k))
        .collect();
    let mut traces: Vec<Trace> = traced
        .iter()
        .map(|&(lane, _)| Trace {
            instance: first + lane,
            ..Trace::default()
        })
        .collect();

    // the theorem check: its constants and Theorem 3's pairs per gain vector, shared by the
    // lanes with those gains (a lane with its predecessor's gains, bit for bit, uses its check:
    // most batches share one gain vector); the per-step state of every lane is `LaneCheck`'s
    let spec = batch.theorems.as_ref();
    let mut distinct: Vec<TheoremCheck> = Vec::new();
    let mut check_of: Vec<Option<usize>> = Vec::with_capacity(count);
    for lane in 0..count {
        let gains = &batch.instances[first + lane].gains;
        let same = lane > 0 && {
            let before = &batch.instances[first + lane - 1].gains;
            before.len() == gains.len()
                && before
                    .iter()
                    .zip(gains)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        };
        let check = if same {
            check_of[lane - 1]
        } else {
            spec.and_then(|spec| {
                let constants = Constants::new(gains, sh.l, true).ok()?;
                let data = BoundData {
                    lambda: sh.lambda,
                    l: sh.l,
                    constants,
                    initial: sh.initial_norms.clone(),
                };
                distinct.push(TheoremCheck::new(data, sh.h, spec.sigma.sigma.len()));
                Some(distinct.len() - 1)
            })
        };
        check_of.push(check);
    }
    let checks: Vec<Option<&TheoremCheck>> =
        check_of.iter().map(|k| k.map(|k| &distinct[k])).collect();
    let start_step = spec.map_or(1, |s| {
        s.start_step
            .unwrap_or_else(|| CheckSpec::default_start_step(sh.h, sh.alpha, sh.t0_dt))
            .max(1)
    });
    let mut measures = InputMeasures {
        f: vec![0.0; n],
        q: vec![0.0; n],
        ..Default::default()
    };
    // the per-step check runs across the chunk's lanes (`theory::lanes`, the same bits as
    // `TheoremCheck::observe`); the scalar checks keep the constants for the report
    let mut lane_check = spec
        .filter(|_| checks.iter().any(|c| c.is_some()))
        .map(|spec| LaneCheck::<L>::new(n, sh.h, sh.l, spec, &checks));

    for step in 0..=steps {
        let t = step as f64 * sh.t0_dt;
        if step % Cancel::POLL_STEPS == 0 {
            cancel::check(batch.cancel.as_ref())?;
        }
        if step == 0 {
            chunk.eval_signals(0.0, 0);
            chunk.f_max_on_grid();
            chunk.combine_and_observe::<DQ>(false);
        } else {
            chunk.step::<DQ>(t, step);
            if let Some(lane) = chunk.non_finite_lane() {
                return Err(Error::NonFinite {
                    instance: first + lane,
                    t,
                    step,
                });
            }
        }
        chunk.absorb(step >= batch.settle_step);
        // The theorems assume compatible initial data (eq. `CC`); the given data need not be,
        // and the scheme imposes the boundary values from the first step on. So each theorem
        // is applied to the trajectory from t0 = start_step dt (default max(2 dt, 25 h^2 / alpha),
        // docs/theorems.md), with the state at t0 as its initial data
        // (the system is autonomous: a bound from t0 holds for every t >= t0).
        if let (Some(spec), Some(lc)) = (spec, lane_check.as_mut())
            && step >= start_step
        {
            let t0 = start_step as f64 * sh.t0_dt;
            if step == start_step {
                // one vector of f64 per block: 512 bits on the AVX-512 path (DQ), 256 elsewhere
                let initial = if DQ {
                    chunk.initial_norms_lanes::<8>()
                } else {
                    chunk.initial_norms_lanes::<4>()
                };
                for ((lane, check), initial) in checks.iter().enumerate().zip(initial) {
                    if check.is_some() {
                        lc.set_initial(lane, &initial);
                    }
                }
            }
            let o = &chunk.obs;
            let obs = LaneObservation {
                t,
                est: &o.est,
                track: &o.track,
                sync: &o.sync,
                closed_loop: &o.closed_loop,
            };
            // the traced lanes' bounds of this step, if it is traced (`LaneCheck::last`)
            let wanted = if !traced.is_empty() && step % tr.every == 0 {
                traced.iter().fold(0u64, |m, &(lane, _)| m | 1 << lane)
            } else {
                0
            };
            let inputs = &chunk.inputs;
            lc.observe(spec, t0, &obs, |m| inputs.measures_lanes::<L>(m), wanted);
        }
        if !traced.is_empty() && step % tr.every == 0 {
            for &(lane, k) in &traced {
                chunk.snapshot(lane, t);
                traces[k].samples.push(chunk.snap.clone());
                if let (Some(_), Some(lc)) = (&checks[lane], &lane_check) {
                    let active = step >= start_step;
                    traces[k].bounds.push(if active {
                        lc.last(lane)
                    } else {
                        crate::theory::check::Bounds::none(n)
                    });
                }
                if tr.fields {
                    let sample = chunk.field_sample(lane, t);
                    traces[k].fields.push(sample);
                }
            }
        }
    }
    let metrics = (0..count)
        .map(|lane| {
            chunk.snapshot(lane, steps as f64 * sh.t0_dt);
            let settled = chunk.settled.lane(lane, L);
            let theorems = checks[lane].map(|check| {
                let outcomes = lane_check
                    .as_ref()
                    .map_or_else(|| check.outcomes.clone(), |lc| lc.outcomes(lane));
                chunk.inputs.measures(lane, L, &mut measures);
                check.report(
                    outcomes,
                    spec.expect("a check exists only with a spec"),
                    &settled.est,
                    &settled.track,
                    settled.sync,
                    &settled.closed_loop,
                    &measures,
                )
            });
            InstanceMetrics {
                sup: chunk.sup.lane(lane, L),
                settled,
                inputs: chunk.inputs.lane(lane, L),
                last: chunk.snap.clone(),
                theorems,
            }
        })
        .collect();
    Ok(ChunkOutput { metrics, traces })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretisation::Grid;
    use crate::model::Scenario;
    use crate::model::{Amplitudes, PhaseShifts};

    /// `$on::<R, L, DQ>(args)` with the generic abs-max (DQ off), then with AVX-512DQ's
    /// (`raise_abs`) where the processor has it.
    macro_rules! both_abs_max {
        ($on:ident::<$r:ty, $l:literal>($($a:expr),*)) => {{
            $on::<$r, $l, false>($($a),*);
            if crate::backend::cpu::isa() == "avx512" {
                $on::<$r, $l, true>($($a),*);
            }
        }};
    }

    /// `count` paper instances that differ lane by lane: gains, amplitudes and phases.
    fn differing_instances(sc: &Scenario, count: usize) -> Vec<crate::model::Instance> {
        (0..count)
            .map(|b| crate::model::Instance {
                // factors 0.5 to 1.4: the paper's gains stay in (0, l)
                gains: sc
                    .gains
                    .iter()
                    .map(|k| k * (0.5 + 0.9 * b as f64 / count as f64))
                    .collect(),
                amplitudes: Amplitudes {
                    D0: 0.1 * b as f64,
                    D1: 1.0,
                    A: 0.2 * b as f64,
                    A0: (3.0 - 0.05 * b as f64).abs(),
                    A1: 0.7,
                },
                phases: PhaseShifts {
                    f: 0.4 * b as f64,
                    d0: 0.1 * b as f64,
                    ..Default::default()
                },
                noise: Default::default(),
                inputs_scale: 1.0,
            })
            .collect()
    }

    /// The lane-block combination and observation gives the node-by-node walk's bits: the
    /// state after the controls and every observation, after steps with different amplitudes,
    /// gains and phases per lane (f32 and f64, narrow and wide chunks, with and without the
    /// controls, N = 2, 5 and 7, grids of 7 and 40 intervals).
    #[test]
    fn lane_blocks_combine_and_observe_as_the_node_walk() {
        fn on<R: Real, const L: usize, const DQ: bool>(n: usize, m: usize) {
            let sc = Scenario::paper(n).unwrap();
            let instances = differing_instances(&sc, L);
            let grid = Grid::new(m, 1e-3, 0.05).unwrap();
            let batch = Batch::new(sc, grid, instances, None, false).unwrap();
            let sh = Shared::<R>::new(&batch);
            let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
            chunk.eval_signals(0.0, 0);
            for step in 1..=9 {
                let t = step as f64 * sh.t0_dt;
                chunk.eval_signals(t, step);
                chunk.forward_dirichlet_robin::<DQ>();
                chunk.backward_dirichlet_robin();
                chunk.observer();
                chunk.controls();
                for apply in [false, true] {
                    let before = chunk.dr.clone();
                    chunk.combine_and_observe_nodes(apply);
                    let (dr, o) = (chunk.dr.clone(), observed(&chunk.obs));
                    chunk.dr = before;
                    chunk.combine_and_observe::<DQ>(apply);
                    assert!(bits(&dr) == bits(&chunk.dr), "state, step {step}");
                    assert!(o == observed(&chunk.obs), "observations, step {step}");
                    assert!(o[0].iter().any(|&x| x != o[0][0]), "the lanes differ");
                    if !apply {
                        chunk.dr = dr;
                    }
                }
            }
        }
        fn bits<R: Real>(v: &[R]) -> Vec<u64> {
            v.iter().map(|x| x.f64().to_bits()).collect()
        }
        fn observed<R: Real>(o: &Observed<R>) -> Vec<Vec<u64>> {
            [
                &o.track,
                &o.norm_u,
                &o.norm_v,
                &o.norm_qh,
                &o.norm_uref,
                &o.sync,
                &o.est,
                &o.closed_loop,
                &o.j,
            ]
            .map(|v| bits(v))
            .to_vec()
        }
        both_abs_max!(on::<f32, 16>(5, 40));
        both_abs_max!(on::<f32, 64>(2, 7));
        both_abs_max!(on::<f64, 8>(5, 40));
        both_abs_max!(on::<f64, 32>(7, 40));
    }

    /// Three agents with two waves, one and none (a constant only) in f, lanes with different
    /// amplitudes and phases, and with `tabulated` f at nodes and uniform f on top.
    fn sources_batch(lanes: usize, tabulated: bool) -> Batch {
        use crate::signals::table::{Channel, InputTable};
        use crate::signals::{Signal, Term};
        let (n, m) = (3, 12);
        let mut sc = Scenario::paper(n).unwrap();
        sc.signals.f = vec![
            Signal::new(vec![
                Term::constant(-0.5),
                Term::wave(1.0, 1.0, 10.0, 0.0),
                Term::wave(0.3, 3.0, -4.0, 0.5),
            ]),
            Signal::new(vec![Term::constant(1.2), Term::sin(0.4, 7.0, 0.0)]),
            Signal::new(vec![Term::wave(0.7, 2.0, 10.0, 1.0)]),
        ];
        let instances = (0..lanes)
            .map(|b| crate::model::Instance {
                gains: sc.gains.clone(),
                amplitudes: Amplitudes {
                    A: 0.5 + 0.1 * b as f64,
                    ..Default::default()
                },
                phases: PhaseShifts {
                    f: 0.3 * b as f64,
                    ..Default::default()
                },
                noise: Default::default(),
                inputs_scale: 1.0,
            })
            .collect();
        let grid = Grid::new(m, 1e-3, 0.01).unwrap();
        let mut batch = Batch::new(sc, grid, instances, None, false).unwrap();
        if tabulated {
            let steps = batch.grid.steps + 1;
            let column = |c: usize| (0..steps).map(|s| 0.01 * (s * c) as f64 - 0.2).collect();
            let columns = vec![
                (Channel::FNode(0, 3), column(1)),
                (Channel::FNode(2, 0), column(2)),
                (Channel::F(1), column(3)),
            ];
            batch = batch
                .with_inputs(&InputTable::per_step(columns, "test").unwrap())
                .unwrap();
        }
        batch
    }

    /// The source table gives `source_at`'s bits at every node, and its running |f_i| and
    /// spread: agents with two waves, one, none (a constant only), tabulated f at nodes (and
    /// uniform f) on top; f32 and f64, narrow and wide chunks, lanes with different amplitudes
    /// and phases, at several times.
    #[test]
    fn source_table_as_node_by_node() {
        fn on<R: Real, const L: usize>(tabulated: bool) {
            let batch = sources_batch(L, tabulated);
            let (n, m) = (batch.scenario.gains.len(), batch.grid.m);
            let sh = Shared::<R>::new(&batch);
            let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
            assert!(chunk.has_f);
            let nl = n * L;
            for step in [0, 1, 4, 9] {
                chunk.eval_signals(step as f64 * sh.t0_dt, step);
                chunk.f_max.fill(R::ZERO);
                chunk.f_spread.fill(R::ZERO);
                let mut want = vec![R::ZERO; (m + 1) * nl];
                for j in 0..=m {
                    chunk.source_at(j, &mut want[j * nl..(j + 1) * nl]);
                }
                let (f_max, f_spread) = (chunk.f_max.clone(), chunk.f_spread.clone());
                chunk.source_table();
                let bits = |v: &[R]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&want), bits(&chunk.source), "f, step {step}");
                assert_eq!(bits(&f_max), bits(&chunk.f_max), "|f|, step {step}");
                assert_eq!(
                    bits(&f_spread),
                    bits(&chunk.f_spread),
                    "spread, step {step}"
                );
                assert!(f_spread.iter().all(|&x| x > R::ZERO));
                assert!(f_max.windows(2).any(|w| w[0] != w[1]), "the lanes differ");
            }
        }
        for tabulated in [false, true] {
            on::<f32, 16>(tabulated);
            on::<f32, 64>(tabulated);
            on::<f64, 8>(tabulated);
            on::<f64, 32>(tabulated);
        }
    }

    /// The forward sweeps that form f as they go (the agent walks, `forward_walks`, without a
    /// tabulated f on the grid; the node-major `sources` with one) leave the bits of the sweep
    /// through the table of f (`forward_dirichlet_robin_table`) in the state, the running |f_i|
    /// and the spread, step after step of whole steps (so the fields they read differ by agent,
    /// lane and node); and `f_max_on_grid` (t = 0) the table's maxima. Agents with two waves,
    /// one and none; every agent's f and the spread are nonzero, so a lost or misplaced term
    /// changes bits.
    #[test]
    fn forward_sweeps_with_the_source_as_the_table() {
        fn on<R: Real, const L: usize, const DQ: bool>(tabulated: bool) {
            let batch = sources_batch(L, tabulated);
            let sh = Shared::<R>::new(&batch);
            let bits = |v: &[R]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
            let (mut fused, mut table) = (
                Chunk::<R, L>::new(&sh, &batch, 0, L),
                Chunk::<R, L>::new(&sh, &batch, 0, L),
            );
            for c in [&mut fused, &mut table] {
                c.eval_signals(0.0, 0);
            }
            fused.f_max_on_grid();
            table.source_table();
            assert_eq!(bits(&fused.f_max), bits(&table.f_max), "|f| at t = 0");
            assert_eq!(
                bits(&fused.f_spread),
                bits(&table.f_spread),
                "spread at t = 0"
            );
            for step in 1..=batch.grid.steps {
                let t = step as f64 * sh.t0_dt;
                for c in [&mut fused, &mut table] {
                    c.eval_signals(t, step);
                }
                fused.forward_dirichlet_robin::<DQ>();
                table.forward_dirichlet_robin_table();
                assert_eq!(bits(&fused.dr), bits(&table.dr), "state, step {step}");
                assert_eq!(bits(&fused.f_max), bits(&table.f_max), "|f|, step {step}");
                assert_eq!(
                    bits(&fused.f_spread),
                    bits(&table.f_spread),
                    "spread, step {step}"
                );
                assert!(fused.f_spread.iter().all(|&x| x > R::ZERO));
                assert!(fused.f_max.iter().all(|&x| x > R::ZERO));
                for c in [&mut fused, &mut table] {
                    c.backward_dirichlet_robin();
                    c.observer();
                    c.controls();
                    c.combine_and_observe::<DQ>(true);
                }
            }
        }
        for tabulated in [false, true] {
            both_abs_max!(on::<f32, 16>(tabulated));
            both_abs_max!(on::<f32, 64>(tabulated));
            both_abs_max!(on::<f64, 8>(tabulated));
            both_abs_max!(on::<f64, 32>(tabulated));
        }
    }

    /// The chunk's arrays start on cache lines (`crate::aligned`), whatever was allocated before.
    #[test]
    fn every_state_array_starts_on_a_cache_line() {
        fn on<R: Real, const L: usize>() {
            let sc = Scenario::paper(5).unwrap();
            let instances = differing_instances(&sc, L);
            let grid = Grid::new(40, 1e-3, 0.05).unwrap();
            let batch = Batch::new(sc, grid, instances, None, false).unwrap();
            let sh = Shared::<R>::new(&batch);
            // an odd allocation first, as the theorem check's come before the chunk's
            let _before = vec![0u8; 4099];
            let c = Chunk::<R, L>::new(&sh, &batch, 0, L);
            let o = &c.obs;
            for (name, v) in [
                ("dr", &c.dr),
                ("qh", &c.qh),
                ("u0", &c.u0),
                ("u1", &c.u1),
                ("q", &c.q),
                ("f_const", &c.f_const),
                ("f_max", &c.f_max),
                ("norm_u", &o.norm_u),
                ("track", &o.track),
                ("sync", &o.sync),
            ] {
                assert_eq!(v.as_ptr() as usize % 64, 0, "{name}");
            }
        }
        on::<f64, 8>();
        on::<f64, 32>();
        on::<f32, 16>();
        on::<f32, 64>();
    }

    /// `initial_norms_lanes` gives each lane's `InitialNorms::new` of its profiles bit for bit,
    /// at t = 0 (the paper's incompatible data) and after steps with different amplitudes per
    /// lane (different spreads, tracking errors and q~ per lane).
    #[test]
    fn initial_norms_of_all_lanes_equal_each_lanes() {
        fn on<R: Real, const L: usize>(steps: usize) {
            let sc = Scenario::paper(5).unwrap();
            let instances = differing_instances(&sc, L);
            let grid = Grid::new(40, 1e-3, 0.05).unwrap();
            let batch = Batch::new(sc, grid, instances, None, false).unwrap();
            let sh = Shared::<R>::new(&batch);
            let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
            chunk.eval_signals(0.0, 0);
            for step in 1..=steps {
                chunk.step::<false>(step as f64 * sh.t0_dt, step);
            }
            let all = chunk.initial_norms_lanes::<4>();
            assert!(
                all == chunk.initial_norms_lanes::<8>(),
                "blocks of 4 and 8 lanes"
            );
            for (lane, got) in all.iter().enumerate() {
                assert_eq!(*got, chunk.initial_norms(lane), "lane {lane} step {steps}");
            }
            if steps > 0 {
                // the lanes differ: the comparison is not of one lane L times
                assert!(all.windows(2).all(|w| w[0].sync_max != w[1].sync_max));
            }
        }
        for steps in [0, 7, 30] {
            on::<f64, 8>(steps);
            on::<f64, 32>(steps);
            on::<f32, 16>(steps);
            on::<f32, 64>(steps);
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod speed {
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
                chunk.combine_and_observe_nodes(true);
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
}
