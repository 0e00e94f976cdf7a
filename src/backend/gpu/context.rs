//! Device setup, kept apart from the work: which adapters wgpu sees, which one to use, and the
//! device opened on it with the adapter's real limits. Validation errors and device loss are
//! caught into a slot the driver checks, so a GPU failure is an error, never a panic.

use crate::error::{Error, Result};
use serde::Serialize;
use std::sync::{Arc, Mutex};

/// What `pdesync adapters` prints of one adapter.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
    pub max_storage_buffers_per_shader_stage: u32,
    /// What the on-chip kernel needs (`gpu::kernel::onchip_capacity`): workgroup memory and
    /// invocations per workgroup.
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_invocations_per_workgroup: u32,
    /// Timestamp queries (bench's kernel-only rate from the device's clock).
    pub timestamp_query: bool,
}

impl AdapterSummary {
    fn of(a: &wgpu::Adapter) -> AdapterSummary {
        let info = a.get_info();
        let lim = a.limits();
        AdapterSummary {
            name: info.name,
            backend: format!("{:?}", info.backend).to_lowercase(),
            device_type: device_type_name(info.device_type).to_string(),
            driver: info.driver,
            driver_info: info.driver_info,
            max_storage_buffer_binding_size: lim.max_storage_buffer_binding_size,
            max_buffer_size: lim.max_buffer_size,
            max_compute_workgroups_per_dimension: lim.max_compute_workgroups_per_dimension,
            max_storage_buffers_per_shader_stage: lim.max_storage_buffers_per_shader_stage,
            max_compute_workgroup_storage_size: lim.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: lim.max_compute_invocations_per_workgroup,
            timestamp_query: a.features().contains(wgpu::Features::TIMESTAMP_QUERY),
        }
    }

    /// A real GPU (discrete, integrated or virtual), not a software rasteriser.
    pub fn is_hardware(&self) -> bool {
        matches!(
            self.device_type.as_str(),
            "discrete" | "integrated" | "virtual"
        )
    }
}

fn device_type_name(t: wgpu::DeviceType) -> &'static str {
    match t {
        wgpu::DeviceType::DiscreteGpu => "discrete",
        wgpu::DeviceType::IntegratedGpu => "integrated",
        wgpu::DeviceType::VirtualGpu => "virtual",
        wgpu::DeviceType::Cpu => "cpu",
        wgpu::DeviceType::Other => "other",
    }
}

/// Preference among adapters: discrete, integrated, virtual, other, software.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn enumerate(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    let mut all = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    // the GL backend duplicates Vulkan adapters and lacks compute on some drivers
    all.retain(|a| a.get_info().backend != wgpu::Backend::Gl);
    all.sort_by_key(|a| rank(a.get_info().device_type));
    all
}

/// Every adapter wgpu sees, best first.
pub fn adapters() -> Vec<AdapterSummary> {
    enumerate(&instance())
        .iter()
        .map(AdapterSummary::of)
        .collect()
}

/// The adapter name asked for: `--adapter`, else `WGPU_ADAPTER_NAME`.
pub fn requested_name(flag: Option<&str>) -> Option<String> {
    flag.map(str::to_string)
        .or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok())
        .filter(|s| !s.trim().is_empty())
}

/// An open device and what the driver must know of it.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    pub limits: wgpu::Limits,
    /// The first uncaptured error or device loss, if any.
    failure: Arc<Mutex<Option<String>>>,
    /// Compiled step shaders by their generated source: a sweep's chunks (one `gpu::run`
    /// each) share one layout, so the shader is compiled once per device and shape.
    pub(crate) pipelines: Mutex<std::collections::HashMap<String, Arc<Pipelines>>>,
    /// How many times a step shader was compiled, and the seconds it took.
    pub(crate) compiles: Mutex<(u64, f64)>,
    /// The kernel variant runs use unless `GpuOptions::kernel` says otherwise.
    pub kernel: super::GpuKernel,
    /// What the last run's kernel was and moved.
    pub(crate) last_run: Mutex<Option<KernelRun>>,
    /// The last run's buffers, reused by the next run of the same shape and chunk capacity
    /// (a sweep's chunks), and how many sets were created.
    pub(crate) buffers: Mutex<Option<super::driver::Buffers>>,
    pub(crate) buffer_sets: Mutex<u64>,
}

/// The kernel of a finished run: which variant, its workgroups, its global traffic.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct KernelRun {
    /// `global` or `onchip`.
    pub kernel: &'static str,
    pub instances_per_workgroup: u32,
    /// Bytes of per-instance buffers the advance dispatches read and wrote, per node-update
    /// (`kernel::dispatch_bytes`).
    pub bytes_per_node_update: f64,
    /// The most steps one dispatch advanced.
    pub steps_per_dispatch: usize,
    /// Device time of the run's dispatches (the initial one and the steps') from timestamp
    /// queries (None where the adapter has none).
    pub kernel_s: Option<f64>,
}

/// A compiled step shader: its bind group layout and the two entry points' pipelines.
pub(crate) struct Pipelines {
    pub(crate) bind_layout: wgpu::BindGroupLayout,
    pub(crate) init: wgpu::ComputePipeline,
    pub(crate) advance: wgpu::ComputePipeline,
}

impl Gpu {
    /// How many step shaders this device compiled so far, and the seconds they took.
    pub fn shader_compiles(&self) -> (u64, f64) {
        *self.compiles.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// How many sets of run buffers this device allocated so far (a sweep's chunks share one).
    pub fn buffer_sets(&self) -> u64 {
        *self.buffer_sets.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The kernel of the last finished run on this device.
    pub fn last_run(&self) -> Option<KernelRun> {
        self.last_run
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Opens the best adapter, or the first whose name contains `name` (case-insensitive).
    /// `None` when no adapter is present (or none matches); `software` = accept adapters such
    /// as llvmpipe when no hardware one is present.
    pub fn open(name: Option<&str>, software: bool) -> Result<Option<Gpu>> {
        let inst = instance();
        let all = enumerate(&inst);
        let chosen = match name {
            Some(want) => {
                let w = want.to_lowercase();
                match all
                    .iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&w))
                {
                    Some(a) => a,
                    None => {
                        let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
                        return Err(Error::Gpu(format!(
                            "no adapter matches '{want}' (found: {})",
                            if names.is_empty() {
                                "none".to_string()
                            } else {
                                names.join(", ")
                            }
                        )));
                    }
                }
            }
            None => match all.first() {
                Some(a) if software || AdapterSummary::of(a).is_hardware() => a,
                _ => return Ok(None),
            },
        };
        let summary = AdapterSummary::of(chosen);
        let limits = chosen.limits();
        let desc = wgpu::DeviceDescriptor {
            label: Some("pdesync"),
            // device time of each dispatch where the adapter can tell it (bench's kernel rate)
            required_features: chosen.features() & wgpu::Features::TIMESTAMP_QUERY,
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(chosen.request_device(&desc))
            .map_err(|e| Error::Gpu(format!("cannot open '{}': {e}", summary.name)))?;
        let failure = Arc::new(Mutex::new(None));
        let slot = failure.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut f = slot.lock().unwrap_or_else(|p| p.into_inner());
            f.get_or_insert_with(|| one_line(&e.to_string()));
        }));
        let slot = failure.clone();
        device.set_device_lost_callback(move |reason, msg| {
            let mut f = slot.lock().unwrap_or_else(|p| p.into_inner());
            f.get_or_insert_with(|| format!("device lost ({reason:?}): {}", one_line(&msg)));
        });
        Ok(Some(Gpu {
            device,
            queue,
            adapter: summary,
            limits,
            failure,
            pipelines: Mutex::new(Default::default()),
            compiles: Mutex::new((0, 0.0)),
            kernel: super::GpuKernel::Auto,
            last_run: Mutex::new(None),
            buffers: Mutex::new(None),
            buffer_sets: Mutex::new(0),
        }))
    }

    /// The first failure since the device was opened, if any.
    pub fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// wgpu's messages span lines; errors here are one line.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
