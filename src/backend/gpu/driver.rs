//! Runs a batch on an open device: buffers and pipelines created once per run and reused by
//! every chunk, the shared factors uploaded once, per-instance coefficients once per chunk,
//! many steps per dispatch (one small table of signal columns per dispatch, no per-step round
//! trip), and one readback path for the summaries (and the requested traces).

use super::context::{Gpu, KernelRun, Pipelines};
use super::kernel::{self, GpuKernel};
use super::layout::{Access, BINDINGS, Dims, Kernel, Layout, StepBuffer};
use super::signals::SignalProgram;
use crate::backend::Precision;
use crate::backend::shared::Shared;
use crate::batch::{Batch, BatchResult};
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, Inputs, InstanceMetrics, Snapshot, Sups, Trace};
use crate::model::GainRange;
use crate::theory::check::{CheckSpec, TheoremCheck, TheoremOutcome};
use crate::theory::{BoundData, Constants, InitialNorms, InputMeasures};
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

/// Timestamp queries around a dispatch, where the adapter has them.
struct Timer {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    read: wgpu::Buffer,
}

impl Timer {
    fn new(gpu: &Gpu) -> Option<Timer> {
        if !gpu
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
        {
            return None;
        }
        let d = &gpu.device;
        let buf = |label, usage| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 16,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(Timer {
            queries: d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("dispatch time"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            }),
            resolved: buf(
                "timestamps",
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            ),
            read: buf(
                "timestamps read",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
        })
    }
}

/// The buffers of a run and their bind group, kept on the device for the next run of the same
/// shader, chunk capacity and readback size (a sweep's chunks): `Gpu::buffers`.
pub(crate) struct Buffers {
    key: (usize, usize, bool),
    cap: usize,
    timer: Option<Timer>,
    shared: wgpu::Buffer,
    index: wgpu::Buffer,
    dims: wgpu::Buffer,
    table: wgpu::Buffer,
    coef: wgpu::Buffer,
    dr: wgpu::Buffer,
    qh: wgpu::Buffer,
    acc: wgpu::Buffer,
    state: wgpu::Buffer,
    staging: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

fn storage(device: &wgpu::Device, label: &str, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

fn bind_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let entries: Vec<wgpu::BindGroupLayoutEntry> = BINDINGS
        .iter()
        .enumerate()
        .map(|(k, b)| {
            entry(
                k as u32,
                match b.access {
                    Access::Uniform => wgpu::BufferBindingType::Uniform,
                    Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                    Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                },
            )
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("pdesync step"),
        entries: &entries,
    })
}

/// Everything uploaded once per run.
struct Plan<'a> {
    batch: &'a Batch,
    sh: Shared<f32>,
    program: SignalProgram,
    layout: Layout,
    spec: Option<&'a CheckSpec>,
    check_from: u32,
    sigma_points: usize,
}

impl<'a> Plan<'a> {
    fn new(batch: &'a Batch) -> Plan<'a> {
        let sh = Shared::<f32>::new(batch);
        let program = SignalProgram::new(&sh, batch);
        let spec = batch.theorems.as_ref();
        let sigma_points = spec.map_or(1, |s| s.sigma.sigma.len());
        let layout = Layout::new(sh.n, sh.m, program.waves(), sigma_points, program.width());
        let check_from = spec.map_or(u32::MAX, |s| {
            s.start_step
                .unwrap_or_else(|| CheckSpec::default_start_step(sh.h, sh.alpha, sh.t0_dt))
                .max(1) as u32
        });
        Plan {
            batch,
            sh,
            program,
            layout,
            spec,
            check_from,
            sigma_points,
        }
    }

    /// The shared buffer (`SharedSlots`): factors, phi/psi, wave profiles, initial data,
    /// 1 / (lambda - sigma_k), each table written at its offset.
    fn shared_data(&self) -> Vec<f32> {
        let sh = &self.sh;
        let (n, m) = (sh.n, sh.m);
        let nodes = m + 1;
        let at = &self.layout.shared;
        let mut v = vec![0.0f32; self.layout.shared_len as usize];
        let mut put = |offset: usize, values: &[f32]| {
            v[offset..offset + values.len()].copy_from_slice(values);
        };
        for (offset, f) in [
            (at.sh_dr_m, &sh.dr_m),
            (at.sh_dr_p, &sh.dr_p),
            (at.sh_dr_s, &sh.dr_s),
            (at.sh_nr_m, &sh.nr_m),
            (at.sh_nr_p, &sh.nr_p),
            (at.sh_nr_s, &sh.nr_s),
            (at.sh_phi, &sh.phi),
            (at.sh_psi, &sh.psi),
        ] {
            put(offset, f);
        }
        for (w, wave) in sh.waves.iter().enumerate() {
            put(at.sh_sin_kx + w * nodes, &wave.sin_kx);
            put(at.sh_cos_kx + w * nodes, &wave.cos_kx);
        }
        // node-major: u_ref, u_1..u_N, w_1..w_N at each node, then qh_1..qh_N at each node
        let row = 2 * n + 1;
        for j in 0..=m {
            let mut init = Vec::with_capacity(row);
            init.push(sh.init_uref[j] as f32);
            init.extend((0..n).map(|i| sh.init_u[i][j] as f32));
            init.extend((0..n).map(|i| sh.init_w[i][j] as f32));
            put(at.sh_init + j * row, &init);
            let qh: Vec<f32> = (0..n).map(|i| sh.init_qh[i][j] as f32).collect();
            put(at.sh_init + nodes * row + j * n, &qh);
        }
        if let Some(s) = self.spec {
            let gaps: Vec<f32> = s.sigma.inv_gap.iter().map(|&g| g as f32).collect();
            put(at.sh_inv_gap, &gaps);
        }
        v
    }

    fn index_data(&self) -> Vec<u32> {
        let mut v = Vec::new();
        for &(s, l) in &self.program.ranges {
            v.extend([s, l]);
        }
        for &(s, e) in &self.program.wave_range {
            v.extend([s, e]);
        }
        v
    }

    /// The theorem constants of one instance (None where the check does not apply).
    fn constants(&self, b: usize) -> Option<Constants> {
        self.spec?;
        Constants::new(
            &self.batch.instances[b].gains,
            self.sh.l,
            GainRange::Unproven,
        )
        .ok()
    }

    /// Coefficient columns of instances first..first+count, interleaved with `stride`.
    fn coefficients(
        &self,
        first: usize,
        count: usize,
        stride: usize,
        constants: &[Option<Constants>],
    ) -> Vec<f32> {
        use rayon::prelude::*;
        let l = &self.layout;
        let n = self.sh.n;
        let cols = l.coef_cols as usize;
        let c = &l.coef;
        let (cg, cct, cpa, cpb, cnp, cc, cn) = (
            c.c_gain,
            c.c_c_tilde,
            c.c_pair_a,
            c.c_pair_b,
            c.c_pairs,
            c.c_check,
            c.c_noise,
        );
        // each instance's columns, in parallel (lane-major), then interleaved column by column
        let mut by_lane = vec![0.0f32; cols * count];
        by_lane
            .par_chunks_mut(cols.max(1))
            .enumerate()
            .for_each(|(lane, row)| {
                let inst = &self.batch.instances[first + lane];
                let mut c = Vec::new();
                self.program.coefficients(inst, &mut c);
                for (k, &x) in c.iter().enumerate() {
                    row[k] = x as f32;
                }
                for i in 0..n {
                    row[cg + i] = inst.gains[i] as f32;
                }
                let z = &inst.noise;
                for (c, a) in [z.d0, z.d1, z.f].into_iter().enumerate() {
                    row[cn + c] = a as f32;
                }
                if let Some(k) = &constants[lane] {
                    for i in 0..n {
                        row[cct + i] = k.c_tilde[i] as f32;
                    }
                    // Theorem 3's pairs (C~_j, H~_ij C~_i) that no other pair dominates, as the
                    // CPU keeps them (rounding to f32 is monotone, so the max over these is the
                    // max over all N(N - 1) pairs in f32 too); the shader loops over C_PAIRS
                    let pairs = crate::theory::check::dominant_pairs(k);
                    for (p, (ca, cb)) in pairs.iter().enumerate() {
                        row[cpa + p] = *ca as f32;
                        row[cpb + p] = *cb as f32;
                    }
                    row[cnp] = pairs.len() as f32;
                    row[cc] = 1.0;
                }
            });
        let mut out = vec![0.0f32; cols * stride];
        out.par_chunks_mut(stride.max(1))
            .enumerate()
            .for_each(|(col, column)| {
                for (lane, v) in column[..count].iter_mut().enumerate() {
                    *v = by_lane[lane * cols + col];
                }
            });
        out
    }

    /// Table rows of steps first..first+rows: the signal columns, then exp(-sigma_k (t - t0)).
    fn table(&self, first: usize, rows: usize, out: &mut Vec<f32>) {
        let width = self.layout.row_width() as usize;
        let k = self.program.width();
        out.clear();
        out.resize(rows * width, 0.0);
        let mut row = vec![0.0; k];
        let dt = self.sh.t0_dt;
        let t0 = self.check_from as f64 * dt;
        for r in 0..rows {
            let t = (first + r) as f64 * dt;
            self.program.row(first + r, t, &mut row);
            let o = &mut out[r * width..(r + 1) * width];
            for (a, &b) in o.iter_mut().zip(&row) {
                *a = b as f32;
            }
            if let Some(s) = self.spec {
                for (a, &sigma) in o[k..].iter_mut().zip(&s.sigma.sigma) {
                    *a = (-sigma * (t - t0)).exp() as f32;
                }
            }
        }
    }

    fn dims(&self, stride: usize, first: usize, count: usize) -> Dims {
        let sh = &self.sh;
        let b = self.batch;
        let f_terms = !sh.waves.is_empty() || sh.f_time.iter().any(|s| !s.terms.is_empty());
        let in_chunk = || b.instances[first..first + count].iter();
        let has_f = (f_terms && in_chunk().any(|i| i.amplitudes.A != 0.0))
            || in_chunk().any(|i| i.noise.f != 0.0)
            || b.inputs.as_ref().is_some_and(|t| t.has_f());
        let has_noise = in_chunk().any(|i| !i.noise.is_zero());
        let first_id = b.first_id + first as u64;
        Dims {
            stride: stride as u32,
            count: count as u32,
            first_step: 0,
            steps: 0,
            settle_step: b.settle_step.min(u32::MAX as usize) as u32,
            check_from: self.check_from,
            has_f: has_f as u32,
            row_width: self.layout.row_width(),
            dt: sh.dt,
            two_rh: sh.two_rh,
            inv_2h: sh.inv_2h,
            tol: self.spec.and_then(|s| s.tol).map_or(-1.0, |t| t as f32),
            tol_h2: (CheckSpec::DEFAULT_TOL_H2 * sh.h * sh.h) as f32,
            bound_scale: self.spec.map_or(1.0, |s| s.bound_scale as f32),
            inv_l: (1.0 / sh.l) as f32,
            // the grid's first point, as the CPU check (`TheoremCheck::new`)
            sigma_start: 0,
            noise_key_lo: b.noise.seed as u32,
            noise_key_hi: (b.noise.seed >> 32) as u32,
            noise_hold: b.noise.hold_steps.max(1),
            has_noise: has_noise as u32,
            first_id_lo: first_id as u32,
            first_id_hi: (first_id >> 32) as u32,
            bounds_step: u32::MAX,
            pad0: 0,
        }
    }
}

/// The step shader of `layout`, compiled once per device and shape (the generated source is the
/// key: everything in it is fixed before the module is built; the chunk size is a uniform).
fn pipelines(gpu: &Gpu, layout: &Layout, checked: bool) -> Result<std::sync::Arc<Pipelines>> {
    let source = layout.shader_source();
    let key = format!("// runtime checks: {checked}\n{source}");
    let mut cache = gpu.pipelines.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = cache.get(&key) {
        return Ok(p.clone());
    }
    let started = Instant::now();
    let device = &gpu.device;
    let shader_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let desc = wgpu::ShaderModuleDescriptor {
        label: Some("step.wgsl"),
        source: wgpu::ShaderSource::Wgsl(source.as_str().into()),
    };
    let module = if checked {
        device.create_shader_module(desc)
    } else {
        // SAFETY: wgpu's runtime checks clamp buffer indices and bound every loop. The shader's
        // indices stay in range by construction (lane < count <= stride, every buffer sized for
        // the stride, table rows and coefficient ranges written by the host from the same
        // layout), its loops are bounded (the descent strictly decreases its bound on a finite
        // grid), and naga validates the module first. tests/gpu.rs runs both builds and
        // requires the same bits; measured on llvmpipe: +18 % kernel-only (docs/gpu.md).
        unsafe { device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
    };
    let bind_layout = bind_layout(device);
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("pdesync step"),
        bind_group_layouts: &[Some(&bind_layout)],
        immediate_size: 0,
    });
    let pipeline = |entry: &str| {
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&pl),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    };
    let init = pipeline("init");
    let advance = pipeline("advance");
    if let Some(e) = pollster::block_on(shader_scope.pop()) {
        return Err(Error::Gpu(format!("the step shader was refused: {e}")));
    }
    let p = std::sync::Arc::new(Pipelines {
        bind_layout,
        init,
        advance,
    });
    cache.insert(key, p.clone());
    let mut c = gpu.compiles.lock().unwrap_or_else(|e| e.into_inner());
    c.0 += 1;
    c.1 += started.elapsed().as_secs_f64();
    Ok(p)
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
    if let Some(tab) = batch.inputs.as_deref().filter(|t| t.f_node.is_some()) {
        return Err(Error::input(format!(
            "tabulated f per node (f_i_j columns of '{}') runs on the cpu backend only: use --backend cpu",
            tab.origin
        )));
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
    let device = &gpu.device;
    let b = batch.instances.len();
    let mut cap = chunk_capacity(layout, &gpu.limits, b, options.max_chunk)?;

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
        None => loop {
            let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let words = layout.words_per_instance();
            let bytes = |w: u64| 4 * w * cap as u64;
            let row_bytes = 4 * layout.row_width() as u64;
            let dims = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("dims"),
                size: std::mem::size_of::<Dims>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let table = storage(device, "table", row_bytes * MAX_STEPS_PER_DISPATCH as u64);
            let dr = storage(device, "dr", bytes(words[0]));
            let qh = storage(device, "qh", bytes(words[1]));
            let acc = storage(device, "acc", bytes(words[2]));
            let state = storage(device, "state", bytes(words[3]));
            let coef = storage(device, "coef", bytes(words[4]));
            let staging_words = if traced_fields {
                words[..4].iter().copied().max().unwrap_or(1)
            } else {
                words[2].max(words[3])
            };
            let staging = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("staging"),
                size: bytes(staging_words),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let shared = storage(device, "shared", 4 * shared_data.len() as u64);
            let index = storage(device, "index", 4 * index_data.len() as u64);
            let oom = pollster::block_on(scope.pop());
            match oom {
                None => {
                    let buffer = |b: StepBuffer| match b {
                        StepBuffer::Dims => &dims,
                        StepBuffer::Shared => &shared,
                        StepBuffer::Table => &table,
                        StepBuffer::Coef => &coef,
                        StepBuffer::Index => &index,
                        StepBuffer::Dr => &dr,
                        StepBuffer::Qh => &qh,
                        StepBuffer::Acc => &acc,
                        StepBuffer::State => &state,
                    };
                    let entries: Vec<wgpu::BindGroupEntry> = BINDINGS
                        .iter()
                        .enumerate()
                        .map(|(k, b)| wgpu::BindGroupEntry {
                            binding: k as u32,
                            resource: buffer(b.buffer).as_entire_binding(),
                        })
                        .collect();
                    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("pdesync step"),
                        layout: bgl,
                        entries: &entries,
                    });
                    *gpu.buffer_sets.lock().unwrap_or_else(|e| e.into_inner()) += 1;
                    break Buffers {
                        timer: Timer::new(gpu),
                        cap,
                        key,
                        shared,
                        index,
                        dims,
                        table,
                        coef,
                        dr,
                        qh,
                        acc,
                        state,
                        staging,
                        bind,
                    };
                }
                Some(e) if cap > layout.group_instances() as usize => {
                    let _ = e;
                    let g = layout.group_instances() as usize;
                    cap = (cap / 2).div_ceil(g) * g;
                }
                Some(e) => {
                    return Err(Error::Gpu(format!(
                        "out of memory for chunks of {cap} instances: {e}"
                    )));
                }
            }
        },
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

struct Runner<'a> {
    gpu: &'a Gpu,
    plan: &'a Plan<'a>,
    bufs: &'a Buffers,
    init: &'a wgpu::ComputePipeline,
    advance: &'a wgpu::ComputePipeline,
    stride: usize,
    table: Vec<f32>,
    options: GpuOptions,
    /// Global traffic of the advance dispatches so far (kernel::dispatch_bytes), the
    /// node-updates they made, the most steps one advanced.
    bytes: u64,
    node_updates: u64,
    max_rows: usize,
    /// Device time of the dispatches, init and advance (timestamp queries; None without them).
    kernel_s: Option<f64>,
}

impl Runner<'_> {
    fn check(&self) -> Result<()> {
        match self.gpu.failure() {
            Some(f) => Err(Error::Gpu(f)),
            None => Ok(()),
        }
    }

    /// Uploads the table and the dims, runs one dispatch of `pipeline`, waits for it; `timed`:
    /// adds the pass's device time to `kernel_s` where the adapter has timestamp queries.
    fn dispatch(
        &mut self,
        pipeline: &wgpu::ComputePipeline,
        dims: Dims,
        rows: usize,
        timed: bool,
    ) -> Result<()> {
        let timer = self.bufs.timer.as_ref().filter(|_| timed);
        let q = &self.gpu.queue;
        self.plan
            .table(dims.first_step as usize, rows.max(1), &mut self.table);
        q.write_buffer(&self.bufs.table, 0, bytemuck::cast_slice(&self.table));
        q.write_buffer(&self.bufs.dims, 0, bytemuck::bytes_of(&dims));
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: timer.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.queries,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.bufs.bind, &[]);
            pass.dispatch_workgroups(
                (dims.count).div_ceil(self.plan.layout.group_instances()),
                1,
                1,
            );
        }
        if let Some(t) = timer {
            enc.resolve_query_set(&t.queries, 0..2, &t.resolved, 0);
            enc.copy_buffer_to_buffer(&t.resolved, 0, &t.read, 0, 16);
        }
        let idx = q.submit([enc.finish()]);
        self.wait(idx)?;
        if let Some(t) = timer {
            let ticks: Vec<u64> = self.map_read(&t.read, 16)?;
            let period = q.get_timestamp_period() as f64;
            let seconds = ticks[1].saturating_sub(ticks[0]) as f64 * period * 1e-9;
            *self.kernel_s.get_or_insert(0.0) += seconds;
        }
        Ok(())
    }

    fn wait(&self, idx: wgpu::SubmissionIndex) -> Result<()> {
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: Some(DISPATCH_TIMEOUT),
            })
            .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
        self.check()
    }

    /// Copies the first `words` words of `src` back to the host.
    fn read<T: bytemuck::Pod>(&self, src: &wgpu::Buffer, words: usize) -> Result<Vec<T>> {
        let bytes = (4 * words) as u64;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_buffer_to_buffer(src, 0, &self.bufs.staging, 0, bytes);
        let idx = self.gpu.queue.submit([enc.finish()]);
        self.wait(idx)?;
        self.map_read(&self.bufs.staging, bytes)
    }

    /// Maps the first `bytes` of a MAP_READ buffer whose copy was submitted, and reads them.
    fn map_read<T: bytemuck::Pod>(&self, buf: &wgpu::Buffer, bytes: u64) -> Result<Vec<T>> {
        let slice = buf.slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(DISPATCH_TIMEOUT),
            })
            .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
        self.check()?;
        match rx.recv_timeout(DISPATCH_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(Error::Gpu(format!("cannot read results back: {e}"))),
            Err(_) => return Err(Error::Gpu("results never came back".into())),
        }
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("cannot read results back: {e}")))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        buf.unmap();
        Ok(out)
    }

    fn chunk(&mut self, first: usize, count: usize) -> Result<(Vec<InstanceMetrics>, Vec<Trace>)> {
        let plan = self.plan;
        let batch = plan.batch;
        let l = &plan.layout;
        let stride = self.stride;
        let q = &self.gpu.queue;
        // the theorem constants of every instance, once, in parallel: the coefficients' C~_i
        // and pair terms, and the decoding of the check's report
        use rayon::prelude::*;
        let constants: Vec<Option<Constants>> = (0..count)
            .into_par_iter()
            .map(|lane| plan.constants(first + lane))
            .collect();
        q.write_buffer(
            &self.bufs.coef,
            0,
            bytemuck::cast_slice(&plan.coefficients(first, count, stride, &constants)),
        );
        let base = plan.dims(stride, first, count);
        let acc_words = l.acc_words as usize * stride;
        let state_words = l.state_slots as usize * stride;
        let tr = &batch.trace;
        let traced: Vec<usize> = tr
            .instances
            .iter()
            .filter(|&&i| tr.every > 0 && i >= first && i < first + count)
            .map(|&i| i - first)
            .collect();
        let mut traces: Vec<Trace> = traced
            .iter()
            .map(|&lane| Trace {
                instance: first + lane,
                ..Trace::default()
            })
            .collect();
        // the traced instances whose check runs: their samples carry the bounds (as the CPU's)
        let with_bounds: Vec<bool> = traced
            .iter()
            .map(|&lane| constants[lane].is_some())
            .collect();
        self.dispatch(self.init, base, 1, true)?;
        if !traced.is_empty() {
            self.sample(&traced, &with_bounds, &mut traces, 0)?;
        }

        let steps = batch.grid.steps;
        let m = l.m as u64;
        let per_step = count as u64 * (3 * l.n as u64 + 1) * m;
        let target: u64 = if self.gpu.adapter.is_hardware() {
            2_000_000_000
        } else {
            200_000_000
        };
        let mut seg = (target / per_step.max(1)).clamp(1, MAX_STEPS_PER_DISPATCH as u64) as usize;
        if l.kernel == Kernel::OnChip && self.gpu.adapter.is_hardware() {
            // the on-chip variant moves the state through global memory once per dispatch:
            // enough steps to amortise it (under 2 B per node-update from 16 steps)
            seg = seg.max(ONCHIP_MIN_STEPS);
        }
        if !self.gpu.adapter.is_hardware() && !self.options.no_software_cap {
            // software adapters: keep an invocation under llvmpipe's 65535 loop iterations
            seg = seg.min((SOFTWARE_LOOP_BUDGET / l.loop_iterations_per_step()).max(1) as usize);
        }
        if let Some(s) = self.options.steps_per_dispatch {
            seg = seg.min(s.max(1));
        }
        let mut step = 1;
        while step <= steps {
            let mut rows = seg.min(steps + 1 - step);
            if !traced.is_empty() {
                // end the dispatch at the next sampled step
                let next = step.next_multiple_of(tr.every);
                rows = rows.min(next + 1 - step);
            }
            let last = step + rows - 1;
            let sampled = !traced.is_empty() && last.is_multiple_of(tr.every);
            let dims = Dims {
                first_step: step as u32,
                steps: rows as u32,
                // the bounds of a sampled step, which ends the dispatch
                bounds_step: if sampled { last as u32 } else { u32::MAX },
                ..base
            };
            self.dispatch(self.advance, dims, rows, true)?;
            self.bytes += kernel::dispatch_bytes(l, rows as u64) * count as u64;
            self.node_updates += per_step * rows as u64;
            self.max_rows = self.max_rows.max(rows);
            step += rows;
            if sampled {
                self.sample(&traced, &with_bounds, &mut traces, last)?;
            }
        }
        let acc: Vec<f32> = self.read(&self.bufs.acc, acc_words)?;
        let state: Vec<u32> = self.read(&self.bufs.state, state_words)?;
        let bad = l.state.bad_step;
        if let Some(lane) = (0..count).find(|&lane| state[bad * stride + lane] != 0) {
            let step = state[bad * stride + lane] as usize;
            return Err(Error::NonFinite {
                instance: first + lane,
                t: step as f64 * plan.sh.t0_dt,
                step,
            });
        }
        let init_done = l.state.init_done;
        if let Some(lane) = (0..count).find(|&lane| state[init_done * stride + lane] != 1) {
            return Err(Error::Gpu(format!(
                "instance {}: the adapter did not finish the initial dispatch and reported no \
                 error (a driver limit on shader run time or loop iterations; try a coarser grid)",
                first + lane
            )));
        }
        let done = l.state.steps_done;
        if let Some(lane) = (0..count).find(|&lane| state[done * stride + lane] as usize != steps) {
            return Err(Error::Gpu(format!(
                "instance {}: the adapter ran {} of {steps} steps and stopped without an error \
                 (a driver limit on shader run time or loop iterations); \
                 try fewer steps per dispatch",
                first + lane,
                state[done * stride + lane]
            )));
        }
        let view = AccView {
            acc: &acc,
            state: &state,
            layout: l,
            stride,
            n: plan.sh.n,
        };
        let t_end = steps as f64 * plan.sh.t0_dt;
        // decoding is per instance (the theorem constants, the check's report): in parallel,
        // off the device's critical path between chunks
        let metrics = constants
            .into_par_iter()
            .enumerate()
            .map(|(lane, k)| view.metrics(plan, lane, k, t_end))
            .collect();
        Ok((metrics, traces))
    }

    /// Appends the traced instances' snapshot (and profiles) at `step`, and where
    /// `with_bounds` their theorem bounds (NaN before the check's first step, as the CPU's).
    fn sample(
        &self,
        traced: &[usize],
        with_bounds: &[bool],
        traces: &mut [Trace],
        step: usize,
    ) -> Result<()> {
        let plan = self.plan;
        let l = &plan.layout;
        let stride = self.stride;
        let acc: Vec<f32> = self.read(&self.bufs.acc, l.acc_words as usize * stride)?;
        let view = AccView {
            acc: &acc,
            state: &[],
            layout: l,
            stride,
            n: plan.sh.n,
        };
        let t = step as f64 * plan.sh.t0_dt;
        for (k, &lane) in traced.iter().enumerate() {
            traces[k].samples.push(view.snapshot(lane, t));
            if with_bounds[k] {
                traces[k].bounds.push(if step as u32 >= plan.check_from {
                    view.bounds(lane)
                } else {
                    crate::theory::check::Bounds::none(plan.sh.n)
                });
            }
        }
        if plan.batch.trace.fields {
            let (n, nodes) = (plan.sh.n, l.nodes() as usize);
            let nf = 2 * n + 1;
            let dr: Vec<f32> = self.read(&self.bufs.dr, nodes * nf * stride)?;
            let qh: Vec<f32> = self.read(&self.bufs.qh, nodes * n * stride)?;
            for (k, &lane) in traced.iter().enumerate() {
                let at = |j: usize, f: usize| dr[(j * nf + f) * stride + lane];
                let mut fields = Vec::with_capacity((3 * n + 1) * nodes);
                fields.extend((0..nodes).map(|j| at(j, 0) as f64));
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| at(j, 1 + i) as f64));
                }
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| (at(j, 1 + i) - at(j, 1 + n + i)) as f64));
                }
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| qh[(j * n + i) * stride + lane] as f64));
                }
                traces[k].fields.push(FieldSample { t, fields });
            }
        }
        Ok(())
    }
}

/// Reads one instance's slots out of the accumulator and state arrays.
struct AccView<'a> {
    acc: &'a [f32],
    state: &'a [u32],
    layout: &'a Layout,
    stride: usize,
    n: usize,
}

impl AccView<'_> {
    fn f(&self, slot: usize, lane: usize) -> f64 {
        self.acc[slot * self.stride + lane] as f64
    }
    fn fv(&self, slot: usize, lane: usize) -> Vec<f64> {
        (0..self.n)
            .map(|i| self.acc[(slot + i) * self.stride + lane] as f64)
            .collect()
    }
    fn u(&self, slot: usize, k: usize, lane: usize) -> u32 {
        self.state[(slot + k) * self.stride + lane]
    }

    /// The bounds the check wrote at `Dims::bounds_step` (the bound slots).
    fn bounds(&self, lane: usize) -> crate::theory::check::Bounds {
        let b = &self.layout.bounds;
        crate::theory::check::Bounds {
            est: self.fv(b.b_est, lane),
            track: self.fv(b.b_track, lane),
            sync: self.f(b.b_sync, lane),
            closed_loop: self.fv(b.b_closed_loop, lane),
            tol: self.f(b.b_tol, lane),
        }
    }

    fn snapshot(&self, lane: usize, t: f64) -> Snapshot {
        let a = &self.layout.acc;
        Snapshot {
            t,
            track: self.fv(a.a_track, lane),
            est: self.fv(a.a_est, lane),
            closed_loop: self.fv(a.a_closed_loop, lane),
            norm_u: self.fv(a.a_norm_u, lane),
            norm_v: self.fv(a.a_norm_v, lane),
            norm_qh: self.fv(a.a_norm_qh, lane),
            norm_uref: self.f(a.a_norm_uref, lane),
            sync: self.f(a.a_sync, lane),
            j: self.f(a.a_j, lane),
            inputs: Inputs {
                r: self.f(a.a_in_r, lane),
                q: self.fv(a.a_in_q, lane),
                f: self.fv(a.a_in_f, lane),
                d0: self.fv(a.a_in_d0, lane),
                d1: self.fv(a.a_in_d1, lane),
            },
        }
    }

    /// The sups over [0, T] (`settled` false) or over [t_settle, T].
    fn sups(&self, settled: bool, lane: usize) -> Sups {
        let a = &self.layout.acc;
        let [track, est, closed_loop, sync, j] = if settled {
            [a.t_track, a.t_est, a.t_closed_loop, a.t_sync, a.t_j]
        } else {
            [a.s_track, a.s_est, a.s_closed_loop, a.s_sync, a.s_j]
        };
        Sups {
            track: self.fv(track, lane),
            est: self.fv(est, lane),
            closed_loop: self.fv(closed_loop, lane),
            sync: self.f(sync, lane),
            j: self.f(j, lane),
        }
    }

    fn inputs(&self, lane: usize) -> Inputs {
        let a = &self.layout.acc;
        Inputs {
            r: self.f(a.i_r, lane),
            q: self.fv(a.i_q, lane),
            f: self.fv(a.i_f, lane),
            d0: self.fv(a.i_d0, lane),
            d1: self.fv(a.i_d1, lane),
        }
    }

    fn measures(&self, lane: usize, i: Inputs) -> InputMeasures {
        let a = &self.layout.acc;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        InputMeasures {
            f_max: max(&i.f),
            d0_max: max(&i.d0),
            d1_max: max(&i.d1),
            f: i.f,
            q: i.q,
            r: i.r,
            f_spread: self.f(a.i_f_spread, lane),
            d0_spread: self.f(a.i_d0_spread, lane),
            d1_spread: self.f(a.i_d1_spread, lane),
        }
    }

    fn initial_norms(&self, lane: usize) -> InitialNorms {
        let a = &self.layout.acc;
        InitialNorms {
            q_tilde: self.fv(a.n_q_tilde, lane),
            track_max: self.f(a.n_track_max, lane),
            q_tilde_max: self.f(a.n_q_tilde_max, lane),
            sync_max: self.f(a.n_sync_max, lane),
            q_tilde_sync_max: self.f(a.n_q_tilde_sync_max, lane),
            u_max: self.f(a.n_u_max, lane),
            uref: self.f(a.n_uref, lane),
            v_max: self.f(a.n_v_max, lane),
            qh_max: self.f(a.n_qh_max, lane),
        }
    }

    fn metrics(
        &self,
        plan: &Plan,
        lane: usize,
        constants: Option<Constants>,
        t_end: f64,
    ) -> InstanceMetrics {
        let settled = self.sups(true, lane);
        let inputs = self.inputs(lane);
        let (a, st) = (&self.layout.acc, &self.layout.state);
        let dt = plan.sh.t0_dt;
        let theorems = constants.map(|constants| {
            let spec = plan.spec.expect("constants exist only with a spec");
            let data = BoundData {
                lambda: plan.sh.lambda,
                l: plan.sh.l,
                constants,
                initial: self.initial_norms(lane),
            };
            let mut check = TheoremCheck::new(data, plan.sh.h, plan.sigma_points);
            for (th, o) in check.outcomes.iter_mut().enumerate() {
                let agent = self.u(st.worst_agent, th, lane) as usize;
                *o = TheoremOutcome {
                    worst_ratio: self.f(a.o_worst + th, lane),
                    worst_t: self.u(st.worst_step, th, lane) as f64 * dt,
                    worst_ratio_with_tol: self.f(a.o_worst_tol + th, lane),
                    worst_t_with_tol: self.u(st.worst_step_tol, th, lane) as f64 * dt,
                    worst_agent: (agent > 0).then_some(agent),
                    violations: self.u(st.violations, th, lane) as u64,
                };
            }
            check.finish(
                spec,
                &settled.est,
                &settled.track,
                settled.sync,
                &settled.closed_loop,
                &self.measures(lane, inputs.clone()),
            )
        });
        InstanceMetrics {
            sup: self.sups(false, lane),
            settled,
            inputs,
            last: self.snapshot(lane, t_end),
            theorems,
        }
    }
}
