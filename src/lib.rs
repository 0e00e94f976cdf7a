//! pdesync: batched simulation of the networked reaction-diffusion system of the paper
//! (N agents with Dirichlet boundary disturbances, disturbance observers and a shared reference,
//! coupled over a directed cycle), to study its robust synchronisation statistically.
//!
//! Layout: [`model`] (the system and scenarios), [`signals`] (inputs as data),
//! [`discretisation`] (the scheme), [`backend`] (the CPU and GPU backends), [`ensemble`]
//! (batches), [`metrics`] (what is measured), [`theory`] (the theorems' constants and bounds),
//! [`reports`] (files written), [`sweep`] (Monte Carlo sweeps over a run directory: run,
//! resume, shards, merge), [`cli`] (the command line).

pub mod backend;
pub mod batch;
pub mod cli;
pub mod discretisation;
pub mod error;
pub mod metrics;
pub mod model;
pub mod reports;
pub mod rng;
pub mod signals;
pub mod sweep;
pub mod theory;

pub use backend::simulate;
pub use batch::{Batch, BatchResult, Precision};
pub use discretisation::Grid;
pub use error::{Error, Result};
pub use model::{Amplitudes, Instance, NoiseAmplitudes, PhaseShifts, Scenario, SystemParams};
