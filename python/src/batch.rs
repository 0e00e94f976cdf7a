//! `simulate_batch` (a batch of instances, one row of the sweep table each, in memory) and
//! `run` (one traced instance: trace, summary, manifest, and the files of `pdesync run`).

use crate::detach;
use crate::errors::{input, to_py};
use numpy::{PyArray2, PyReadonlyArray2};
use pdesync::BatchOptions;
use pdesync::GainRange;
use pdesync::backend::gpu::GpuKernel;
use pdesync::backend::{BackendChoice, Engine};
use pdesync::batch::Cancel;
use pdesync::model::{Amplitudes, Instance, NoiseAmplitudes, PhaseShifts, Scenario};
use pdesync::reports::run_dir::{RunRecord, RunSettings};
use pdesync::reports::{sweep_table, trace_table};
use pdesync::signals::table::InputTable;
use pdesync::theory::check::CheckSpec;
use pdesync::{Batch, Grid, Precision};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::time::Instant;

/// The model and scheme keywords shared by `simulate_batch`, `run` and `bench` (named as the
/// CLI's flags; `lam` for lambda).
#[derive(Clone, Debug)]
pub struct Model {
    pub scenario: String,
    pub agents: Option<usize>,
    pub alpha: Option<f64>,
    pub lam: Option<f64>,
    pub l: Option<f64>,
    pub grid: usize,
    pub dt: f64,
    pub t_end: f64,
    pub t_settle: Option<f64>,
    pub allow_unproven: bool,
}

impl Model {
    pub fn scenario(&self) -> pdesync::Result<Scenario> {
        Scenario::with_overrides(&self.scenario, self.agents, self.alpha, self.lam, self.l)
    }
}

/// The theorem check's keywords.
#[derive(Clone, Debug)]
pub struct Check {
    pub theorems: bool,
    pub sigma_points: usize,
    pub sigma: Option<Vec<f64>>,
    pub tol: Option<f64>,
    pub check_from_step: Option<usize>,
}

impl Check {
    fn spec(&self, lambda: f64) -> pdesync::Result<Option<CheckSpec>> {
        let spec = CheckSpec::from_options(
            lambda,
            self.sigma.clone(),
            self.sigma_points,
            self.tol,
            self.check_from_step,
        )?;
        Ok(self.theorems.then_some(spec))
    }
}

/// Where a batch runs.
#[derive(Clone, Debug)]
pub struct Backend {
    pub precision: Precision,
    pub choice: BackendChoice,
    pub adapter: Option<String>,
    pub gpu_kernel: GpuKernel,
}

impl Backend {
    pub fn parse(
        precision: &str,
        backend: &str,
        adapter: Option<String>,
        gpu_kernel: &str,
    ) -> PyResult<Backend> {
        let precision = match precision {
            "f32" => Precision::F32,
            "f64" => Precision::F64,
            other => {
                return Err(input(format!(
                    "precision must be 'f32' or 'f64', got '{other}'"
                )));
            }
        };
        let choice = BackendChoice::parse(backend).ok_or_else(|| {
            input(format!(
                "backend must be 'auto', 'cpu' or 'gpu', got '{backend}'"
            ))
        })?;
        let gpu_kernel = GpuKernel::parse(gpu_kernel).ok_or_else(|| {
            input(format!(
                "gpu_kernel must be 'auto', 'global' or 'onchip', got '{gpu_kernel}'"
            ))
        })?;
        Ok(Backend {
            precision,
            choice,
            adapter,
            gpu_kernel,
        })
    }

    /// The engine, and auto's fallback notice; a batch only the CPU takes (tabulated f per
    /// node, `Batch::cpu_only`) runs on the CPU under auto.
    pub fn engine(&self, batch: &Batch) -> pdesync::Result<(Engine, Option<String>)> {
        let cpu_only = batch.cpu_only().is_some();
        let (engine, notice) = Engine::select_for(
            self.choice,
            self.adapter.as_deref(),
            self.precision,
            cpu_only,
        )?;
        Ok((engine.with_gpu_kernel(self.gpu_kernel), notice))
    }
}

/// The noise's key and hold time.
#[derive(Clone, Copy, Debug)]
pub struct Noise {
    pub seed: u64,
    pub hold: Option<f64>,
}

fn batch_of(
    model: &Model,
    check: &Check,
    noise: Noise,
    instances: Vec<Instance>,
) -> pdesync::Result<Batch> {
    let sc = model.scenario()?;
    let grid = Grid::new(model.grid, model.dt, model.t_end)?;
    let lambda = sc.system.lambda;
    let mut batch = Batch::with_options(
        sc,
        grid,
        instances,
        BatchOptions {
            t_settle: model.t_settle,
            gains: GainRange::allowing_unproven(model.allow_unproven),
        },
    )?
    .with_noise(noise.seed, noise.hold.unwrap_or(model.dt), 0)?;
    batch.theorems = check.spec(lambda)?;
    Ok(batch)
}

/// The k rows of a (k, B) array, its shape checked.
fn rows(a: &PyReadonlyArray2<'_, f64>, k: usize, b: usize, what: &str) -> PyResult<Vec<Vec<f64>>> {
    let v = a.as_array();
    if v.shape() != [k, b] {
        return Err(input(format!(
            "{what} must have shape ({k}, {b}), got {:?}",
            v.shape()
        )));
    }
    Ok((0..k).map(|i| v.row(i).to_vec()).collect())
}

/// The amplitudes [D0, D1, A, A0, A1] as the Python layer passes them.
pub fn amplitudes_of(a: [f64; 5]) -> Amplitudes {
    Amplitudes {
        D0: a[0],
        D1: a[1],
        A: a[2],
        A0: a[3],
        A1: a[4],
    }
}

/// The random term's amplitudes [d0, d1, f].
pub fn noise_of(n: [f64; 3]) -> NoiseAmplitudes {
    NoiseAmplitudes {
        d0: n[0],
        d1: n[1],
        f: n[2],
    }
}

/// The info dict of a batch result.
fn info<'py>(
    py: Python<'py>,
    res: &pdesync::BatchResult,
    notice: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("backend", res.backend)?;
    d.set_item("adapter", res.adapter.clone())?;
    d.set_item("precision", res.precision.name())?;
    d.set_item("isa", res.isa)?;
    d.set_item("lanes", res.lanes)?;
    d.set_item("threads", res.threads)?;
    d.set_item("wall_s", res.wall_s)?;
    d.set_item("notice", notice)?;
    Ok(d)
}

/// The table's column names, its (columns, B) values and the info dict.
type BatchTable<'py> = (Vec<String>, Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>);

/// `simulate_batch`: the sweep table's columns, its values as a (columns, B) array (each
/// column contiguous), and where it ran.
#[pyfunction]
#[pyo3(signature = (gains, amplitudes, phases, noise, model, check, backend, seed, noise_hold, threads))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_batch<'py>(
    py: Python<'py>,
    gains: PyReadonlyArray2<'py, f64>,
    amplitudes: PyReadonlyArray2<'py, f64>,
    phases: PyReadonlyArray2<'py, f64>,
    noise: PyReadonlyArray2<'py, f64>,
    model: &Bound<'py, PyDict>,
    check: &Bound<'py, PyDict>,
    backend: &Bound<'py, PyDict>,
    seed: u64,
    noise_hold: Option<f64>,
    threads: Option<usize>,
) -> PyResult<BatchTable<'py>> {
    let g = gains.as_array();
    let (b, n) = (g.shape()[0], g.shape()[1]);
    if b == 0 {
        return Err(input("gains must hold at least one row (one instance)"));
    }
    let mut model = model_of(model)?;
    match model.agents {
        Some(a) if a != n => {
            return Err(input(format!(
                "agents = {a} but gains has {n} columns (one per agent)"
            )));
        }
        _ => model.agents = Some(n),
    }
    let check = check_of(check)?;
    let be = backend_of(backend)?;
    let amps = rows(&amplitudes, 5, b, "amplitudes")?;
    let ph = rows(&phases, 5, b, "phases")?;
    let nz = rows(&noise, 3, b, "noise")?;
    let instances: Vec<Instance> = (0..b)
        .map(|k| Instance {
            gains: g.row(k).to_vec(),
            amplitudes: Amplitudes {
                D0: amps[0][k],
                D1: amps[1][k],
                A: amps[2][k],
                A0: amps[3][k],
                A1: amps[4][k],
            },
            phases: PhaseShifts {
                r: ph[0][k],
                q: ph[1][k],
                f: ph[2][k],
                d0: ph[3][k],
                d1: ph[4][k],
            },
            noise: NoiseAmplitudes {
                d0: nz[0][k],
                d1: nz[1][k],
                f: nz[2][k],
            },
            inputs_scale: 1.0,
        })
        .collect();
    let noise_key = Noise {
        seed,
        hold: noise_hold,
    };
    let cancel = Cancel::new();
    let (columns, table, res, notice) = detach::run(
        py,
        threads,
        &cancel,
        |_| Ok(()),
        || {
            let batch = batch_of(&model, &check, noise_key, instances)?.with_cancel(cancel.clone());
            let (engine, notice) = be.engine(&batch)?;
            let res = engine.simulate(&batch, be.precision, None)?;
            let sys = &batch.scenario.system;
            let columns = sweep_table::columns(n, false);
            // column-major: column j of the table is row j here, contiguous for NumPy views
            let mut table = vec![0.0; columns.len() * b];
            for (k, (m, inst)) in res.metrics.iter().zip(&batch.instances).enumerate() {
                let row = sweep_table::row(k as u64, inst, m, sys.lambda, sys.l, false);
                for (j, v) in row.into_iter().enumerate() {
                    table[j * b + k] = v;
                }
            }
            Ok((columns, table, res, notice))
        },
    )?;
    let array = numpy::ndarray::Array2::from_shape_vec((columns.len(), b), table)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let info = info(py, &res, notice)?;
    Ok((columns, PyArray2::from_owned_array(py, array), info))
}

/// The outcome of `run`: the record of `pdesync run`'s files, and the trace as numbers.
#[pyclass(module = "pdesync._core", frozen)]
pub struct RunResult {
    record: RunRecord,
    columns: Vec<String>,
    rows: Vec<Vec<f64>>,
}

#[pymethods]
impl RunResult {
    /// trace.csv's column names.
    #[getter]
    fn trace_columns(&self) -> Vec<String> {
        self.columns.clone()
    }

    /// The trace as a (samples, columns) array (NaN where a bound does not exist yet).
    fn trace_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray2::from_vec2(py, &self.rows).map_err(|e| input(e.to_string()))
    }

    /// summary.json as JSON text.
    #[getter]
    fn summary_json(&self) -> String {
        self.record.summary.to_string()
    }

    /// manifest.json as JSON text.
    #[getter]
    fn manifest_json(&self) -> String {
        self.record.manifest.to_string()
    }

    /// trace.csv's bytes.
    #[getter]
    fn trace_csv<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.record.trace_csv)
    }

    /// Writes what `pdesync run --out DIR` writes; returns the file names.
    #[pyo3(signature = (dir, plot=true))]
    fn save(&self, py: Python<'_>, dir: std::path::PathBuf, plot: bool) -> PyResult<Vec<String>> {
        py.detach(|| self.record.write(&dir, plot)).map_err(to_py)
    }
}

/// `run`: one instance of the scenario (or of `gains`), traced every `sample_every`.
#[pyfunction]
#[pyo3(signature = (gains, amplitudes, noise, model, check, backend, seed, noise_hold, sample_every, inputs_csv, inputs_origin, threads))]
#[allow(clippy::too_many_arguments)]
pub fn run(
    py: Python<'_>,
    gains: Option<Vec<f64>>,
    amplitudes: [f64; 5],
    noise: [f64; 3],
    model: &Bound<'_, PyDict>,
    check: &Bound<'_, PyDict>,
    backend: &Bound<'_, PyDict>,
    seed: u64,
    noise_hold: Option<f64>,
    sample_every: f64,
    inputs_csv: Option<String>,
    inputs_origin: Option<String>,
    threads: Option<usize>,
) -> PyResult<RunResult> {
    let started = Instant::now();
    let model = model_of(model)?;
    let check = check_of(check)?;
    let be = backend_of(backend)?;
    let cancel = Cancel::new();
    let noise_key = Noise {
        seed,
        hold: noise_hold,
    };
    detach::run(
        py,
        threads,
        &cancel,
        |_| Ok(()),
        || {
            let sc = model.scenario()?;
            let inst = Instance {
                gains: gains.unwrap_or_else(|| sc.gains.clone()),
                amplitudes: amplitudes_of(amplitudes),
                phases: PhaseShifts::default(),
                noise: noise_of(noise),
                inputs_scale: 1.0,
            };
            let mut batch = batch_of(&model, &check, noise_key, vec![inst])?
                .with_trace(vec![0], sample_every, false)?
                .with_cancel(cancel.clone());
            if let Some(text) = &inputs_csv {
                let origin = inputs_origin.as_deref().unwrap_or("inputs");
                batch =
                    batch.with_inputs(&InputTable::from_csv_reader(text.as_bytes(), origin)?)?;
            }
            let (engine, _notice) = be.engine(&batch)?;
            let res = engine.simulate(&batch, be.precision, None)?;
            let settings = RunSettings {
                sample_every,
                inputs: inputs_origin.clone().filter(|_| inputs_csv.is_some()),
                precision: be.precision,
                allow_unproven: model.allow_unproven,
                backend: engine.describe(be.choice),
                gpu_kernel: serde_json::json!(engine.gpu_kernel_run()),
                total_s: started.elapsed().as_secs_f64(),
            };
            let record = RunRecord::new(&batch, &res, &settings)?;
            let (columns, rows) = trace_table(&res.traces[0], batch.n_agents());
            Ok(RunResult {
                record,
                columns,
                rows,
            })
        },
    )
}

fn get<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    match d.get_item(key)? {
        Some(v) => v.extract::<T>().map_err(|e| {
            let e: PyErr = e.into();
            input(format!("{key}: {e}"))
        }),
        None => Err(input(format!("missing keyword '{key}'"))),
    }
}

/// The model keywords (a dict the Python layer fills with the documented defaults).
pub fn model_of(d: &Bound<'_, PyDict>) -> PyResult<Model> {
    Ok(Model {
        scenario: get(d, "scenario")?,
        agents: get(d, "agents")?,
        alpha: get(d, "alpha")?,
        lam: get(d, "lam")?,
        l: get(d, "l")?,
        grid: get(d, "grid")?,
        dt: get(d, "dt")?,
        t_end: get(d, "t_end")?,
        t_settle: get(d, "t_settle")?,
        allow_unproven: get(d, "allow_unproven")?,
    })
}

pub fn check_of(d: &Bound<'_, PyDict>) -> PyResult<Check> {
    Ok(Check {
        theorems: get(d, "theorems")?,
        sigma_points: get(d, "sigma_points")?,
        sigma: get(d, "sigma")?,
        tol: get(d, "tol")?,
        check_from_step: get(d, "check_from_step")?,
    })
}

pub fn backend_of(d: &Bound<'_, PyDict>) -> PyResult<Backend> {
    let precision: String = get(d, "precision")?;
    let backend: String = get(d, "backend")?;
    let kernel: String = get(d, "gpu_kernel")?;
    Backend::parse(&precision, &backend, get(d, "adapter")?, &kernel)
}

/// A batch of `copies` alike instances from the keywords (for `bench`).
pub fn alike_batch(
    model: &Model,
    check: &Check,
    noise: Noise,
    gains: Option<Vec<f64>>,
    amplitudes: Amplitudes,
    noise_amplitudes: NoiseAmplitudes,
    copies: usize,
) -> pdesync::Result<Batch> {
    if copies == 0 {
        return Err(pdesync::Error::input(
            "the batch must hold at least one instance",
        ));
    }
    let sc = model.scenario()?;
    let inst = Instance {
        gains: gains.unwrap_or_else(|| sc.gains.clone()),
        amplitudes,
        phases: PhaseShifts::default(),
        noise: noise_amplitudes,
        inputs_scale: 1.0,
    };
    batch_of(model, check, noise, vec![inst; copies])
}
