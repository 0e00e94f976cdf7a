//! The certificate of a gain: the worst-case input of a family for the output attaining it,
//! run forward through the normal simulation path (a batch with tabulated inputs on the CPU
//! backend, f64), must reach the computed G at the final step. This shows the gain is attained,
//! not just bounded, and checks the impulse engine against the production kernel.
//!
//! For output y = u_i(x) and horizon N steps, y_N = Σ_n Σ_s h_s(N - n + 1) w_s(n), so
//! w_s(n) = sign h_s(N - n + 1) (sup-norm 1) gives y_N = Σ_s Σ_k |h_s(k)| = G.

use super::impulse::{self, Family, LANES, Source, System};
use super::{GainsReport, GainsSpec};
use crate::backend::Engine;
use crate::batch::BatchOptions;
use crate::batch::{Batch, Precision};
use crate::discretisation::Grid;
use crate::error::{Error, Result};
use crate::model::GainRange;
use crate::model::{Amplitudes, Instance, Scenario};
use crate::signals::Signal;
use crate::signals::table::{Channel, InputTable};
use rayon::prelude::*;
use serde::Serialize;

/// Relative agreement the certificate must reach in f64.
pub const CERTIFY_TOL: f64 = 1e-9;
/// ... and in f32 (GPU or CPU f32 against the f64 gain): the f32 state carries ~5e-6 of its
/// scale (tests/precision.rs) and the attained value accumulates rounding over ~4000 steps;
/// measured at the paper's size (M = 100): 3.8e-5 for f (CPU f32), 1.5e-5 for d1 (llvmpipe),
/// 0 for d0; 1.3e-5 and 6e-6 at M = 30. So 1e-4.
pub const CERTIFY_TOL_F32: f64 = 1e-4;

#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct Certificate {
    pub family: &'static str,
    /// 1-based agent and node j of the output.
    pub agent: usize,
    pub node: usize,
    /// The computed gain `G[family][agent]` at that node.
    pub G: f64,
    /// u_agent(x_node, T) of the simulation under the worst-case input.
    pub attained: f64,
    pub rel_error: f64,
    /// The tolerance it must meet: 1e-9 in f64, 1e-4 in f32.
    pub tol: f64,
    /// rel_error <= tol.
    pub ok: bool,
    /// Where the certificate's simulation ran ("cpu" or "gpu") and in which precision.
    pub backend: &'static str,
    pub precision: &'static str,
}

fn channel(s: Source) -> Option<Channel> {
    match s {
        Source::F { agent, node } => Some(Channel::FNode(agent, node)),
        Source::D0(i) => Some(Channel::D0(i)),
        Source::D1(i) => Some(Channel::D1(i)),
        Source::None => None,
    }
}

/// The worst-case input table of `family` for the output (agent, node) over `steps` steps.
pub(crate) fn worst_input(
    sys: &System,
    family: Family,
    agent: usize,
    node: usize,
    steps: usize,
) -> Result<InputTable> {
    let sources = Source::of_family(family, sys.n, sys.m);
    let kernels: Vec<Vec<f64>> = sources
        .par_chunks(LANES)
        .flat_map_iter(|chunk| {
            let r = impulse::run_chunk(sys, chunk, steps, Some((agent, node)));
            (0..chunk.len())
                .map(|lane| r.recorded[lane * steps..(lane + 1) * steps].to_vec())
                .collect::<Vec<_>>()
        })
        .collect();
    let columns = sources
        .iter()
        .zip(&kernels)
        .filter_map(|(&s, h)| {
            let ch = channel(s)?;
            // row 0 (t = 0) drives nothing; row n = sign h(N - n + 1)
            let mut v = vec![0.0; steps + 1];
            for n in 1..=steps {
                let k = h[steps - n];
                v[n] = if k > 0.0 {
                    1.0
                } else if k < 0.0 {
                    -1.0
                } else {
                    0.0
                };
            }
            Some((ch, v))
        })
        .collect();
    InputTable::per_step(columns, &format!("worst-case {} input", family.name()))
}

pub(crate) fn certify(
    spec: &GainsSpec,
    sys: &System,
    report: &GainsReport,
    family: Family,
    engine: &Engine,
) -> Result<Certificate> {
    let g = report.tracking.G.get(family);
    let nodes = report.tracking.node.get(family);
    let agent = (0..sys.n).fold(0, |best, i| if g[i] > g[best] { i } else { best });
    let node = nodes[agent];
    let steps = report.steps;
    let table = worst_input(sys, family, agent, node, steps)?;

    // the paper's system with the spec's parameters, zero initial data, r = q = 0
    let mut sc = Scenario::paper(sys.n)?;
    sc.system = spec.system;
    for p in sc
        .initial
        .u
        .iter_mut()
        .chain(sc.initial.v.iter_mut())
        .chain(sc.initial.qh.iter_mut())
    {
        *p = Signal::zero();
    }
    sc.initial.u_ref = Signal::zero();
    let inst = Instance {
        gains: spec.gains.clone(),
        amplitudes: Amplitudes::ZERO,
        phases: Default::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    let t_end = steps as f64 * spec.dt;
    let grid = Grid::new(spec.grid, spec.dt, t_end)?;
    if grid.steps != steps {
        return Err(Error::input(format!(
            "the certificate's grid has {} steps, the gains {steps}",
            grid.steps
        )));
    }
    let mut batch = Batch::with_options(
        sc,
        grid,
        vec![inst],
        BatchOptions {
            gains: GainRange::allowing_unproven(spec.allow_unproven),
            ..Default::default()
        },
    )?
    .with_inputs(&table)?
    .with_trace(vec![0], t_end, true)?;
    batch.theorems = None;
    // f's worst case is per node: the cpu backend (in the requested precision) takes it
    let res = match (engine, family) {
        (Engine::Gpu { .. }, Family::F) => crate::backend::cpu::run(&batch, spec.precision, None)?,
        _ => engine.simulate(&batch, spec.precision, None)?,
    };
    let last = res.traces[0]
        .fields
        .last()
        .ok_or_else(|| Error::input("the certificate run recorded no profile"))?;
    // fields: u_ref, then u_1..u_N (each M + 1 nodes)
    let attained = last.fields[(1 + agent) * (sys.m + 1) + node];
    let want = g[agent];
    let rel_error = (attained - want).abs() / want;
    let tol = match res.precision {
        Precision::F64 => CERTIFY_TOL,
        Precision::F32 => CERTIFY_TOL_F32,
    };
    Ok(Certificate {
        family: family.name(),
        agent: agent + 1,
        node,
        G: want,
        attained,
        rel_error,
        tol,
        ok: rel_error <= tol,
        backend: res.backend,
        precision: res.precision.name(),
    })
}
