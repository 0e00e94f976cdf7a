//! The theorem check of L instances at once, for the CPU kernel: the same computation as
//! [`TheoremCheck::observe`](crate::theory::check::TheoremCheck::observe), with the same bits, laid out
//! as the kernel lays out its lanes (every per-agent quantity a column `i * L + lane`, every
//! per-instance one a column `lane`), so that the bound evaluations, the descents over the sigma
//! grid and the comparisons run across lanes instead of once per instance.
//!
//! Precision: f64, whatever the kernel's precision, as the scalar check: a run's theorem
//! columns (worst ratios, their times, violation counts) then depend on the kernel's precision
//! only through the observations, and the lanes can be tested against the scalar check bit for
//! bit. The kernel's f32 would be accurate enough for the comparisons (the tolerance
//! 20 h^2 max(1, S) is 1e-3 relative at M = 100, far above f32's 6e-8) and would double the
//! lanes per vector; that is the next step if the check's cost matters more than that property.
//!
//! Same bits as `TheoremCheck::observe`: every bound is evaluated with the same expression in the
//! same order (sub-expressions that do not depend on sigma are computed once, which rounds them
//! identically), the same comparisons are skipped (the floors, `TheoremOutcome::may_count`),
//! and the descent is the same sequence of comparisons (see [`descend_lanes`]). Before the
//! floors, a quick test per group of lanes ([`Thresholds`]) that answers only where the floors
//! would answer "skip". `tests` compare the two bit for bit on random data, and both with the
//! check that compares at every step.
//!
//! The quick tests run first, on the kernel's observations in its precision (each converted to
//! f64 to compare, exact); the input sups in f64 and the rest of a step only where they leave a
//! group open or a lane is traced (9 % of the chunk steps of a paper-sized run).

use crate::aligned::{Aligned, filled};
use crate::theory::InitialNorms;
use crate::theory::check::{
    Bounds, CheckSpec, FLOOR_MARGIN, TheoremCheck, TheoremOutcome, floor_decay,
};

mod bounds;
mod compare;
mod descent;

use bounds::*;
use compare::*;
use descent::*;

/// Lanes whose quick tests and floors are evaluated together (`open_groups`,
/// `LaneOutcomes::may_count_group`): 8 f64 lanes are two 256-bit or one 512-bit vector, and a
/// group of alike lanes is decided by one test. Every chunk width (8, 16, 32, 64) is a multiple.
const GROUP: usize = 8;

/// A lane's flag, 0 or 1, as wide as the check's f64 (the lanes' loops then stay vector loops:
/// `[bool; L]` costs a pack of every comparison's mask, a large share of the check:
/// docs/benchmarks-log.md).
type Mask = u64;

/// Counters of the check's work, read by its tests and speed probe; outside tests the calls
/// compile to nothing.
mod tally {
    #[cfg(test)]
    thread_local! {
        /// Windows of grid points the descents evaluated (`descend_lane`).
        pub(super) static WINDOWS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
        /// The lanes' comparisons made (`count`), per theorem bound (T2 once per lane).
        pub(super) static COUNTED: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
    }

    /// One more window evaluated.
    #[inline(always)]
    pub(super) fn window() {
        #[cfg(test)]
        WINDOWS.with(|c| c.set(c.get() + 1));
    }

    /// `lanes` more comparisons made.
    #[inline(always)]
    pub(super) fn counted(_lanes: u64) {
        #[cfg(test)]
        COUNTED.with(|c| c.set(c.get() + _lanes));
    }
}

/// The running sups of L lanes' inputs, in f64 (the check's precision), columns as the kernel's.
#[derive(Clone, Debug)]
pub(crate) struct LaneMeasures {
    /// ||f_i||, ||q_i|| per agent and lane (`i * L + lane`).
    pub f: Aligned<f64>,
    pub q: Aligned<f64>,
    /// Per lane.
    pub r: Aligned<f64>,
    pub f_max: Aligned<f64>,
    pub d0_max: Aligned<f64>,
    pub d1_max: Aligned<f64>,
    pub f_spread: Aligned<f64>,
    pub d0_spread: Aligned<f64>,
    pub d1_spread: Aligned<f64>,
}

impl LaneMeasures {
    pub fn zeros(n: usize, lanes: usize) -> LaneMeasures {
        let z = |k: usize| filled(k, 0.0);
        LaneMeasures {
            f: z(n * lanes),
            q: z(n * lanes),
            r: z(lanes),
            f_max: z(lanes),
            d0_max: z(lanes),
            d1_max: z(lanes),
            f_spread: z(lanes),
            d0_spread: z(lanes),
            d1_spread: z(lanes),
        }
    }
}

/// Where [`LaneCheck::observe`] gets the input sups when it needs them (in f64, columns as the
/// kernel's). A trait rather than a closure: the kernel's implementation is then inlined into
/// its instruction set's code, where a closure was compiled apart, with the baseline's scalar
/// instructions, and called (docs/benchmarks-log.md, 2026-12-22). Closures implement it, for the
/// tests.
pub(crate) trait InputSups {
    fn fill(&self, out: &mut LaneMeasures);
}

impl<F: Fn(&mut LaneMeasures)> InputSups for F {
    #[inline(always)]
    fn fill(&self, out: &mut LaneMeasures) {
        self(out)
    }
}

/// What the kernel observed of L lanes at one time, in its precision (compared in f64),
/// columns as the kernel's.
pub(crate) struct LaneObservation<'a, O = f64> {
    pub t: f64,
    pub est: &'a [O],
    pub track: &'a [O],
    pub sync: &'a [O],
    pub closed_loop: &'a [O],
}

/// The check state of L lanes.
pub(crate) struct LaneCheck<const L: usize> {
    n: usize,
    /// (20 h^2): the default tolerance per unit of the largest input sup.
    tol_per_input: f64,
    l: f64,
    /// C~_i scaled by the spec's bound scale (Theorem 2's bound is (scale C~_i) factor).
    scaled_c_tilde: Aligned<f64>,
    /// 1 + 2 C~_i and 4 + 2 C~_i (Theorem 4).
    t4_c1: Aligned<f64>,
    t4_c2: Aligned<f64>,
    /// Theorem 3's non-dominated pairs (C~_j, H~_ij C~_i) of each lane, padded to the chunk's
    /// largest count with (0, 0), which adds 0 (or NaN, which `f64::max` skips, where a factor
    /// is infinite) to a maximum that starts at 0: pair p of lane `lane` at `p * L + lane`.
    pair_a: Aligned<f64>,
    pair_b: Aligned<f64>,
    pairs: usize,
    // the initial-data terms, set at t0 (`set_initial`)
    q_tilde: Aligned<f64>,
    /// max ||ũ0|| + max ||q~0|| (Theorem 2), max ||ũ0^{ij}|| + max ||q~0^{ij}|| (Theorem 3)
    t2_initial: Aligned<f64>,
    t3_initial: Aligned<f64>,
    /// 2 max ||u0|| + ||uref0||, max ||v0|| + max ||qh0|| (Theorem 4)
    t4_x: Aligned<f64>,
    t4_y: Aligned<f64>,
    /// Current minimisers on the sigma grid: Theorem 1 and 4 per agent, 2 and 3 per lane.
    argmin1: Aligned<u32>,
    argmin2: Aligned<u32>,
    argmin3: Aligned<u32>,
    argmin4: Aligned<u32>,
    /// The decayed floors (`check::floor_decay`), as the minimisers.
    floor1: Aligned<f64>,
    floor2: Aligned<f64>,
    floor3: Aligned<f64>,
    floor4: Aligned<f64>,
    /// The skip thresholds ([`Thresholds`]): T1, T2 and T4 per agent, T3 per lane.
    thr1: Aligned<f64>,
    thr2: Aligned<f64>,
    thr3: Aligned<f64>,
    thr4: Aligned<f64>,
    /// The last step's floor decay factor (NaN before the first step).
    kappa_last: f64,
    /// The first and the last observed time (NaN before the first).
    t_first: f64,
    t_last: f64,
    results: LaneOutcomes<L>,
    /// The bounds of the last observed step, per agent and lane or per lane.
    last_est: Aligned<f64>,
    last_track: Aligned<f64>,
    last_sync: Aligned<f64>,
    last_closed_loop: Aligned<f64>,
    last_tol: Aligned<f64>,
    // per-step scratch
    tol: Aligned<f64>,
    scratch: Aligned<f64>,
    /// The sigma grid's g_k and the step's e^{-sigma_k (t - t0)}, where a descent needs them,
    /// padded for the descents' windows ([`StepDecays`], [`Grid`]).
    grid_g: Aligned<f64>,
    decay: Aligned<f64>,
    /// Per bound (T1 per agent, T2, T3, T4 per agent): the groups of lanes the thresholds
    /// left open at this step (bit k: lanes k GROUP..), found before the inputs are needed.
    open: Vec<u8>,
    /// 1 in the lanes without a check (a chunk's padding lanes, instances outside the
    /// theorems): nothing reads their outcomes, so they never keep a group open. (Their
    /// thresholds, never set, reopened their groups at every step: in the last, partial chunk
    /// of a batch, or a single run's chunk, the second pass ran at every step.)
    idle: Aligned<Mask>,
    /// The inputs and the tracking errors of the step in f64, where the comparisons need them.
    inputs: LaneMeasures,
    track: Aligned<f64>,
}

impl<const L: usize> LaneCheck<L> {
    /// The check of the lanes whose entry of `checks` is `Some` (as `TheoremCheck::new` built
    /// them: constants and pairs; their initial data follow at t0 through `set_initial`).
    pub fn new(
        n: usize,
        h: f64,
        l: f64,
        spec: &CheckSpec,
        checks: &[Option<&TheoremCheck>],
    ) -> Self {
        assert!(
            checks.len() <= L && L <= 64,
            "at most one check per lane, 64 lanes"
        );
        let zeros = |k: usize| filled(k * L, 0.0);
        let mut c = LaneCheck {
            n,
            tol_per_input: CheckSpec::DEFAULT_TOL_H2 * (h * h),
            l,
            scaled_c_tilde: zeros(n),
            t4_c1: zeros(n),
            t4_c2: zeros(n),
            pair_a: zeros(0),
            pair_b: zeros(0),
            pairs: 0,
            q_tilde: zeros(n),
            t2_initial: zeros(1),
            t3_initial: zeros(1),
            t4_x: zeros(1),
            t4_y: zeros(1),
            // at the grid's first point, as `TheoremCheck::new`
            argmin1: filled(n * L, 0),
            argmin2: filled(L, 0),
            argmin3: filled(L, 0),
            argmin4: filled(n * L, 0),
            floor1: zeros(n),
            floor2: zeros(1),
            floor3: zeros(1),
            floor4: zeros(n),
            thr1: filled(n * L, f64::NAN),
            thr2: filled(n * L, f64::NAN),
            thr3: filled(L, f64::NAN),
            thr4: filled(n * L, f64::NAN),
            kappa_last: f64::NAN,
            t_first: f64::NAN,
            t_last: f64::NAN,
            results: LaneOutcomes {
                worst: std::array::from_fn(|_| zeros(1)),
                worst_tol: std::array::from_fn(|_| zeros(1)),
                violations: std::array::from_fn(|_| filled(L, 0)),
                outcomes: vec![Default::default(); L],
            },
            last_est: zeros(n),
            last_track: zeros(n),
            last_sync: zeros(1),
            last_closed_loop: zeros(n),
            last_tol: zeros(1),
            tol: zeros(1),
            scratch: zeros(1),
            grid_g: filled(Grid::padded(spec.sigma.sigma.len()), 0.0),
            decay: filled(Grid::padded(spec.sigma.sigma.len()), 0.0),
            open: vec![0; 2 * n + 2],
            idle: filled(L, 1),
            inputs: LaneMeasures::zeros(n, L),
            track: zeros(n),
        };
        let scale = spec.bound_scale;
        c.pairs = checks
            .iter()
            .flatten()
            .map(|k| k.pairs().len())
            .max()
            .unwrap_or(0);
        c.pair_a = zeros(c.pairs);
        c.pair_b = zeros(c.pairs);
        for (lane, check) in checks.iter().enumerate() {
            let Some(check) = check else { continue };
            c.idle[lane] = 0;
            let ct = &check.data().constants.c_tilde;
            for i in 0..n {
                let k = i * L + lane;
                c.scaled_c_tilde[k] = scale * ct[i];
                c.t4_c1[k] = 1.0 + 2.0 * ct[i];
                c.t4_c2[k] = 4.0 + 2.0 * ct[i];
            }
            for (p, &(a, b)) in check.pairs().iter().enumerate() {
                c.pair_a[p * L + lane] = a;
                c.pair_b[p * L + lane] = b;
            }
        }
        c
    }

    /// The initial-data norms of one lane (the state at t0, where the check starts).
    pub fn set_initial(&mut self, lane: usize, ini: &InitialNorms) {
        for i in 0..self.n {
            self.q_tilde[i * L + lane] = ini.q_tilde[i];
        }
        self.t2_initial[lane] = ini.track_max + ini.q_tilde_max;
        self.t3_initial[lane] = ini.sync_max + ini.q_tilde_sync_max;
        self.t4_x[lane] = 2.0 * ini.u_max + ini.uref;
        self.t4_y[lane] = ini.v_max + ini.qh_max;
    }

    /// Folds one step of every lane in (`TheoremCheck::observe` lane by lane): a bound is
    /// found by descent only in the lanes where a comparison with it could count (its floor
    /// says so, `TheoremOutcome::may_count`) and in the lanes of `wanted` (bit `lane`), whose
    /// [`last`](Self::last) bounds are then this step's; the minimisers move only in the
    /// first. The bounds decay as e^{-sigma_k (t - t0)} (`TheoremCheck::observe`'s `decay`),
    /// `g = spec.sigma.inv_gap`.
    ///
    /// In two passes: the first decays the floors and the skip thresholds and finds the groups
    /// of lanes the thresholds do not decide; only where there is one (or a wanted lane) does
    /// the second ask for the inputs (`inputs` fills them, in f64: [`InputSups`]) and convert
    /// observations.
    /// Each bound's decisions depend only on its own state and the worst ratios, which only
    /// grow (so a threshold stays valid), so the passes decide what one pass per bound did.
    #[inline(always)]
    pub fn observe<O: Copy + Into<f64>>(
        &mut self,
        spec: &CheckSpec,
        t0: f64,
        obs: &LaneObservation<O>,
        inputs: impl InputSups,
        wanted: u64,
    ) {
        let n = self.n;
        let g = &spec.sigma.inv_gap[..];
        let padded = Grid::padded(g.len());
        assert!(!g.is_empty() && spec.sigma.sigma.len() == g.len() && self.decay.len() == padded);
        assert!(
            obs.est.len() == n * L
                && obs.track.len() == n * L
                && obs.closed_loop.len() == n * L
                && obs.sync.len() == L
        );
        let scale = spec.bound_scale;
        // a negative scale would turn the floors into upper bounds (`TheoremCheck::observe`)
        let lazy = scale >= 0.0;
        let t = obs.t;
        if self.t_first.is_nan() {
            self.t_first = t;
        }
        let kappa = floor_decay(&spec.sigma.sigma, self.t_first, self.t_last, t);
        self.t_last = t;
        let thresholds = Thresholds::decay(kappa, self.kappa_last);
        self.kappa_last = kappa;

        // pass 1: per bound (T1 per agent, T2, T3, T4 per agent) the groups left open
        let all_groups = ((1u16 << (L / GROUP)) - 1) as u8;
        let quick = (kappa, thresholds, lazy);
        let open = &mut self.open;
        let idle = &self.idle[..];
        for i in 0..n {
            let at = i * L..(i + 1) * L;
            let (thr, floor) = (&mut self.thr1[at.clone()], &mut self.floor1[at.clone()]);
            open[i] = open_groups::<O, L>(&obs.est[at], thr, floor, quick, idle);
        }
        decay_bound(&mut self.thr2, &mut self.floor2, kappa, thresholds);
        open[n] = if lazy { 0 } else { all_groups };
        for (k, g0) in (0..L).step_by(GROUP).enumerate().filter(|_| lazy) {
            let decided = (0..n).all(|i| {
                let (track, thr) = (&obs.track[i * L + g0..], &self.thr2[i * L + g0..]);
                below(&track[..GROUP], &thr[..GROUP], &idle[g0..g0 + GROUP])
            });
            if !decided {
                open[n] |= 1 << k;
            }
        }
        open[n + 1] = open_groups::<O, L>(obs.sync, &mut self.thr3, &mut self.floor3, quick, idle);
        for i in 0..n {
            let at = i * L..(i + 1) * L;
            let (thr, floor) = (&mut self.thr4[at.clone()], &mut self.floor4[at.clone()]);
            open[n + 2 + i] = open_groups::<O, L>(&obs.closed_loop[at], thr, floor, quick, idle);
        }
        if wanted == 0 && open.iter().all(|&o| o == 0) {
            return;
        }

        // pass 2: the inputs, the tolerances and the open groups' comparisons
        inputs.fill(&mut self.inputs);
        let inp = &self.inputs;
        let g_min = g.iter().copied().fold(f64::INFINITY, f64::min);
        let mut decays = StepDecays {
            sigma: &spec.sigma.sigma,
            g,
            elapsed: t - t0,
            g_padded: &mut self.grid_g,
            values: &mut self.decay,
            ready: false,
        };
        let wanted: [Mask; L] = std::array::from_fn(|lane| wanted >> lane & 1);

        // tol = 20 h^2 max(1, |r|, max ||f_i||, max ||d0_i||, max ||d1_i||, ||q_i||)
        match spec.tol {
            Some(tol) => self.tol.fill(tol),
            None => {
                let mut s = [1.0; L];
                for v in [&inp.r, &inp.f_max, &inp.d0_max, &inp.d1_max] {
                    let v = col::<L>(v, 0);
                    for lane in 0..L {
                        s[lane] = f64::max(s[lane], v[lane]);
                    }
                }
                for i in 0..n {
                    let q = col::<L>(&inp.q, i);
                    for lane in 0..L {
                        s[lane] = f64::max(s[lane], q[lane]);
                    }
                }
                let tol = col_mut::<L>(&mut self.tol, 0);
                for lane in 0..L {
                    tol[lane] = self.tol_per_input * s[lane];
                }
            }
        }
        self.last_tol.copy_from_slice(&self.tol);
        let tol = col::<L>(&self.tol, 0);
        let (mut d1_l, mut d1s_l) = ([0.0; L], [0.0; L]);
        let (d1, d1s) = (col::<L>(&inp.d1_max, 0), col::<L>(&inp.d1_spread, 0));
        for lane in 0..L {
            d1_l[lane] = d1[lane] / self.l;
            d1s_l[lane] = d1s[lane] / self.l;
        }
        let d = Disturbance {
            f: col::<L>(&inp.f_max, 0),
            d0: col::<L>(&inp.d0_max, 0),
            d1_l: &d1_l,
        };
        let t2 = Theorem2Factor {
            d,
            initial: col::<L>(&self.t2_initial, 0),
        };
        let mut violated = [[0; L]; 4];
        let best = &mut self.scratch[..];

        // Theorem 1 per agent
        let mut lanes = CheckedLanes {
            results: &mut self.results,
            best,
            violated: &mut violated,
            g_min,
            decays: &mut decays,
            tol,
            t,
            scale,
            lazy,
            wanted: &wanted,
        };
        for i in 0..n {
            let bound = Theorem1 {
                q_tilde: col::<L>(&self.q_tilde, i),
                f: col::<L>(&inp.f, i),
            };
            let at = i * L..(i + 1) * L;
            lanes.check(
                0,
                Some(i + 1),
                &bound,
                &obs.est[at.clone()],
                open[i],
                &mut self.argmin1[at.clone()],
                &mut self.floor1[at.clone()],
                &mut self.thr1[at.clone()],
                &mut self.last_est[at],
            );
        }

        // Theorem 2: (scale C~_i) times one factor per lane
        let mut count = [!lazy as Mask; L];
        if open[n] != 0 || any(&wanted) {
            for (d, &x) in self.track.iter_mut().zip(obs.track) {
                *d = x.into();
            }
        }
        for (_, g0) in (0..L)
            .step_by(GROUP)
            .enumerate()
            .filter(|&(k, _)| lazy && open[n] >> k & 1 != 0)
        {
            let mut lower = [0.0; GROUP];
            t2.eval::<GROUP, 1>(g0, (&[g_min; GROUP], &[0.0; GROUP]), &mut lower);
            for w in 0..GROUP {
                lower[w] = f64::max(lower[w], self.floor2[g0 + w]);
            }
            for i in 0..n {
                let sct = &self.scaled_c_tilde[i * L + g0..];
                let mut lower_i = [0.0; GROUP];
                for w in 0..GROUP {
                    lower_i[w] = sct[w] * lower[w];
                }
                let thr = &mut self.thr2[i * L..(i + 1) * L];
                let results = &lanes.results;
                let track = col::<L>(&self.track, i);
                results.may_count_group(1, g0, track, &lower_i, tol, &mut count, thr);
            }
        }
        tally::counted(count.iter().sum());
        let want = or(&count, &wanted);
        if any(&want) {
            let best = &mut *lanes.best;
            let grid = lanes.decays.grid();
            descend_lanes::<L, _>(&mut self.argmin2, best, grid, &t2, &want, &count);
            keep_floors(&mut self.floor2, best, &count);
            for i in 0..n {
                let thr = &mut self.thr2[i * L..(i + 1) * L];
                Thresholds::forget(thr, &count);
            }
            let best = col::<L>(best, 0);
            for i in 0..n {
                let sct = col::<L>(&self.scaled_c_tilde, i);
                let last = col_mut::<L>(&mut self.last_track, i);
                for lane in 0..L {
                    last[lane] = select(want[lane], sct[lane] * best[lane], last[lane]);
                }
                let bound = col::<L>(&self.last_track, i);
                let violated = &mut lanes.violated[1];
                lanes.results.compare(
                    1,
                    col(&self.track, i),
                    bound,
                    tol,
                    t,
                    Some(i + 1),
                    violated,
                    &count,
                );
            }
        }

        // Theorem 3: the maximum over the non-dominated pairs
        let t3 = Theorem3 {
            t2,
            d_tilde: Disturbance {
                f: col::<L>(&inp.f_spread, 0),
                d0: col::<L>(&inp.d0_spread, 0),
                d1_l: &d1s_l,
            },
            initial: col::<L>(&self.t3_initial, 0),
            pair_a: &self.pair_a,
            pair_b: &self.pair_b,
            pairs: self.pairs,
        };
        let (argmin, floor, last) = (&mut self.argmin3, &mut self.floor3, &mut self.last_sync);
        let thr = &mut self.thr3;
        lanes.check(
            2,
            None,
            &t3,
            obs.sync,
            open[n + 1],
            argmin,
            floor,
            thr,
            last,
        );

        // Theorem 4 per agent
        let (mut three_r, r) = ([0.0; L], col::<L>(&inp.r, 0));
        for lane in 0..L {
            three_r[lane] = 3.0 * r[lane];
        }
        for i in 0..n {
            let q = col::<L>(&inp.q, i);
            let mut two_q = [0.0; L];
            for lane in 0..L {
                two_q[lane] = 2.0 * q[lane];
            }
            let bound = Theorem4 {
                d,
                c1: col::<L>(&self.t4_c1, i),
                c2: col::<L>(&self.t4_c2, i),
                x: col::<L>(&self.t4_x, 0),
                y: col::<L>(&self.t4_y, 0),
                three_r: &three_r,
                two_q: &two_q,
            };
            let at = i * L..(i + 1) * L;
            lanes.check(
                3,
                Some(i + 1),
                &bound,
                &obs.closed_loop[at.clone()],
                open[n + 2 + i],
                &mut self.argmin4[at.clone()],
                &mut self.floor4[at.clone()],
                &mut self.thr4[at.clone()],
                &mut self.last_closed_loop[at],
            );
        }
        for (v, flags) in self.results.violations.iter_mut().zip(violated) {
            let v: &mut [u64; L] = (&mut v[..L]).try_into().expect("one column");
            for lane in 0..L {
                v[lane] += flags[lane] as u64;
            }
        }
    }

    /// One lane's outcomes so far.
    pub fn outcomes(&self, lane: usize) -> [TheoremOutcome; 4] {
        let mut o = self.results.outcomes[lane].clone();
        for (th, o) in o.iter_mut().enumerate() {
            o.violations = self.results.violations[th][lane];
        }
        o
    }

    /// One lane's bounds at the last observed step.
    pub fn last(&self, lane: usize) -> Bounds {
        let pick = |v: &[f64]| v.iter().skip(lane).step_by(L).copied().collect();
        Bounds {
            est: pick(&self.last_est),
            track: pick(&self.last_track),
            sync: self.last_sync[lane],
            closed_loop: pick(&self.last_closed_loop),
            tol: self.last_tol[lane],
        }
    }
}

#[cfg(any(test, feature = "probes"))]
mod fixtures;
#[cfg(all(feature = "probes", target_arch = "x86_64"))]
pub(crate) mod probe;
#[cfg(test)]
mod tests;
