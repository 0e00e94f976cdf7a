//! GPU backend: `shaders/step/` through wgpu in f32, in two kernel variants (one invocation per
//! instance with the state in storage buffers, or one per field with it on chip; [`kernel`]).
//!
//! - [`context`]: which adapters wgpu sees, and the device opened on the chosen one (once per
//!   process).
//! - [`select`]: which adapter `--adapter` or the scheduler's variables name.
//! - [`kernel`]: the two step kernels (global memory, on chip) and the choice between them.
//! - `layout`: the `#[repr(C)]` uniform and the offsets shared with the shader (crate-private).
//! - [`signals`]: the batch's input signals as per-step columns and per-instance coefficients.
//! - [`driver`]: buffers, chunks, dispatches and the one readback path.
//! - [`philox`]: the generator's WGSL twin run on its own (for known-answer tests).

pub mod context;
pub mod driver;
pub mod kernel;
pub(crate) mod layout;
pub mod philox;
pub mod select;
#[cfg(test)]
mod shader_tests;
pub mod signals;

pub use context::{AdapterSummary, Gpu, KernelRun, adapters, device_creations, requested};
pub use driver::{GpuOptions, run};
pub use kernel::GpuKernel;
