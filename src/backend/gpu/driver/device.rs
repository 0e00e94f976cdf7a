//! The compiled step shader and the buffers of a run, both kept on the device for the next run
//! of the same shape (a sweep's chunks): `Gpu::pipelines`, `Gpu::buffers`.

use super::super::context::{Gpu, Pipelines};
use super::super::layout::{Access, BINDINGS, Dims, Layout, StepBuffer};
use super::MAX_STEPS_PER_DISPATCH;
use crate::error::{Error, Result};
use std::time::Instant;

/// Timestamp queries around a dispatch, where the adapter has them.
pub(super) struct Timer {
    pub(super) queries: wgpu::QuerySet,
    pub(super) resolved: wgpu::Buffer,
    pub(super) read: wgpu::Buffer,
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
    pub(super) key: (usize, usize, bool),
    pub(super) cap: usize,
    pub(super) timer: Option<Timer>,
    pub(super) shared: wgpu::Buffer,
    pub(super) index: wgpu::Buffer,
    pub(super) dims: wgpu::Buffer,
    pub(super) table: wgpu::Buffer,
    pub(super) coef: wgpu::Buffer,
    pub(super) dr: wgpu::Buffer,
    pub(super) qh: wgpu::Buffer,
    pub(super) acc: wgpu::Buffer,
    pub(super) state: wgpu::Buffer,
    pub(super) staging: wgpu::Buffer,
    pub(super) bind: wgpu::BindGroup,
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

impl Buffers {
    /// Buffers for chunks of `cap` instances (halved on out-of-memory, down to one workgroup)
    /// and their bind group, built from `BINDINGS`; `key` names what they were made for.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn allocate(
        gpu: &Gpu,
        layout: &Layout,
        bgl: &wgpu::BindGroupLayout,
        key: (usize, usize, bool),
        mut cap: usize,
        traced_fields: bool,
        shared_words: usize,
        index_words: usize,
    ) -> Result<Buffers> {
        let device = &gpu.device;
        loop {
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
            let shared = storage(device, "shared", 4 * shared_words as u64);
            let index = storage(device, "index", 4 * index_words as u64);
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
                    return Ok(Buffers {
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
                    });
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
        }
    }
}

/// The step shader of `layout`, compiled once per device and shape (the generated source is the
/// key: everything in it is fixed before the module is built; the chunk size is a uniform).
pub(super) fn pipelines(
    gpu: &Gpu,
    layout: &Layout,
    checked: bool,
) -> Result<std::sync::Arc<Pipelines>> {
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
        label: Some("shaders/step"),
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
