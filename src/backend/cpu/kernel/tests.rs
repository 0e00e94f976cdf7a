use super::*;
use crate::discretisation::Grid;
use crate::model::Scenario;
use crate::model::{Amplitudes, PhaseShifts};

/// `$on::<R, L, ISA>(args)` with the generic loops (`simd::BASELINE`), then with each instruction
/// set's own (`raise_abs`, `raise_stored`, ...) that the processor has: AVX2, AVX-512.
macro_rules! every_isa {
    ($on:ident::<$r:ty, $l:literal>($($a:expr),*)) => {{
        $on::<$r, $l, { simd::BASELINE }>($($a),*);
        if crate::backend::cpu::isa() != "baseline" {
            $on::<$r, $l, { simd::AVX2 }>($($a),*);
        }
        if crate::backend::cpu::isa() == "avx512" {
            $on::<$r, $l, { simd::AVX512 }>($($a),*);
        }
    }};
}

/// `count` paper instances that differ lane by lane: gains, amplitudes and phases.
fn differing_instances(sc: &Scenario, count: usize) -> Vec<crate::model::Instance> {
    (0..count)
        .map(|b| crate::model::Instance {
            // factors 0.5 to 1.4: the paper's gains stay in (0, l)
            gains: sc
                .gains
                .iter()
                .map(|k| k * (0.5 + 0.9 * b as f64 / count as f64))
                .collect(),
            amplitudes: Amplitudes {
                D0: 0.1 * b as f64,
                D1: 1.0,
                A: 0.2 * b as f64,
                A0: (3.0 - 0.05 * b as f64).abs(),
                A1: 0.7,
            },
            phases: PhaseShifts {
                f: 0.4 * b as f64,
                d0: 0.1 * b as f64,
                ..Default::default()
            },
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect()
}

/// The lane-block combination and observation, with the observer's ||qh_i|| after a step,
/// gives the node-by-node walk's bits: the state after the controls and every observation,
/// after steps with different amplitudes, gains and phases per lane (f32 and f64, narrow and
/// wide chunks, with and without the controls, N = 2, 5 and 7, grids of 7 and 40 intervals).
#[test]
fn lane_blocks_combine_and_observe_as_the_node_walk() {
    fn on<R: Real, const L: usize, const ISA: u8>(n: usize, m: usize) {
        let sc = Scenario::paper(n).unwrap();
        let instances = differing_instances(&sc, L);
        let grid = Grid::new(m, 1e-3, 0.05).unwrap();
        let batch = Batch::new(sc, grid, instances).unwrap();
        let sh = Shared::<R>::new(&batch);
        let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
        chunk.eval_signals(0.0, 0);
        for step in 1..=9 {
            let t = step as f64 * sh.t0_dt;
            chunk.eval_signals(t, step);
            chunk.forward_dirichlet_robin::<ISA>();
            chunk.backward_dirichlet_robin();
            chunk.observer::<ISA>();
            let measured_qh = chunk.obs.norm_qh.clone();
            chunk.controls();
            for apply in [false, true] {
                let before = chunk.dr.clone();
                reference::combine_and_observe_nodes(&mut chunk, apply);
                let (dr, o) = (chunk.dr.clone(), observed(&chunk.obs));
                chunk.dr = before;
                // after a step ||qh_i|| is the observer's; at t = 0 the combination's own
                // (a stale value would show)
                if apply {
                    chunk.obs.norm_qh.copy_from_slice(&measured_qh);
                } else {
                    chunk.obs.norm_qh.fill(R::of(-1.0));
                }
                chunk.combine_and_observe::<ISA>(apply);
                assert!(bits(&dr) == bits(&chunk.dr), "state, step {step}");
                assert!(o == observed(&chunk.obs), "observations, step {step}");
                assert!(o[0].iter().any(|&x| x != o[0][0]), "the lanes differ");
                if !apply {
                    chunk.dr = dr;
                }
            }
        }
    }
    fn bits<R: Real>(v: &[R]) -> Vec<u64> {
        v.iter().map(|x| x.f64().to_bits()).collect()
    }
    fn observed<R: Real>(o: &Observed<R>) -> Vec<Vec<u64>> {
        [
            &o.track,
            &o.norm_u,
            &o.norm_v,
            &o.norm_qh,
            &o.norm_uref,
            &o.sync,
            &o.est,
            &o.closed_loop,
            &o.j,
        ]
        .map(|v| bits(v))
        .to_vec()
    }
    every_isa!(on::<f32, 16>(5, 40));
    every_isa!(on::<f32, 64>(2, 7));
    every_isa!(on::<f64, 8>(5, 40));
    every_isa!(on::<f64, 32>(7, 40));
}

/// Agents whose f has `kinds[i]` waves (0: a constant and a time signal only, 1 or 2, with a
/// constant), lanes with different amplitudes and phases, and with `tabulated` f at nodes and
/// uniform f on top.
fn sources_batch(lanes: usize, tabulated: bool, kinds: &[usize]) -> Batch {
    use crate::signals::table::{Channel, InputTable};
    use crate::signals::{Signal, Term};
    let (n, m) = (kinds.len(), 12);
    let mut sc = Scenario::paper(n).unwrap();
    sc.signals.f = kinds
        .iter()
        .enumerate()
        .map(|(i, &kind)| {
            let a = 0.1 * i as f64;
            Signal::new(match kind {
                0 => vec![Term::constant(1.2 - a), Term::sin(0.4, 7.0, a)],
                1 => vec![
                    Term::constant(a - 0.3),
                    Term::wave(0.7 + a, 2.0 + a, 10.0, 1.0),
                ],
                _ => vec![
                    Term::constant(-0.5 + a),
                    Term::wave(1.0, 1.0 + a, 10.0, 0.0),
                    Term::wave(0.3, 3.0, -4.0, 0.5 + a),
                ],
            })
        })
        .collect();
    let instances = (0..lanes)
        .map(|b| crate::model::Instance {
            gains: sc.gains.clone(),
            amplitudes: Amplitudes {
                A: 0.5 + 0.1 * b as f64,
                ..Default::default()
            },
            phases: PhaseShifts {
                f: 0.3 * b as f64,
                ..Default::default()
            },
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect();
    let grid = Grid::new(m, 1e-3, 0.01).unwrap();
    let mut batch = Batch::new(sc, grid, instances).unwrap();
    if tabulated {
        let steps = batch.grid.steps + 1;
        let column = |c: usize| (0..steps).map(|s| 0.01 * (s * c) as f64 - 0.2).collect();
        let columns = vec![
            (Channel::FNode(0, 3), column(1)),
            (Channel::FNode(n - 1, 0), column(2)),
            (Channel::F(1), column(3)),
        ];
        batch = batch
            .with_inputs(&InputTable::per_step(columns, "test").unwrap())
            .unwrap();
    }
    batch
}

/// The source table gives `source_at`'s bits at every node, and its running |f_i| and
/// spread: agents with two waves, one, none (a constant only), tabulated f at nodes (and
/// uniform f) on top; f32 and f64, narrow and wide chunks, lanes with different amplitudes
/// and phases, at several times.
#[test]
fn source_table_as_node_by_node() {
    fn on<R: Real, const L: usize>(tabulated: bool) {
        let batch = sources_batch(L, tabulated, &[2, 0, 1]);
        let (n, m) = (batch.scenario.gains.len(), batch.grid.m);
        let sh = Shared::<R>::new(&batch);
        let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
        assert!(chunk.has_f);
        let nl = n * L;
        for step in [0, 1, 4, 9] {
            chunk.eval_signals(step as f64 * sh.t0_dt, step);
            chunk.f_max.fill(R::ZERO);
            chunk.f_spread.fill(R::ZERO);
            let mut want = vec![R::ZERO; (m + 1) * nl];
            for j in 0..=m {
                reference::source_at(&mut chunk, j, &mut want[j * nl..(j + 1) * nl]);
            }
            let (f_max, f_spread) = (chunk.f_max.clone(), chunk.f_spread.clone());
            let table = reference::source_table(&mut chunk);
            let bits = |v: &[R]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&want), bits(&table), "f, step {step}");
            assert_eq!(bits(&f_max), bits(&chunk.f_max), "|f|, step {step}");
            assert_eq!(
                bits(&f_spread),
                bits(&chunk.f_spread),
                "spread, step {step}"
            );
            assert!(f_spread.iter().all(|&x| x > R::ZERO));
            assert!(f_max.windows(2).any(|w| w[0] != w[1]), "the lanes differ");
        }
    }
    for tabulated in [false, true] {
        on::<f32, 16>(tabulated);
        on::<f32, 64>(tabulated);
        on::<f64, 8>(tabulated);
        on::<f64, 32>(tabulated);
    }
}

/// The forward sweeps that form f as they go (the agent walks, `forward_walks`, without a
/// tabulated f on the grid; the node-major `sources` with one) leave the bits of the sweep
/// through the table of f (`forward_dirichlet_robin_table`) in the state, the running |f_i|
/// and the spread, step after step of whole steps (so the fields they read differ by agent,
/// lane and node); and `f_max_on_grid` (t = 0) the table's maxima. Agents with two waves,
/// one and none, in several layouts (two agents to six); every agent's f and the spread are
/// nonzero, so a lost or misplaced term changes bits.
#[test]
fn forward_sweeps_with_the_source_as_the_table() {
    fn on<R: Real, const L: usize, const ISA: u8>(tabulated: bool, kinds: &[usize]) {
        let batch = sources_batch(L, tabulated, kinds);
        let sh = Shared::<R>::new(&batch);
        let bits = |v: &[R]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
        let (mut fused, mut table) = (
            Chunk::<R, L>::new(&sh, &batch, 0, L),
            Chunk::<R, L>::new(&sh, &batch, 0, L),
        );
        for c in [&mut fused, &mut table] {
            c.eval_signals(0.0, 0);
        }
        fused.f_max_on_grid();
        reference::source_table(&mut table);
        assert_eq!(bits(&fused.f_max), bits(&table.f_max), "|f| at t = 0");
        assert_eq!(
            bits(&fused.f_spread),
            bits(&table.f_spread),
            "spread at t = 0"
        );
        for step in 1..=batch.grid.steps {
            let t = step as f64 * sh.t0_dt;
            for c in [&mut fused, &mut table] {
                c.eval_signals(t, step);
            }
            fused.forward_dirichlet_robin::<ISA>();
            reference::forward_dirichlet_robin_table(&mut table);
            assert_eq!(bits(&fused.dr), bits(&table.dr), "state, step {step}");
            assert_eq!(bits(&fused.f_max), bits(&table.f_max), "|f|, step {step}");
            assert_eq!(
                bits(&fused.f_spread),
                bits(&table.f_spread),
                "spread, step {step}"
            );
            assert!(fused.f_spread.iter().all(|&x| x > R::ZERO));
            assert!(fused.f_max.iter().all(|&x| x > R::ZERO));
            for c in [&mut fused, &mut table] {
                c.backward_dirichlet_robin();
                c.observer::<ISA>();
                c.controls();
                c.combine_and_observe::<ISA>(true);
            }
        }
    }
    // the agent walks first, in the middle and last, of f of one kind and of mixed kinds, and
    // a first walk followed by the last
    let layouts: [&[usize]; 4] = [&[2, 0, 1], &[1, 1, 1, 1, 1], &[2, 2, 0, 0, 1, 1], &[1, 1]];
    for (tabulated, kinds) in [false, true]
        .into_iter()
        .flat_map(|t| layouts.map(|k| (t, k)))
    {
        every_isa!(on::<f32, 16>(tabulated, kinds));
        every_isa!(on::<f32, 64>(tabulated, kinds));
        every_isa!(on::<f64, 8>(tabulated, kinds));
        every_isa!(on::<f64, 32>(tabulated, kinds));
    }
}

/// Rows of both groups are padded to an odd number of cache lines where they fill whole lines,
/// by at most one line, and left as they are otherwise (`node_stride`).
#[test]
fn rows_fill_an_odd_number_of_cache_lines() {
    fn on<R: Real, const L: usize>() {
        let line = 64 / size_of::<R>();
        for fields in 1..=41 {
            let (stride, elems) = (node_stride::<R, L>(fields), fields * L);
            assert!(
                stride >= elems && stride - elems <= line,
                "{fields} fields, {L} lanes"
            );
            if elems.is_multiple_of(line) {
                assert!(
                    (stride / line) % 2 == 1,
                    "{fields} fields, {L} lanes: {stride}"
                );
            } else {
                assert_eq!(stride, elems);
            }
        }
    }
    on::<f32, 16>();
    on::<f32, 64>();
    on::<f64, 8>();
    on::<f64, 32>();
    // the paper's sizes: 44 lines padded to 45, 20 to 21; 11 lines (16 f32 lanes) kept
    assert_eq!(node_stride::<f32, 64>(11), 45 * 16);
    assert_eq!(node_stride::<f64, 32>(5), 21 * 8);
    assert_eq!(node_stride::<f32, 16>(11), 11 * 16);
}

/// The chunk's arrays start on cache lines (`crate::aligned`), whatever was allocated before.
#[test]
fn every_state_array_starts_on_a_cache_line() {
    fn on<R: Real, const L: usize>() {
        let sc = Scenario::paper(5).unwrap();
        let instances = differing_instances(&sc, L);
        let grid = Grid::new(40, 1e-3, 0.05).unwrap();
        let batch = Batch::new(sc, grid, instances).unwrap();
        let sh = Shared::<R>::new(&batch);
        // an odd allocation first, as the theorem check's come before the chunk's
        let _before = vec![0u8; 4099];
        let c = Chunk::<R, L>::new(&sh, &batch, 0, L);
        let o = &c.obs;
        for (name, v) in [
            ("dr", &c.dr),
            ("qh", &c.qh),
            ("u0", &c.u0),
            ("u1", &c.u1),
            ("q", &c.q),
            ("f_const", &c.f_const),
            ("f_max", &c.f_max),
            ("norm_u", &o.norm_u),
            ("track", &o.track),
            ("sync", &o.sync),
        ] {
            assert_eq!(v.as_ptr() as usize % 64, 0, "{name}");
        }
    }
    on::<f64, 8>();
    on::<f64, 32>();
    on::<f32, 16>();
    on::<f32, 64>();
}

/// `initial_norms_lanes` gives each lane's `InitialNorms::new` of its profiles bit for bit,
/// at t = 0 (the paper's incompatible data) and after steps with different amplitudes per
/// lane (different spreads, tracking errors and q~ per lane).
#[test]
fn initial_norms_of_all_lanes_equal_each_lanes() {
    fn on<R: Real, const L: usize>(steps: usize) {
        let sc = Scenario::paper(5).unwrap();
        let instances = differing_instances(&sc, L);
        let grid = Grid::new(40, 1e-3, 0.05).unwrap();
        let batch = Batch::new(sc, grid, instances).unwrap();
        let sh = Shared::<R>::new(&batch);
        let mut chunk = Chunk::<R, L>::new(&sh, &batch, 0, L);
        chunk.eval_signals(0.0, 0);
        for step in 1..=steps {
            chunk.step::<{ simd::BASELINE }>(step as f64 * sh.t0_dt, step);
        }
        let all = chunk.initial_norms_lanes::<4>();
        assert!(
            all == chunk.initial_norms_lanes::<8>(),
            "blocks of 4 and 8 lanes"
        );
        for (lane, got) in all.iter().enumerate() {
            assert_eq!(
                *got,
                reference::initial_norms(&chunk, lane),
                "lane {lane} step {steps}"
            );
        }
        if steps > 0 {
            // the lanes differ: the comparison is not of one lane L times
            assert!(all.windows(2).all(|w| w[0].sync_max != w[1].sync_max));
        }
    }
    for steps in [0, 7, 30] {
        on::<f64, 8>(steps);
        on::<f64, 32>(steps);
        on::<f32, 16>(steps);
        on::<f32, 64>(steps);
    }
}

/// The accumulators in memory (`raise_stored`, `lower_stored`, `raise_abs_stored`) give the
/// plain `raise`, `lower` and `raise(acc, |x|)` bits on every instruction set, on the values
/// where a max or min is delicate: ties of +0 and -0, NaN on either side, infinities and
/// equal values (x86 `max` and `min` return their second operand on ties and NaN, so the
/// operand order decides them).
#[test]
fn stored_accumulators_give_the_plain_loops_bits() {
    fn on<R: Real, const V: usize, const ISA: u8>() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            2.5,
            -2.5,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ]
        .map(R::of);
        let pairs: Vec<(R, R)> = specials
            .iter()
            .flat_map(|&a| specials.iter().map(move |&x| (a, x)))
            .collect();
        let bits = |v: &[R]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
        for block in pairs.chunks(V) {
            let mut acc = [R::ZERO; V];
            let mut x = [R::ZERO; V];
            for (v, &(a, b)) in block.iter().enumerate() {
                (acc[v], x[v]) = (a, b);
            }
            let want_raise = acc
                .iter()
                .zip(&x)
                .map(|(&a, &b)| raise(a, b))
                .collect::<Vec<_>>();
            let want_lower = acc
                .iter()
                .zip(&x)
                .map(|(&a, &b)| lower(a, b))
                .collect::<Vec<_>>();
            let want_abs = acc
                .iter()
                .zip(&x)
                .map(|(&a, &b)| raise(a, b.abs()))
                .collect::<Vec<_>>();
            let (mut r, mut l, mut s) = (acc, acc, acc);
            raise_stored::<R, V, ISA>(&mut r, x);
            lower_stored::<R, V, ISA>(&mut l, x);
            raise_abs_stored::<R, V, ISA>(&mut s, x);
            assert_eq!(bits(&r), bits(&want_raise), "raise, ISA {ISA}, {block:?}");
            assert_eq!(bits(&l), bits(&want_lower), "lower, ISA {ISA}, {block:?}");
            // AVX-512DQ's max-abs (`Real::raise_abs_dq`) has the plain bits for finite x only
            // (a NaN state is reported before: `non_finite_lane`)
            let finite = |v: usize| ISA != simd::AVX512 || x[v].is_finite();
            let (s, want_abs): (Vec<R>, Vec<R>) = (0..V)
                .filter(|&v| finite(v))
                .map(|v| (s[v], want_abs[v]))
                .unzip();
            assert_eq!(bits(&s), bits(&want_abs), "raise |x|, ISA {ISA}, {block:?}");
        }
    }
    every_isa!(on::<f32, 16>());
    every_isa!(on::<f32, 8>());
    every_isa!(on::<f64, 8>());
    every_isa!(on::<f64, 4>());
}
