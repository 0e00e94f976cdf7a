//! The combination u_i = uhat_i + U0_i phi + U1_i psi with the step's norms and errors folded
//! along x (`combine_and_observe`), and the running sups of a step (`absorb`).

use super::*;

/// est_i = |q_i - qh_i(0)| and J_i = ||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||, J = max_i J_i.
#[inline(always)]
pub(super) fn errors_and_closed_loop<R: Real, const L: usize>(
    o: &mut Observed<R>,
    q: &[R],
    qh0: &[R],
) {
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

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// Step 6 and the metrics in one pass: u_i = uhat_i + U0_i phi + U1_i psi (phi_0 = 1 and
    /// psi_0 = 0 give u_i(0) = q_i + U0_i), then the max norms over j = 0..M, those of qh_i
    /// already measured by the `observer`. `after_step` false (t = 0): no controls, and
    /// ||qh_i|| measured here.
    /// Lane blocks (`combine_and_observe_blocks`): on the AVX-512 path of 256 bytes in f32 (a
    /// wide chunk's 64 lanes) and 128 bytes in f64 (16 lanes), else of the whole narrow chunk:
    /// each walk along x then has 4 (f32) or 2 (f64) 512-bit vectors per running norm,
    /// independent operations to overlap, where one vector per norm left the walk waiting on
    /// each maximum in turn. On the AVX2 path f32 takes blocks of 16 lanes (two 256-bit vectors
    /// per norm): AVX2 has 16 vector registers, and four norms of 64 f32 lanes (32 vectors)
    /// were spilled at every node; f64 takes 8 lanes there since ||qh_i|| moved to the
    /// observer (three norms).
    /// The widths were measured per path (docs/benchmarks-log.md: 2026-12-14 on AVX-512, 2026-12-21
    /// and 2026-12-22 on AVX2).
    #[inline(always)]
    pub(super) fn combine_and_observe<const ISA: u8>(&mut self, after_step: bool) {
        if after_step {
            self.combine_and_observe_width::<ISA, true>()
        } else {
            self.combine_and_observe_width::<ISA, false>()
        }
    }

    #[inline(always)]
    fn combine_and_observe_width<const ISA: u8, const STEP: bool>(&mut self) {
        if size_of::<R>() == 4 && L.is_multiple_of(64) && ISA == simd::AVX512 {
            self.combine_and_observe_blocks::<64, ISA, STEP>()
        } else if L.is_multiple_of(16) && (size_of::<R>() == 4 || ISA == simd::AVX512) {
            self.combine_and_observe_blocks::<16, ISA, STEP>()
        } else {
            self.combine_and_observe_blocks::<8, ISA, STEP>()
        }
    }

    /// `combine_and_observe` lane block by lane block: for V lanes and one agent the
    /// walk along x keeps the control coefficients and the running norms in registers and
    /// touches u_i, w_i, u_ref (and at t = 0 qh_i) once per node (the node-major walk loads and
    /// stores every accumulator at every node). The same operations on the same values; a max
    /// is exact in any order, so the bits are those of the node-major walk. `STEP`: after a
    /// step (`combine_and_observe`).
    #[inline(always)]
    pub(super) fn combine_and_observe_blocks<const V: usize, const ISA: u8, const STEP: bool>(
        &mut self,
    ) {
        assert!(L % V == 0, "lane blocks tile the chunk");
        let (n, m) = (self.sh.n, self.sh.m);
        let (row, qh_row) = (self.dr_row, self.qh_row);
        let nl = n * L;
        let (phi, psi) = (&self.sh.phi[..=m], &self.sh.psi[..=m]);
        let dr = &mut self.dr[..(m + 1) * row];
        let qh = &self.qh[..(m + 1) * qh_row];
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
                    .zip(qh.chunks_exact(qh_row))
                    .zip(phi.iter().zip(psi))
                {
                    let uref: [R; V] = node[lb..][..V].try_into().expect("one block");
                    let w: [R; V] = node[at_w..][..V].try_into().expect("one block");
                    let slot: &mut [R; V] = (&mut node[at_u..][..V]).try_into().expect("one block");
                    let mut u = *slot;
                    if STEP {
                        for v in 0..V {
                            u[v] = u0[v].mul_add(phi, u1[v].mul_add(psi, u[v]));
                        }
                    }
                    let (mut v_i, mut e_i) = ([R::ZERO; V], [R::ZERO; V]);
                    for v in 0..V {
                        (v_i[v], e_i[v]) = (u[v] - w[v], u[v] - uref[v]);
                    }
                    raise_abs::<R, V, ISA>(&mut nu, u);
                    raise_abs::<R, V, ISA>(&mut nv, v_i);
                    if !STEP {
                        let q: [R; V] = qh_node[k..][..V].try_into().expect("one block");
                        raise_abs::<R, V, ISA>(&mut nq, q);
                    }
                    raise_abs::<R, V, ISA>(&mut tr, e_i);
                    *slot = u;
                }
                o.norm_u[k..k + V].copy_from_slice(&nu);
                o.norm_v[k..k + V].copy_from_slice(&nv);
                if !STEP {
                    o.norm_qh[k..k + V].copy_from_slice(&nq);
                }
                o.track[k..k + V].copy_from_slice(&tr);
            }
            let (mut sync, mut nuref) = ([R::ZERO; V], [R::ZERO; V]);
            // rows and agents as fixed-size views: the bounds are checked once here, not per
            // node and agent (with index arithmetic they took 12 of its 102 instructions)
            assert!(lb + V <= L && (n + 1) * L <= row, "the blocks lie in a row");
            for node in dr.chunks_exact(row) {
                let uref = pack(node, lb);
                let agents = node[L..(n + 1) * L].chunks_exact(L);
                let mut hi = pack(node, L + lb);
                let mut lo = hi;
                for agent in agents.skip(1) {
                    let u = pack(agent, lb);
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
    pub(super) fn absorb(&mut self, settled: bool) {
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
}
