use super::fixtures::*;
use super::*;
use crate::model::GainRange;
use crate::theory::check::Observation;
use crate::theory::{BoundData, Constants, InputMeasures, SigmaGrid};

/// The checks as `LaneCheck::new` takes them.
fn refs(v: &[Option<TheoremCheck>]) -> Vec<Option<&TheoremCheck>> {
    v.iter().map(Option::as_ref).collect()
}

#[test]
fn lanes_without_a_check_keep_no_group_open() {
    // a partial chunk: the first GROUP lanes have instances, the next GROUP are padding
    const L: usize = 2 * GROUP;
    let n = 3;
    let sigma = SigmaGrid::even(2.0, 16).unwrap();
    let spec = CheckSpec::new(sigma, None).unwrap();
    let gains: Vec<f64> = (0..n).map(|i| 0.2 + 0.1 * i as f64).collect();
    let checks: Vec<Option<TheoremCheck>> = (0..L)
        .map(|lane| (lane < GROUP).then(|| check_of(&gains, 16)))
        .collect();
    let mut lc = LaneCheck::<L>::new(n, 0.01, 1.0, &spec, &refs(&checks));
    let ini = some_initial(n);
    for lane in 0..GROUP {
        lc.set_initial(lane, &ini);
    }
    let mut inp = LaneMeasures::zeros(n, L);
    for v in [&mut inp.f, &mut inp.q] {
        v.fill(1.0);
    }
    inp.r.fill(1.0);
    inp.f_max.fill(1.0);
    inp.d0_max.fill(1.0);
    // decaying faster than the bounds, as in a run (`speed::lanes_speed`); the padding
    // lanes repeat the last instance's observations, as the kernel's do
    let (mut obs_v, mut sync) = (vec![0.0; n * L], vec![0.0; L]);
    let mut open_steps = [0usize; 2];
    for step in 0..50 {
        let obs = decaying(1e-3 * step as f64, &mut obs_v, &mut sync);
        lc.observe(
            &spec,
            0.0,
            &obs,
            |m: &mut LaneMeasures| m.clone_from(&inp),
            0,
        );
        for (g, count) in open_steps.iter_mut().enumerate() {
            *count += usize::from(lc.open.iter().any(|&o| o >> g & 1 != 0));
        }
    }
    // the instances' group is compared at the first steps and then decided by the
    // thresholds; the padding group never needs its comparisons
    assert!(open_steps[0] >= 1 && open_steps[0] < 10, "{open_steps:?}");
    assert_eq!(open_steps[1], 0, "{open_steps:?}");
    assert!(lc.idle[..GROUP].iter().all(|&i| i == 0));
    assert!(lc.idle[GROUP..].iter().all(|&i| i == 1));
}

/// Uniform in [0, 1), one stream per (case, what, index).
fn u(case: u64, what: u32, index: u32) -> f64 {
    crate::rng::uniform(0x1A7E, case, what, index)
}

/// One lane's descent as the scalar check makes it (`TheoremCheck`'s `descend`), on the
/// unpadded grid `(g, decay)`: from its point, left while the left value is smaller, else
/// right while the right one is; an end's missing neighbour is the end itself.
fn descent_of<B: LaneBound>(
    bound: &B,
    lane: usize,
    g: &[f64],
    decay: &[f64],
    from: u32,
) -> (u32, f64) {
    let last = g.len() - 1;
    let value = |k: usize| bound.at(lane, g[k], decay[k]);
    let mut k = (from as usize).min(last);
    let mut b = value(k);
    loop {
        let (left, right) = (value(k.saturating_sub(1)), value((k + 1).min(last)));
        if left < b {
            (k, b) = (k - 1, left);
        } else if right < b {
            (k, b) = (k + 1, right);
        } else {
            return (k as u32, b);
        }
    }
}

/// `descend_lanes` gives every wanted lane the scalar descent's point and minimum, bit for
/// bit: walks within the first window and past it (several windows), to either end of the
/// grid (and from beyond its end), on grids of 1, 2, 5 and 40 points, with every lane,
/// none or a few wanted; Theorem 4's bound and Theorem 3's (the pairs' maximum), and a
/// bound that is NaN at some points (no move onto or off them). The other lanes' minimisers
/// and minima stay as they were, and the minimisers move only in the lanes of `keep`.
#[test]
fn windowed_descents_give_the_scalar_descents() {
    const L: usize = 4 * GROUP;
    let col = |what: u32, scale: f64| -> [f64; L] {
        std::array::from_fn(|lane| scale * u(7, what, lane as u32))
    };
    let (f, d0, d1_l) = (col(0, 1.0), col(1, 1.0), col(2, 1.0));
    let (c1, c2, x, y) = (col(3, 4.0), col(4, 4.0), col(5, 30.0), col(6, 30.0));
    let (three_r, two_q) = (col(7, 3.0), col(8, 2.0));
    let (initial, t_initial) = (col(9, 5.0), col(10, 5.0));
    let (tf, td0, td1_l) = (col(11, 1.0), col(12, 1.0), col(13, 1.0));
    let mut nan_f = f;
    nan_f[3] = f64::NAN;
    let d = Disturbance {
        f: &f,
        d0: &d0,
        d1_l: &d1_l,
    };
    let t4 = Theorem4 {
        d,
        c1: &c1,
        c2: &c2,
        x: &x,
        y: &y,
        three_r: &three_r,
        two_q: &two_q,
    };
    let with_nan = Theorem4 {
        d: Disturbance { f: &nan_f, ..d },
        ..t4
    };
    let pairs = 3;
    let pair = |what: u32| -> Vec<f64> { (0..pairs * L).map(|i| u(7, what, i as u32)).collect() };
    let (pair_a, pair_b) = (pair(14), pair(15));
    let t3 = Theorem3 {
        t2: Theorem2Factor {
            d,
            initial: &initial,
        },
        d_tilde: Disturbance {
            f: &tf,
            d0: &td0,
            d1_l: &td1_l,
        },
        initial: &t_initial,
        pair_a: &pair_a,
        pair_b: &pair_b,
        pairs,
    };
    let mut far = 0;
    for (case, points) in [40usize, 5, 2, 1].into_iter().cycle().take(32).enumerate() {
        let case = case as u64;
        // sigma in (0, 2): g increasing, the decays falling (faster at later times), so the
        // bounds have their minima inside the grid or at either end
        let elapsed = 0.05 + 3.0 * u(case, 30, 0);
        let (mut g, mut decay) = (vec![0.0; points], vec![0.0; points]);
        for k in 0..points {
            let sigma = 2.0 * (k as f64 + 0.5) / points as f64;
            g[k] = 1.0 / (2.0 - sigma);
            decay[k] = (-sigma * elapsed).exp();
        }
        let (mut g_padded, mut decay_padded) = (
            vec![0.0; Grid::padded(points)],
            vec![0.0; Grid::padded(points)],
        );
        g_padded[Grid::PAD..][..points].copy_from_slice(&g);
        decay_padded[Grid::PAD..][..points].copy_from_slice(&decay);
        Grid::pad(&mut g_padded);
        Grid::pad(&mut decay_padded);
        let grid = Grid {
            g: &g_padded,
            decay: &decay_padded,
            last: points - 1,
        };
        let mask = |what: u32, density: f64| -> [Mask; L] {
            std::array::from_fn(|lane| (u(case, what, lane as u32) < density) as Mask)
        };
        // every lane, none, a few, about half: each with each grid size
        let density = [1.0, 0.0, 0.15, 0.5][(case / 4) as usize % 4];
        let want = mask(20, density);
        let keep: [Mask; L] = std::array::from_fn(|lane| want[lane] & mask(21, 0.7)[lane]);
        let start: [u32; L] =
            std::array::from_fn(|lane| (u(case, 22, lane as u32) * 1.2 * points as f64) as u32);
        let bounds: [&dyn Fn(&mut [u32], &mut [f64]); 3] = [
            &|k, best| descend_lanes::<L, _>(k, best, grid, &t4, &want, &keep),
            &|k, best| descend_lanes::<L, _>(k, best, grid, &t3, &want, &keep),
            &|k, best| descend_lanes::<L, _>(k, best, grid, &with_nan, &want, &keep),
        ];
        for (which, descend) in bounds.iter().enumerate() {
            let (mut k, mut best) = (start.to_vec(), vec![-1.0; L]);
            descend(&mut k, &mut best);
            for lane in 0..L {
                let at = format!("case {case} bound {which} lane {lane}");
                if want[lane] == 0 {
                    assert_eq!((k[lane], best[lane]), (start[lane], -1.0), "{at}");
                    continue;
                }
                let (to, min) = match which {
                    0 => descent_of(&t4, lane, &g, &decay, start[lane]),
                    1 => descent_of(&t3, lane, &g, &decay, start[lane]),
                    _ => descent_of(&with_nan, lane, &g, &decay, start[lane]),
                };
                far += usize::from(to.abs_diff(start[lane].min(points as u32 - 1)) >= 4);
                assert_eq!(best[lane].to_bits(), min.to_bits(), "{at}");
                assert_eq!(
                    k[lane],
                    if keep[lane] != 0 { to } else { start[lane] },
                    "{at}"
                );
            }
        }
    }
    // walks past the first window happened (4 points or more), or the test would not see
    // a wrong continuation
    assert!(far > 20, "{far}");
}

/// Every lane of a `LaneCheck` gives the bits of its own `TheoremCheck::observe`, step by
/// step (bounds) and at the end (outcomes, violations), for random gains, initial data,
/// inputs and observations: lanes without a check among them, inputs that are zero (no f,
/// no d0), a fixed and the default tolerance, shrunken bounds (violations), sigma grids of
/// 1, 3 and 64 points, observations around the bounds so that worst ratios keep moving.
///
/// And the skipped comparisons change nothing: the outcomes equal those of the check that
/// compares at every step (`observe_every_step`), and those of lanes whose bounds are
/// wanted at other steps (every third lane at every tenth step), with observations
/// at random (most comparisons skipped, asserted, except with shrunken bounds, violated at most
/// steps) or within 3 % or 1e-6 of the previous step's bounds (many made: the floors and
/// the skip thresholds are tested where they decide; the tests fail with a threshold or a
/// decayed floor 1e-3 too high, or one that does not decay).
fn lanes_equal_scalar<const L: usize>(case: u64) {
    let n = 2 + (case % 6) as usize;
    let lambda = 1.0 + 9.0 * u(case, 0, 0);
    let l = 0.3 + 3.0 * u(case, 0, 1);
    let points = [1, 3, 64][(case % 3) as usize];
    let sigma = SigmaGrid::even(lambda, points).unwrap();
    let mut spec = CheckSpec::new(sigma, (case % 4 == 1).then_some(1e-3)).unwrap();
    // a shrunken bound in some cases, a negative one (no floors: every step compares) in
    // others
    spec.bound_scale = match case % 5 {
        2 => 0.3,
        4 => -0.5,
        _ => 1.0,
    };
    let h = 0.01 + 0.05 * u(case, 0, 2);
    let mut w = 10u32;
    let mut next = || {
        w += 1;
        u(case, w, 0)
    };
    let mut scalar: Vec<Option<TheoremCheck>> = (0..L)
        .map(|lane| {
            if lane % 7 == 3 {
                return None;
            }
            let gains: Vec<f64> = (0..n).map(|_| (0.02 + 0.95 * next()) * l).collect();
            let constants = Constants::new(&gains, l, GainRange::Unproven).ok()?;
            let data = BoundData {
                lambda,
                l,
                constants,
                initial: InitialNorms::default(),
            };
            Some(TheoremCheck::new(data, h, points))
        })
        .collect();
    let mut lanes = LaneCheck::<L>::new(n, h, l, &spec, &refs(&scalar));
    for (lane, check) in scalar.iter_mut().enumerate() {
        let mut ini = InitialNorms {
            q_tilde: (0..n).map(|_| next()).collect(),
            track_max: next(),
            q_tilde_max: next(),
            sync_max: next(),
            q_tilde_sync_max: next(),
            u_max: next(),
            uref: next(),
            v_max: next(),
            qh_max: next(),
        };
        if lane % 5 == 1 {
            ini.q_tilde[0] = 0.0;
        }
        lanes.set_initial(lane, &ini);
        if let Some(c) = check {
            c.set_initial(ini);
        }
    }
    let mut eager = scalar.clone();
    let mut unwanted = LaneCheck::<L>::new(n, h, l, &spec, &refs(&scalar));
    for (lane, check) in scalar.iter().enumerate() {
        if let Some(c) = check {
            unwanted.set_initial(lane, &c.data().initial);
        }
    }
    let near_bounds = case % 2 == 1;
    // within 3 %, or within 1e-6 (where the thresholds and the decayed floors, tight where
    // a bound falls at the fastest rate, decide records)
    let spread = if case % 4 == 1 { 0.03 } else { 1e-6 };
    // and the other observations 0, so that whole groups of lanes skip on the thresholds
    let quiet = case % 8 == 7;
    let s_max = spec.sigma.sigma.iter().copied().fold(0.0, f64::max);
    // long steps in some cases: sigma_max (t - t0) passes 700, where the decayed floors
    // go off (`check::floor_decay`) and the decays underflow
    let long_steps = case % 6 == 5;
    // observations in f32 (as the f32 kernel's) in some cases
    let in_f32 = case % 3 == 2;
    let dt = if long_steps { 3.0 } else { 0.01 };
    let (mut counted, steps) = (0, 120);
    let mut inp = LaneMeasures::zeros(n, L);
    let (mut est, mut track, mut cl) = (vec![0.0; n * L], vec![0.0; n * L], vec![0.0; n * L]);
    let mut sync = vec![0.0; L];
    let t0 = 0.02;
    for step in 0..steps {
        let t = t0 + dt * step as f64;
        let decay: Vec<f64> = spec
            .sigma
            .sigma
            .iter()
            .map(|s| (-s * (t - t0)).exp())
            .collect();
        // running sups: non-decreasing, some lanes without f or d0
        let grow = |x: &mut f64, v: f64| *x = x.max(v);
        let mut next = || {
            w += 1;
            u(case, w, step)
        };
        for lane in 0..L {
            let no_f = lane % 4 == 2;
            grow(&mut inp.r[lane], next());
            grow(&mut inp.d1_max[lane], 2.0 * next());
            grow(&mut inp.d1_spread[lane], next());
            if lane % 3 != 0 {
                grow(&mut inp.d0_max[lane], 3.0 * next());
                grow(&mut inp.d0_spread[lane], next());
            }
            for i in 0..n {
                let k = i * L + lane;
                grow(&mut inp.q[k], next());
                if !no_f {
                    grow(&mut inp.f[k], 2.0 * next());
                }
                grow(&mut inp.f_max[lane], inp.f[k]);
                grow(&mut inp.f_spread[lane], inp.f[k] * next());
                // observations up to a few times the order of the bounds
                est[k] = 3.0 * next() * next();
                track[k] = 5.0 * next() * next();
                cl[k] = 30.0 * next() * next();
            }
            sync[lane] = 10.0 * next() * next();
            if let Some(e) = eager[lane].as_ref().filter(|_| near_bounds) {
                // no observation before the first bounds, none far above them
                let zeros = Bounds {
                    est: vec![0.0; n],
                    track: vec![0.0; n],
                    closed_loop: vec![0.0; n],
                    ..Default::default()
                };
                let b = if step == 0 { &zeros } else { &e.last };
                // the previous bounds as fast as a bound can fall (`floor_decay`)
                let fall = (-s_max * dt).exp();
                let mut near = |x: f64| x * fall * (1.0 + spread * (2.0 * next() - 1.0));
                for i in 0..n {
                    let k = i * L + lane;
                    est[k] = near(b.est[i]);
                    track[k] = near(b.track[i]);
                    cl[k] = near(b.closed_loop[i]);
                }
                sync[lane] = near(b.sync);
                if quiet {
                    // Theorem 1 without f (the bound falls at the fastest rate) only
                    for i in 0..n {
                        let k = i * L + lane;
                        if !no_f {
                            est[k] = 0.0;
                        }
                        (track[k], cl[k]) = (0.0, 0.0);
                    }
                    sync[lane] = 0.0;
                }
            }
        }
        let obs = LaneObservation {
            t,
            est: &est,
            track: &track,
            sync: &sync,
            closed_loop: &cl,
        };
        let inputs = |m: &mut LaneMeasures| m.clone_from(&inp);
        if in_f32 {
            // the kernel's f32 observations (compared in f64): the same as their values
            for v in [&mut est, &mut track, &mut cl, &mut sync] {
                v.iter_mut().for_each(|x| *x = *x as f32 as f64);
            }
            let narrow = |v: &[f64]| -> Vec<f32> { v.iter().map(|&x| x as f32).collect() };
            let (e, tr, s, c) = (narrow(&est), narrow(&track), narrow(&sync), narrow(&cl));
            let obs = LaneObservation {
                t,
                est: &e,
                track: &tr,
                sync: &s,
                closed_loop: &c,
            };
            lanes.observe(&spec, t0, &obs, inputs, u64::MAX);
        } else {
            lanes.observe(&spec, t0, &obs, inputs, u64::MAX);
        }
        let obs = LaneObservation {
            t,
            est: &est,
            track: &track,
            sync: &sync,
            closed_loop: &cl,
        };
        let some = if step % 10 == 0 {
            0x4924_9249_2492_4924
        } else {
            0
        };
        let before = tally::COUNTED.with(|c| c.get());
        unwanted.observe(&spec, t0, &obs, inputs, some);
        counted += tally::COUNTED.with(|c| c.get()) - before;
        for (lane, check) in scalar.iter_mut().enumerate() {
            let Some(check) = check else { continue };
            let eager = eager[lane].as_mut().expect("a check in the lane");
            let pick = |v: &[f64]| -> Vec<f64> { (0..n).map(|i| v[i * L + lane]).collect() };
            let measures = InputMeasures {
                f: pick(&inp.f),
                q: pick(&inp.q),
                r: inp.r[lane],
                f_max: inp.f_max[lane],
                d0_max: inp.d0_max[lane],
                d1_max: inp.d1_max[lane],
                f_spread: inp.f_spread[lane],
                d0_spread: inp.d0_spread[lane],
                d1_spread: inp.d1_spread[lane],
            };
            let (e, tr, c) = (pick(&est), pick(&track), pick(&cl));
            let o = Observation {
                t,
                est: &e,
                track: &tr,
                sync: sync[lane],
                closed_loop: &c,
                inputs: &measures,
            };
            check.observe(&spec, &decay, &o);
            eager.observe_every_step(&spec, &decay, &o);
            // Debug prints the shortest decimal that round-trips: equal strings, equal bits
            let bits = |b: &Bounds| format!("{b:?}");
            let at = format!("case {case} step {step} lane {lane}");
            assert_eq!(bits(&lanes.last(lane)), bits(&check.last), "{at}");
            if long_steps {
                // where the decays underflow, a bound can be flat up to rounding, and a
                // descent from an older minimiser can end one rounding off (check.rs)
                let (a, b) = (&eager.last, &check.last);
                let all = |b: &Bounds| {
                    let mut v = [b.est.clone(), b.track.clone(), b.closed_loop.clone()].concat();
                    v.push(b.sync);
                    v
                };
                for (x, y) in all(a).into_iter().zip(all(b)) {
                    assert!(x == y || (x - y).abs() <= 1e-14 * x.abs(), "{at}: {x} {y}");
                }
            } else {
                assert_eq!(bits(&eager.last), bits(&check.last), "{at}");
            }
        }
    }
    // every lane compares 2n + 2 bounds at every step without the floors
    let every_step = (steps as usize * (2 * n + 2) * L) as u64;
    if !near_bounds && spec.bound_scale == 1.0 {
        assert!(
            counted < every_step / 2,
            "case {case}: {counted} of {every_step}"
        );
    }
    if points == 64 {
        // the descents moved (from the grid's first point, where they start)
        assert!(
            lanes
                .argmin1
                .iter()
                .chain(lanes.argmin4.iter())
                .any(|&k| k != 0)
        );
        assert!(
            lanes
                .argmin2
                .iter()
                .chain(lanes.argmin3.iter())
                .any(|&k| k != 0)
        );
    }
    let mut violations = 0;
    for (lane, check) in scalar.iter().enumerate() {
        let Some(check) = check else { continue };
        let got = lanes.outcomes(lane);
        let want = format!("{:?}", check.outcomes);
        assert_eq!(format!("{got:?}"), want, "case {case} lane {lane}");
        let every_step = &eager[lane].as_ref().expect("a check").outcomes;
        if long_steps {
            for (e, c) in every_step.iter().zip(&check.outcomes) {
                assert_eq!(e.violations, c.violations, "case {case} lane {lane}");
                let (x, y) = (e.worst_ratio, c.worst_ratio);
                let close = x == y || (x - y).abs() <= 1e-14 * x;
                assert!(close, "case {case} lane {lane}: {e:?} {c:?}");
            }
        } else {
            assert_eq!(format!("{every_step:?}"), want, "case {case} lane {lane}");
        }
        let other_wanted = unwanted.outcomes(lane);
        assert_eq!(format!("{other_wanted:?}"), want, "case {case} lane {lane}");
        violations += got.iter().map(|o| o.violations).sum::<u64>();
    }
    if spec.bound_scale < 1.0 && !near_bounds {
        // the shrunken bounds are violated: the test exercises the counting
        assert!(violations > 0, "case {case}");
    }
}

#[test]
fn every_lane_gives_the_scalar_checks_bits() {
    for case in 0..12 {
        lanes_equal_scalar::<8>(case);
        lanes_equal_scalar::<16>(case + 100);
        lanes_equal_scalar::<64>(case + 200);
    }
}
