//! The bounded random disturbance term (src/signals/noise.rs) in the CPU kernel: the values it
//! adds are the documented draws, it enters the dynamics exactly where d0, d1 and f enter, it
//! depends only on (seed, global instance id), and the theorems' bounds hold under it.

mod common;

use common::*;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::signals::noise::NoiseSpec;
use pdesync::signals::{Signal, Term};
use pdesync::{Amplitudes, Batch, Grid, Instance, NoiseAmplitudes, Precision, Scenario};

fn quiet_instance(sc: &Scenario, noise: NoiseAmplitudes) -> Instance {
    Instance {
        gains: sc.gains.clone(),
        amplitudes: Amplitudes {
            D0: 0.0,
            D1: 0.0,
            A: 0.0,
            A0: 0.0,
            A1: 0.0,
        },
        phases: Default::default(),
        noise,
        inputs_scale: 1.0,
    }
}

/// With every other input zero, the input sups the kernel records are max over the steps of
/// |a e| for the draws e = units(first_id + b, agent, step) of the generator: exactly in f64
/// (0 + a e is a e), and in f32 with a and e rounded to f32 first (e is exact in f32).
#[test]
fn the_kernel_adds_the_documented_draws() {
    let sc = Scenario::paper(5).unwrap();
    let noises = [
        NoiseAmplitudes {
            d0: 0.7,
            d1: 1.3,
            f: 0.4,
        },
        NoiseAmplitudes {
            d0: 0.0,
            d1: 2.0,
            f: 0.0,
        },
        NoiseAmplitudes {
            d0: 3.0,
            d1: 0.0,
            f: 1.1,
        },
    ];
    let instances = noises.iter().map(|&z| quiet_instance(&sc, z)).collect();
    let grid = Grid::new(12, 1e-3, 0.05).unwrap();
    // ids cross 2^32: the counter's high word is used
    let first_id = u32::MAX as u64 - 1;
    let batch = Batch::new(sc, grid, instances)
        .unwrap()
        .with_noise(77, 3e-3, first_id)
        .unwrap();
    assert_eq!(
        batch.noise,
        NoiseSpec {
            seed: 77,
            hold_steps: 3
        }
    );
    for precision in [Precision::F64, Precision::F32] {
        let res = cpu_run(&batch, precision, None).unwrap();
        for (b, z) in noises.iter().enumerate() {
            let inputs = &res.metrics[b].inputs;
            for i in 0..5 {
                let mut want = [0.0f64; 3];
                for step in 0..=grid.steps {
                    let e = batch.noise.units(first_id + b as u64, i, step);
                    for (c, a) in [z.d0, z.d1, z.f].into_iter().enumerate() {
                        let v = match precision {
                            Precision::F64 => a * e[c],
                            Precision::F32 => (a as f32 * e[c] as f32) as f64,
                        };
                        want[c] = want[c].max(v.abs());
                    }
                }
                let got = [inputs.d0[i], inputs.d1[i], inputs.f[i]];
                assert_eq!(got, want, "{precision:?} instance {b} agent {}", i + 1);
                for c in 0..3 {
                    let a = [z.d0, z.d1, z.f][c];
                    // 51 steps of 17 intervals: the sup is close to, and below, a
                    assert!(want[c] <= a && (a == 0.0 || want[c] > 0.5 * a));
                }
            }
        }
    }
}

/// Which value applies at which step, checked against the generator itself (not through
/// `NoiseSpec`): traced every step, |d0_i(t_s)| is |a e| with e from the Philox block of
/// counter (id, 0x4E000000 | i, floor(s / 3)) for a hold of 3 steps, word 0 — in f64, exactly.
#[test]
fn each_step_applies_the_value_of_its_hold_interval() {
    use pdesync::rng::{key_of, philox4x32_10};
    let sc = Scenario::paper(5).unwrap();
    let z = NoiseAmplitudes {
        d0: 1.7,
        d1: 0.0,
        f: 0.0,
    };
    let grid = Grid::new(10, 1e-3, 0.03).unwrap();
    let id = 41u64;
    let batch = Batch::new(sc.clone(), grid, vec![quiet_instance(&sc, z)])
        .unwrap()
        .with_noise(0x1234_5678_9abc, 3e-3, id)
        .unwrap()
        .with_trace(vec![0], 1e-3, false)
        .unwrap();
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let samples = &res.traces[0].samples;
    assert_eq!(samples.len(), 31);
    for (s, snap) in samples.iter().enumerate() {
        for i in 0..5 {
            let w = philox4x32_10(
                [id as u32, 0, 0x4E00_0000 | i as u32, (s / 3) as u32],
                key_of(0x1234_5678_9abc),
            );
            let e = (w[0] >> 8) as f64 / 8388608.0 - 1.0;
            assert_eq!(
                snap.inputs.d0[i],
                (1.7 * e).abs(),
                "step {s}, agent {}",
                i + 1
            );
        }
    }
}

/// A value held for longer than the run is a constant per agent: the run equals, bit for bit
/// in f64, the run whose scenario has those constants as its d0, d1 and f signals.
#[test]
fn a_held_value_acts_as_the_same_constant_disturbance() {
    let mut sc = Scenario::paper(5).unwrap();
    let z = NoiseAmplitudes {
        d0: 1.5,
        d1: 0.8,
        f: 2.5,
    };
    let grid = Grid::new(30, 1e-3, 0.4).unwrap();
    let hold = (grid.steps + 1) as f64 * grid.dt;
    let noisy = Batch::new(sc.clone(), grid, vec![quiet_instance(&sc, z)])
        .unwrap()
        .with_noise(5, hold, 9)
        .unwrap();
    let spec = noisy.noise;
    let constant = |c: usize, a: f64| -> Vec<Signal> {
        (0..5)
            .map(|i| Signal::new(vec![Term::constant(a * spec.units(9, i, 0)[c])]))
            .collect()
    };
    sc.signals.d0 = constant(0, z.d0);
    sc.signals.d1 = constant(1, z.d1);
    sc.signals.f = constant(2, z.f);
    let mut inst = quiet_instance(&sc, NoiseAmplitudes::default());
    inst.amplitudes.A0 = 1.0;
    inst.amplitudes.A1 = 1.0;
    inst.amplitudes.A = 1.0;
    let plain = Batch::new(sc, grid, vec![inst]).unwrap();
    let a = cpu_run(&noisy, Precision::F64, None).unwrap();
    let b = cpu_run(&plain, Precision::F64, None).unwrap();
    assert_eq!(numbers(&a.metrics[0]), numbers(&b.metrics[0]));
    // and the disturbance did something: the settled tracking error is several times the quiet run's
    let quiet = Batch::new(
        Scenario::paper(5).unwrap(),
        grid,
        vec![quiet_instance(
            &Scenario::paper(5).unwrap(),
            NoiseAmplitudes::default(),
        )],
    )
    .unwrap();
    let q = cpu_run(&quiet, Precision::F64, None).unwrap();
    let track = |r: &pdesync::BatchResult| {
        r.metrics[0]
            .settled
            .track
            .iter()
            .copied()
            .fold(0.0, f64::max)
    };
    assert!(
        track(&a) > 3.0 * track(&q),
        "{} vs {}",
        track(&a),
        track(&q)
    );
}

/// Instance b of a batch with first id F draws what instance F + b of any other batch draws:
/// a sub-batch starting at instance 7 reproduces the full batch's rows bit for bit, in both
/// precisions; another seed changes them.
#[test]
fn noise_depends_only_on_seed_and_global_id() {
    let full = with_random_noise(random_batch(23, 4, 16, 0.2), 31, 2e-3, 100);
    let mut part = random_batch(23, 4, 16, 0.2);
    part.instances.drain(..7);
    let part = with_random_noise_from(part, &full, 7);
    for precision in [Precision::F64, Precision::F32] {
        let a = cpu_run(&full, precision, None).unwrap();
        let b = cpu_run(&part, precision, None).unwrap();
        for k in 0..16 {
            assert_eq!(
                numbers(&a.metrics[7 + k]),
                numbers(&b.metrics[k]),
                "{precision:?} instance {}",
                7 + k
            );
        }
        let mut reseeded = full.clone();
        reseeded.noise.seed = 32;
        let c = cpu_run(&reseeded, precision, None).unwrap();
        assert_ne!(numbers(&a.metrics[0]), numbers(&c.metrics[0]));
    }
}

/// The sub-batch `part` (instances skip.. of `full`) with `full`'s noise amplitudes and key.
fn with_random_noise_from(mut part: Batch, full: &Batch, skip: usize) -> Batch {
    for (k, inst) in part.instances.iter_mut().enumerate() {
        inst.noise = full.instances[skip + k].noise;
    }
    part.with_noise(
        full.noise.seed,
        full.noise.hold_steps as f64 * full.grid.dt,
        full.first_id + skip as u64,
    )
    .unwrap()
}

/// The theorems assume nothing of the disturbances but boundedness: with random amplitudes,
/// gains and phases plus noise of amplitude up to 3 held for 5 steps, no bound is violated
/// (beyond the stated discretisation tolerance).
#[test]
fn the_theorems_hold_under_bounded_noise() {
    let batch = with_random_noise(random_batch(48, 8, 30, 1.5), 12, 5e-3, 0);
    let res = cpu_run(&batch, Precision::F64, None).unwrap();
    let mut worst = [0.0f64; 4];
    for (b, m) in res.metrics.iter().enumerate() {
        let th = m.theorems.as_ref().expect("the check ran");
        for k in 0..4 {
            assert_eq!(
                th.outcomes[k].violations,
                0,
                "instance {b}, theorem {}",
                k + 1
            );
            worst[k] = worst[k].max(th.outcomes[k].worst_ratio_with_tol);
        }
    }
    eprintln!("worst observed/(bound + tol) under noise: {worst:?}");
}

#[test]
fn bad_noise_settings_are_refused() {
    let sc = Scenario::paper(5).unwrap();
    let grid = Grid::new(12, 1e-3, 0.05).unwrap();
    let inst = quiet_instance(
        &sc,
        NoiseAmplitudes {
            d0: -1.0,
            d1: 0.0,
            f: 0.0,
        },
    );
    let e = Batch::new(sc.clone(), grid, vec![inst]).unwrap_err();
    assert!(e.to_string().contains("noise d0"), "{e}");
    let inst = quiet_instance(
        &sc,
        NoiseAmplitudes {
            d0: 0.0,
            d1: f64::NAN,
            f: 0.0,
        },
    );
    let e = Batch::new(sc.clone(), grid, vec![inst]).unwrap_err();
    assert!(e.to_string().contains("noise d1"), "{e}");
    let ok = Batch::new(
        sc.clone(),
        grid,
        vec![quiet_instance(&sc, NoiseAmplitudes::default())],
    )
    .unwrap();
    let e = ok.clone().with_noise(1, 1.5e-3, 0).unwrap_err();
    assert!(e.to_string().contains("noise hold"), "{e}");
    let e = ok.with_noise(1, 1e-3, u64::MAX).unwrap_err();
    assert!(e.to_string().contains("too large"), "{e}");
}
