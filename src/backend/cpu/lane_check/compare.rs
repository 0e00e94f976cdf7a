//! The comparisons of one step, lane by lane: the quick tests per group of lanes
//! (`Thresholds`, `open_groups`), the floors, and the outcomes they update (`LaneOutcomes`).

use super::*;

/// Column `i` of a lane-fastest array.
#[inline(always)]
pub(super) fn col<const L: usize>(v: &[f64], i: usize) -> &[f64; L] {
    v[i * L..(i + 1) * L].try_into().expect("one column")
}

/// Column `i` of a lane-fastest array, to write.
#[inline(always)]
pub(super) fn col_mut<const L: usize>(v: &mut [f64], i: usize) -> &mut [f64; L] {
    (&mut v[i * L..(i + 1) * L]).try_into().expect("one column")
}

/// What the comparisons of one step share: the outcomes, the scratch of the descents' minima,
/// the step's violation flags (per theorem and lane), the grid, the tolerances and the time.
pub(super) struct CheckedLanes<'a, const L: usize> {
    pub(super) results: &'a mut LaneOutcomes<L>,
    pub(super) best: &'a mut [f64],
    pub(super) violated: &'a mut [[Mask; L]; 4],
    /// The smallest of the sigma grid's g_k = 1 / (lambda - sigma_k), and the grid of the step.
    pub(super) g_min: f64,
    pub(super) decays: &'a mut StepDecays<'a>,
    pub(super) tol: &'a [f64; L],
    pub(super) t: f64,
    pub(super) scale: f64,
    /// The floors may skip comparisons (`TheoremCheck::observe`: not with a negative scale).
    pub(super) lazy: bool,
    pub(super) wanted: &'a [Mask; L],
}

impl<const L: usize> CheckedLanes<'_, L> {
    /// One bound of theorem `th` (`agent`'s, or the lane's only one) against `observed` in
    /// every lane: in the groups of `open` (bit k: lanes k GROUP.., those the skip thresholds
    /// did not decide; floors and thresholds are decayed already) its floors find the lanes
    /// where the comparison could count; those descend
    /// from their minimisers `argmin` (and move them, and store their decayed `floor`), and are
    /// compared; the lanes of `wanted` descend too, and every descending lane's `last` is this
    /// step's bound.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn check<B: LaneBound, O: Copy + Into<f64>>(
        &mut self,
        th: usize,
        agent: Option<usize>,
        bound: &B,
        observed: &[O],
        open: u8,
        argmin: &mut [u32],
        floor: &mut [f64],
        thr: &mut [f64],
        last: &mut [f64],
    ) {
        let mut count = [!self.lazy as Mask; L];
        if open == 0 && !any(self.wanted) {
            return;
        }
        // through a fixed-size view: no bounds check per lane, and the conversion vectorises
        let observed: &[O; L] = observed[..L].try_into().expect("one column");
        let observed: &[f64; L] = &std::array::from_fn(|lane| observed[lane].into());
        let (g, decay) = ([self.g_min; GROUP], [0.0; GROUP]);
        for (_, g0) in (0..L)
            .step_by(GROUP)
            .enumerate()
            .filter(|&(k, _)| self.lazy && open >> k & 1 != 0)
        {
            let mut lower = [0.0; GROUP];
            bound.eval::<GROUP, 1>(g0, (&g, &decay), &mut lower);
            let floor: &[f64; GROUP] = floor[g0..g0 + GROUP].try_into().expect("a group");
            for w in 0..GROUP {
                lower[w] = self.scale * f64::max(lower[w], floor[w]);
            }
            self.results
                .may_count_group(th, g0, observed, &lower, self.tol, &mut count, thr);
        }
        tally::counted(count.iter().sum());
        let want = or(&count, self.wanted);
        if !any(&want) {
            return;
        }
        let grid = self.decays.grid();
        descend_lanes::<L, _>(argmin, self.best, grid, bound, &want, &count);
        keep_floors(floor, self.best, &count);
        Thresholds::forget(thr, &count);
        scaled(last, self.scale, self.best, &want);
        let (bound, violated) = (col::<L>(last, 0), &mut self.violated[th]);
        self.results.compare(
            th, observed, bound, self.tol, self.t, agent, violated, &count,
        );
    }
}

#[inline(always)]
pub(super) fn any<const L: usize>(m: &[Mask; L]) -> bool {
    m.iter().fold(0, |a, &b| a | b) != 0
}

/// Decays the stored floors by `kappa` (as `TheoremCheck::observe`: every step, in every lane).
#[inline(always)]
pub(super) fn decay_lanes(floor: &mut [f64], kappa: f64) {
    for floor in floor {
        *floor *= kappa;
    }
}

/// Decays one bound's floors by `kappa` and its thresholds by their factor (every step).
#[inline(always)]
pub(super) fn decay_bound(thr: &mut [f64], floor: &mut [f64], kappa: f64, thresholds: Thresholds) {
    decay_lanes(floor, kappa);
    for thr in thr.iter_mut() {
        *thr *= thresholds.factor;
    }
}

/// Decays one bound's floors by `kappa` and its thresholds by their factor, and returns the
/// groups of lanes (bit k: lanes k GROUP..) whose observations the thresholds do not decide:
/// every group where the floors are not used (`lazy` false).
#[inline(always)]
pub(super) fn open_groups<O: Copy + Into<f64>, const L: usize>(
    observed: &[O],
    thr: &mut [f64],
    floor: &mut [f64],
    (kappa, thresholds, lazy): (f64, Thresholds, bool),
    idle: &[Mask],
) -> u8 {
    decay_bound(thr, floor, kappa, thresholds);
    let mut open = 0u8;
    for (k, g0) in (0..L).step_by(GROUP).enumerate() {
        let decided = lazy
            && below(
                &observed[g0..g0 + GROUP],
                &thr[g0..g0 + GROUP],
                &idle[g0..g0 + GROUP],
            );
        if !decided {
            open |= 1 << k;
        }
    }
    open
}

/// Whether every observation (in f64) is at most its threshold (NaN: no), in the lanes that
/// are not `idle`.
#[inline(always)]
pub(super) fn below<O: Copy + Into<f64>>(observed: &[O], thr: &[f64], idle: &[Mask]) -> bool {
    observed
        .iter()
        .zip(thr)
        .zip(idle)
        .fold(true, |all, ((&o, &t), &idle)| {
            all & ((o.into() <= t) | (idle != 0))
        })
}

/// A lane's skip threshold for one bound: an observation at most this cannot count, without
/// the floors being evaluated — a quick test before [`LaneOutcomes::may_count_group`] that
/// gives the same answer where it answers (so the same bits).
///
/// Where `may_count` answered no with a lower bound `lower`, the observations that cannot
/// count with it are those at most min(lower + tol, wt (lower + tol), w lower). Until the
/// lane's next comparison, w and wt stay, tol only grows, and the floors fall by at most the
/// decay factor per step (the floor at g_min does not fall; the decayed floor falls by it). So
/// that minimum, less a margin of 1e-9 and decayed with the floors (less 1e-12 per step), stays
/// below what `may_count` would compare with: the margins cover the roundings of the floors'
/// and the thresholds' own products (u per step). NaN (always answer "test") before a
/// lane's first test, after a comparison that counted (its worst ratios moved) and where a
/// term is NaN.
#[derive(Clone, Copy)]
pub(super) struct Thresholds {
    /// The per-step factor of the thresholds.
    pub(super) factor: f64,
}

impl Thresholds {
    pub(super) const MARGIN: f64 = 1e-9;

    /// The thresholds' factor at a step whose floor decay factor is `kappa`, the last step's
    /// `kappa_last`: kappa less the margin; once the decayed floors are off (kappa = 0, the
    /// floors at g_min only, which do not fall) 1, except at the step they go off and at the
    /// first (NaN: every lane tests again, without its decayed floor).
    pub(super) fn decay(kappa: f64, kappa_last: f64) -> Thresholds {
        let factor = if kappa > 0.0 {
            kappa * (1.0 - 1e-12)
        } else if kappa_last == 0.0 {
            1.0
        } else {
            f64::NAN
        };
        Thresholds { factor }
    }

    /// The threshold of `may_count`'s three comparisons' right-hand sides.
    #[inline(always)]
    pub(super) fn of(slack: f64, with_tol: f64, ratio: f64) -> f64 {
        let min = f64::min(slack, f64::min(with_tol, ratio)) * (1.0 - Self::MARGIN);
        // NaN where a term is: the quiet NaN's bits ORed in (an all-ones exponent and the
        // quiet bit make any value a NaN) rather than a branch, so that the loops vectorise
        let nan = (slack.is_nan() | with_tol.is_nan() | ratio.is_nan()) as u64;
        f64::from_bits(min.to_bits() | (nan * f64::NAN.to_bits()))
    }

    /// No threshold in the lanes of `count` (their worst ratios and floors changed).
    #[inline(always)]
    pub(super) fn forget<const L: usize>(thr: &mut [f64], count: &[Mask; L]) {
        for (thr, &c) in thr.iter_mut().zip(count) {
            *thr = select(c, f64::NAN, *thr);
        }
    }
}

/// Stores the minima of the lanes of `count` as their decayed floors.
#[inline(always)]
pub(super) fn keep_floors<const L: usize>(floor: &mut [f64], best: &[f64], count: &[Mask; L]) {
    for ((floor, &b), &c) in floor.iter_mut().zip(best).zip(count) {
        *floor = select(c, b * (1.0 - FLOOR_MARGIN), *floor);
    }
}

/// `new` where `mask` (0 or 1) is 1, else `old`, by their bits: the lane loops then store every
/// lane (a blend), where a conditional store compiled to masked stores or branches.
#[inline(always)]
pub(super) fn select(mask: Mask, new: f64, old: f64) -> f64 {
    let keep_new = 0u64.wrapping_sub(mask & 1);
    f64::from_bits((new.to_bits() & keep_new) | (old.to_bits() & !keep_new))
}

/// `bound[lane] = scale * best[lane]` in the lanes of `want`.
#[inline(always)]
pub(super) fn scaled<const L: usize>(
    bound: &mut [f64],
    scale: f64,
    best: &[f64],
    want: &[Mask; L],
) {
    for ((b, &x), &w) in bound.iter_mut().zip(best).zip(want) {
        *b = select(w, scale * x, *b);
    }
}

#[inline(always)]
pub(super) fn or<const L: usize>(a: &[Mask; L], b: &[Mask; L]) -> [Mask; L] {
    std::array::from_fn(|lane| a[lane] | b[lane])
}

/// The worst ratios, their times and the violation counts of every theorem and lane.
pub(super) struct LaneOutcomes<const L: usize> {
    /// worst_ratio and worst_ratio_with_tol of every theorem per lane (the comparisons' operands;
    /// the outcomes hold them too, updated together).
    pub(super) worst: [Aligned<f64>; 4],
    pub(super) worst_tol: [Aligned<f64>; 4],
    pub(super) violations: [Aligned<u64>; 4],
    pub(super) outcomes: Vec<[TheoremOutcome; 4]>,
}

impl<const L: usize> LaneOutcomes<L> {
    /// Compares one theorem's observations with their bounds in every lane (one agent's, or the
    /// lane's one value): flags `violated` where observed > bound + tol, and does
    /// `TheoremOutcome::record` — the vectorised comparisons find the lanes where a worst ratio
    /// moves (`record`'s own conditions; rare after the first steps), and the outcome's own
    /// method updates those (on the others it would change nothing). Only in the lanes of
    /// `count`: the others' comparisons cannot count (`may_count`), and their `bound` need not
    /// be this step's.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn compare(
        &mut self,
        th: usize,
        observed: &[f64; L],
        bound: &[f64; L],
        tol: &[f64; L],
        t: f64,
        agent: Option<usize>,
        violated: &mut [Mask; L],
        count: &[Mask; L],
    ) {
        let (w, wt) = (
            col::<L>(&self.worst[th], 0),
            col::<L>(&self.worst_tol[th], 0),
        );
        let mut moves = [0; L];
        let mut any = 0;
        for lane in 0..L {
            violated[lane] |= count[lane] & (observed[lane] > bound[lane] + tol[lane]) as Mask;
            let slack = bound[lane] + tol[lane];
            moves[lane] = count[lane]
                & (((slack > 0.0) & (observed[lane] > wt[lane] * slack))
                    | (observed[lane] > w[lane] * bound[lane])) as Mask;
            any |= moves[lane];
        }
        if any == 0 {
            return;
        }
        for lane in (0..L).filter(|&lane| moves[lane] != 0) {
            let o = &mut self.outcomes[lane][th];
            o.record(observed[lane], bound[lane], tol[lane], t, agent);
            self.worst[th][lane] = o.worst_ratio;
            self.worst_tol[th][lane] = o.worst_ratio_with_tol;
        }
    }

    /// `count[lane] |= TheoremOutcome::may_count(...)` of theorem `th` in the lanes
    /// g0..g0 + GROUP (`lower` theirs), with the worst ratios as `compare` keeps them; and
    /// their skip thresholds ([`Thresholds`]).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn may_count_group(
        &self,
        th: usize,
        g0: usize,
        observed: &[f64; L],
        lower: &[f64; GROUP],
        tol: &[f64; L],
        count: &mut [Mask; L],
        thr: &mut [f64],
    ) {
        // fixed-size views (one bounds check each, none in the loop, which then vectorises)
        let at = g0..g0 + GROUP;
        let w: &[f64; GROUP] = self.worst[th][at.clone()].try_into().expect("a group");
        let wt: &[f64; GROUP] = self.worst_tol[th][at.clone()].try_into().expect("a group");
        let observed: &[f64; GROUP] = observed[at.clone()].try_into().expect("a group");
        let tol: &[f64; GROUP] = tol[at.clone()].try_into().expect("a group");
        let count: &mut [Mask; GROUP] = (&mut count[at.clone()]).try_into().expect("a group");
        let thr: &mut [f64; GROUP] = (&mut thr[at]).try_into().expect("a group");
        let (mut slack, mut with_tol, mut ratio) = ([0.0; GROUP], [0.0; GROUP], [0.0; GROUP]);
        for v in 0..GROUP {
            slack[v] = lower[v] + tol[v];
            with_tol[v] = wt[v] * slack[v];
            ratio[v] = w[v] * lower[v];
        }
        for v in 0..GROUP {
            let o = observed[v];
            let decided = (o <= slack[v]) & (o <= with_tol[v]) & (o <= ratio[v]);
            count[v] |= decided as Mask ^ 1;
        }
        for v in 0..GROUP {
            thr[v] = Thresholds::of(slack[v], with_tol[v], ratio[v]);
        }
    }
}
