//! The GPU backend against the CPU backend, and the shader against its Rust twins.
//!
//! Without an adapter the GPU tests print a notice and pass, unless `PDESYNC_REQUIRE_GPU=1`
//! (set by `.ci/run`, where Mesa's llvmpipe is installed), which turns "no adapter" into a
//! failure. The naga and layout tests need no adapter.

mod common;

use common::*;
use pdesync::backend::gpu::layout::{Dims, Layout};
use pdesync::backend::gpu::{self, Gpu, GpuOptions};
use pdesync::{Amplitudes, Batch, BatchResult, Error, Precision, simulate};
use std::sync::OnceLock;

/// The device shared by the tests of this binary (opening one per test is slow on llvmpipe).
fn device() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    let gpu = GPU
        .get_or_init(|| {
            let name = gpu::requested_name(None);
            Gpu::open(name.as_deref(), true).expect("opening the adapter")
        })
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

fn parse(src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)))
}

#[test]
fn naga_validates_the_shader_for_every_layout_shape() {
    // agents, nodes, waves, sigma points, signal columns: the paper's shape, the smallest
    // cases, many agents
    for (n, m, w, p, k) in [
        (5, 100, 0, 64, 41),
        (5, 100, 2, 64, 49),
        (2, 2, 0, 1, 0),
        (2, 8, 1, 3, 7),
        (17, 40, 3, 16, 80),
    ] {
        let src = Layout::new(n, m, w, p, k).shader_source();
        let module = parse(&src);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("N = {n}, M = {m}: {}", e.emit_to_string(&src)));
        let entries: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        assert_eq!(entries, ["init", "advance"]);
    }
}

#[test]
fn dims_has_the_size_and_offsets_of_its_wgsl_twin() {
    let module = parse(&Layout::new(5, 100, 0, 64, 41).shader_source());
    let (members, span) = module
        .types
        .iter()
        .find_map(|(_, t)| match (&t.name, &t.inner) {
            (Some(name), naga::TypeInner::Struct { members, span }) if name == "Dims" => {
                Some((members.clone(), *span))
            }
            _ => None,
        })
        .expect("struct Dims in the shader");
    assert_eq!(span as usize, std::mem::size_of::<Dims>());
    let rust: [(&str, usize); 16] = [
        ("stride", std::mem::offset_of!(Dims, stride)),
        ("count", std::mem::offset_of!(Dims, count)),
        ("first_step", std::mem::offset_of!(Dims, first_step)),
        ("steps", std::mem::offset_of!(Dims, steps)),
        ("settle_step", std::mem::offset_of!(Dims, settle_step)),
        ("check_from", std::mem::offset_of!(Dims, check_from)),
        ("has_f", std::mem::offset_of!(Dims, has_f)),
        ("row_width", std::mem::offset_of!(Dims, row_width)),
        ("dt", std::mem::offset_of!(Dims, dt)),
        ("two_rh", std::mem::offset_of!(Dims, two_rh)),
        ("inv_2h", std::mem::offset_of!(Dims, inv_2h)),
        ("tol", std::mem::offset_of!(Dims, tol)),
        ("tol_h2", std::mem::offset_of!(Dims, tol_h2)),
        ("bound_scale", std::mem::offset_of!(Dims, bound_scale)),
        ("inv_l", std::mem::offset_of!(Dims, inv_l)),
        ("sigma_mid", std::mem::offset_of!(Dims, sigma_mid)),
    ];
    assert_eq!(members.len(), rust.len());
    for (m, (name, offset)) in members.iter().zip(rust) {
        assert_eq!(m.name.as_deref(), Some(name));
        assert_eq!(m.offset as usize, offset, "offset of {name}");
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

fn assert_parity(gpu: &Gpu, batch: &Batch, what: &str) {
    let g = run_gpu(gpu, batch, GpuOptions::default());
    let c32 = simulate(batch, Precision::F32, None).unwrap();
    let c64 = simulate(batch, Precision::F64, None).unwrap();
    let (d32, w32) = worst_difference(&g, &c32);
    let (d64, w64) = worst_difference(&g, &c64);
    eprintln!("{what}: gpu vs cpu f32 {d32:e} ({w32}), vs cpu f64 {d64:e} ({w64})");
    assert!(
        d32 <= TOL_F32,
        "{what}: gpu vs cpu f32 differ by {d32:e} at {w32}"
    );
    assert!(
        d64 <= TOL_F64,
        "{what}: gpu vs cpu f64 differ by {d64:e} at {w64}"
    );
}

#[test]
fn gpu_agrees_with_cpu_on_the_paper_scenarios() {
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
        assert_parity(gpu, &batch, &format!("paper {amps:?}"));
    }
}

#[test]
fn gpu_agrees_with_cpu_on_random_instances() {
    let Some(gpu) = device() else { return };
    let batch = random_batch(256, 21, 40, 1.0);
    assert_parity(gpu, &batch, "256 random instances");
}
