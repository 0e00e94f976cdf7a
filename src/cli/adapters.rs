//! `pdesync adapters`: what wgpu sees, best first (the order `--backend gpu` picks from, and
//! the indices `--adapter INDEX` takes), with each adapter's PCI bus id and UUID.

use crate::backend::gpu;
use crate::error::Result;
use clap::Args;

#[derive(Args, Debug)]
pub struct AdaptersArgs {
    /// Print the list as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn adapters(a: &AdaptersArgs) -> Result<()> {
    let all = gpu::adapters();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&all).unwrap_or_default());
        return Ok(());
    }
    if all.is_empty() {
        println!(
            "no adapter: wgpu finds none (install a Vulkan driver, e.g. Debian's mesa-vulkan-drivers)"
        );
        return Ok(());
    }
    for s in &all {
        println!(
            "{}: {} ({}, {}{})",
            s.index,
            s.name,
            s.backend,
            s.device_type,
            if s.is_hardware() { "" } else { ", software" }
        );
        println!(
            "   PCI bus id {}, UUID {}, vendor {:#06x}, device {:#06x}",
            s.pci_bus_id.as_deref().unwrap_or("not reported"),
            s.uuid.as_deref().unwrap_or("not reported"),
            s.vendor,
            s.device_id
        );
        println!("   driver: {} {}", s.driver, s.driver_info);
        println!(
            "   max storage binding {} MiB, max buffer {} MiB, {} storage buffers per stage, {} workgroups per dimension",
            s.max_storage_buffer_binding_size >> 20,
            s.max_buffer_size >> 20,
            s.max_storage_buffers_per_shader_stage,
            s.max_compute_workgroups_per_dimension
        );
        // the on-chip kernel at the paper's size (N = 5, M = 100): instances per workgroup
        let paper = crate::backend::gpu::layout::Layout::new(5, 100, 2, 64, 49);
        let limits = wgpu::Limits {
            max_compute_workgroup_storage_size: s.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: s.max_compute_invocations_per_workgroup,
            max_compute_workgroup_size_x: s.max_compute_invocations_per_workgroup,
            ..wgpu::Limits::default()
        };
        println!(
            "   workgroup memory {} KiB, {} invocations per workgroup, timestamps {}: the on-chip kernel holds {} at the paper's size",
            s.max_compute_workgroup_storage_size >> 10,
            s.max_compute_invocations_per_workgroup,
            if s.timestamp_query { "yes" } else { "no" },
            match crate::backend::gpu::kernel::onchip_capacity(&paper, &limits) {
                Ok(ipw) => format!("{ipw} instances per workgroup"),
                Err(_) => "no instance".to_string(),
            }
        );
    }
    Ok(())
}
