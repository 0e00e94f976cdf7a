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

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// Step 3: observer input g0_i = w_x(0) (second-order formula, w_i(0) = q_i) and the
    /// Neumann-Robin solve of qh_i, with the step's norm max_j |qh_i| folded into the back
    /// substitution while each row is in L1 (`combine_and_observe` after a step does not read
    /// qh again).
    #[inline(always)]
    pub(super) fn observer<const ISA: u8>(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let (row, stride) = (self.dr_row, self.qh_row);
        let nl = n * L;
        let (two_rh, inv_2h) = (self.sh.two_rh, self.sh.inv_2h);
        let w1 = &self.dr[row + L + nl..][..nl];
        let w2 = &self.dr[2 * row + L + nl..][..nl];
        observer_input(&mut self.qh[..nl], w1, w2, &self.q, two_rh, inv_2h);
        for j in 1..=m {
            let (before, after) = self.qh.split_at_mut(j * stride);
            add_scaled(
                &mut after[..nl],
                &before[(j - 1) * stride..],
                self.sh.nr_m[j],
            );
        }
        let pm = self.sh.nr_p[m];
        let norm = &mut self.obs.norm_qh[..nl];
        norm.fill(R::ZERO);
        let last = &mut self.qh[m * stride..m * stride + nl];
        for c in last.iter_mut() {
            *c *= pm;
        }
        fold_abs_stored::<R, ISA>(norm, last);
        for j in (0..m).rev() {
            let (before, after) = self.qh.split_at_mut((j + 1) * stride);
            let row = &mut before[j * stride..][..nl];
            back_substitute(row, &after[..nl], self.sh.nr_p[j], self.sh.nr_s[j]);
            fold_abs_stored::<R, ISA>(norm, row);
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
}
