//! The command line: raw flags are parsed by clap, validated into a [`crate::Batch`], run, and
//! reported. `main` only maps the outcome to an exit code.

mod adapters;
mod bench;
pub mod constants;
mod figures;
pub mod gains;
mod plot;
mod run;
pub mod sweep;

use crate::backend::gpu::GpuKernel;
use crate::backend::{BackendChoice, Engine};
use crate::batch::BatchOptions;
use crate::error::{Error, Result};
use crate::model::GainRange;
use crate::model::{Amplitudes, Instance, NoiseAmplitudes, PhaseShifts, Scenario};
use crate::theory::SigmaGrid;
use crate::theory::check::CheckSpec;
use crate::{Batch, Grid};
use clap::{Args, Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "pdesync",
    version,
    about = "Simulate batches of networked reaction-diffusion agents with disturbance observers",
    args_override_self = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Worker threads for the CPU work of any command (default: every core this process may
    /// use, which honours Slurm's and the container's CPU sets, or RAYON_NUM_THREADS).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Simulate one closed-loop instance (the paper's scenario by default) and write
    /// trace.csv, summary.json and manifest.json.
    Run(run::RunArgs),
    /// Measure throughput on a batch of instances.
    Bench(bench::BenchArgs),
    /// Regenerate the paper's Section 6 figures (PNG, SVG, CSV and an index).
    Figures(figures::FiguresArgs),
    /// Assemble a sharded sweep (every shard must have finished with the same spec).
    Merge(sweep::MergeArgs),
    /// Plot a finished sweep: tracking error against D, empirical vs theorem gain, tightness.
    Plot(plot::PlotArgs),
    /// Monte Carlo sweep over amplitudes, gains and phases from a TOML spec.
    Sweep(sweep::SweepArgs),
    /// List the GPU adapters wgpu sees (name, backend, device type, driver, key limits).
    Adapters(adapters::AdaptersArgs),
    /// Print the constants of Theorems 2-3 (calN, M_i, C_i, C~_i, H~) for given gains.
    Constants(constants::ConstantsArgs),
    /// Exact worst-case ISS gains of the discretised loop (batched impulse responses) against
    /// the theorem constants, with an optional certificate.
    Gains(gains::GainsArgs),
}

/// Where a batch runs: `--backend auto|cpu|gpu` and `--adapter NAME`.
#[derive(Args, Debug, Clone)]
pub struct BackendArgs {
    /// Backend: auto = a hardware GPU for f32 when one is present, else the CPU; gpu = any
    /// adapter, software ones (llvmpipe) included.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// GPU adapter: auto (the card a scheduler gave the process through CUDA_VISIBLE_DEVICES,
    /// SLURM_STEP_GPUS or GPU_DEVICE_ORDINAL, else the best one), an index in `pdesync
    /// adapters`' list, a PCI bus id, a UUID, or a name substring (default WGPU_ADAPTER_NAME,
    /// else auto).
    #[arg(long, value_name = "auto|INDEX|BUS_ID|UUID|NAME")]
    pub adapter: Option<String>,
    /// GPU kernel: onchip = each instance's fields in workgroup memory for a whole dispatch,
    /// global = in storage buffers; auto = onchip on hardware adapters where an instance fits
    /// (docs/gpu.md).
    #[arg(long, value_enum, default_value_t = GpuKernel::Auto)]
    pub gpu_kernel: GpuKernel,
}

impl BackendArgs {
    /// Resolves the backend; prints auto's fallback notice unless `quiet`.
    pub fn engine(&self, precision: crate::Precision, quiet: bool) -> Result<Engine> {
        self.engine_for(precision, quiet, false)
    }

    /// `engine` for batches only the CPU backend may take (`Engine::select_for`).
    pub fn engine_for(
        &self,
        precision: crate::Precision,
        quiet: bool,
        cpu_only: bool,
    ) -> Result<Engine> {
        let adapter = self.adapter.as_deref();
        let (engine, notice) = Engine::select_for(self.backend, adapter, precision, cpu_only)?;
        let engine = engine.with_gpu_kernel(self.gpu_kernel);
        if let Some(n) = notice
            && !quiet
        {
            eprintln!("note: {n}");
        }
        Ok(engine)
    }
}

/// The manifest's record of a backend.
pub fn backend_json(engine: &Engine, requested: BackendChoice) -> serde_json::Value {
    engine.describe(requested)
}

/// The system, its gains and the grid: flags shared by `run`, `bench` and `gains`.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Built-in scenario.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Number of agents N (default: the scenario's; the paper's data repeat cyclically).
    #[arg(long, value_name = "N")]
    pub agents: Option<usize>,
    /// Coupling gains k1,k2,...,kN (default: the scenario's).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub gains: Option<Vec<f64>>,
    /// Diffusion coefficient alpha (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    pub alpha: Option<f64>,
    /// Reaction coefficient lambda (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// Robin coefficient l (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    pub l: Option<f64>,
    /// Grid intervals M (h = 1/M).
    #[arg(long, value_name = "M", default_value_t = 100)]
    pub grid: usize,
    /// Time step.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub dt: f64,
    /// Allow gains outside (0, l), where the theorems do not apply (recorded in the manifest).
    #[arg(long)]
    pub allow_unproven: bool,
}

impl ModelArgs {
    /// The scenario with the flag overrides applied, and validated.
    pub fn scenario(&self) -> Result<Scenario> {
        Scenario::with_overrides(&self.scenario, self.agents, self.alpha, self.lambda, self.l)
    }

    /// The flags' gains, else the scenario's.
    pub fn gains(&self, sc: &Scenario) -> Vec<f64> {
        self.gains.clone().unwrap_or_else(|| sc.gains.clone())
    }
}

/// The system, its inputs and the grid: flags shared by `run` and `bench`, named after the
/// paper's symbols.
#[derive(Args, Debug, Clone)]
#[allow(non_snake_case)]
pub struct SystemArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Amplitude of the reference r.
    #[arg(long = "D0", default_value_t = 1.0, allow_negative_numbers = true)]
    pub D0: f64,
    /// Amplitude of the observable Dirichlet disturbances q_i.
    #[arg(long = "D1", default_value_t = 1.0, allow_negative_numbers = true)]
    pub D1: f64,
    /// Amplitude of the in-domain disturbances f_i.
    #[arg(long = "A", default_value_t = 0.0, allow_negative_numbers = true)]
    pub A: f64,
    /// Amplitude of the Dirichlet implementation disturbances d0_i.
    #[arg(long = "A0", default_value_t = 0.0, allow_negative_numbers = true)]
    pub A0: f64,
    /// Amplitude of the Robin implementation disturbances d1_i.
    #[arg(long = "A1", default_value_t = 0.0, allow_negative_numbers = true)]
    pub A1: f64,
    /// Beyond the paper: amplitude a of a bounded random term in d0_i (values i.i.d. uniform in
    /// [-a, a], see --noise-hold).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        value_name = "a"
    )]
    pub noise_d0: f64,
    /// Amplitude of the random term in d1_i.
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        value_name = "a"
    )]
    pub noise_d1: f64,
    /// Amplitude of the random term in f_i (uniform in x).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        value_name = "a"
    )]
    pub noise_f: f64,
    /// Time each random value is held, a whole number of steps (default: one step).
    #[arg(long, allow_negative_numbers = true, value_name = "T")]
    pub noise_hold: Option<f64>,
    /// Key of the random term's generator (Philox4x32-10), and of `bench`'s --random-phases
    /// and --random-amplitudes draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Points of the even sigma grid in (0, lambda) over which each bound is minimised.
    #[arg(long, default_value_t = SigmaGrid::DEFAULT_POINTS)]
    pub sigma_points: usize,
    /// Explicit sigma values s1,s2,... in (0, lambda) (instead of the even grid).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub sigma: Option<Vec<f64>>,
    /// Absolute tolerance of the theorem check (default 20 h^2 max(1, largest input sup)).
    #[arg(long, allow_negative_numbers = true)]
    pub tol: Option<f64>,
    /// Skip the theorem check.
    #[arg(long)]
    pub no_theorems: bool,
    /// Apply the theorems from step K >= 1 on, with the state at t0 = K dt as initial data
    /// (default: t0 = max(2 dt, 25 h^2 / alpha), see docs/theorems.md).
    #[arg(long, value_name = "K")]
    pub check_from_step: Option<usize>,
}

impl SystemArgs {
    /// The scenario with the flag overrides applied, and validated.
    pub fn scenario(&self) -> Result<Scenario> {
        self.model.scenario()
    }

    pub fn amplitudes(&self) -> Amplitudes {
        Amplitudes {
            D0: self.D0,
            D1: self.D1,
            A: self.A,
            A0: self.A0,
            A1: self.A1,
        }
    }

    pub fn instance(&self, sc: &Scenario) -> Instance {
        Instance {
            gains: self.model.gains(sc),
            amplitudes: self.amplitudes(),
            phases: PhaseShifts::default(),
            noise: NoiseAmplitudes {
                d0: self.noise_d0,
                d1: self.noise_d1,
                f: self.noise_f,
            },
            inputs_scale: 1.0,
        }
    }

    /// A validated batch of `copies` instances of the flags' instance.
    pub fn batch(&self, t_end: f64, t_settle: Option<f64>, copies: usize) -> Result<Batch> {
        let sc = self.scenario()?;
        let m = &self.model;
        let grid = Grid::new(m.grid, m.dt, t_end)?;
        let inst = self.instance(&sc);
        inst.validate(&sc.system, GainRange::allowing_unproven(m.allow_unproven))?;
        if copies == 0 {
            return Err(Error::input("the batch must hold at least one instance"));
        }
        // copies draw independent noise (instance b is generator instance b)
        let mut batch = Batch::with_options(
            sc,
            grid,
            vec![inst; copies],
            BatchOptions {
                t_settle,
                gains: GainRange::allowing_unproven(m.allow_unproven),
            },
        )?
        .with_noise(self.seed, self.noise_hold.unwrap_or(m.dt), 0)?;
        batch.theorems = self.check_spec(batch.scenario.system.lambda)?;
        Ok(batch)
    }

    /// The theorem check the flags ask for.
    pub fn check_spec(&self, lambda: f64) -> Result<Option<CheckSpec>> {
        let spec = CheckSpec::from_options(
            lambda,
            self.sigma.clone(),
            self.sigma_points,
            self.tol,
            self.check_from_step,
        )?;
        Ok((!self.no_theorems).then_some(spec))
    }
}

/// Parses the arguments, runs the command and returns the process exit code: 0 on success,
/// 130 when a sweep was interrupted (SIGINT, SIGTERM), 2 on any other error (printed as one
/// line on stderr).
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = e.print();
                    return 0;
                }
                ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                    let _ = e.print();
                    return 2;
                }
                _ => {
                    let text = e.render().to_string();
                    let first = text.lines().next().unwrap_or("error: invalid arguments");
                    eprintln!("{first} (see --help)");
                    return 2;
                }
            }
        }
    };
    let pool = match worker_pool(cli.threads) {
        Ok(pool) => pool,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let command = cli.command;
    let run = move || match command {
        Command::Run(a) => run::run(&a),
        Command::Bench(a) => bench::bench(&a),
        Command::Adapters(a) => adapters::adapters(&a),
        Command::Constants(a) => constants::constants(&a),
        Command::Gains(a) => gains::gains(&a),
        Command::Sweep(a) => sweep::sweep(&a),
        Command::Figures(a) => figures::figures(&a),
        Command::Plot(a) => plot::plot(&a),
        Command::Merge(a) => sweep::merge(&a),
    };
    let outcome = match &pool {
        Some(pool) => pool.install(run),
        None => run(),
    };
    match outcome {
        Ok(()) => 0,
        // the command printed what was kept (as a shell's 128 + SIGINT)
        Err(Error::Interrupted) => 130,
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

/// `--threads N`: a rayon pool of N workers that the command runs in (a pool of its own, not
/// the global one, so that `main_with_args` can run again in the same process).
fn worker_pool(threads: Option<usize>) -> Result<Option<rayon::ThreadPool>> {
    let Some(t) = threads else { return Ok(None) };
    if t == 0 {
        return Err(Error::input("--threads must be at least 1"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(t)
        .build()
        .map(Some)
        .map_err(|e| Error::input(format!("cannot start {t} worker threads: {e}")))
}
