//! What the chunk reports: the running sups per lane, the input measures the theorems use,
//! non-finite detection, snapshots, the initial norms and the field samples.

use super::*;

impl<R: Real> LaneSups<R> {
    pub(super) fn new(n: usize, lanes: usize) -> Self {
        LaneSups {
            track: aligned_zeros(n * lanes),
            est: aligned_zeros(n * lanes),
            closed_loop: aligned_zeros(n * lanes),
            sync: aligned_zeros(lanes),
            j: aligned_zeros(lanes),
        }
    }

    #[inline(always)]
    pub(super) fn absorb(&mut self, o: &Observed<R>) {
        fold_max(&mut self.track, &o.track);
        fold_max(&mut self.est, &o.est);
        fold_max(&mut self.closed_loop, &o.closed_loop);
        fold_max(&mut self.sync, &o.sync);
        fold_max(&mut self.j, &o.j);
    }

    pub(super) fn lane(&self, lane: usize, lanes: usize) -> Sups {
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
pub(super) fn lane_values<R: Real>(v: &[R], lane: usize, lanes: usize) -> Vec<f64> {
    v.iter()
        .skip(lane)
        .step_by(lanes)
        .map(|x| x.f64())
        .collect()
}

impl<R: Real> LaneInputs<R> {
    pub(super) fn lane(&self, lane: usize, lanes: usize) -> Inputs {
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
    pub(super) fn measures_lanes<const L: usize>(&self, out: &mut LaneMeasures) {
        let n = self.f.len() / L;
        for (o, &x) in out.f.iter_mut().zip(self.f.iter()) {
            *o = x.f64();
        }
        for (o, &x) in out.q.iter_mut().zip(self.q.iter()) {
            *o = x.f64();
        }
        let (mut f_max, mut d0_max, mut d1_max) = ([0.0; L], [0.0; L], [0.0; L]);
        // agent by agent, through fixed-size columns: no bounds check in the lane loop, which
        // then vectorises (indexed `i * L + lane`, it compiled to scalar code)
        let columns = out
            .f
            .chunks_exact(L)
            .zip(self.d0.chunks_exact(L))
            .zip(self.d1.chunks_exact(L));
        for ((f, d0), d1) in columns.take(n) {
            let (f, d0, d1): (&[f64; L], &[R; L], &[R; L]) = (
                f.try_into().expect("a column"),
                d0.try_into().expect("a column"),
                d1.try_into().expect("a column"),
            );
            for lane in 0..L {
                f_max[lane] = f64::max(f_max[lane], f[lane]);
                d0_max[lane] = f64::max(d0_max[lane], d0[lane].f64());
                d1_max[lane] = f64::max(d1_max[lane], d1[lane].f64());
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
    pub(super) fn measures(&self, lane: usize, lanes: usize, out: &mut InputMeasures) {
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
pub(super) fn spread<R: Real, const L: usize>(v: &[R]) -> [R; L] {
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

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// The first lane whose boundary values or controls are not finite. Any non-finite value
    /// reaches z, U0 and qh(0) within the step: each solve is dense (the inverse of an
    /// irreducible M-matrix is positive), so one bad node spoils its whole field.
    /// Inlined into the step's instruction set: as a function of its own it was compiled for
    /// the baseline (SSE2).
    #[inline(always)]
    pub(super) fn non_finite_lane(&self) -> Option<usize> {
        // one branch-free pass first (the padding lanes repeat the chunk's last instance, so
        // they are non-finite only with it); the search by lane only when something is
        let nl = self.sh.n * L;
        let (z, u0, qh) = (&self.z[..nl], &self.u0[..nl], &self.qh[..nl]);
        // x * 0 is NaN exactly where x is not finite (else a zero), and NaN stays in a sum:
        // lane-wise operations on fixed-size columns, which vectorise
        let mut nan = [R::ZERO; L];
        let columns = z
            .chunks_exact(L)
            .zip(u0.chunks_exact(L))
            .zip(qh.chunks_exact(L));
        for ((z, u0), qh) in columns {
            let (z, u0, qh): (&[R; L], &[R; L], &[R; L]) = (
                z.try_into().expect("a column"),
                u0.try_into().expect("a column"),
                qh.try_into().expect("a column"),
            );
            for lane in 0..L {
                nan[lane] += (z[lane] + u0[lane] + qh[lane]) * R::ZERO;
            }
        }
        if nan.iter().fold(R::ZERO, |s, &x| s + x).is_finite() {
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
    pub(super) fn snapshot(&mut self, lane: usize, t: f64) {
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
    pub(super) fn initial_norms_lanes<const V: usize>(&self) -> Vec<InitialNorms> {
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
                let row = &self.dr[j * self.dr_row..][..nf * L];
                let qh_row = &self.qh[j * self.qh_row..][..n * L];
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

    /// Profiles of u_ref, u_i, v_i = u_i - w_i and qh_i of one lane.
    pub(super) fn field_sample(&self, lane: usize, t: f64) -> FieldSample {
        let (n, m) = (self.sh.n, self.sh.m);
        let at = |j: usize, f: usize| self.dr[j * self.dr_row + f * L + lane];
        let mut fields = Vec::with_capacity((3 * n + 1) * (m + 1));
        fields.extend((0..=m).map(|j| at(j, 0).f64()));
        for i in 0..n {
            fields.extend((0..=m).map(|j| at(j, 1 + i).f64()));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| (at(j, 1 + i) - at(j, 1 + n + i)).f64()));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| self.qh[j * self.qh_row + i * L + lane].f64()));
        }
        FieldSample { t, fields }
    }
}

/// A chunk's input sups of L lanes, for the theorem check (`LaneCheck::observe`).
pub(super) struct SupsOf<'a, R, const L: usize>(pub(super) &'a LaneInputs<R>);

impl<R: Real, const L: usize> InputSups for SupsOf<'_, R, L> {
    #[inline(always)]
    fn fill(&self, out: &mut LaneMeasures) {
        self.0.measures_lanes::<L>(out)
    }
}
