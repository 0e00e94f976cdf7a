//! The theorems' bounds of L lanes at grid points of sigma (`LaneBound`, one type per
//! theorem, each `BoundData`'s expression in the same order), and the grid and decays the
//! descents evaluate them at.

/// A bound as a function of the lane and the sigma grid point k.
pub(super) trait LaneBound {
    /// The lanes of its columns (L).
    const LANES: usize;

    /// The bound of `lane` at a grid point with g = 1 / (lambda - sigma), decay = e^{-sigma t}.
    fn at(&self, lane: usize, g: f64, decay: f64) -> f64;

    /// The bounds at K grid points (`g`, `decay`) of the lanes `base + STRIDE w`, w < K:
    /// with STRIDE 1 each of GROUP lanes at its own point (the comparisons' lower bounds),
    /// with STRIDE 0 one lane at WINDOW consecutive points (a descent). The loop the compiler
    /// turns into vector instructions, across lanes or across points.
    #[inline(always)]
    fn eval<const K: usize, const STRIDE: usize>(
        &self,
        base: usize,
        (g, decay): (&[f64; K], &[f64; K]),
        out: &mut [f64; K],
    ) {
        // every lane in the columns, checked once: no bounds check in the loop, which then
        // vectorises
        assert!(
            base + STRIDE * (K - 1) < Self::LANES,
            "lanes in the columns"
        );
        for w in 0..K {
            out[w] = self.at(base + STRIDE * w, g[w], decay[w]);
        }
    }
}

/// e^{-sigma_k (t - t0)} on the sigma grid at one step, evaluated when a descent first needs
/// them: most steps descend nowhere, and 64 exponentials per chunk and step at every step were a
/// measurable share of a run (docs/benchmarks-log.md). The expression is the one the callers of `TheoremCheck::observe`
/// use, so the bits are theirs.
pub(super) struct StepDecays<'a> {
    pub(super) sigma: &'a [f64],
    /// g_k = 1 / (lambda - sigma_k)
    pub(super) g: &'a [f64],
    /// t - t0
    pub(super) elapsed: f64,
    /// g and the decays as [`Grid`] pads them (`Grid::padded(len)` each)
    pub(super) g_padded: &'a mut [f64],
    pub(super) values: &'a mut [f64],
    pub(super) ready: bool,
}

impl StepDecays<'_> {
    #[inline(always)]
    pub(super) fn grid(&mut self) -> Grid<'_> {
        if !self.ready {
            let decay = &mut self.values[Grid::PAD..][..self.sigma.len()];
            for (d, &sigma) in decay.iter_mut().zip(self.sigma) {
                *d = (-sigma * self.elapsed).exp();
            }
            Grid::pad(self.values);
            self.g_padded[Grid::PAD..][..self.g.len()].copy_from_slice(self.g);
            Grid::pad(self.g_padded);
            self.ready = true;
        }
        Grid {
            g: self.g_padded,
            decay: self.values,
            last: self.sigma.len() - 1,
        }
    }
}

/// The sigma grid at this step: g_k = 1 / (lambda - sigma_k), decay_k = e^{-sigma_k (t - t0)},
/// k in 0..=last, at positions PAD + k of both arrays, which repeat their end values PAD times
/// on either side: a window of WINDOW points next to any grid point is then in the arrays, and
/// its points beyond an end have the end's value, as the scalar descent's neighbour of an end is
/// the end itself (never smaller: the descent stops there).
#[derive(Clone, Copy)]
pub(super) struct Grid<'a> {
    pub(super) g: &'a [f64],
    pub(super) decay: &'a [f64],
    pub(super) last: usize,
}

/// The grid points a descent evaluates at once ([`descend_lane`]).
pub(super) const WINDOW: usize = 8;

impl Grid<'_> {
    pub(super) const PAD: usize = WINDOW;

    /// The padded length of a grid of `len` points.
    pub(super) fn padded(len: usize) -> usize {
        len + 2 * Self::PAD
    }

    /// Fills the padding of `v` (grid values at PAD..len - PAD) with the end values.
    pub(super) fn pad(v: &mut [f64]) {
        let end = v.len() - Self::PAD;
        let (first, last) = (v[Self::PAD], v[end - 1]);
        v[..Self::PAD].fill(first);
        v[end..].fill(last);
    }

    /// g and decay at WINDOW consecutive positions from `at` (PAD + k is grid point k).
    #[inline(always)]
    pub(super) fn window(&self, at: usize) -> (&[f64; WINDOW], &[f64; WINDOW]) {
        let g = self.g[at..at + WINDOW].try_into().expect("a window");
        let decay = self.decay[at..at + WINDOW].try_into().expect("a window");
        (g, decay)
    }
}

/// D(g) = 2 g max ||f_i|| + max ||d0_i|| + (1/l) max ||d1_i|| per lane (`BoundData::d`), or
/// D̃ with the spreads.
#[derive(Clone, Copy)]
pub(super) struct Disturbance<'a, const L: usize> {
    pub(super) f: &'a [f64; L],
    pub(super) d0: &'a [f64; L],
    pub(super) d1_l: &'a [f64; L],
}

impl<const L: usize> Disturbance<'_, L> {
    #[inline(always)]
    pub(super) fn at(&self, lane: usize, g: f64) -> f64 {
        2.0 * g * self.f[lane] + self.d0[lane] + self.d1_l[lane]
    }
}

/// `BoundData::theorem1`: e^{-sigma t} ||q~0_i|| + ||f_i|| / (lambda - sigma).
pub(super) struct Theorem1<'a, const L: usize> {
    pub(super) q_tilde: &'a [f64; L],
    pub(super) f: &'a [f64; L],
}

impl<const L: usize> LaneBound for Theorem1<'_, L> {
    const LANES: usize = L;

    #[inline(always)]
    fn at(&self, lane: usize, g: f64, decay: f64) -> f64 {
        decay * self.q_tilde[lane] + self.f[lane] * g
    }
}

/// `BoundData::theorem2_factor`: D + e^{-sigma t}(max ||ũ0|| + max ||q~0||).
#[derive(Clone, Copy)]
pub(super) struct Theorem2Factor<'a, const L: usize> {
    pub(super) d: Disturbance<'a, L>,
    pub(super) initial: &'a [f64; L],
}

impl<const L: usize> LaneBound for Theorem2Factor<'_, L> {
    const LANES: usize = L;

    #[inline(always)]
    fn at(&self, lane: usize, g: f64, decay: f64) -> f64 {
        self.d.at(lane, g) + decay * self.initial[lane]
    }
}

/// Theorem 3's bound maximised over the lane's non-dominated pairs (`theorem3_max` of
/// `BoundData::theorem3_pair_factor` and `theorem2_factor`).
pub(super) struct Theorem3<'a, const L: usize> {
    pub(super) t2: Theorem2Factor<'a, L>,
    pub(super) d_tilde: Disturbance<'a, L>,
    pub(super) initial: &'a [f64; L],
    pub(super) pair_a: &'a [f64],
    pub(super) pair_b: &'a [f64],
    pub(super) pairs: usize,
}

impl<const L: usize> LaneBound for Theorem3<'_, L> {
    const LANES: usize = L;

    #[inline(always)]
    fn at(&self, lane: usize, g: f64, decay: f64) -> f64 {
        let a = self.d_tilde.at(lane, g) + decay * self.initial[lane];
        let b = self.t2.at(lane, g, decay);
        let mut m = 0.0;
        for p in 0..self.pairs {
            m = f64::max(
                m,
                self.pair_a[p * L + lane] * a + self.pair_b[p * L + lane] * b,
            );
        }
        m
    }

    /// `at` with the loop over the pairs outside the loop over the lanes or points (the same
    /// operations per value, in the same order).
    #[inline(always)]
    fn eval<const K: usize, const STRIDE: usize>(
        &self,
        base: usize,
        (g, decay): (&[f64; K], &[f64; K]),
        out: &mut [f64; K],
    ) {
        assert!(base + STRIDE * (K - 1) < L, "lanes in the columns");
        let lane = |w: usize| base + STRIDE * w;
        let (mut a, mut b) = ([0.0; K], [0.0; K]);
        for w in 0..K {
            a[w] = self.d_tilde.at(lane(w), g[w]) + decay[w] * self.initial[lane(w)];
            b[w] = self.t2.at(lane(w), g[w], decay[w]);
            out[w] = 0.0;
        }
        // the pairs' factors of the K values' lanes, sliced once per pair to a length the
        // indices provably stay in (no bounds check in the loop)
        let span = STRIDE * (K - 1) + 1;
        for p in 0..self.pairs {
            let pa = &self.pair_a[p * L + base..][..span];
            let pb = &self.pair_b[p * L + base..][..span];
            for w in 0..K {
                out[w] = f64::max(out[w], pa[STRIDE * w] * a[w] + pb[STRIDE * w] * b[w]);
            }
        }
    }
}

/// `BoundData::theorem4`: (1 + 2C~_i) e^{-sigma t}(2 max ||u0|| + ||uref0||) + (4 + 2C~_i)
/// e^{-sigma t}(max ||v0|| + max ||qh0||) + 3||r|| + 2||q_i|| + (1 + 2C~_i) D.
pub(super) struct Theorem4<'a, const L: usize> {
    pub(super) d: Disturbance<'a, L>,
    pub(super) c1: &'a [f64; L],
    pub(super) c2: &'a [f64; L],
    pub(super) x: &'a [f64; L],
    pub(super) y: &'a [f64; L],
    pub(super) three_r: &'a [f64; L],
    pub(super) two_q: &'a [f64; L],
}

impl<const L: usize> LaneBound for Theorem4<'_, L> {
    const LANES: usize = L;

    #[inline(always)]
    fn at(&self, lane: usize, g: f64, decay: f64) -> f64 {
        self.c1[lane] * decay * self.x[lane]
            + self.c2[lane] * decay * self.y[lane]
            + self.three_r[lane]
            + self.two_q[lane]
            + self.c1[lane] * self.d.at(lane, g)
    }
}
