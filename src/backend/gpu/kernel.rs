//! Which of the two step kernels runs a batch (`--gpu-kernel auto|global|onchip`, spec key
//! `gpu_kernel`), and what each one costs in global memory traffic.
//!
//! - `global` (`shaders/global.wgsl`): one invocation per instance, the state in storage
//!   buffers; needs nothing beyond the default limits.
//! - `onchip` (`shaders/onchip.wgsl`): one invocation per field and instance, the instance's
//!   fields in workgroup memory for all the steps of a dispatch. Needs
//!   `Layout::onchip_bytes_per_instance` of `max_compute_workgroup_storage_size` per instance
//!   and G = 3N + 1 invocations per instance within `max_compute_invocations_per_workgroup`.
//!
//! `auto` takes `onchip` on hardware adapters when one instance fits, else `global`: on a
//! software adapter (llvmpipe) workgroup memory is ordinary memory and the barriers cost more
//! than they save (docs/benchmarks-log.md has both on llvmpipe).

use super::layout::{Kernel, Layout};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The kernel a command asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum GpuKernel {
    /// `onchip` on hardware adapters where an instance fits the workgroup memory, else `global`.
    #[default]
    Auto,
    /// The state in global memory, one invocation per instance.
    Global,
    /// The state in workgroup memory for a whole dispatch, one invocation per field.
    #[cfg_attr(feature = "cli", value(name = "onchip"))]
    #[serde(rename = "onchip")]
    OnChip,
}

impl GpuKernel {
    pub fn name(self) -> &'static str {
        match self {
            GpuKernel::Auto => "auto",
            GpuKernel::Global => "global",
            GpuKernel::OnChip => "onchip",
        }
    }

    pub fn parse(s: &str) -> Option<GpuKernel> {
        match s {
            "auto" => Some(GpuKernel::Auto),
            "global" => Some(GpuKernel::Global),
            "onchip" => Some(GpuKernel::OnChip),
            _ => None,
        }
    }
}

/// Invocations per on-chip workgroup the instances-per-workgroup choice stays within (unless
/// one instance needs more). Small shapes (N = 2, M = 4) fit ~60 instances, ~1 000 invocations,
/// in the workgroup memory; a workgroup of 1 024 leaves each thread 64 registers on NVIDIA's
/// 64 K-register SMs and the lead phases spill; 256 leave 255. The grouping changes no result
/// (each instance's operations are its own; tests/gpu.rs compares the variants bit for bit).
pub const ONCHIP_MAX_INVOCATIONS: u64 = 256;

/// Instances per workgroup the on-chip variant can hold on an adapter with `limits`, or why
/// none fits.
pub(crate) fn onchip_capacity(
    layout: &Layout,
    limits: &wgpu::Limits,
) -> std::result::Result<u32, String> {
    let per = layout.onchip_bytes_per_instance();
    let by_memory = limits.max_compute_workgroup_storage_size as u64 / per;
    let g = layout.g as u64;
    let allowed = (limits.max_compute_invocations_per_workgroup as u64)
        .min(limits.max_compute_workgroup_size_x as u64);
    // at least one instance where the adapter allows it, else within the register budget
    let by_threads = allowed.min(ONCHIP_MAX_INVOCATIONS.max(g)) / g;
    let ipw = by_memory.min(by_threads);
    if ipw == 0 {
        return Err(if by_memory == 0 {
            format!(
                "one instance needs {per} bytes of workgroup memory, the adapter offers {} \
                 (max_compute_workgroup_storage_size); lower --grid or --agents",
                limits.max_compute_workgroup_storage_size
            )
        } else {
            format!(
                "one instance needs {g} invocations (3N + 1), the adapter allows {} per \
                 workgroup; lower --agents",
                limits
                    .max_compute_invocations_per_workgroup
                    .min(limits.max_compute_workgroup_size_x)
            )
        });
    }
    Ok(ipw as u32)
}

/// The layout of the variant that runs: `requested` resolved on an adapter with `limits`.
pub(crate) fn resolve(
    requested: GpuKernel,
    layout: Layout,
    limits: &wgpu::Limits,
    hardware: bool,
) -> Result<Layout> {
    match requested {
        GpuKernel::Global => Ok(layout),
        GpuKernel::OnChip => match onchip_capacity(&layout, limits) {
            Ok(ipw) => Ok(layout.onchip(ipw)),
            Err(why) => Err(Error::Gpu(format!(
                "--gpu-kernel onchip does not fit this adapter: {why}; or use --gpu-kernel global"
            ))),
        },
        GpuKernel::Auto => match onchip_capacity(&layout, limits) {
            Ok(ipw) if hardware => Ok(layout.onchip(ipw)),
            _ => Ok(layout),
        },
    }
}

/// Global memory traffic of one dispatch of `steps` steps, in bytes per instance: what the
/// variant reads and writes of the per-instance buffers (fields, accumulators, state words,
/// coefficients). The shared factors and the step's table row are the same words for every
/// instance (cache-resident after the first workgroup) and are not counted.
pub(crate) fn dispatch_bytes(layout: &Layout, steps: u64) -> u64 {
    let [dr, qh, acc, state, coef] = layout.words_per_instance();
    let (n, m1) = (layout.n as u64, layout.nodes() as u64);
    let f = layout.fields() as u64;
    match layout.kernel {
        // per step: the forward and backward sweeps read and write every Dirichlet-Robin field
        // and qh_i (4 (F + N) values per node), the combination pass reads u_ref, u_i, w_i, qh_i
        // and writes u_i (F + N + N), the observer reads two w_i; the accumulators are read and
        // written (sups) and the coefficients read (signals, gains, the check's constants)
        Kernel::Global => 4 * steps * (m1 * (4 * (f + n) + f + 2 * n) + 2 * acc + coef),
        // once per dispatch: every field, accumulator and state word in and out, the
        // coefficients in
        Kernel::OnChip => 4 * (2 * (dr + qh + acc + state) + coef),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(storage: u32, invocations: u32) -> wgpu::Limits {
        wgpu::Limits {
            max_compute_workgroup_storage_size: storage,
            max_compute_invocations_per_workgroup: invocations,
            max_compute_workgroup_size_x: invocations,
            ..wgpu::Limits::default()
        }
    }

    #[test]
    fn capacity_follows_the_workgroup_memory_and_the_invocations() {
        // the paper's size: N = 5, M = 100, no waves, 64 sigma points
        let l = Layout::new(5, 100, 0, 64, 21);
        let per = l.onchip_bytes_per_instance();
        assert_eq!(
            per,
            4 * (101 * 11 + 101 * 5 + 21 + 10 + 26 + 32 + 1) as u64,
            "the per-instance words of layout.rs"
        );
        // wgpu's default 16 KiB: two instances; NVIDIA's 48 KiB: seven
        assert_eq!(onchip_capacity(&l, &limits(16384, 256)), Ok(2));
        assert_eq!(onchip_capacity(&l, &limits(49152, 1024)), Ok(7));
        // 16 invocations per instance: 256 allow 16 whatever the memory
        assert_eq!(onchip_capacity(&l, &limits(1 << 30, 256)), Ok(16));
        // issue 33: a small shape that the memory would let fill 1 024 invocations stays
        // within ONCHIP_MAX_INVOCATIONS (N = 2: 7 invocations per instance, 36 instances)
        let small = Layout::new(2, 4, 0, 64, 9);
        let ipw = onchip_capacity(&small, &limits(49152, 1024)).unwrap();
        assert_eq!(ipw as u64, ONCHIP_MAX_INVOCATIONS / 7);
        // one instance needing more than the budget still runs where the adapter allows it
        let big = Layout::new(100, 4, 0, 64, 9);
        assert_eq!(onchip_capacity(&big, &limits(1 << 30, 1024)), Ok(1));
        assert!(
            onchip_capacity(&l, &limits(4096, 256))
                .unwrap_err()
                .contains("workgroup memory")
        );
        let wide = Layout::new(100, 10, 0, 64, 401);
        assert!(
            onchip_capacity(&wide, &limits(1 << 30, 256))
                .unwrap_err()
                .contains("invocations")
        );
    }

    #[test]
    fn auto_takes_onchip_on_hardware_only() {
        let l = Layout::new(5, 100, 0, 64, 21);
        let lim = limits(16384, 256);
        assert_eq!(
            resolve(GpuKernel::Auto, l.clone(), &lim, true)
                .unwrap()
                .kernel,
            Kernel::OnChip
        );
        assert_eq!(
            resolve(GpuKernel::Auto, l.clone(), &lim, false)
                .unwrap()
                .kernel,
            Kernel::Global
        );
        assert_eq!(
            resolve(GpuKernel::OnChip, l.clone(), &lim, false)
                .unwrap()
                .group_instances(),
            2
        );
        let small = limits(1024, 256);
        assert_eq!(
            resolve(GpuKernel::Auto, l.clone(), &small, true)
                .unwrap()
                .kernel,
            Kernel::Global
        );
        assert!(resolve(GpuKernel::OnChip, l, &small, true).is_err());
    }

    #[test]
    fn onchip_moves_under_two_bytes_per_node_update_at_sixteen_steps() {
        let l = Layout::new(5, 100, 0, 64, 21);
        let node_updates = 16 * 16 * 100;
        let global = dispatch_bytes(&l, 16) as f64 / node_updates as f64;
        let onchip = dispatch_bytes(&l.clone().onchip(2), 16) as f64 / node_updates as f64;
        assert!(onchip <= 2.0, "{onchip}");
        assert!(global > 20.0, "{global}");
    }
}
