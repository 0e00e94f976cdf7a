//! The GPU backend against the CPU backend, and the shader against its Rust twins.
//!
//! Without an adapter the GPU tests print a notice and pass, unless `PDESYNC_REQUIRE_GPU=1`
//! (set by `.ci/run`, where Mesa's llvmpipe is installed), which turns "no adapter" into a
//! failure. The shader's naga validation and reflection against the host's layout are unit
//! tests of the crate (src/backend/gpu/shader_tests.rs), where the layout is visible.

mod common;

use common::*;
use pdesync::backend::cpu::run as cpu_run;
use pdesync::backend::gpu::{self, Gpu, GpuKernel, GpuOptions};
use pdesync::{Amplitudes, Batch, BatchResult, Error, Precision};
use std::sync::OnceLock;

/// The device shared by the tests of this binary (opening one per test is slow on llvmpipe).
fn device() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    let gpu = GPU
        .get_or_init(|| Gpu::open(&gpu::requested(None), true).expect("opening the adapter"))
        .as_ref();
    if gpu.is_none() {
        if std::env::var("PDESYNC_REQUIRE_GPU").is_ok_and(|v| v == "1") {
            panic!("PDESYNC_REQUIRE_GPU=1 but wgpu finds no adapter");
        }
        eprintln!("no GPU adapter: GPU test skipped (set PDESYNC_REQUIRE_GPU=1 to fail instead)");
    }
    gpu
}

fn run_gpu(gpu: &Gpu, batch: &Batch, options: GpuOptions) -> BatchResult {
    gpu::run(gpu, batch, options, None).unwrap()
}

/// The default options with the kernel variant pinned.
fn on(kernel: GpuKernel) -> GpuOptions {
    GpuOptions {
        kernel: Some(kernel),
        ..GpuOptions::default()
    }
}

/// One test body per property, stamped out for both kernel variants (issue 12: CI runs both
/// on llvmpipe, where `auto` picks the global one).
macro_rules! for_both_kernels {
    ($($name:ident),* $(,)?) => {
        mod global_kernel {
            $(#[test]
            fn $name() {
                super::$name(super::GpuKernel::Global)
            })*
        }
        mod onchip_kernel {
            $(#[test]
            fn $name() {
                super::$name(super::GpuKernel::OnChip)
            })*
        }
    };
}

for_both_kernels!(
    gpu_agrees_with_cpu_on_the_paper_scenarios,
    gpu_agrees_with_cpu_on_random_instances,
    gpu_agrees_with_cpu_under_noise,
    gpu_traces_and_profiles_agree_with_cpu,
    gpu_trace_bounds_agree_with_cpu,
    gpu_results_do_not_depend_on_chunks_or_dispatch_length,
    gpu_reports_a_non_finite_state_like_the_cpu,
    shrunken_bounds_are_violated_on_the_gpu_too,
    gpu_agrees_with_cpu_under_tabulated_inputs,
    gpu_an_instance_without_f_gives_the_same_bits_among_instances_with_f,
);

/// wgpu's runtime checks (off by default) change nothing but speed: the same bits with them.
#[test]
fn runtime_checks_change_no_bits() {
    let Some(gpu) = device() else { return };
    let batch = with_random_noise(random_batch(40, 9, 20, 0.2), 5, 4e-3, 0);
    for kernel in [GpuKernel::Global, GpuKernel::OnChip] {
        let trusted = run_gpu(gpu, &batch, on(kernel));
        let checked = GpuOptions {
            runtime_checks: true,
            ..on(kernel)
        };
        assert_eq!(
            run_gpu(gpu, &batch, checked).metrics,
            trusted.metrics,
            "{kernel:?}"
        );
    }
}

/// On llvmpipe both variants give the same bits (the same operations in the same order; maxima
/// are exact in any order): any lost or raced write of the on-chip data movement would show.
/// On a hardware adapter, whose compiler may contract the two differently, to f32 parity.
#[test]
fn both_kernels_give_the_same_results() {
    let Some(gpu) = device() else { return };
    let batch = with_random_noise(random_batch(70, 5, 24, 0.3), 77, 4e-3, 0)
        .with_trace(vec![0, 69], 0.05, true)
        .unwrap();
    let g = run_gpu(gpu, &batch, on(GpuKernel::Global));
    let o = run_gpu(gpu, &batch, on(GpuKernel::OnChip));
    assert_eq!(gpu.last_run().unwrap().kernel, "onchip");
    if gpu.adapter.is_hardware() {
        let (d, w) = worst_difference(&o, &g);
        assert!(d <= TOL_F32, "onchip vs global differ by {d:e} at {w}");
    } else {
        assert_eq!(o.metrics, g.metrics);
        // Debug text: the bounds are NaN before the check starts (NaN != NaN for `==`)
        assert_eq!(format!("{:?}", o.traces), format!("{:?}", g.traces));
        assert!(o.traces.iter().all(|t| t.bounds.len() == t.samples.len()));
    }
}

/// The worst difference of two runs over every metric, relative to each instance's scale (its
/// sup of J, which bounds every state value), and over the theorems' worst ratios with the
/// tolerance (absolute: they are O(1)); with where it occurred. The ratios without the
/// tolerance are left out: observed/bound where both are ~h^2 residuals is ill-conditioned
/// (CPU f32 and f64 differ by ~1e-2 there), and the violation counts, compared exactly, carry
/// the verdict.
fn worst_difference(a: &BatchResult, e: &BatchResult) -> (f64, String) {
    assert_eq!(a.metrics.len(), e.metrics.len());
    let mut worst = (0.0f64, String::new());
    let mut see = |d: f64, what: &dyn Fn() -> String| {
        assert!(d.is_finite(), "{}: not finite", what());
        if d > worst.0 {
            worst = (d, what());
        }
    };
    for (b, (x, y)) in a.metrics.iter().zip(&e.metrics).enumerate() {
        let scale = y.sup.j.max(1.0);
        for (k, (p, q)) in numbers(x).iter().zip(numbers(y)).enumerate() {
            see((p - q).abs() / scale, &|| {
                format!("instance {b}, metric {k}: {p} vs {q}")
            });
        }
        match (&x.theorems, &y.theorems) {
            (Some(tx), Some(ty)) => {
                for th in 0..4 {
                    let (ox, oy) = (&tx.outcomes[th], &ty.outcomes[th]);
                    assert_eq!(
                        ox.violations,
                        oy.violations,
                        "instance {b}, theorem {}",
                        th + 1
                    );
                    let (p, q) = (ox.worst_ratio_with_tol, oy.worst_ratio_with_tol);
                    see((p - q).abs(), &|| {
                        format!("instance {b}, theorem {} ratio: {p} vs {q}", th + 1)
                    });
                }
            }
            (None, None) => {}
            _ => panic!("instance {b}: the theorem check ran on one backend only"),
        }
    }
    worst
}

/// Tolerances. GPU and CPU f32 differ by rounding only: the GPU forms each signal as a dot
/// product in f32 (the CPU rounds an f64 value once) and its compiler may contract a*b + c into
/// fused multiply-adds. Those differences are the size of f32 rounding of the state, and the
/// loop forgets them at rate lambda; the output derivative multiplies the observer's share by
/// 1/h. CPU f32 and f64 differ by at most 5e-6 of the scale (tests/precision.rs), so 1e-5 of
/// the scale against CPU f32 and 2e-5 against CPU f64 (tighter than the 1e-3 asked for) leave
/// room for rounding while an algorithmic slip (a lagged coupling: ~1e-3) cannot pass.
const TOL_F32: f64 = 1e-5;
const TOL_F64: f64 = 2e-5;

fn assert_parity(gpu: &Gpu, kernel: GpuKernel, batch: &Batch, what: &str) {
    let g = run_gpu(gpu, batch, on(kernel));
    let c32 = cpu_run(batch, Precision::F32, None).unwrap();
    let c64 = cpu_run(batch, Precision::F64, None).unwrap();
    let (d32, w32) = worst_difference(&g, &c32);
    let (d64, w64) = worst_difference(&g, &c64);
    eprintln!("{what} ({kernel:?}): gpu vs cpu f32 {d32:e} ({w32}), vs cpu f64 {d64:e} ({w64})");
    assert!(
        d32 <= TOL_F32,
        "{what}: gpu vs cpu f32 differ by {d32:e} at {w32}"
    );
    assert!(
        d64 <= TOL_F64,
        "{what}: gpu vs cpu f64 differ by {d64:e} at {w64}"
    );
    // and against the reference scheme (pdesync::scheme, node by node in f64), which takes
    // the closed-form signals only: CPU f64 meets it to 1e-15 of the scale (tests/scheme.rs),
    // so the GPU's tolerance is the one against CPU f64
    if batch.inputs.is_none() && batch.instances.iter().all(|i| i.noise.is_zero()) {
        let reference = BatchResult {
            metrics: pdesync::scheme::simulate(batch).unwrap(),
            ..c64
        };
        let (dr, wr) = worst_difference(&g, &reference);
        eprintln!("{what} ({kernel:?}): gpu vs the reference scheme {dr:e} ({wr})");
        assert!(
            dr <= TOL_F64,
            "{what}: gpu vs the reference scheme differ by {dr:e} at {wr}"
        );
    }
}

fn gpu_agrees_with_cpu_on_the_paper_scenarios(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    for amps in [
        Amplitudes::default(),
        Amplitudes {
            A: 4.0,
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
        let batch = paper_batch(amps, 100, 1e-3, 2.0, 0.5);
        assert_parity(gpu, kernel, &batch, &format!("paper {amps:?}"));
    }
}

fn gpu_agrees_with_cpu_on_random_instances(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let batch = random_batch(256, 21, 40, 1.0);
    assert_parity(gpu, kernel, &batch, "256 random instances");
}

/// The random term on the GPU: same draws (the noise parity below) and, with every other input
/// zero, the same input sups bit for bit (0 + a e in f32 on both). 200 instances in chunks of
/// 64 whose ids cross 2^32 inside a chunk, so the counter's carry is exercised.
fn gpu_agrees_with_cpu_under_noise(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let first_id = u32::MAX as u64 - 100;
    let batch = with_random_noise(
        random_batch(200, 6, 30, 0.5),
        0xdead_beef_1234,
        2e-3,
        first_id,
    );
    assert_parity(gpu, kernel, &batch, "200 random instances with noise");
    let mut quiet = batch.clone();
    for inst in &mut quiet.instances {
        inst.amplitudes = Amplitudes {
            D0: 0.0,
            D1: 0.0,
            A: 0.0,
            A0: 0.0,
            A1: 0.0,
        };
    }
    // dispatches of 7 steps split hold intervals of 2: the cached draw restarts mid-interval
    let options = GpuOptions {
        max_chunk: Some(64),
        steps_per_dispatch: Some(7),
        ..on(kernel)
    };
    let g = run_gpu(gpu, &quiet, options);
    let c = cpu_run(&quiet, Precision::F32, None).unwrap();
    for (b, (x, y)) in g.metrics.iter().zip(&c.metrics).enumerate() {
        let (p, q) = (&x.inputs, &y.inputs);
        assert_eq!((&p.d0, &p.d1, &p.f), (&q.d0, &q.d1, &q.f), "instance {b}");
        assert!(p.d0.iter().all(|&v| v > 0.0));
    }
}

/// The WGSL Philox (shaders/philox.wgsl) gives Random123's known answers and the CPU twin's
/// words and unit variates, bit for bit, for 4096 random counters and keys.
#[test]
fn wgsl_philox_matches_random123_and_the_cpu_twin() {
    let Some(gpu) = device() else { return };
    let mut counters = vec![
        [0, 0, 0, 0],
        [u32::MAX; 4],
        [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
    ];
    let mut keys = vec![[0, 0], [u32::MAX; 2], [0xa4093822, 0x299f31d0]];
    let kat = [
        [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
        [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
        [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
    ];
    let mut rng = TestRng(3);
    let mut word = || (rng.next() * 4294967296.0) as u32;
    for _ in 0..4096 {
        counters.push([word(), word(), word(), word()]);
        keys.push([word(), word()]);
    }
    let (words, units) = gpu::philox::draw(gpu, &counters, &keys).unwrap();
    for k in 0..3 {
        assert_eq!(words[k], kat[k], "known answer {k}");
    }
    for (k, (c, key)) in counters.iter().zip(&keys).enumerate() {
        let want = pdesync::rng::philox4x32_10(*c, *key);
        assert_eq!(words[k], want, "counter {c:x?} key {key:x?}");
        for w in 0..4 {
            let e = pdesync::signals::noise::unit_signed(want[w]);
            assert_eq!(
                units[k][w].to_bits(),
                (e as f32).to_bits(),
                "unit of {:#x}",
                want[w]
            );
        }
    }
}

/// Every number of every trace sample (and field profile) of a run.
fn trace_numbers(r: &BatchResult) -> Vec<f64> {
    let mut v = Vec::new();
    for t in &r.traces {
        for s in &t.samples {
            v.push(s.t);
            v.extend([s.sync, s.j, s.norm_uref, s.inputs.r]);
            for x in [&s.track, &s.est, &s.closed_loop, &s.norm_u, &s.inputs.q] {
                v.extend(x);
            }
        }
        for f in &t.fields {
            v.push(f.t);
            v.extend(&f.fields);
        }
    }
    v
}

fn gpu_traces_and_profiles_agree_with_cpu(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let mut batch = random_batch(5, 8, 20, 0.5)
        .with_trace(vec![1, 4], 0.05, true)
        .unwrap();
    batch.theorems = None;
    let g = run_gpu(gpu, &batch, on(kernel));
    let c = cpu_run(&batch, Precision::F32, None).unwrap();
    let (a, b) = (trace_numbers(&g), trace_numbers(&c));
    assert_eq!(g.traces.len(), 2);
    assert_eq!(g.traces[1].instance, 4);
    assert_eq!(g.traces[0].samples.len(), 11, "t = 0, 0.05, ..., 0.5");
    assert_eq!(a.len(), b.len());
    let scale = c.metrics.iter().map(|m| m.sup.j).fold(1.0, f64::max);
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= TOL_F32 * scale,
            "trace number {k}: {x} vs {y}"
        );
    }
}

fn gpu_trace_bounds_agree_with_cpu(kernel: GpuKernel) {
    // issue 33: the GPU's trace carries the theorem bounds at its samples as the CPU's does
    // (trace.csv's t1_bound_i .. tol): NaN before the check's first step at the same samples,
    // the same bounds after it to f32 rounding of the measures they are formed from
    let Some(gpu) = device() else { return };
    let batch = random_batch(5, 8, 20, 0.5)
        .with_trace(vec![1, 4], 0.05, false)
        .unwrap();
    let g = run_gpu(gpu, &batch, on(kernel));
    let c = cpu_run(&batch, Precision::F32, None).unwrap();
    let scale = c.metrics.iter().map(|m| m.sup.j).fold(1.0, f64::max);
    let mut worst = 0.0f64;
    for (tg, tc) in g.traces.iter().zip(&c.traces) {
        assert_eq!(tc.bounds.len(), tc.samples.len());
        assert_eq!(
            tg.bounds.len(),
            tg.samples.len(),
            "instance {}",
            tg.instance
        );
        let (hg, rg) = pdesync::reports::trace_table(tg, 5);
        let (hc, rc) = pdesync::reports::trace_table(tc, 5);
        assert_eq!(hg, hc, "the same columns");
        assert!(hg.iter().any(|h| h == "t3_bound"));
        let first_bound = hg.iter().position(|h| h == "t1_bound_1").unwrap();
        for (k, (a, b)) in rg.iter().zip(&rc).enumerate() {
            for (col, (x, y)) in a.iter().zip(b).enumerate().skip(first_bound) {
                assert_eq!(x.is_nan(), y.is_nan(), "sample {k}, {}", hg[col]);
                if !y.is_nan() {
                    let d = (x - y).abs() / y.abs().max(scale);
                    worst = worst.max(d);
                    assert!(d <= TOL_F32, "sample {k}, {}: gpu {x} vs cpu {y}", hg[col]);
                }
            }
        }
        // the check starts within the run: some samples have bounds, the first has none
        assert!(rg[0][first_bound].is_nan() && !rg.last().unwrap()[first_bound].is_nan());
    }
    eprintln!("trace bounds ({kernel:?}): worst relative difference {worst:e}");
}

fn gpu_results_do_not_depend_on_chunks_or_dispatch_length(kernel: GpuKernel) {
    // per instance the same operations in the same order: identical bits for any chunk size
    // (one partial chunk, several chunks) and any number of steps per dispatch
    let Some(gpu) = device() else { return };
    let batch = random_batch(150, 4, 16, 0.2);
    let base = run_gpu(gpu, &batch, on(kernel));
    for options in [
        GpuOptions {
            max_chunk: Some(64),
            ..on(kernel)
        },
        GpuOptions {
            steps_per_dispatch: Some(7),
            ..on(kernel)
        },
    ] {
        let other = run_gpu(gpu, &batch, options);
        // with chunks of at most 64 lanes the 150 instances take several
        assert!(options.max_chunk.is_none() || other.lanes <= 64);
        for (b, (x, y)) in base.metrics.iter().zip(&other.metrics).enumerate() {
            assert_eq!(numbers(x), numbers(y), "instance {b} with {options:?}");
            assert_eq!(x.theorems, y.theorems, "instance {b} with {options:?}");
        }
    }
}

#[test]
fn a_million_instances_run_in_chunks_within_the_binding_limit() {
    let Some(gpu) = device() else { return };
    let sc = pdesync::Scenario::paper(2).unwrap();
    let mut rng = TestRng(99);
    let instances: Vec<pdesync::Instance> = (0..1_000_000)
        .map(|_| {
            let mut inst = common::unit_instance(&sc);
            inst.amplitudes.D0 = rng.range(0.0, 5.0);
            inst.amplitudes.A1 = rng.range(0.0, 5.0);
            inst
        })
        .collect();
    let mut batch = Batch::new(sc, pdesync::Grid::new(4, 1e-3, 0.003).unwrap(), instances).unwrap();
    batch.theorems = None;
    let res = run_gpu(gpu, &batch, GpuOptions::default());
    let bytes = gpu.last_run().unwrap().largest_buffer_bytes_per_instance;
    let limit = gpu
        .limits
        .max_storage_buffer_binding_size
        .min(gpu.limits.max_buffer_size);
    eprintln!(
        "{} instances in chunks of {} ({} bytes per buffer, binding limit {limit})",
        res.metrics.len(),
        res.lanes,
        bytes * res.lanes as u64
    );
    assert_eq!(res.metrics.len(), 1_000_000);
    // at least the Dirichlet-Robin fields, (M + 1)(2N + 1) = 25 words for N = 2, M = 4
    assert!(bytes >= 4 * 25, "{bytes}");
    assert!(bytes * res.lanes as u64 <= limit);
    if bytes * 1_000_000 > limit {
        // llvmpipe (128 MiB): the binding limit splits the batch, into the most whole
        // workgroups of 64 (global kernel) that the largest buffer allows
        assert!(res.lanes < 1_000_000, "more than one chunk");
        assert_eq!(res.lanes as u64, limit / bytes / 64 * 64);
    } else {
        // a card whose binding limit holds the whole batch: split it by hand, same bits
        let options = GpuOptions {
            max_chunk: Some(300_032),
            ..Default::default()
        };
        let split = run_gpu(gpu, &batch, options);
        // chunks are whole workgroups: on a hardware adapter `auto` picks the on-chip kernel,
        // whose workgroups hold several instances (e.g. 300 030 for groups of 5)
        let group = gpu.last_run().unwrap().instances_per_workgroup as usize;
        assert_eq!(split.lanes, 300_032 / group * group);
        for (b, (x, y)) in split.metrics.iter().zip(&res.metrics).enumerate() {
            assert_eq!(numbers(x), numbers(y), "instance {b}");
        }
    }
    // spot checks against the CPU, instance by instance (an instance does not depend on its
    // batch), in the first, a middle and the last chunk
    let picks = [
        0,
        1,
        res.lanes.min(999_999) - 1,
        res.lanes.min(999_998),
        500_000,
        999_999,
    ];
    let mut alone = batch.clone();
    alone.instances = picks.iter().map(|&b| batch.instances[b].clone()).collect();
    let cpu = cpu_run(&alone, Precision::F32, None).unwrap();
    for (k, &b) in picks.iter().enumerate() {
        let scale = cpu.metrics[k].sup.j.max(1.0);
        for (x, y) in numbers(&res.metrics[b])
            .iter()
            .zip(numbers(&cpu.metrics[k]))
        {
            assert!((x - y).abs() <= TOL_F32 * scale, "instance {b}: {x} vs {y}");
        }
    }
}

fn gpu_reports_a_non_finite_state_like_the_cpu(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let mut batch = random_batch(5, 2, 20, 0.1);
    // r = 1e39 sin(10 t + phase) overflows f32 on the first step where |r| > 0.34
    batch.instances[3].amplitudes.D0 = 1e39;
    let g = gpu::run(gpu, &batch, on(kernel), None).unwrap_err();
    let c = cpu_run(&batch, Precision::F32, None).unwrap_err();
    match (&g, &c) {
        (
            Error::NonFinite {
                instance: a,
                step: s,
                ..
            },
            Error::NonFinite {
                instance: b,
                step: t,
                ..
            },
        ) => {
            assert_eq!((a, s), (b, t), "gpu {g} vs cpu {c}");
            assert_eq!(*a, 3);
        }
        _ => panic!("gpu: {g}; cpu: {c}"),
    }
}

fn shrunken_bounds_are_violated_on_the_gpu_too(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let mut batch = random_batch(8, 7, 30, 0.5);
    batch.theorems.as_mut().unwrap().bound_scale = 0.01;
    let g = run_gpu(gpu, &batch, on(kernel));
    let c = cpu_run(&batch, Precision::F32, None).unwrap();
    for (b, (x, y)) in g.metrics.iter().zip(&c.metrics).enumerate() {
        let (tx, ty) = (x.theorems.as_ref().unwrap(), y.theorems.as_ref().unwrap());
        for th in 0..4 {
            let (ox, oy) = (&tx.outcomes[th], &ty.outcomes[th]);
            assert!(ox.violations > 0, "instance {b}, theorem {}", th + 1);
            // steps whose margin is within f32 rounding may count differently
            let diff = ox.violations.abs_diff(oy.violations);
            assert!(
                diff <= 1 + oy.violations / 100,
                "instance {b}: {ox:?} vs {oy:?}"
            );
        }
    }
}

#[test]
fn a_shader_stopped_by_the_driver_is_an_error_not_a_result() {
    // llvmpipe ends an invocation after 65535 loop iterations without an error: 200 steps at
    // M = 100 in one dispatch stop after ~77. The step counter must turn that into an error.
    // A hardware adapter has no such limit and must simply agree with the capped run.
    let Some(gpu) = device() else { return };
    let mut batch = paper_batch(Amplitudes::default(), 100, 1e-3, 0.2, 0.2);
    batch.theorems = None;
    let uncapped = GpuOptions {
        steps_per_dispatch: Some(1000),
        no_software_cap: true,
        ..Default::default()
    };
    match gpu::run(gpu, &batch, uncapped, None) {
        Err(Error::Gpu(msg)) => {
            assert!(!gpu.adapter.is_hardware(), "{msg}");
            assert!(
                msg.contains("of 200 steps and stopped without an error"),
                "{msg}"
            );
        }
        Ok(res) => {
            let capped = run_gpu(gpu, &batch, GpuOptions::default());
            assert_eq!(numbers(&res.metrics[0]), numbers(&capped.metrics[0]));
        }
        Err(e) => panic!("{e}"),
    }
}

/// Tabulated d0, d1 and uniform f (`Batch::with_inputs`) on the GPU: one more signal column per
/// tabulated channel with coefficient 1, the same for every instance; parity with the CPU as for
/// closed-form signals, held values crossing dispatches. f per node is refused with the reason.
fn gpu_agrees_with_cpu_under_tabulated_inputs(kernel: GpuKernel) {
    use pdesync::signals::table::{Channel, InputTable};
    let Some(gpu) = device() else { return };
    let text =
        "t,d0_1,d0_3,d1_2,f_4,f_5\n0,0.5,-1,0,2,0\n0.3,-0.25,0,1.5,0,-1\n0.61,1,0.5,-2,1,0.5\n";
    let table = InputTable::from_csv_reader(text.as_bytes(), "held.csv").unwrap();
    let batch = random_batch(40, 3, 30, 1.0).with_inputs(&table).unwrap();
    assert_parity(
        gpu,
        kernel,
        &batch,
        "40 random instances with tabulated inputs",
    );
    let options = GpuOptions {
        steps_per_dispatch: Some(7),
        ..on(kernel)
    };
    let a = run_gpu(gpu, &batch, options);
    let b = run_gpu(gpu, &batch, on(kernel));
    assert_eq!(a.metrics, b.metrics, "dispatch length changed the bits");
    // issue 29: each instance's factor of the table (a sweep's `[amplitudes] inputs`): the
    // GPU's coefficient of the table column, the CPU's per-lane product
    let mut scaled = batch.clone();
    for (k, inst) in scaled.instances.iter_mut().enumerate() {
        inst.inputs_scale = 0.25 * (k % 9) as f64;
    }
    assert_parity(
        gpu,
        kernel,
        &scaled,
        "40 random instances with tabulated inputs scaled per instance",
    );
    let per_node = InputTable::per_step(
        vec![(Channel::FNode(0, 3), vec![1.0; batch.grid.steps + 1])],
        "nodes.csv",
    )
    .unwrap();
    let e = gpu::run(
        gpu,
        &batch.clone().with_inputs(&per_node).unwrap(),
        on(kernel),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("per node") && e.contains("--backend cpu"), "{e}");
}

/// The exact gains' certificate on the GPU: the d0 and d1 worst-case inputs (tabulated) run in
/// f32 on the adapter and reach the CPU f64 gains to 1e-4 (f32 rounding over the horizon);
/// f's per-node worst case runs on the CPU in f32.
#[test]
fn gains_certificates_hold_on_the_gpu_in_f32() {
    use pdesync::gains::{GainsSpec, compute};
    let Some(_gpu) = device() else { return };
    let system = pdesync::SystemParams {
        n_agents: 3,
        alpha: 1.0,
        lambda: 5.0,
        l: 1.0,
    };
    let spec = GainsSpec {
        certify: true,
        backend: pdesync::backend::BackendChoice::Gpu,
        precision: Precision::F32,
        ..GainsSpec::new(system, vec![0.2, 0.5, 0.8], 24, 2e-3)
    };
    let r = compute(&spec).unwrap();
    let certs = r.certificate.unwrap();
    let on = |fam: &str| certs.iter().find(|c| c.family == fam).unwrap();
    for fam in ["d0", "d1"] {
        assert_eq!(on(fam).backend, "gpu");
    }
    assert_eq!(on("f").backend, "cpu");
    for c in &certs {
        assert_eq!(c.precision, "f32");
        assert!(c.ok && c.rel_error <= 1e-4, "{c:?}");
    }
}

/// Issue 12: has_f is decided per chunk; an instance with A = 0 gives the same bits alone and
/// among A > 0 neighbours on the GPU too (the f path is the no-f expression plus dt f).
fn gpu_an_instance_without_f_gives_the_same_bits_among_instances_with_f(kernel: GpuKernel) {
    let Some(gpu) = device() else { return };
    let alone = paper_batch(Amplitudes::default(), 40, 2e-3, 0.5, 0.1);
    let mut mixed = alone.clone();
    let mut with_f = mixed.instances[0].clone();
    with_f.amplitudes.A = 3.0;
    mixed.instances.extend(std::iter::repeat_n(with_f, 20));
    let a = run_gpu(gpu, &alone, on(kernel));
    let m = run_gpu(gpu, &mixed, on(kernel));
    assert_eq!(a.metrics[0], m.metrics[0]);
    assert_eq!(a.traces[0].samples, m.traces[0].samples);
}

#[test]
fn engines_share_one_device_per_adapter_and_process() {
    // issue 33: repeated selections (a Python session's runs, a sweep's and a gains run's
    // engines) reuse the device, its queue, its pipeline cache and its buffers
    use pdesync::backend::{BackendChoice, Engine};
    if device().is_none() {
        return;
    }
    let select = || {
        Engine::select(BackendChoice::Gpu, None, Precision::F32)
            .unwrap()
            .0
    };
    let (a, b) = (select(), select().with_gpu_kernel(GpuKernel::OnChip));
    let (
        Engine::Gpu {
            gpu: ga,
            kernel: ka,
        },
        Engine::Gpu {
            gpu: gb,
            kernel: kb,
        },
    ) = (&a, &b)
    else {
        panic!("--backend gpu gave the cpu")
    };
    assert!(
        std::sync::Arc::ptr_eq(ga, gb),
        "one device for both engines"
    );
    // the kernel variant belongs to the engine, not to the shared device
    assert_eq!((*ka, *kb), (GpuKernel::Auto, GpuKernel::OnChip));
    let batch = random_batch(3, 1, 8, 0.01);
    a.simulate(&batch, Precision::F32, None).unwrap();
    let (compiles, _) = a.shader_compiles().unwrap();
    let again = select();
    again.simulate(&batch, Precision::F32, None).unwrap();
    assert_eq!(
        again.shader_compiles().unwrap().0,
        compiles,
        "the shader compiled once"
    );
    let m = again.describe(BackendChoice::Gpu);
    assert_eq!(m["adapter_selection"], "best adapter", "{m}");
    assert!(m["device_creations"].as_u64().unwrap() >= 1, "{m}");
    assert!(m["adapter"]["index"].is_u64(), "{m}");
}
