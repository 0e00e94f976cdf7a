//! Backends that advance batches of instances. The CPU backend (rayon across SIMD chunks of
//! instances) runs f64 as the reference and f32 for parity with the GPU backend (WGSL compute
//! shaders through wgpu, f32).

pub mod cpu;
pub mod gpu;
pub(crate) mod shared;
pub(crate) mod sweeps;

use serde::{Deserialize, Serialize};
use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub};

pub use crate::batch::Precision;

/// The scalar a kernel computes in. Every operation is a correctly rounded IEEE one, the fused
/// multiply-adds included ([`Real::mul_add`]), so every instruction set gives the same bits.
pub trait Real:
    Copy
    + Into<f64>
    + Default
    + Debug
    + Send
    + Sync
    + 'static
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + MulAssign
{
    const PRECISION: Precision;
    const ZERO: Self;
    fn of(x: f64) -> Self;
    fn f64(self) -> f64;
    fn abs(self) -> Self;
    fn is_finite(self) -> bool;
    /// The larger of two numbers (IEEE maxNum: a NaN operand is ignored).
    fn max(self, other: Self) -> Self;
    /// The smaller of two numbers (IEEE minNum).
    fn min(self, other: Self) -> Self;
    /// `self * a + b` with one rounding (IEEE fusedMultiplyAdd): one instruction where the
    /// processor has FMA (the CPU kernel's AVX2 and AVX-512 paths, every aarch64), a correct but
    /// slow library call elsewhere; the same bits everywhere.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `acc = max(acc, |x|)` lane by lane in one AVX-512DQ `vrangep[sd]` per 512-bit vector
    /// (the larger magnitude, sign bit cleared), for accumulators that are never negative:
    /// then the same bits as `acc.max(x.abs())` for finite x.
    /// Panics unless V is a whole number of vectors.
    ///
    /// # Safety
    /// The processor must have AVX-512DQ.
    #[cfg(target_arch = "x86_64")]
    unsafe fn raise_abs_dq<const V: usize>(acc: &mut [Self; V], x: &[Self; V]);
    /// `acc = if x > acc { x } else { acc }` lane by lane (the CPU kernel's `raise`) as one
    /// 256-bit x86 `max(x, acc)` per vector and a plain store: `max` returns its second
    /// operand unless the first is larger (ties and NaN keep `acc`), so the same bits.
    /// Panics unless V is a whole number of 256-bit vectors.
    ///
    /// # Safety
    /// The processor must have AVX.
    #[cfg(target_arch = "x86_64")]
    unsafe fn raise_avx<const V: usize>(acc: &mut [Self; V], x: &[Self; V]);
    /// `acc = if x < acc { x } else { acc }` (the kernel's `lower`) as x86 `min(x, acc)`.
    ///
    /// # Safety
    /// The processor must have AVX.
    #[cfg(target_arch = "x86_64")]
    unsafe fn lower_avx<const V: usize>(acc: &mut [Self; V], x: &[Self; V]);
}

macro_rules! impl_real {
    (
        $t:ty,
        $p:expr,
        $per:expr,
        $load:ident,
        $store:ident,
        $range:ident,
        avx: $per2:expr,
        $load2:ident,
        $store2:ident,
        $max2:ident,
        $min2:ident
    ) => {
        impl Real for $t {
            const PRECISION: Precision = $p;
            const ZERO: Self = 0.0;
            #[inline(always)]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[cfg(target_arch = "x86_64")]
            #[inline(always)]
            unsafe fn raise_abs_dq<const V: usize>(acc: &mut [Self; V], x: &[Self; V]) {
                use std::arch::x86_64::{$load, $range, $store};
                assert!(V % $per == 0, "whole vectors");
                for (a, x) in acc.chunks_exact_mut($per).zip(x.chunks_exact($per)) {
                    // SAFETY: the caller's processor has AVX-512DQ (and so AVX-512F); the
                    // pointers address $per values each. imm8 0b1011: max-abs, sign cleared.
                    unsafe {
                        let r = $range::<0b1011>($load(a.as_ptr()), $load(x.as_ptr()));
                        $store(a.as_mut_ptr(), r);
                    }
                }
            }
            #[cfg(target_arch = "x86_64")]
            #[inline(always)]
            unsafe fn raise_avx<const V: usize>(acc: &mut [Self; V], x: &[Self; V]) {
                use std::arch::x86_64::{$load2, $max2, $store2};
                assert!(V % $per2 == 0, "whole vectors");
                for (a, x) in acc.chunks_exact_mut($per2).zip(x.chunks_exact($per2)) {
                    // SAFETY: the caller's processor has AVX; the pointers address $per2
                    // values each
                    unsafe {
                        $store2(
                            a.as_mut_ptr(),
                            $max2($load2(x.as_ptr()), $load2(a.as_ptr())),
                        )
                    };
                }
            }
            #[cfg(target_arch = "x86_64")]
            #[inline(always)]
            unsafe fn lower_avx<const V: usize>(acc: &mut [Self; V], x: &[Self; V]) {
                use std::arch::x86_64::{$load2, $min2, $store2};
                assert!(V % $per2 == 0, "whole vectors");
                for (a, x) in acc.chunks_exact_mut($per2).zip(x.chunks_exact($per2)) {
                    // SAFETY: as in `raise_avx`
                    unsafe {
                        $store2(
                            a.as_mut_ptr(),
                            $min2($load2(x.as_ptr()), $load2(a.as_ptr())),
                        )
                    };
                }
            }
        }
    };
}
impl_real!(
    f32,
    Precision::F32,
    16,
    _mm512_loadu_ps,
    _mm512_storeu_ps,
    _mm512_range_ps,
    avx: 8,
    _mm256_loadu_ps,
    _mm256_storeu_ps,
    _mm256_max_ps,
    _mm256_min_ps
);
impl_real!(
    f64,
    Precision::F64,
    8,
    _mm512_loadu_pd,
    _mm512_storeu_pd,
    _mm512_range_pd,
    avx: 4,
    _mm256_loadu_pd,
    _mm256_storeu_pd,
    _mm256_max_pd,
    _mm256_min_pd
);

/// The backend a command asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A hardware GPU when one is present and the precision is f32, else the CPU.
    Auto,
    Cpu,
    /// Any adapter wgpu finds, software ones (llvmpipe) included.
    Gpu,
}

impl BackendChoice {
    pub fn name(self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Cpu => "cpu",
            BackendChoice::Gpu => "gpu",
        }
    }

    pub fn parse(s: &str) -> Option<BackendChoice> {
        match s {
            "auto" => Some(BackendChoice::Auto),
            "cpu" => Some(BackendChoice::Cpu),
            "gpu" => Some(BackendChoice::Gpu),
            _ => None,
        }
    }
}

/// A resolved backend, ready to run batches (the GPU device is opened once and reused).
pub enum Engine {
    Cpu,
    /// A device shared by every engine of the process on that adapter ([`gpu::Gpu::shared`]),
    /// and the kernel variant this engine's runs use.
    Gpu {
        gpu: std::sync::Arc<gpu::Gpu>,
        kernel: gpu::GpuKernel,
    },
}

impl Engine {
    /// Resolves a choice. `auto` opens a hardware adapter only for f32 (the GPU computes in
    /// f32; the f64 reference always runs on the CPU) and falls back to the CPU with a notice
    /// (returned) when there is none. `adapter` is `--adapter` (`auto`, an index, a PCI bus id,
    /// a UUID or a name; `gpu::select`), else `WGPU_ADAPTER_NAME`; under `auto` the card a
    /// scheduler gave the process (`CUDA_VISIBLE_DEVICES`, `SLURM_STEP_GPUS`, …). The device
    /// is opened once per process and adapter, and shared.
    pub fn select(
        choice: BackendChoice,
        adapter: Option<&str>,
        precision: Precision,
    ) -> crate::Result<(Engine, Option<String>)> {
        let request = gpu::requested(adapter);
        let explicit = request != gpu::select::Request::Auto;
        let engine = |g| Engine::Gpu {
            gpu: g,
            kernel: gpu::GpuKernel::Auto,
        };
        match choice {
            BackendChoice::Cpu => Ok((Engine::Cpu, None)),
            BackendChoice::Gpu => {
                if precision == Precision::F64 {
                    return Err(crate::Error::input(
                        "the gpu backend computes in f32: use --precision f32, or --backend cpu for f64",
                    ));
                }
                match gpu::Gpu::shared(&request, true)? {
                    (Some(g), notice) => Ok((engine(g), notice)),
                    (None, _) => Err(crate::Error::Gpu(
                        "wgpu finds no adapter (install a Vulkan, Metal or DX12 driver, e.g. \
                         Debian's mesa-vulkan-drivers), or use --backend cpu"
                            .into(),
                    )),
                }
            }
            BackendChoice::Auto if precision == Precision::F64 => Ok((Engine::Cpu, None)),
            BackendChoice::Auto => match gpu::Gpu::shared(&request, explicit) {
                Ok((Some(g), notice)) => Ok((engine(g), notice)),
                Ok((None, notice)) => Ok((
                    Engine::Cpu,
                    Some(match notice {
                        Some(n) => format!("{n}: running on the cpu backend"),
                        None => "no hardware gpu adapter: running on the cpu backend".into(),
                    }),
                )),
                Err(e) if !explicit => Ok((
                    Engine::Cpu,
                    Some(format!("{e}: running on the cpu backend")),
                )),
                Err(e) => Err(e),
            },
        }
    }

    /// [`Engine::select`] for batches of which some only the CPU backend takes
    /// ([`Batch::cpu_only`](crate::Batch::cpu_only)): `auto` then picks the CPU without
    /// opening a device; an explicit `gpu` is left to refuse them with the reason.
    pub fn select_for(
        choice: BackendChoice,
        adapter: Option<&str>,
        precision: Precision,
        cpu_only: bool,
    ) -> crate::Result<(Engine, Option<String>)> {
        if cpu_only && choice == BackendChoice::Auto {
            return Ok((Engine::Cpu, None));
        }
        Engine::select(choice, adapter, precision)
    }

    pub fn name(&self) -> &'static str {
        match self {
            Engine::Cpu => "cpu",
            Engine::Gpu { .. } => "gpu",
        }
    }

    /// The manifest's record of this backend and of the choice that resolved to it.
    pub fn describe(&self, requested: BackendChoice) -> serde_json::Value {
        let gpu = match self {
            Engine::Cpu => None,
            Engine::Gpu { gpu, .. } => Some(gpu),
        };
        serde_json::json!({
            "name": self.name(),
            "requested": requested.name(),
            "adapter": self.adapter(),
            // how the adapter was chosen, and the devices this process opened in all
            "adapter_selection": gpu.map(|g| g.selection.clone()),
            "device_creations": gpu.map(|_| gpu::device_creations()),
            "cpu_isa": cpu::isa(),
        })
    }

    /// This engine with the GPU's kernel variant set (no effect on the CPU).
    pub fn with_gpu_kernel(mut self, kernel: gpu::GpuKernel) -> Engine {
        if let Engine::Gpu { kernel: k, .. } = &mut self {
            *k = kernel;
        }
        self
    }

    /// How many sets of run buffers the GPU allocated so far (None on the CPU).
    pub fn gpu_buffer_sets(&self) -> Option<u64> {
        match self {
            Engine::Cpu => None,
            Engine::Gpu { gpu, .. } => Some(gpu.buffer_sets()),
        }
    }

    /// The kernel of the GPU's last finished run (None on the CPU or before any run).
    pub fn gpu_kernel_run(&self) -> Option<gpu::KernelRun> {
        match self {
            Engine::Cpu => None,
            Engine::Gpu { gpu, .. } => gpu.last_run(),
        }
    }

    /// How many step shaders the GPU compiled so far and the seconds it took (None on the CPU).
    pub fn shader_compiles(&self) -> Option<(u64, f64)> {
        match self {
            Engine::Cpu => None,
            Engine::Gpu { gpu, .. } => Some(gpu.shader_compiles()),
        }
    }

    /// The adapter's description (None on the CPU).
    pub fn adapter(&self) -> Option<&gpu::AdapterSummary> {
        match self {
            Engine::Cpu => None,
            Engine::Gpu { gpu, .. } => Some(&gpu.adapter),
        }
    }

    /// Runs a batch. `progress` receives the instances finished by each chunk.
    pub fn simulate(
        &self,
        batch: &crate::Batch,
        precision: Precision,
        progress: Option<&(dyn Fn(usize) + Sync)>,
    ) -> crate::Result<crate::BatchResult> {
        match self {
            Engine::Cpu => cpu::run(batch, precision, progress),
            Engine::Gpu { gpu: g, kernel } => {
                if precision == Precision::F64 {
                    return Err(crate::Error::input("the gpu backend computes in f32"));
                }
                let options = gpu::GpuOptions {
                    kernel: Some(*kernel),
                    ..gpu::GpuOptions::default()
                };
                gpu::run(g, batch, options, progress)
            }
        }
    }
}

/// Runs a batch on the backend `--backend auto` picks: a hardware GPU for f32 when one is
/// present, else the CPU (f64, and batches with tabulated f per node, always run on the CPU). `BatchResult::backend` says which ran.
/// To pin a backend use [`Engine`] (or [`cpu::run`]). `progress` is called
/// with the number of instances finished by each chunk, from worker threads.
pub fn simulate(
    batch: &crate::Batch,
    precision: Precision,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> crate::Result<crate::BatchResult> {
    let cpu_only = batch.cpu_only().is_some();
    let (engine, _notice) = Engine::select_for(BackendChoice::Auto, None, precision, cpu_only)?;
    engine.simulate(batch, precision, progress)
}
