//! The observer qh_i (forward and backward sweeps from the input w_x(0), the paper's
//! observer equation) and the boundary coupling: the controls U0_i and U1_i over the directed
//! cycle.

use super::*;

/// Observer input and first forward row: `qh0 -= 2rh (4 w1 - 3 q - w2) / (2h)`.
#[inline(always)]
pub(super) fn observer_input<R: Real>(
    qh0: &mut [R],
    w1: &[R],
    w2: &[R],
    q: &[R],
    two_rh: R,
    inv_2h: R,
) {
    let (three, four) = (R::of(3.0), R::of(4.0));
    for (((y, &a), &b), &c) in qh0.iter_mut().zip(w1).zip(w2).zip(q) {
        let g0 = (four * a - three * c - b) * inv_2h;
        *y = *y - two_rh * g0;
    }
}

/// `back_substitute` of one row with `norm = max(norm, |cur|)` on the way, in blocks of V
/// (`raise_abs_stored`; the row's length a multiple of V).
#[inline(always)]
fn back_substitute_norm<R: Real, const V: usize, const ISA: u8>(
    cur: &mut [R],
    next: &[R],
    p: R,
    s: R,
    norm: &mut [R],
) {
    let blocks = cur.chunks_exact_mut(V).zip(next.chunks_exact(V));
    for ((c, x), a) in blocks.zip(norm.chunks_exact_mut(V)) {
        let mut v: [R; V] = (&*c).try_into().expect("one block");
        for k in 0..V {
            v[k] = p.mul_add(v[k], s * x[k]);
        }
        c.copy_from_slice(&v);
        raise_abs_stored::<R, V, ISA>(a.try_into().expect("one block"), v);
    }
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// Step 3: observer input g0_i = w_x(0) (second-order formula, w_i(0) = q_i) and the
    /// Neumann-Robin solve of qh_i, with the step's norm max_j |qh_i| raised from each
    /// back-substituted block while it is in registers (`back_substitute_norm`;
    /// `combine_and_observe` after a step does not read qh again).
    #[inline(always)]
    pub(super) fn observer<const ISA: u8>(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let (row, stride) = (self.dr_row, self.qh_row);
        let nl = n * L;
        let (two_rh, inv_2h) = (self.sh.two_rh, self.sh.inv_2h);
        let w1 = &self.dr[row + L + nl..][..nl];
        let w2 = &self.dr[2 * row + L + nl..][..nl];
        observer_input(&mut self.qh[..nl], w1, w2, &self.q, two_rh, inv_2h);
        sweep_forward(
            &mut self.qh[..(m + 1) * stride],
            stride,
            nl,
            &self.sh.nr_m[..=m],
        );
        let pm = self.sh.nr_p[m];
        let norm = &mut self.obs.norm_qh[..nl];
        norm.fill(R::ZERO);
        let last = &mut self.qh[m * stride..m * stride + nl];
        for c in last.iter_mut() {
            *c *= pm;
        }
        fold_abs_stored::<R, ISA>(norm, last);
        // rows m - 1 down to 0: four at a time from the top, the rest one by one
        let mut j = m;
        while j >= 4 {
            j -= 4;
            let [r0, r1, r2, r3, next] = five_rows(&mut self.qh, j, stride, nl);
            let (nr_p, nr_s) = (&self.sh.nr_p[j..j + 4], &self.sh.nr_s[j..j + 4]);
            let p = [nr_p[0], nr_p[1], nr_p[2], nr_p[3]];
            let s = [nr_s[0], nr_s[1], nr_s[2], nr_s[3]];
            if size_of::<R>() == 4 {
                back4::<R, 16, ISA, true>((r3, r2, r1, r0), next, p, s, norm);
            } else {
                back4::<R, 8, ISA, true>((r3, r2, r1, r0), next, p, s, norm);
            }
        }
        for j in (0..j).rev() {
            let (before, after) = self.qh.split_at_mut((j + 1) * stride);
            let row = &mut before[j * stride..][..nl];
            let (p, s) = (self.sh.nr_p[j], self.sh.nr_s[j]);
            if size_of::<R>() == 4 {
                back_substitute_norm::<R, 16, ISA>(row, &after[..nl], p, s, norm);
            } else {
                back_substitute_norm::<R, 8, ISA>(row, &after[..nl], p, s, norm);
            }
        }
    }

    /// Steps 4-5: U0_i, then the boundary values z_i = u_i(1) from the cycle
    /// z_i = a_i + b_i z_{i-1}, solved in O(N), then U1_i (eq. `control lawv`).
    #[inline(always)]
    pub(super) fn controls(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nl = n * L;
        let (phi_m, psi_m) = (self.sh.phi[m], self.sh.psi[m]);
        let last = &self.dr[m * self.dr_row..][..(2 * n + 1) * L];
        let (uref_m, uhat_m) = (&last[..L], &last[L..L + nl]);
        let one = R::of(1.0);
        // local slices, rows of L lanes: reached through `self` the lane loops stayed scalar
        let lanes = |v: &[R], at: usize| -> [R; L] { v[at..at + L].try_into().expect("one row") };
        let (r, uref_m) = (lanes(&self.r, 0), lanes(uref_m, 0));
        let (gains, qh, d0, d1) = (
            &self.gains[..nl],
            &self.qh[..nl],
            &self.d0[..nl],
            &self.d1[..nl],
        );
        let (u0, u1) = (&mut self.u0[..nl], &mut self.u1[..nl]);
        let (z, cyc_b) = (&mut self.z[..nl], &mut self.cyc_b[..nl]);
        for ((u0, qh), d0) in u0
            .chunks_exact_mut(L)
            .zip(qh.chunks_exact(L))
            .zip(d0.chunks_exact(L))
        {
            for lane in 0..L {
                u0[lane] = r[lane] - qh[lane] + d0[lane];
            }
        }
        // Unroll the cycle once: z_i = A_i + B_i z_N, A in z, B in cyc_b.
        for i in 0..n {
            let at = i * L;
            let (g, uh, u0i, d1i) = (
                lanes(gains, at),
                lanes(uhat_m, at),
                lanes(u0, at),
                lanes(d1, at),
            );
            let (mut a, mut b) = ([R::ZERO; L], [R::ZERO; L]);
            for lane in 0..L {
                a[lane] =
                    uh[lane] + u0i[lane] * phi_m + psi_m * (d1i[lane] - g[lane] * uref_m[lane]);
                b[lane] = psi_m * g[lane];
            }
            if i > 0 {
                let (zp, bp) = (lanes(z, at - L), lanes(cyc_b, at - L));
                for lane in 0..L {
                    a[lane] += b[lane] * zp[lane];
                    b[lane] *= bp[lane];
                }
            }
            z[at..at + L].copy_from_slice(&a);
            cyc_b[at..at + L].copy_from_slice(&b);
        }
        let lastk = (n - 1) * L;
        let (mut zn, bn) = (lanes(z, lastk), lanes(cyc_b, lastk));
        for lane in 0..L {
            zn[lane] = zn[lane] / (one - bn[lane]);
        }
        z[lastk..].copy_from_slice(&zn);
        for (zi, bi) in z[..lastk].chunks_exact_mut(L).zip(cyc_b.chunks_exact(L)) {
            for lane in 0..L {
                zi[lane] += bi[lane] * zn[lane];
            }
        }
        for i in 0..n {
            let prev = if i == 0 { n - 1 } else { i - 1 };
            let (g, d1i, zp) = (lanes(gains, i * L), lanes(d1, i * L), lanes(z, prev * L));
            let u1i = &mut u1[i * L..(i + 1) * L];
            for lane in 0..L {
                u1i[lane] = g[lane] * (zp[lane] - uref_m[lane]) + d1i[lane];
            }
        }
    }
}
