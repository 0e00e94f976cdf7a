//! `gains` (exact worst-case ISS gains, as gains.json), `constants` (`constants --json`),
//! `adapters` (`adapters --json`) and `bench` (throughput of a batch of alike instances).

use crate::batch::{Noise, alike_batch, amplitudes_of, backend_of, check_of, model_of, noise_of};
use crate::detach;
use crate::errors::input;
use pdesync::backend::BackendChoice;
use pdesync::batch::Cancel;
use pdesync::gains::{GainsSpec, compute};
use pdesync::{Precision, Scenario};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `gains`: the report of `pdesync gains --json` (gains.json) as JSON text.
#[pyfunction]
#[pyo3(signature = (gains, scenario, agents, alpha, lam, l, grid, dt, horizon, certify, backend, precision, allow_unproven, threads))]
#[allow(clippy::too_many_arguments)]
pub fn gains(
    py: Python<'_>,
    gains: Option<Vec<f64>>,
    scenario: String,
    agents: Option<usize>,
    alpha: Option<f64>,
    lam: Option<f64>,
    l: Option<f64>,
    grid: usize,
    dt: f64,
    horizon: Option<f64>,
    certify: bool,
    backend: String,
    precision: String,
    allow_unproven: bool,
    threads: Option<usize>,
) -> PyResult<String> {
    let backend = BackendChoice::parse(&backend).ok_or_else(|| {
        input(format!(
            "backend must be 'auto', 'cpu' or 'gpu', got '{backend}'"
        ))
    })?;
    let precision = match precision.as_str() {
        "f32" => Precision::F32,
        "f64" => Precision::F64,
        other => {
            return Err(input(format!(
                "precision must be 'f32' or 'f64', got '{other}'"
            )));
        }
    };
    let agents = agents.or(gains.as_ref().map(Vec::len));
    let cancel = Cancel::new();
    let report = detach::run(
        py,
        threads,
        &cancel,
        |_| Ok(()),
        || {
            let sc = Scenario::with_overrides(&scenario, agents, alpha, lam, l)?;
            let gains = gains.unwrap_or_else(|| sc.gains.clone());
            let spec = GainsSpec {
                horizon,
                certify,
                backend,
                precision,
                allow_unproven,
                ..GainsSpec::new(sc.system, gains, grid, dt)
            };
            compute(&spec)
        },
    )?;
    let json = serde_json::to_string(&report).map_err(|e| input(e.to_string()))?;
    if let Some(certs) = &report.certificate
        && let Some(bad) = certs.iter().find(|c| !c.ok)
    {
        return Err(input(format!(
            "certificate failed for {}: the worst-case input reaches {} against G = {} (relative {:.3e})",
            bad.family, bad.attained, bad.G, bad.rel_error
        )));
    }
    Ok(json)
}

/// `constants`: `pdesync constants --json` as JSON text.
#[pyfunction]
#[pyo3(signature = (gains, l=1.0, alpha=1.0, allow_unproven=false))]
pub fn constants(gains: Vec<f64>, l: f64, alpha: f64, allow_unproven: bool) -> PyResult<String> {
    let v = pdesync::theory::constants_report(
        &gains,
        l,
        alpha,
        pdesync::GainRange::allowing_unproven(allow_unproven),
    )
    .map_err(crate::errors::to_py)?;
    Ok(v.to_string())
}

/// `adapters`: `pdesync adapters --json` as JSON text.
#[pyfunction]
pub fn adapters(py: Python<'_>) -> PyResult<String> {
    let all = py.detach(pdesync::backend::gpu::adapters);
    serde_json::to_string(&all).map_err(|e| input(e.to_string()))
}

/// `bench`: the best of `repeat` runs of `batch` alike instances (after a warm-up of a tenth),
/// as JSON text with the keys of `pdesync bench --json` that a CPU or GPU run has in common.
#[pyfunction]
#[pyo3(signature = (gains, amplitudes, noise, model, check, backend, seed, noise_hold, batch, repeat, random_phases, random_amplitudes, threads))]
#[allow(clippy::too_many_arguments)]
pub fn bench(
    py: Python<'_>,
    gains: Option<Vec<f64>>,
    amplitudes: [f64; 5],
    noise: [f64; 3],
    model: &Bound<'_, PyDict>,
    check: &Bound<'_, PyDict>,
    backend: &Bound<'_, PyDict>,
    seed: u64,
    noise_hold: Option<f64>,
    batch: usize,
    repeat: usize,
    random_phases: bool,
    random_amplitudes: bool,
    threads: Option<usize>,
) -> PyResult<String> {
    let model = model_of(model)?;
    let check = check_of(check)?;
    let be = backend_of(backend)?;
    let (amps, nz) = (amplitudes_of(amplitudes), noise_of(noise));
    let variation = pdesync::bench::Variation {
        random_phases,
        random_amplitudes,
        seed,
    };
    let key = Noise {
        seed,
        hold: noise_hold,
    };
    let cancel = Cancel::new();
    let out = detach::run(
        py,
        threads,
        &cancel,
        |_| Ok(()),
        || {
            let varied = |copies: usize| -> pdesync::Result<pdesync::Batch> {
                let mut b = alike_batch(&model, &check, key, gains.clone(), amps, nz, copies)?
                    .with_cancel(cancel.clone());
                variation.apply(&mut b.instances);
                Ok(b)
            };
            let full = varied(batch)?;
            let warm = varied((batch / 10).max(1))?;
            let (engine, _) = be.engine(&full)?;
            let m = pdesync::bench::measure(&engine, &full, Some(&warm), be.precision, repeat)?;
            Ok(serde_json::json!({
                "backend": m.backend,
                "adapter": engine.adapter(),
                "precision": be.precision.name(),
                "batch": full.instances.len(),
                "agents": full.n_agents(),
                "grid": full.grid.m,
                "dt": full.grid.dt,
                "steps": full.grid.steps,
                "wall_s": m.wall_s,
                "wall_s_all": m.wall_s_all,
                "node_updates": m.node_updates,
                "node_updates_per_s": m.node_updates_per_s,
                "instance_steps_per_s": m.instance_steps_per_s,
                "threads": m.threads,
                "isa": m.isa,
                "lanes": m.lanes,
                "amplitudes": amps,
                "noise": nz,
                "random_phases": random_phases,
                "random_amplitudes": random_amplitudes,
                "seed": seed,
                "pdesync_version": env!("CARGO_PKG_VERSION"),
            }))
        },
    )?;
    Ok(out.to_string())
}
