//! Runs a batch on an open device: buffers and pipelines created once per run and reused by
//! every chunk, the shared factors uploaded once, per-instance coefficients once per chunk,
//! many steps per dispatch (one small table of signal columns per dispatch, no per-step round
//! trip), and one readback path for the summaries (and the requested traces).
//!
//! - `plan`: what is uploaded once per run (shared factors, coefficient columns, the tables).
//! - `device`: the compiled pipelines and the run's buffers, kept on the device for reuse.
//! - `runner`: one chunk's dispatches and readbacks.
//! - `decode`: an instance's metrics out of the accumulator and state words.

mod decode;
mod device;
mod plan;
mod runner;

use super::context::{Gpu, KernelRun};
use super::kernel::{self, GpuKernel};
use super::layout::Layout;
use crate::backend::Precision;
use crate::batch::{Batch, BatchResult};
use crate::error::{Error, Result};
pub(crate) use device::Buffers;
use device::pipelines;
use plan::Plan;
use runner::Runner;
use std::time::{Duration, Instant};

/// Rows of the per-dispatch table, i.e. the most steps one dispatch advances.
const MAX_STEPS_PER_DISPATCH: u32 = 1024;
/// Fewest steps of an on-chip dispatch on hardware, whatever the batch (a 2²⁰-instance chunk
/// would otherwise get one step per dispatch from the node-update target).
const ONCHIP_MIN_STEPS: usize = 32;
/// Loop iterations one invocation may run on a software adapter (llvmpipe stops at 65535).
const SOFTWARE_LOOP_BUDGET: u64 = 60_000;
/// Longest wait for one dispatch before the run is abandoned.
const DISPATCH_TIMEOUT: Duration = Duration::from_secs(300);

/// Knobs of the GPU driver (the defaults suit every adapter; tests shrink the chunks).
#[derive(Clone, Copy, Debug, Default)]
pub struct GpuOptions {
    /// Upper bound on the instances per chunk (rounded down to the workgroup size).
    pub max_chunk: Option<usize>,
    /// Upper bound on the steps one dispatch advances (default: sized to the adapter).
    pub steps_per_dispatch: Option<usize>,
    /// Skip the software adapters' dispatch cap (a test shows the step counter catches
    /// llvmpipe's silent loop limit).
    pub no_software_cap: bool,
    /// The kernel variant (default `auto`).
    pub kernel: Option<GpuKernel>,
    /// Keep wgpu's runtime checks (index clamps, loop bounds) in the shader; also
    /// `PDESYNC_GPU_RUNTIME_CHECKS=1`. Off by default: the validated shader runs as written.
    pub runtime_checks: bool,
}

/// Instances per chunk: every per-instance buffer within the adapter's binding and buffer
/// limits, the workgroup count within its dispatch limit, a multiple of the instances per
/// workgroup.
pub(crate) fn chunk_capacity(
    layout: &Layout,
    limits: &wgpu::Limits,
    batch: usize,
    max: Option<usize>,
) -> Result<usize> {
    let wg = layout.group_instances() as u64;
    let limit = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    let words = layout.words_per_instance().into_iter().max().unwrap_or(1);
    let per_instance = 4 * words;
    let mut cap = limit / per_instance;
    cap = cap.min(limits.max_compute_workgroups_per_dimension as u64 * wg);
    if let Some(m) = max {
        cap = cap.min(m as u64);
    }
    cap = cap / wg * wg;
    if cap == 0 {
        return Err(Error::Gpu(format!(
            "one instance needs {per_instance} bytes per buffer; {} instances ({} bytes) exceed the adapter's binding limit of {limit} bytes",
            wg,
            per_instance * wg
        )));
    }
    Ok(cap.min((batch as u64).div_ceil(wg) * wg) as usize)
}

/// Runs a batch on the GPU (f32).
pub fn run(
    gpu: &Gpu,
    batch: &Batch,
    options: GpuOptions,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<BatchResult> {
    let start = Instant::now();
    let steps = batch.grid.steps;
    if let Some(why) = batch.cpu_only() {
        return Err(Error::input(why));
    }
    if steps >= u32::MAX as usize {
        return Err(Error::input(format!(
            "{steps} steps are too many for the gpu backend"
        )));
    }
    // the host's share (the state lives on the device, checked against its limits below)
    batch.footprint(crate::Precision::F32, 1, 0).check(
        "this batch",
        "--grid or the instances per run (--batch, a sweep's chunk)",
    )?;
    let mut plan = Plan::new(batch);
    plan.layout = kernel::resolve(
        options.kernel.unwrap_or(super::GpuKernel::Auto),
        plan.layout.clone(),
        &gpu.limits,
        gpu.adapter.is_hardware(),
    )?;
    let layout = &plan.layout;
    let b = batch.instances.len();
    let cap = chunk_capacity(layout, &gpu.limits, b, options.max_chunk)?;

    let checked = options.runtime_checks
        || std::env::var("PDESYNC_GPU_RUNTIME_CHECKS").is_ok_and(|v| v == "1");
    let pipes = pipelines(gpu, layout, checked)?;
    let (bgl, init, advance) = (&pipes.bind_layout, &pipes.init, &pipes.advance);

    let shared_data = plan.shared_data();
    let index_data = plan.index_data();
    let traced_fields = batch.trace.fields && batch.trace.every > 0;
    // the compiled shader (cached for the device's life, so its address names it), the
    // capacity and the readback size
    let key = (std::sync::Arc::as_ptr(&pipes) as usize, cap, traced_fields);
    // the previous run's buffers when they fit this one (a sweep's next chunk), else buffers at
    // the chunk capacity, halved on out-of-memory
    let cached = gpu
        .buffers
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
        .filter(|b| b.key == key);
    let bufs = match cached {
        Some(b) => b,
        None => Buffers::allocate(
            gpu,
            layout,
            bgl,
            key,
            cap,
            traced_fields,
            shared_data.len(),
            index_data.len(),
        )?,
    };
    let q = &gpu.queue;
    q.write_buffer(&bufs.shared, 0, bytemuck::cast_slice(&shared_data));
    q.write_buffer(&bufs.index, 0, bytemuck::cast_slice(&index_data));
    // the capacity the buffers were made for (halved on out-of-memory, or a cached set's)
    let cap = bufs.cap;

    let mut run = Runner {
        gpu,
        plan: &plan,
        bufs: &bufs,
        init,
        advance,
        stride: cap,
        table: Vec::new(),
        options,
        bytes: 0,
        node_updates: 0,
        max_rows: 0,
        kernel_s: None,
    };
    let mut metrics = Vec::with_capacity(b);
    let mut traces = Vec::new();
    let chunks = b.div_ceil(cap);
    for c in 0..chunks {
        // polled between chunks: a chunk's dispatches are not interrupted
        crate::batch::cancel::check(batch.cancel.as_ref())?;
        let first = c * cap;
        let count = cap.min(b - first);
        let (m, t) = run.chunk(first, count).map_err(|e| match e {
            Error::Gpu(msg) => Error::Gpu(format!(
                "chunk {} of {chunks} (instances {first}..{}): {msg}",
                c + 1,
                first + count
            )),
            other => other,
        })?;
        metrics.extend(m);
        traces.extend(t);
        if let Some(p) = progress {
            p(count);
        }
    }
    *gpu.last_run.lock().unwrap_or_else(|e| e.into_inner()) = Some(KernelRun {
        kernel: layout.kernel.name(),
        instances_per_workgroup: layout.group_instances(),
        bytes_per_node_update: run.bytes as f64 / run.node_updates.max(1) as f64,
        steps_per_dispatch: run.max_rows,
        largest_buffer_bytes_per_instance: 4 * layout
            .words_per_instance()
            .into_iter()
            .max()
            .unwrap_or(1),
        kernel_s: run.kernel_s,
    });
    drop(run);
    *gpu.buffers.lock().unwrap_or_else(|e| e.into_inner()) = Some(bufs);
    Ok(BatchResult {
        metrics,
        traces,
        precision: Precision::F32,
        lanes: cap,
        isa: "wgsl",
        threads: 1,
        wall_s: start.elapsed().as_secs_f64(),
        backend: "gpu",
        adapter: Some(gpu.adapter.name.clone()),
    })
}
