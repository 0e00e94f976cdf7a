//! pdesync: batched simulation of the networked reaction-diffusion system of the paper
//! (N agents with Dirichlet boundary disturbances, disturbance observers and a shared reference,
//! coupled over a directed cycle), to study its robust synchronisation statistically.
//!
//! Layout, every dependency pointing down: [`rng`] (Philox), `aligned` (cache-line aligned
//! arrays for the CPU kernel and the lane check), [`signals`] (inputs as data),
//! [`model`] (the system and scenarios), [`discretisation`] (the scheme's operators),
//! [`theory`] (the theorems' constants, bounds and check), [`metrics`] (what is measured),
//! [`batch`] (what every backend consumes and returns), [`scheme`] (one readable reference of
//! the scheme: one instance, f64, node by node, what every backend is tested against),
//! [`backend`] (CPU and GPU), [`reports`] (files written),
//! [`sweep`] (Monte Carlo sweeps over a run directory: run, resume, shards, merge), and `cli`
//! (the command line, behind the default cargo feature `cli`; `default-features = false` gives
//! the library without clap and indicatif).

mod aligned;
pub mod backend;
pub mod batch;
pub mod bench;
#[cfg(feature = "cli")]
mod cli;
pub mod discretisation;
pub mod error;
pub mod gains;
pub mod metrics;
pub mod model;
#[cfg(all(feature = "probes", target_arch = "x86_64"))]
pub mod probes;
pub mod reports;
pub mod rng;
pub mod scheme;
pub mod signals;
pub mod sweep;
pub mod theory;

pub use backend::{BackendChoice, Engine, simulate};
pub use batch::{Batch, BatchOptions, BatchResult, Precision};
/// The `pdesync` command line (`src/main.rs` calls only this): parses the arguments, runs the
/// command, returns the exit code (0 success, 130 interrupted, 2 any other error).
#[cfg(feature = "cli")]
pub use cli::main_with_args;
pub use discretisation::Grid;
pub use error::{Error, Result};
pub use model::{
    Amplitudes, GainRange, Instance, NoiseAmplitudes, PhaseShifts, Scenario, SystemParams,
};
