//! (d) f32 and f64 agree, and the CPU kernel is deterministic: the same bits whatever the
//! instruction set, the batch composition or the thread count.

mod common;

use common::*;
use pdesync::backend::cpu;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::{Amplitudes, BatchResult, Precision};

/// f32 against f64 on every metric. Tolerance: 2e-5 of the instance's scale (its sup of J,
/// which bounds every state value). f32 rounds each step at about 6e-8 of that scale; the
/// loop forgets old errors at rate >= lambda, and the output derivative amplifies the observer's
/// input error by 1/h: measured differences stay below 5e-6 of the scale, so 2e-5 leaves room
/// without hiding an algorithmic difference (a lagged coupling is off by ~1e-3 absolute).
fn assert_f32_close(f32s: &BatchResult, f64s: &BatchResult) {
    let mut worst = 0.0f64;
    for (a, e) in f32s.metrics.iter().zip(&f64s.metrics) {
        let scale = e.sup.j.max(1.0);
        for (x, y) in numbers(a).iter().zip(numbers(e)) {
            worst = worst.max((x - y).abs() / scale);
        }
    }
    eprintln!("worst f32/f64 difference relative to scale: {worst:e}");
    for (b, (a, e)) in f32s.metrics.iter().zip(&f64s.metrics).enumerate() {
        let scale = e.sup.j.max(1.0);
        for (k, (x, y)) in numbers(a).iter().zip(numbers(e)).enumerate() {
            assert!(
                (x - y).abs() <= 2e-5 * scale,
                "instance {b}, number {k}: f32 {x} vs f64 {y} (scale {scale})"
            );
        }
    }
}

#[test]
fn f32_agrees_with_f64_on_the_paper_scenarios() {
    for amps in [
        Amplitudes::default(),
        Amplitudes {
            A: 4.0,
            ..Amplitudes::default()
        },
        Amplitudes {
            A0: 5.0,
            A1: 5.0,
            ..Amplitudes::default()
        },
        Amplitudes {
            D0: 5.0,
            D1: 5.0,
            A: 2.0,
            A0: 3.0,
            A1: 3.0,
        },
    ] {
        let batch = paper_batch(amps, 100, 1e-3, 10.0, 0.5);
        let lo = cpu_run(&batch, Precision::F32, None).unwrap();
        let hi = cpu_run(&batch, Precision::F64, None).unwrap();
        assert_f32_close(&lo, &hi);
    }
}

#[test]
fn f32_agrees_with_f64_on_random_instances() {
    let batch = random_batch(40, 11, 60, 3.0);
    let lo = cpu_run(&batch, Precision::F32, None).unwrap();
    let hi = cpu_run(&batch, Precision::F64, None).unwrap();
    assert_f32_close(&lo, &hi);
}

#[test]
fn every_instruction_set_gives_the_same_bits() {
    let batch = random_batch(19, 3, 30, 0.5);
    for precision in [Precision::F32, Precision::F64] {
        let base = cpu::run_with_isa(&batch, precision, "baseline").unwrap();
        assert_eq!(base.isa, "baseline");
        for isa in ["avx2", "avx512"] {
            let other = match cpu::run_with_isa(&batch, precision, isa) {
                Ok(r) => r,
                Err(e) => {
                    // only a cpu without the set may refuse it
                    let has = match isa {
                        "avx2" => cpu::isa() != "baseline",
                        _ => cpu::isa() == "avx512",
                    };
                    assert!(!has, "{isa} refused on a cpu with {}: {e}", cpu::isa());
                    eprintln!("skipped {isa}: {e}");
                    continue;
                }
            };
            assert_eq!(other.isa, isa, "the kernel ran another instruction set");
            for (a, b) in base.metrics.iter().zip(&other.metrics) {
                assert_eq!(numbers(a), numbers(b), "{isa} {precision:?}");
            }
        }
    }
}

#[test]
fn an_instance_does_not_depend_on_its_batch() {
    // 37 instances run together (chunks of 16/8 lanes, a partial last chunk, 2 threads) give
    // the same bits as each instance alone, and as the batch on one thread.
    let batch = random_batch(37, 5, 30, 0.5);
    for precision in [Precision::F32, Precision::F64] {
        let together = cpu_run(&batch, precision, None).unwrap();
        let one_thread = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| cpu_run(&batch, precision, None).unwrap());
        for b in [0, 7, 16, 36] {
            let mut alone = batch.clone();
            alone.instances = vec![batch.instances[b].clone()];
            let single = cpu_run(&alone, precision, None).unwrap();
            assert_eq!(
                numbers(&single.metrics[0]),
                numbers(&together.metrics[b]),
                "instance {b}"
            );
        }
        for (a, b) in together.metrics.iter().zip(&one_thread.metrics) {
            assert_eq!(numbers(a), numbers(b));
        }
    }
}

/// Wide chunks (64 f32 lanes, 16 or 32 f64: `wide_lanes`; for batches with one per thread) and
/// narrow ones (one vector) give the same bits per instance: 150 instances on 2 threads run
/// wide, each alone narrow, a partial last wide chunk included.
#[test]
fn wide_and_narrow_chunks_give_the_same_bits() {
    use pdesync::backend::cpu::{LANES_F32, LANES_F64, wide_lanes};
    let batch = random_batch(150, 9, 24, 0.3);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for (precision, narrow) in [(Precision::F32, LANES_F32), (Precision::F64, LANES_F64)] {
        let wide = wide_lanes(precision);
        let together = pool.install(|| cpu_run(&batch, precision, None).unwrap());
        assert_eq!(together.lanes, wide, "{precision:?}");
        for b in [0, 63, 64, 149] {
            let mut alone = batch.clone();
            alone.instances = vec![batch.instances[b].clone()];
            let single = pool.install(|| cpu_run(&alone, precision, None).unwrap());
            assert_eq!(single.lanes, narrow);
            assert_eq!(
                numbers(&single.metrics[0]),
                numbers(&together.metrics[b]),
                "{precision:?} instance {b}"
            );
        }
    }
}

/// Issue 12: whether a chunk takes the f path depends on its instances; an instance with A = 0
/// must give the same bits alone and among A > 0 neighbours (the f path adds the source to the
/// no-f expression, so f = 0 changes nothing), in both precisions on the CPU (the GPU twin:
/// tests/gpu.rs).
#[test]
fn an_instance_without_f_gives_the_same_bits_among_instances_with_f() {
    for precision in [Precision::F32, Precision::F64] {
        let alone = paper_batch(Amplitudes::default(), 40, 2e-3, 0.5, 0.1);
        let mut mixed = alone.clone();
        let mut with_f = mixed.instances[0].clone();
        with_f.amplitudes.A = 3.0;
        // lanes 1.. of the same chunk have f
        mixed.instances.extend(std::iter::repeat_n(with_f, 20));
        let a = cpu_run(&alone, precision, None).unwrap();
        let m = cpu_run(&mixed, precision, None).unwrap();
        assert_eq!(a.metrics[0], m.metrics[0], "{precision:?}");
        // (Debug text: the bounds before the check starts are NaN, which == would call unequal)
        assert_eq!(
            format!("{:?}", a.traces[0]),
            format!("{:?}", m.traces[0]),
            "{precision:?}"
        );
        assert_ne!(
            m.metrics[1].sup.j, m.metrics[0].sup.j,
            "the neighbours do have f"
        );
    }
}
