//! The Dirichlet-Robin sweeps (DESIGN.md §2): the forward Thomas elimination of u_ref, u_i
//! and w_i without a source and the back substitution of the whole group.

use super::*;

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// The Dirichlet values of the particular parts in row 0 (r for u_ref, q_i for u_i and w_i)
    /// and this step's source maxima reset, before a forward sweep.
    #[inline(always)]
    pub(super) fn start_forward(&mut self) {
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
    pub(super) fn forward_dirichlet_robin<const ISA: u8>(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let (row, stride) = ((2 * n + 1) * L, self.dr_row);
        self.start_forward();
        if self.has_f {
            let tabulated = self
                .sh
                .inputs
                .as_deref()
                .is_some_and(|t| t.f_node.is_some());
            if tabulated {
                self.sources::<true, ISA>();
            } else {
                self.forward_walks::<ISA>();
            }
            return;
        }
        sweep_forward(
            &mut self.dr[..(m + 1) * stride],
            stride,
            row,
            &self.sh.dr_m[..=m],
        );
    }

    /// Backward sweep of the whole Dirichlet-Robin group.
    #[inline(always)]
    pub(super) fn backward_dirichlet_robin(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let (row, stride) = ((2 * n + 1) * L, self.dr_row);
        let pm = self.sh.dr_p[m];
        for c in &mut self.dr[m * stride..m * stride + row] {
            *c *= pm;
        }
        sweep_back(
            &mut self.dr,
            stride,
            row,
            &self.sh.dr_p[..=m],
            &self.sh.dr_s[..=m],
            1,
        );
    }
}
