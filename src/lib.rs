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
//!
//! # A batch
//!
//! A batch is one scenario, one grid and many instances (gains, amplitudes, phases); an
//! [`Engine`] runs it on the CPU or a GPU (built once, reused across calls), and every instance
//! comes back with its sups, its input sups and the check of Theorems 1-4.
//!
//! ```
//! use pdesync::{Amplitudes, Batch, Engine, Grid, Instance, Precision, Scenario};
//!
//! let sc = Scenario::paper(5)?;
//! let instances: Vec<Instance> = [0.0, 2.0, 4.0]
//!     .iter()
//!     .map(|&a| Instance {
//!         gains: sc.gains.clone(),
//!         amplitudes: Amplitudes { A: a, ..Amplitudes::default() },
//!         phases: Default::default(),
//!         noise: Default::default(),
//!         inputs_scale: 1.0,
//!     })
//!     .collect();
//! // M = 40 intervals, dt = 1e-3, T = 0.5
//! let batch = Batch::new(sc, Grid::new(40, 1e-3, 0.5)?, instances)?;
//! let result = Engine::Cpu.simulate(&batch, Precision::F64, None)?;
//! for m in &result.metrics {
//!     let report = m.theorems.as_ref().expect("the check is on by default");
//!     assert!(report.outcomes.iter().all(|o| o.violations == 0));
//!     // sups over [0, T] (from the initial data on) and over [t_settle, T] (default T/2)
//!     println!("sync: sup {:.3}, settled {:.3e}", m.sup.sync, m.settled.sync);
//! }
//! // the in-domain disturbance f raises the settled synchronisation error
//! assert!(result.metrics[2].settled.sync > result.metrics[0].settled.sync);
//!
//! // the same instance through the reference scheme (one instance, f64, node by node)
//! let reference = pdesync::scheme::simulate_instance(&batch, 1)?;
//! assert!((reference.sup.sync - result.metrics[1].sup.sync).abs() < 1e-12);
//! # Ok::<(), pdesync::Error>(())
//! ```
//!
//! # A sweep
//!
//! A sweep draws instances from distributions (the TOML spec of `pdesync sweep`), runs them in
//! checksummed chunks into a directory that can be resumed, sharded and merged, and writes
//! `instances.csv` and `summary.json`.
//!
//! ```
//! use pdesync::sweep::{Sweep, SweepSpec};
//!
//! let spec = SweepSpec::parse(
//!     r#"
//!     scenario = "paper"
//!     instances = 8
//!     seed = 1
//!     grid = 20
//!     dt = 1e-3
//!     t_end = 0.1
//!     backend = "cpu"
//!     [amplitudes]
//!     A = { dist = "uniform", low = 0, high = 4 }
//!     "#,
//!     &[],
//!     "example",
//! )?;
//! let dir = std::env::temp_dir().join(format!("pdesync-doc-sweep-{}", std::process::id()));
//! let _ = std::fs::remove_dir_all(&dir);
//! let outcome = Sweep::new(spec, &dir)?.run(false, &|_event| {})?;
//! let summary = outcome.summary.expect("an unsharded sweep assembles its tables");
//! assert_eq!(summary.instances, 8);
//! assert!(dir.join("instances.csv").exists());
//! # std::fs::remove_dir_all(&dir).ok();
//! # Ok::<(), pdesync::Error>(())
//! ```
//!
//! # The exact gains
//!
//! [`gains::compute`] gives the exact worst-case gains of the sampled closed loop from each
//! disturbance family (impulse responses, f64) and sets them beside the theorems' constants C̃.
//!
//! ```
//! use pdesync::gains::{GainsSpec, compute};
//! use pdesync::{Scenario, SystemParams};
//!
//! let system = SystemParams { n_agents: 5, alpha: 1.0, lambda: 5.0, l: 1.0 };
//! let gains = Scenario::paper(5)?.gains;
//! let report = compute(&GainsSpec::new(system, gains, 20, 1e-2))?;
//! for (i, ratio) in report.tracking.ratio.iter().enumerate() {
//!     println!("agent {}: C~ / exact gain = {ratio:.2}", i + 1);
//!     // Theorem 2's constant bounds the exact gain
//!     assert!(*ratio >= 1.0);
//! }
//! # Ok::<(), pdesync::Error>(())
//! ```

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
