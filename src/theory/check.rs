//! The empirical ISS check, on the fly: at every step of every instance, each theorem's bound
//! (minimised over the sigma grid) against what the simulation observes.
//!
//! `TheoremCheck` is the per-instance reference; the CPU kernel runs its twin across a chunk's
//! lanes (`backend::cpu::lane_check::LaneCheck`, the same bits, tested lane by lane), the GPU its
//! own in f32.
//!
//! - Theorem 1, per agent: est_i(t) = |q_i - qh_i(0,t)|.
//! - Theorem 2, per agent: track_i(t) = ||u_i - u_ref||.
//! - Theorem 3, in its max-over-pairs form: sync(t) = max_{i,j} ||u_i - u_j|| against
//!   max_{i != j} B_ij (each ordered pair's own bound, which the theorem gives for every sigma;
//!   the minimum over sigma is taken of that maximum). Valid, and cheaper than N^2 pair norms.
//! - Theorem 4, per agent: J_i(t) = ||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||.
//!
//! Every bound is convex in sigma (sums of e^{-sigma t} and 1/(lambda - sigma) with positive
//! weights, and maxima of such), so on the grid its minimum is found by local descent from the
//! previous step's minimiser: a few evaluations per step instead of the whole grid. And most
//! steps need no bound at all: where a cheap lower bound of it (its floors) already shows that
//! the comparison cannot count — no violation, no new worst ratio — it is skipped
//! (`TheoremOutcome::may_count`, `floor_decay`; 98 % of the comparisons at the paper's
//! size).
//!
//! A violation is counted when observed > bound + tol. The scheme's consistency error at x = 0
//! leaves a disturbance-free estimation residual of order h^2 (DESIGN.md §4: 4.94e-4 = 4.94 h^2
//! at M = 100 for unit inputs, 1.24e-4 = 4.96 h^2 at M = 200), and the tracking and
//! synchronisation errors inherit it, while the bounds decay to zero. The default tolerance is
//! therefore tol(t) = 20 h^2 max(1, S(t)), S(t) the largest input sup so far (|r|, |q_i|, |d0_i|,
//! |d1_i|, ||f_i||): four times the measured residual per unit of input.

use super::{BoundData, InputMeasures, SigmaGrid};
use serde::Serialize;

/// What the check needs besides the bounds' data.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckSpec {
    pub sigma: SigmaGrid,
    /// Absolute tolerance; `None` for the default 20 h^2 max(1, S(t)).
    pub tol: Option<f64>,
    /// Multiplies every bound. 1 except in tests that show the check can fail.
    pub bound_scale: f64,
    /// The step t0 = start_step dt from which the theorems are applied, with the state at t0
    /// as initial data (>= 1); `None` for [`CheckSpec::default_start_step`].
    pub start_step: Option<usize>,
}

impl CheckSpec {
    pub const DEFAULT_TOL_H2: f64 = 20.0;
    /// The default first checked step: t0 = max(2 dt, 25 h^2 / alpha). The theorems assume
    /// compatible initial data (eq. `CC`); the scheme imposes the boundary values from the first
    /// step on, so the state at any t0 >= dt is compatible and the theorems hold from t0 with it
    /// as initial data (the system is autonomous). Incompatible data (the paper's) leave a
    /// boundary layer of width sqrt(alpha t) at x = 0, across which the one-sided output
    /// derivative is not consistent while it spans only a few cells; from 25 h^2 / alpha on it
    /// spans 5 cells (measured: no violation after that in 1000 random paper instances at
    /// M = 60, while starting at 2 dt left excesses of 6e-4 relative at t = 3 dt).
    pub fn default_start_step(h: f64, alpha: f64, dt: f64) -> usize {
        ((25.0 * h * h / alpha / dt - 1e-9).ceil() as usize).max(2)
    }

    pub fn new(sigma: SigmaGrid, tol: Option<f64>) -> crate::Result<CheckSpec> {
        if let Some(t) = tol
            && !(t >= 0.0 && t.is_finite())
        {
            return Err(crate::Error::input(format!(
                "tol must be a finite number >= 0, got {t}"
            )));
        }
        Ok(CheckSpec {
            sigma,
            tol,
            bound_scale: 1.0,
            start_step: None,
        })
    }

    /// The check of the command line's flags: explicit `sigma` values in (0, lambda), else an
    /// even grid of `sigma_points`; `tol` (default 20 h^2 max(1, largest input sup)); the first
    /// checked step `start_step` >= 1 (default [`CheckSpec::default_start_step`]).
    pub fn from_options(
        lambda: f64,
        sigma: Option<Vec<f64>>,
        sigma_points: usize,
        tol: Option<f64>,
        start_step: Option<usize>,
    ) -> crate::Result<CheckSpec> {
        let sigma = match sigma {
            Some(values) => SigmaGrid::from_values(values, lambda)?,
            None => SigmaGrid::even(lambda, sigma_points)?,
        };
        let mut spec = CheckSpec::new(sigma, tol)?;
        if start_step == Some(0) {
            return Err(crate::Error::input("--check-from-step must be at least 1"));
        }
        spec.start_step = start_step;
        Ok(spec)
    }
}

/// The worst case of one theorem over a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TheoremOutcome {
    /// max over steps (and agents) of observed / bound.
    pub worst_ratio: f64,
    pub worst_t: f64,
    /// max over steps (and agents) of observed / (bound + tol): above 1 exactly when some step
    /// violated the theorem.
    pub worst_ratio_with_tol: f64,
    pub worst_t_with_tol: f64,
    /// 1-based agent of the worst ratio (None for Theorem 3, which is not per agent).
    pub worst_agent: Option<usize>,
    /// Steps at which observed > bound + tol for some agent.
    pub violations: u64,
}

impl TheoremOutcome {
    /// Folds in one comparison. Ratios are compared by multiplication and divided only when
    /// they set a new worst (this runs for every agent of every instance at every step).
    #[inline]
    pub(crate) fn record(
        &mut self,
        observed: f64,
        bound: f64,
        tol: f64,
        t: f64,
        agent: Option<usize>,
    ) {
        let slack = bound + tol;
        if slack > 0.0 && observed > self.worst_ratio_with_tol * slack {
            self.worst_ratio_with_tol = observed / slack;
            self.worst_t_with_tol = t;
        }
        if observed > self.worst_ratio * bound {
            self.worst_ratio = if bound > 0.0 {
                observed / bound
            } else {
                f64::INFINITY
            };
            self.worst_t = t;
            self.worst_agent = agent;
        }
    }

    /// Whether [`record`](Self::record) or the violation count (observed > bound + tol) could
    /// change for some bound >= `lower`: false only where neither can. The conditions are
    /// `record`'s and the count's with `lower` for the bound, which in floating point too give
    /// a smaller right-hand side (rounding is monotone, and the worst ratios and `tol` are
    /// >= 0); `record`'s `slack > 0` is dropped (it only stops a change), and a NaN operand
    /// (an infinite worst ratio times a zero) answers true.
    ///
    /// The check's `lower` is the larger of two lower bounds of a bound's grid minimum. The
    /// floor at g_min: the bound's own expression at the sigma grid's smallest
    /// g = 1 / (lambda - sigma) and no decay (e^{-sigma t} replaced by 0). Every theorem's
    /// bound is built from >= 0 operands by +, * and max, each monotone in every operand also
    /// as rounded, and it increases with g and with the decay; so this floor is at most the
    /// bound's computed value at every grid point, exactly (a NaN floor, from an infinite
    /// constant times the zero decay, answers true). And the decayed floor (`floor_decay`),
    /// tight while the initial-data terms dominate, where the floor at g_min is loose.
    /// Where the bound itself is infinite or NaN no comparison can count, so any lower bound
    /// is right there.
    #[inline(always)]
    pub(crate) fn may_count(&self, observed: f64, lower: f64, tol: f64) -> bool {
        let slack = lower + tol;
        !(observed <= slack
            && observed <= self.worst_ratio_with_tol * slack
            && observed <= self.worst_ratio * lower)
    }
}

/// Each theorem's bound at the last observed step (minimised over sigma, as checked): per agent
/// for Theorems 1, 2 and 4, one value for Theorem 3.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Bounds {
    pub est: Vec<f64>,
    pub track: Vec<f64>,
    pub sync: f64,
    pub closed_loop: Vec<f64>,
    /// The discretisation tolerance of that step: a violation is observed > bound + tol.
    pub tol: f64,
}

impl Bounds {
    /// NaN everywhere: no bound applies yet (before the check's first step).
    pub fn none(n: usize) -> Bounds {
        Bounds {
            est: vec![f64::NAN; n],
            track: vec![f64::NAN; n],
            sync: f64::NAN,
            closed_loop: vec![f64::NAN; n],
            tol: f64::NAN,
        }
    }
}

/// One instance's check state.
#[derive(Clone, Debug)]
pub struct TheoremCheck {
    data: BoundData,
    h2: f64,
    /// Per family: current minimiser on the sigma grid (T1 per agent, T2, T3, T4 per agent).
    argmin: Vec<usize>,
    /// Theorem 3's pair coefficients (C~_j, H~_ij C~_i) that are not dominated by another pair.
    pairs: Vec<(f64, f64)>,
    /// Per family as `argmin`: the decayed floors (`floor_decay`).
    floor: Vec<f64>,
    /// The first and the last observed time (NaN before the first).
    t_first: f64,
    t_last: f64,
    pub outcomes: [TheoremOutcome; 4],
    /// The bounds of the last observed step.
    pub last: Bounds,
}

/// What the kernel observed of one instance at one time.
pub struct Observation<'a> {
    pub t: f64,
    pub est: &'a [f64],
    pub track: &'a [f64],
    pub sync: f64,
    pub closed_loop: &'a [f64],
    pub inputs: &'a InputMeasures,
}

impl TheoremCheck {
    /// The check of one instance on a sigma grid of `sigma_points` points.
    ///
    /// The minimisers start at the grid's first point, its smallest sigma (the grid is sorted):
    /// at t0 every decay e^{-sigma (t - t0)} is 1 and every bound grows with g = 1/(lambda - sigma),
    /// so that is where the first minimum is (found in one evaluation of each neighbour, where a
    /// start in the middle walked half the grid, most of the descents' work in a short run);
    /// later the minimisers move right as the decays fall.
    pub fn new(data: BoundData, h: f64, sigma_points: usize) -> TheoremCheck {
        assert!(sigma_points > 0, "a sigma grid has at least one point");
        let n = data.constants.n();
        let pairs = dominant_pairs(&data.constants);
        TheoremCheck {
            data,
            h2: h * h,
            argmin: vec![0; 2 * n + 2],
            pairs,
            floor: vec![0.0; 2 * n + 2],
            t_first: f64::NAN,
            t_last: f64::NAN,
            outcomes: Default::default(),
            last: Bounds::none(n),
        }
    }

    pub fn data(&self) -> &BoundData {
        &self.data
    }

    /// Theorem 3's non-dominated pair coefficients (C~_j, H~_ij C~_i), as [`dominant_pairs`].
    pub fn pairs(&self) -> &[(f64, f64)] {
        &self.pairs
    }

    /// Replaces the initial-data norms (the check restarts the theorems at t0, the first checked step).
    pub fn set_initial(&mut self, initial: super::InitialNorms) {
        self.data.initial = initial;
    }

    /// The default tolerance at the current input sups.
    pub fn default_tol(&self, inp: &InputMeasures) -> f64 {
        let s = [inp.r, inp.f_max, inp.d0_max, inp.d1_max]
            .into_iter()
            .chain(inp.q.iter().copied())
            .fold(1.0, f64::max);
        CheckSpec::DEFAULT_TOL_H2 * self.h2 * s
    }

    /// Folds one step in. `decay[k] = exp(-sigma_k t)` for the grid's sigma values.
    ///
    /// A comparison is made only where it could count (`TheoremOutcome::may_count` with a
    /// lower bound of the bound: the larger of its floor at g_min and its decayed floor,
    /// `floor_decay`); only there the descent's minimiser moves. Skipping the others changes
    /// no outcome (they could not count), so every bound is the grid minimum found by descent
    /// from its minimiser at the last step whose comparison counted: the same value as a
    /// descent from the previous step's minimiser unless rounding leaves the bound two local
    /// minima on the grid (tested: `observe_every_step` gives the same bits). `self.last`
    /// holds every bound of this step all the same (descents whose minimisers are not kept
    /// where skipped).
    pub fn observe(&mut self, spec: &CheckSpec, decay: &[f64], obs: &Observation) {
        self.observe_with(spec, decay, obs, true)
    }

    /// `observe` with every comparison made and every minimiser kept (`lazy` false): the
    /// check as it was before the skipped comparisons, for the tests that they change nothing.
    #[cfg(test)]
    pub(crate) fn observe_every_step(
        &mut self,
        spec: &CheckSpec,
        decay: &[f64],
        obs: &Observation,
    ) {
        self.observe_with(spec, decay, obs, false)
    }

    fn observe_with(&mut self, spec: &CheckSpec, decay: &[f64], obs: &Observation, lazy: bool) {
        let n = self.data.constants.n();
        let g = &spec.sigma.inv_gap;
        let scale = spec.bound_scale;
        let tol = spec.tol.unwrap_or_else(|| self.default_tol(obs.inputs));
        let inp = obs.inputs;
        let d = &self.data;
        let mut violated = [false; 4];
        self.last.tol = tol;
        let g_min = g.iter().copied().fold(f64::INFINITY, f64::min);
        // the floors are lower bounds only with a scale >= 0
        let lazy = lazy && scale >= 0.0;
        if self.t_first.is_nan() {
            self.t_first = obs.t;
        }
        let kappa = floor_decay(&spec.sigma.sigma, self.t_first, self.t_last, obs.t);
        self.t_last = obs.t;
        let (len, argmin, floor) = (g.len(), &mut self.argmin, &mut self.floor);
        // the lower bound of a bound at this step from its floor at g_min (`may_count`) and
        // its decayed floor
        let mut lower = |k: usize, at_g_min: f64| {
            floor[k] *= kappa;
            f64::max(at_g_min, floor[k])
        };
        let mut lowers = Vec::with_capacity(2 * n);

        for i in 0..n {
            lowers.push(scale * lower(i, d.theorem1(i, g_min, 0.0, inp)));
        }
        let t2_lower = lower(n, d.theorem2_factor(g_min, 0.0, inp));
        let pairs = &self.pairs;
        let t3 = |g: f64, decay: f64| {
            let a = d.theorem3_pair_factor(g, decay, inp);
            let b = d.theorem2_factor(g, decay, inp);
            theorem3_max(pairs, a, b)
        };
        let t3_lower = scale * lower(n + 1, t3(g_min, 0.0));
        for i in 0..n {
            lowers.push(scale * lower(n + 2 + i, d.theorem4(i, g_min, 0.0, inp)));
        }
        let keep = |floor: &mut f64, count: bool, value: f64| {
            if count {
                *floor = value * (1.0 - FLOOR_MARGIN);
            }
        };

        for i in 0..n {
            let o = &mut self.outcomes[0];
            let count = !lazy || o.may_count(obs.est[i], lowers[i], tol);
            let v = descend_from(&mut argmin[i], count, len, |k| {
                d.theorem1(i, g[k], decay[k], inp)
            });
            keep(&mut floor[i], count, v);
            let b = scale * v;
            self.last.est[i] = b;
            if count {
                o.record(obs.est[i], b, tol, obs.t, Some(i + 1));
                violated[0] |= obs.est[i] > b + tol;
            }
        }
        let o = &mut self.outcomes[1];
        let count = !lazy
            || (0..n).any(|i| {
                let lower = scale * d.constants.c_tilde[i] * t2_lower;
                o.may_count(obs.track[i], lower, tol)
            });
        let factor = descend_from(&mut argmin[n], count, len, |k| {
            d.theorem2_factor(g[k], decay[k], inp)
        });
        keep(&mut floor[n], count, factor);
        for i in 0..n {
            let b = scale * d.constants.c_tilde[i] * factor;
            self.last.track[i] = b;
            if count {
                o.record(obs.track[i], b, tol, obs.t, Some(i + 1));
                violated[1] |= obs.track[i] > b + tol;
            }
        }
        let o = &mut self.outcomes[2];
        let count = !lazy || o.may_count(obs.sync, t3_lower, tol);
        let v = descend_from(&mut argmin[n + 1], count, len, |k| t3(g[k], decay[k]));
        keep(&mut floor[n + 1], count, v);
        let b3 = scale * v;
        self.last.sync = b3;
        if count {
            o.record(obs.sync, b3, tol, obs.t, None);
            violated[2] |= obs.sync > b3 + tol;
        }
        for i in 0..n {
            let o = &mut self.outcomes[3];
            let count = !lazy || o.may_count(obs.closed_loop[i], lowers[n + i], tol);
            let v = descend_from(&mut argmin[n + 2 + i], count, len, |k| {
                d.theorem4(i, g[k], decay[k], inp)
            });
            keep(&mut floor[n + 2 + i], count, v);
            let b = scale * v;
            self.last.closed_loop[i] = b;
            if count {
                o.record(obs.closed_loop[i], b, tol, obs.t, Some(i + 1));
                violated[3] |= obs.closed_loop[i] > b + tol;
            }
        }
        for (o, v) in self.outcomes.iter_mut().zip(violated) {
            o.violations += v as u64;
        }
    }
}

/// A descent's minimum, stored as its decayed floor, times 1 - FLOOR_MARGIN: covers the
/// rounding of the bounds' evaluations (relative 1e-15), a descent ending on a rounding
/// plateau above the grid's minimum (< 64 such), and the decays' own rounding (relative
/// < 1500 u while sigma_max (t - t0) <= DECAY_LIMIT).
pub(crate) const FLOOR_MARGIN: f64 = 1e-9;
/// Taken off the decay factor at every step: covers its own rounding and the floor's product.
const STEP_MARGIN: f64 = 1e-12;
/// The decayed floors are used while sigma_max (t - t0) stays below this: the grid's decays
/// e^{-sigma (t - t0)} are then normal numbers (> 1e-304), each within 1500 u of its value.
const DECAY_LIMIT: f64 = 700.0;

/// The factor by which every decayed floor falls from the last observed time to `t`.
///
/// Between two steps a bound falls by at most e^{-sigma_max (t - t_last)} at every grid point:
/// only its terms in e^{-sigma t} fall, none faster than that, and the input sups and the
/// initial data do not fall (running sups; data fixed at t0). So a minimum found at some step
/// times the factors since is below the bound's minimum at this step: the decayed floor, a
/// second lower bound besides the floor at g_min, which is loose while the initial-data terms
/// are large. 0 (no decayed floor) at the first step and from DECAY_LIMIT on.
pub(crate) fn floor_decay(sigma: &[f64], t_first: f64, t_last: f64, t: f64) -> f64 {
    let s_max = sigma.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if t_last >= t_first && s_max * (t - t_first) <= DECAY_LIMIT {
        (-s_max * (t - t_last)).exp() * (1.0 - STEP_MARGIN)
    } else {
        0.0
    }
}

/// The asymptotic comparison of one theorem: its bound with sigma -> 0 and the initial terms
/// gone (what the theorem guarantees after transients), against the sup over [t_settle, T].
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Asymptotic {
    /// sup over [t_settle, T] of the observed quantity (per agent, or one value for Theorem 3).
    pub observed: Vec<f64>,
    /// The asymptotic bound (per agent, or one value).
    pub bound: Vec<f64>,
    /// observed / bound (None where the bound is 0).
    pub ratio: Vec<Option<f64>>,
    /// Theorems 1 and 2: observed / input measure (est_i / ||f_i||, track_i / D), per agent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub empirical_gain: Option<Vec<Option<f64>>>,
    /// The theorem's gain for the same measure (1/lambda, resp. C~_i).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theorem_gain: Option<Vec<f64>>,
}

impl Asymptotic {
    /// The largest observed / bound over the agents (None where no bound is positive).
    pub fn max_ratio(&self) -> Option<f64> {
        self.ratio.iter().flatten().copied().reduce(f64::max)
    }
}

fn div(a: f64, b: f64) -> Option<f64> {
    (b > 0.0).then(|| a / b)
}

/// The check's outcome for one instance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TheoremReport {
    pub outcomes: [TheoremOutcome; 4],
    pub asymptotic: [Asymptotic; 4],
    pub tol: Option<f64>,
}

impl TheoremCheck {
    /// Ends the check: `settled` are the sups over [t_settle, T] (est, track, sync, J_i) and
    /// `inp` the input sups over [0, T].
    pub fn finish(
        mut self,
        spec: &CheckSpec,
        settled_est: &[f64],
        settled_track: &[f64],
        settled_sync: f64,
        settled_closed_loop: &[f64],
        inp: &InputMeasures,
    ) -> TheoremReport {
        let outcomes = std::mem::take(&mut self.outcomes);
        self.report(
            outcomes,
            spec,
            settled_est,
            settled_track,
            settled_sync,
            settled_closed_loop,
            inp,
        )
    }

    /// The report of a run whose per-step comparisons gave `outcomes` (made elsewhere, as the
    /// CPU kernel's lanes do: one check then serves every instance with its gains), with the
    /// asymptotic comparisons of `finish`.
    #[allow(clippy::too_many_arguments)]
    pub fn report(
        &self,
        outcomes: [TheoremOutcome; 4],
        spec: &CheckSpec,
        settled_est: &[f64],
        settled_track: &[f64],
        settled_sync: f64,
        settled_closed_loop: &[f64],
        inp: &InputMeasures,
    ) -> TheoremReport {
        let d = &self.data;
        let c = &d.constants;
        let n = c.n();
        // sigma -> 0: g = 1/lambda
        let d0 = d.d(1.0 / d.lambda, inp);
        let dt0 = d.d_tilde(1.0 / d.lambda, inp);
        let make = |observed: Vec<f64>, bound: Vec<f64>| {
            let ratio = observed
                .iter()
                .zip(&bound)
                .map(|(&o, &b)| div(o, b))
                .collect();
            Asymptotic {
                observed,
                bound,
                ratio,
                empirical_gain: None,
                theorem_gain: None,
            }
        };
        let mut t1 = make(
            settled_est.to_vec(),
            inp.f.iter().map(|f| f / d.lambda).collect(),
        );
        t1.empirical_gain = Some((0..n).map(|i| div(settled_est[i], inp.f[i])).collect());
        t1.theorem_gain = Some(vec![1.0 / d.lambda; n]);
        let mut t2 = make(
            settled_track.to_vec(),
            c.c_tilde.iter().map(|ct| ct * d0).collect(),
        );
        t2.empirical_gain = Some((0..n).map(|i| div(settled_track[i], d0)).collect());
        t2.theorem_gain = Some(c.c_tilde.clone());
        let b3 = theorem3_max(&self.pairs, dt0, d0);
        let t3 = make(vec![settled_sync], vec![b3]);
        let t4 = make(
            settled_closed_loop.to_vec(),
            (0..n)
                .map(|i| 3.0 * inp.r + 2.0 * inp.q[i] + (1.0 + 2.0 * c.c_tilde[i]) * d0)
                .collect(),
        );
        TheoremReport {
            outcomes,
            asymptotic: [t1, t2, t3, t4],
            tol: spec.tol,
        }
    }
}

/// max over the pairs of C~_j a + H~_ij C~_i b: Theorem 3's bound B_ij maximised over i != j,
/// given a = the factor of C~_j and b = Theorem 2's factor (both >= 0).
fn theorem3_max(pairs: &[(f64, f64)], a: f64, b: f64) -> f64 {
    pairs
        .iter()
        .map(|&(ca, cb)| ca * a + cb * b)
        .fold(0.0, f64::max)
}

/// Theorem 3's pair coefficients (C~_j, H~_ij C~_i), i != j, that no other pair dominates
/// (>= in both, > in one; of equal ones the first), in the order of (i, j). With a, b >= 0,
/// C~_j a + H~_ij C~_i b is monotone in both coefficients, also as rounded, so the maximum over
/// these equals the maximum over all N(N - 1) pairs bit for bit.
///
/// O(N^2 + N log N): the pairs of column j share C~_j, so only the largest H~_ij C~_i of a column
/// (its first i) can survive; the surviving candidates, sorted by C~_j descending, are those
/// whose second coefficient exceeds every earlier one's. Pairs with a NaN coefficient are
/// neither dominated nor dominating, and all kept.
pub fn dominant_pairs(c: &super::Constants) -> Vec<(f64, f64)> {
    let n = c.n();
    let mut kept: Vec<(usize, f64, f64)> = Vec::new();
    let mut cand: Vec<(usize, f64, f64)> = Vec::with_capacity(n);
    for j in 0..n {
        let a = c.c_tilde[j];
        let mut best: Option<(usize, f64)> = None;
        for i in (0..n).filter(|&i| i != j) {
            let b = c.h_tilde[i][j] * c.c_tilde[i];
            if a.is_nan() || b.is_nan() {
                kept.push((i * n + j, a, b));
            } else if best.is_none_or(|(_, bb)| b > bb) {
                best = Some((i * n + j, b));
            }
        }
        if let Some((p, b)) = best {
            cand.push((p, a, b));
        }
    }
    let desc = |x: f64, y: f64| y.partial_cmp(&x).expect("no NaN among the candidates");
    cand.sort_by(|x, y| desc(x.1, y.1).then(desc(x.2, y.2)).then(x.0.cmp(&y.0)));
    let mut top: Option<f64> = None;
    for &(p, a, b) in &cand {
        if top.is_none_or(|t| b > t) {
            kept.push((p, a, b));
            top = Some(b);
        }
    }
    kept.sort_by_key(|&(p, _, _)| p);
    kept.into_iter().map(|(_, a, b)| (a, b)).collect()
}

/// [`descend`] from `*k`, which moves to the minimiser only where `keep`.
fn descend_from(k: &mut usize, keep: bool, len: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut at = *k;
    let b = descend(&mut at, len, f);
    if keep {
        *k = at;
    }
    b
}

/// Local descent to the grid minimum of a convex function, starting at `*k`.
fn descend(k: &mut usize, len: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut best = f(*k);
    loop {
        if *k > 0 {
            let left = f(*k - 1);
            if left < best {
                *k -= 1;
                best = left;
                continue;
            }
        }
        if *k + 1 < len {
            let right = f(*k + 1);
            if right < best {
                *k += 1;
                best = right;
                continue;
            }
        }
        return best;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::GainRange;
    use crate::theory::{Constants, InitialNorms};

    /// SplitMix64, uniform in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    /// The O(N^4) filter `TheoremCheck::new` applied before `dominant_pairs`: every ordered
    /// pair, dropped when another pair is >= in both coefficients (and > in one, or earlier).
    fn dominant_pairs_brute_force(c: &Constants) -> Vec<(f64, f64)> {
        let n = c.n();
        let mut all: Vec<(f64, f64)> = Vec::new();
        for i in 0..n {
            for j in 0..n {
                if i != j {
                    all.push((c.c_tilde[j], c.h_tilde[i][j] * c.c_tilde[i]));
                }
            }
        }
        all.iter()
            .enumerate()
            .filter(|&(p, &(a, b))| {
                !all.iter().enumerate().any(|(q, &(a2, b2))| {
                    q != p && a2 >= a && b2 >= b && (a2 > a || b2 > b || q < p)
                })
            })
            .map(|(_, &x)| x)
            .collect()
    }

    #[test]
    fn dominant_pairs_equal_the_all_pairs_filter_and_maximum() {
        let mut rng = Rng(314);
        let mut fronts = [0usize; 4];
        for case in 0..600 {
            let n = 2 + case % 11;
            let l = rng.range(0.2, 4.0);
            let mut gains: Vec<f64> = (0..n).map(|_| rng.range(0.01, 0.99) * l).collect();
            match case % 4 {
                // repeated gains: equal coefficient pairs, ties in both coordinates
                1 => (0..n).for_each(|i| gains[i] = gains[i % 3]),
                2 => gains
                    .iter_mut()
                    .for_each(|k| *k = (*k * 4.0 / l).round() * l / 4.0 + 0.01),
                // beyond l (--allow-unproven), where 𝒩 < 1
                3 => gains.iter_mut().for_each(|k| *k *= rng.range(0.3, 1.8)),
                _ => {}
            }
            let Ok(c) = Constants::new(&gains, l, GainRange::Unproven) else {
                continue;
            };
            let pairs = dominant_pairs(&c);
            assert_eq!(
                pairs,
                dominant_pairs_brute_force(&c),
                "case {case}: {gains:?}"
            );
            fronts[pairs.len().min(3)] += 1;
            let data = BoundData {
                lambda: rng.range(0.5, 10.0),
                l,
                constants: c,
                initial: InitialNorms {
                    track_max: rng.next(),
                    q_tilde_max: rng.next(),
                    sync_max: rng.next(),
                    q_tilde_sync_max: rng.next(),
                    ..Default::default()
                },
            };
            let check = TheoremCheck::new(data.clone(), 0.01, 64);
            assert_eq!(check.pairs, pairs);
            for k in 0..20 {
                let zero = |x: f64| if k % 5 == 0 { 0.0 } else { x };
                let inp = InputMeasures {
                    f_max: rng.next(),
                    d0_max: zero(rng.next()),
                    d1_max: rng.next(),
                    f_spread: zero(rng.next()),
                    d0_spread: rng.next(),
                    d1_spread: zero(rng.next()),
                    ..Default::default()
                };
                let (g, decay) = (rng.range(0.1, 10.0), rng.next());
                let all = (0..n)
                    .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
                    .map(|(i, j)| data.theorem3(i, j, g, decay, &inp))
                    .fold(0.0, f64::max);
                let a = data.theorem3_pair_factor(g, decay, &inp);
                let b = data.theorem2_factor(g, decay, &inp);
                assert_eq!(theorem3_max(&pairs, a, b), all, "case {case} k {k}");
            }
        }
        // the fronts are not trivial: some have one pair, some two, some more
        assert!(
            fronts[1] > 0 && fronts[2] > 0 && fronts[3] > 0,
            "{fronts:?}"
        );
    }

    #[test]
    fn descent_finds_the_grid_minimum_of_convex_functions() {
        let grid: Vec<f64> = (1..=64).map(|k| 5.0 * k as f64 / 65.0).collect();
        for (t, q, f) in [
            (0.0, 1.0, 1.0),
            (3.0, 2.0, 0.1),
            (10.0, 5.0, 0.0),
            (0.5, 0.0, 3.0),
        ] {
            let g = |k: usize| (-grid[k] * t).exp() * q + f / (5.0 - grid[k]);
            let full = (0..64).map(g).fold(f64::INFINITY, f64::min);
            for start in [0, 20, 63] {
                let mut k = start;
                assert_eq!(descend(&mut k, 64, g), full);
            }
        }
    }
}
