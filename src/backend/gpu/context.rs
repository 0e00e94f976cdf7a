//! Device setup, kept apart from the work: which adapters wgpu sees, which one to use, and the
//! device opened on it with the adapter's real limits. Validation errors and device loss are
//! caught into a slot the driver checks, so a GPU failure is an error, never a panic.

use super::select::{self, Outcome, Request};
use crate::error::{Error, Result};
use serde::Serialize;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// What `pdesync adapters` prints of one adapter.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AdapterSummary {
    /// Position in `pdesync adapters`' list (`--adapter INDEX`).
    pub index: usize,
    pub name: String,
    pub backend: String,
    pub device_type: String,
    /// PCI vendor and device ids (Vulkan's, a superset of PCI's).
    pub vendor: u32,
    pub device_id: u32,
    /// `dddd:bb:dd.f` where the driver reports it (Vulkan's `VK_EXT_pci_bus_info`).
    pub pci_bus_id: Option<String>,
    /// The device UUID (Vulkan's `deviceUUID`; on NVIDIA nvidia-smi's `GPU-…` without the
    /// prefix) where the driver reports one.
    pub uuid: Option<String>,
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
    fn of(index: usize, a: &wgpu::Adapter) -> AdapterSummary {
        let info = a.get_info();
        let lim = a.limits();
        AdapterSummary {
            index,
            name: info.name.clone(),
            backend: format!("{:?}", info.backend).to_lowercase(),
            device_type: device_type_name(info.device_type).to_string(),
            vendor: info.vendor,
            device_id: info.device,
            pci_bus_id: super::select::normalise_bus_id(&info.device_pci_bus_id),
            uuid: device_uuid(a),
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

/// The Vulkan device UUID (`VkPhysicalDeviceIDProperties::deviceUUID`, Vulkan 1.1), which
/// wgpu's `AdapterInfo` does not carry; None on other backends or older drivers.
#[cfg(not(target_arch = "wasm32"))]
fn device_uuid(a: &wgpu::Adapter) -> Option<String> {
    use ash::vk;
    // SAFETY: the handles are only read, while `a` (and so its instance) is alive; the
    // function is core in Vulkan 1.1, checked for both the instance and the device.
    unsafe {
        let hal = a.as_hal::<wgpu::hal::api::Vulkan>()?;
        let shared = hal.shared_instance();
        let raw = shared.raw_instance();
        let pd = hal.raw_physical_device();
        let v11 = vk::make_api_version(0, 1, 1, 0);
        if shared.instance_api_version() < v11
            || raw.get_physical_device_properties(pd).api_version < v11
        {
            return None;
        }
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut id);
        raw.get_physical_device_properties2(pd, &mut props);
        let uuid = id.device_uuid;
        (uuid != [0; 16]).then(|| super::select::format_uuid(&uuid))
    }
}

#[cfg(target_arch = "wasm32")]
fn device_uuid(_: &wgpu::Adapter) -> Option<String> {
    None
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

/// The process's wgpu instance and its adapters, best first, enumerated once: `pdesync
/// adapters`' indices and every selection read the same list.
struct Adapters {
    // kept alive with the adapters it enumerated
    _instance: wgpu::Instance,
    adapters: Vec<wgpu::Adapter>,
    summaries: Vec<AdapterSummary>,
}

fn enumerated() -> &'static Adapters {
    static ALL: OnceLock<Adapters> = OnceLock::new();
    ALL.get_or_init(|| {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        // the GL backend duplicates Vulkan adapters and lacks compute on some drivers
        adapters.retain(|a| a.get_info().backend != wgpu::Backend::Gl);
        // best kind first, then PCI bus order: the same indices on every run of a node
        adapters.sort_by_cached_key(|a| {
            let i = a.get_info();
            (
                rank(i.device_type),
                super::select::normalise_bus_id(&i.device_pci_bus_id),
                i.name,
            )
        });
        let summaries = adapters
            .iter()
            .enumerate()
            .map(|(k, a)| AdapterSummary::of(k, a))
            .collect();
        Adapters {
            _instance: instance,
            adapters,
            summaries,
        }
    })
}

/// Every adapter wgpu sees, best first (the indices `--adapter INDEX` takes).
pub fn adapters() -> Vec<AdapterSummary> {
    enumerated().summaries.clone()
}

/// What `--adapter` asks for (`auto`, an index, a PCI bus id, a UUID, a name), else
/// `WGPU_ADAPTER_NAME` as a name, else `auto`.
pub fn requested(flag: Option<&str>) -> Request {
    Request::from_flag(flag, &|k| std::env::var(k).ok())
}

/// How many devices this process has opened (the manifest's `device_creations`).
pub fn device_creations() -> u64 {
    DEVICE_CREATIONS.load(std::sync::atomic::Ordering::Relaxed)
}

static DEVICE_CREATIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The devices this process opened through [`Gpu::shared`], by adapter index.
fn open_devices() -> &'static Mutex<HashMap<usize, Arc<Gpu>>> {
    static OPEN: OnceLock<Mutex<HashMap<usize, Arc<Gpu>>>> = OnceLock::new();
    OPEN.get_or_init(Default::default)
}

/// What [`Gpu::pick`] found: the adapter's index and how it was chosen (None when none
/// qualifies), and a notice.
type Picked = (Option<(usize, String)>, Option<String>);

/// An open device and what the driver must know of it.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    /// How the adapter was chosen ("best adapter", "--adapter 2", "SLURM_STEP_GPUS=3: …").
    pub selection: String,
    pub limits: wgpu::Limits,
    /// The first uncaptured error or device loss, if any.
    failure: Arc<Mutex<Option<String>>>,
    /// Compiled step shaders by their generated source: a sweep's chunks (one `gpu::run`
    /// each) share one layout, so the shader is compiled once per device and shape.
    pub(crate) pipelines: Mutex<std::collections::HashMap<String, Arc<Pipelines>>>,
    /// How many times a step shader was compiled, and the seconds it took.
    pub(crate) compiles: Mutex<(u64, f64)>,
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
    /// Bytes one instance takes in the largest per-instance buffer (what the adapter's binding
    /// limit divides into the chunk size).
    pub largest_buffer_bytes_per_instance: u64,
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

    /// The device of the adapter `request` names (under `auto`, the scheduler's card or the
    /// best one), opened once per process and shared by every later call, until it fails.
    /// `Ok(None)` when no adapter qualifies (`software`: accept a software adapter under `auto`
    /// when no hardware one is present); the notice says what the user should read.
    pub fn shared(request: &Request, software: bool) -> Result<(Option<Arc<Gpu>>, Option<String>)> {
        let (chosen, notice) = Self::pick(request, software)?;
        let Some((index, selection)) = chosen else {
            return Ok((None, notice));
        };
        let mut open = open_devices().lock().unwrap_or_else(|e| e.into_inner());
        if let Some(g) = open.get(&index)
            && g.failure().is_none()
        {
            return Ok((Some(g.clone()), notice));
        }
        let g = Arc::new(Self::open_index(index, selection)?);
        open.insert(index, g.clone());
        Ok((Some(g), notice))
    }

    /// A new device on the adapter `request` names (not shared: [`Gpu::shared`] reuses one).
    pub fn open(request: &Request, software: bool) -> Result<Option<Gpu>> {
        match Self::pick(request, software)?.0 {
            Some((index, selection)) => Self::open_index(index, selection).map(Some),
            None => Ok(None),
        }
    }

    /// The adapter's index and how it was chosen (None when none qualifies), and a notice.
    fn pick(request: &Request, software: bool) -> Result<Picked> {
        let env = |k: &str| std::env::var(k).ok();
        match select::choose(&enumerated().summaries, request, &env, software)? {
            Outcome::Open(c) => Ok((Some((c.index, c.by)), c.notice)),
            Outcome::None { notice } => Ok((None, notice)),
            Outcome::NotGiven { why } => Err(Error::Gpu(format!(
                "{why}; unset the variable or pass --adapter to choose a card"
            ))),
        }
    }

    fn open_index(index: usize, selection: String) -> Result<Gpu> {
        let chosen = &enumerated().adapters[index];
        let summary = enumerated().summaries[index].clone();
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
        DEVICE_CREATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Ok(Gpu {
            device,
            queue,
            adapter: summary,
            selection,
            limits,
            failure,
            pipelines: Mutex::new(Default::default()),
            compiles: Mutex::new((0, 0.0)),
            last_run: Mutex::new(None),
            buffers: Mutex::new(None),
            buffer_sets: Mutex::new(0),
        })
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
