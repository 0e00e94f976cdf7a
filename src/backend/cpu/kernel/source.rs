//! The in-domain source f_i (DESIGN.md §2) formed node by node inside the forward sweep of
//! u_i and w_i, never stored on the grid: node-major (`sources`, for a tabulated f and t = 0)
//! or agent by agent along x in lane blocks (`forward_walks`), with the step's |f_i| and
//! spread of f over agents folded on the way.

use super::*;

/// One forward Thomas step of a block with the source, `fma(m, prev, fma(dt, f, cur))` lane by
/// lane, for both forward sweeps with f: `cu = (cu + dt f) + m pu`, so that with f = 0 it is
/// the no-source step's `fma(m, pu, cu)` and a lane whose f is 0 gets the same bits in a
/// chunk with f as in one without (the GPU twin keeps `(cu + m pu) + dt f`, where this also
/// holds under any contraction). The previous node's value enters the last operation only:
/// one fused latency per node.
#[inline(always)]
pub(super) fn forward_step<R: Real, const V: usize>(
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
pub(super) const WALK_BLOCK: usize = 16;

/// f_i at node j for a block of V lanes, formed in registers (`AgentWalk`): a trait, not a
/// closure, because closures were compiled apart from the kernel's instruction set and called.
pub(super) trait SourceAt<R, const V: usize> {
    fn at(&self, j: usize) -> [R; V];
}

/// f without waves: f_const.
pub(super) struct Flat<R, const V: usize>([R; V]);

impl<R: Real, const V: usize> SourceAt<R, V> for Flat<R, V> {
    #[inline(always)]
    fn at(&self, _: usize) -> [R; V] {
        self.0
    }
}

/// One wave: f_const + (fs sin kx + fc cos kx), the time factors in registers.
pub(super) struct OneWave<'s, R, const V: usize> {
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
pub(super) struct Waves<'s, R, const V: usize> {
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
pub(super) struct AgentWalk<'s, R, const V: usize> {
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
    fn run<const ISA: u8, const FIRST: bool, const LAST: bool>(
        &self,
        dr: &mut [R],
        form: &impl SourceAt<R, V>,
        fm: &mut [R; V],
        hi: &mut [R],
        lo: &mut [R],
        spread: &mut [R; V],
    ) {
        let (row, at_u, at_w, dt) = (self.row, self.at_u, self.at_w, self.dt);
        // checked once here, so that the compiler drops the loop's checks of the row's
        // blocks (they cost 4 of the middle agents' 47 instructions per node)
        assert!(
            at_u + V <= row && at_w + V <= row,
            "the blocks lie in a row"
        );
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
            raise_abs::<R, V, ISA>(fm, f);
            let (h, l): (&mut [R; V], &mut [R; V]) = (
                h.try_into().expect("one block"),
                l.try_into().expect("one block"),
            );
            if FIRST && LAST {
                // one agent: no spread (it stays 0, as max_i f_i - min_i f_i would)
            } else if FIRST {
                (*h, *l) = (f, f);
            } else if LAST {
                let (mut a, mut b) = (*h, *l);
                for v in 0..V {
                    a[v] = raise(a[v], f[v]);
                    b[v] = lower(b[v], f[v]);
                    spread[v] = raise(spread[v], a[v] - b[v]);
                }
            } else {
                raise_stored::<R, V, ISA>(h, f);
                lower_stored::<R, V, ISA>(l, f);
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

/// u_ref's forward sweep without a source beside the agent walks: `add_scaled`'s
/// fma(m_j, prev, cur) row by row over fixed-size rows (the previous one just written, in L1;
/// kept in registers instead, it was spilled).
#[inline(always)]
fn uref_forward<R: Real, const L: usize>(dr: &mut [R], row: usize, m: &[R]) {
    assert!(
        L <= row && m.len() * row <= dr.len(),
        "u_ref lies in the rows"
    );
    for (j, &mj) in m.iter().enumerate().skip(1) {
        let (before, after) = dr.split_at_mut(j * row);
        let prev: &[R; L] = before[(j - 1) * row..][..L].try_into().expect("one row");
        let cur: &mut [R; L] = (&mut after[..L]).try_into().expect("one row");
        for v in 0..L {
            cur[v] = mj.mul_add(prev[v], cur[v]);
        }
    }
}

/// `uref_forward` as a function of its own, with the kernel's AVX2 and FMA. Inlined into
/// `forward_walks_blocks`, this loop (as the split_at_mut loop before it) changed how the
/// walks' loops were register-allocated (the middle agents' 42 instructions per node became
/// 46-51), and as that loop it took 82 instructions per node in f32 and 8 % of all
/// instructions in f64, with spills and bounds checks.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline(never)]
fn uref_forward_avx2<R: Real, const L: usize>(dr: &mut [R], row: usize, m: &[R]) {
    uref_forward::<R, L>(dr, row, m)
}

/// `uref_forward_avx2` for the AVX-512 path, with its 512-bit vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
#[inline(never)]
fn uref_forward_avx512<R: Real, const L: usize>(dr: &mut [R], row: usize, m: &[R]) {
    uref_forward::<R, L>(dr, row, m)
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// max_j |f_i(x_j)| over the whole grid (t = 0 only; steps fuse it into the sweep).
    pub(super) fn f_max_on_grid(&mut self) {
        self.f_max.fill(R::ZERO);
        self.f_spread.fill(R::ZERO);
        if self.has_f {
            self.sources::<false, { simd::BASELINE }>();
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
    pub(super) fn sources<const SWEEP: bool, const ISA: u8>(&mut self) {
        let tabulated = self
            .sh
            .inputs
            .as_deref()
            .is_some_and(|t| t.f_node.is_some());
        if tabulated {
            self.sources_tab::<SWEEP, true, ISA>()
        } else {
            self.sources_tab::<SWEEP, false, ISA>()
        }
    }

    /// `sources` with `TAB` = whether f has a tabulated part on the grid, fixed at compile
    /// time: with a branch on it inside the block, LLVM kept the f64 block of f in memory
    /// (stored whole, then reloaded in pieces at every node; docs/benchmarks-log.md).
    #[inline(always)]
    pub(super) fn sources_tab<const SWEEP: bool, const TAB: bool, const ISA: u8>(&mut self) {
        if size_of::<R>() == 4 {
            self.sources_blocks::<L, SWEEP, TAB, ISA>()
        } else if L.is_multiple_of(32) {
            self.sources_blocks::<32, SWEEP, TAB, ISA>()
        } else {
            self.sources_blocks::<8, SWEEP, TAB, ISA>()
        }
    }

    #[inline(always)]
    pub(super) fn sources_blocks<
        const V: usize,
        const SWEEP: bool,
        const TAB: bool,
        const ISA: u8,
    >(
        &mut self,
    ) {
        assert!(L.is_multiple_of(V), "lane blocks tile the chunk");
        let sh = self.sh;
        let (n, m) = (sh.n, sh.m);
        let (nl, row, stride) = (n * L, (2 * n + 1) * L, self.dr_row);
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
        let dr = &mut self.dr[..(m + 1) * stride];
        for j in 0..=m {
            let mj = sh.dr_m[j];
            let (before, after) = dr.split_at_mut(j * stride);
            let cur = &mut after[..row];
            let prev = if SWEEP && j > 0 {
                let prev = &before[(j - 1) * stride..][..row];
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
                    let fm: &mut [R; V] = (&mut f_max[k..][..V]).try_into().expect("one block");
                    raise_abs_stored::<R, V, ISA>(fm, f);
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
                let mut d = hi;
                for v in 0..V {
                    d[v] = hi[v] - lo[v];
                }
                raise_stored::<R, V, ISA>(sp, d);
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
    /// f64 on the AVX2 path walks blocks of 8 lanes (two 256-bit vectors per quantity, as
    /// f32's 16): with 16, its f, u, w, |f| and the rows' blocks did not fit AVX2's 16
    /// registers and spilled at every node (docs/benchmarks-log.md, 2026-12-21).
    #[inline(always)]
    pub(super) fn forward_walks<const ISA: u8>(&mut self) {
        if ISA != simd::AVX512 && size_of::<R>() == 8 {
            self.forward_walks_blocks::<8, ISA>()
        } else if L >= WALK_BLOCK {
            self.forward_walks_blocks::<WALK_BLOCK, ISA>()
        } else {
            self.forward_walks_blocks::<8, ISA>()
        }
    }

    #[inline(always)]
    pub(super) fn forward_walks_blocks<const V: usize, const ISA: u8>(&mut self) {
        assert!(
            L.is_multiple_of(V) && V <= WALK_BLOCK,
            "lane blocks tile the chunk"
        );
        let sh = self.sh;
        let (n, m) = (sh.n, sh.m);
        let (nl, row) = (n * L, self.dr_row);
        let dr = &mut self.dr[..(m + 1) * row];
        #[cfg(target_arch = "x86_64")]
        if ISA == simd::BASELINE {
            uref_forward::<R, L>(dr, row, &sh.dr_m[..=m]);
        } else if ISA == simd::AVX512 {
            // SAFETY: the kernel runs with ISA AVX512 only where the processor has AVX-512 F,
            // VL and DQ, AVX2 and FMA (`backend::cpu`)
            unsafe { uref_forward_avx512::<R, L>(dr, row, &sh.dr_m[..=m]) };
        } else {
            // SAFETY: the kernel runs with ISA AVX2 only where the processor has AVX2 and FMA
            // (`backend::cpu`)
            unsafe { uref_forward_avx2::<R, L>(dr, row, &sh.dr_m[..=m]) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        uref_forward::<R, L>(dr, row, &sh.dr_m[..=m]);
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
                            (true, true) => walk.run::<ISA, true, true>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                            (true, false) => walk.run::<ISA, true, false>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                            (false, true) => walk.run::<ISA, false, true>(
                                dr,
                                &$form,
                                &mut fm,
                                hi,
                                lo,
                                &mut spread,
                            ),
                            (false, false) => walk.run::<ISA, false, false>(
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
            raise_stored::<R, V, ISA>(sp, spread);
        }
    }
}
