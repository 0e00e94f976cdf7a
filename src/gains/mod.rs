//! Exact worst-case ISS gains of the discretised closed loop, against the theorem constants.
//!
//! The loop is linear and time-invariant in its error coordinates, so the worst case over inputs
//! of sup-norm 1 of an output at a time t is the l1 norm over steps of its discrete impulse
//! responses, summed over the sources of a family. [`compute`] runs every source as one lane of
//! a batch (`impulse`), reads off per family F ∈ {f, d0, d1}:
//! - tracking: `G[F][i]` = max_x Σ_sources Σ_n |u_i(x, n)| (u_ref = 0 here), and
//!   gamma_i = max((λ/2) `G[f][i]`, `G[d0][i]`, l `G[d1][i]`): the exact asymptotic gain with respect
//!   to the theorems' measure D = (2/λ)F + D0 + D1/l (σ → 0; linear in the three sups, so the worst
//!   case over the simplex D = 1 is a vertex), against C̃_i (Theorem 2);
//! - synchronisation: the same for u_a - u_b, max over pairs, against Theorem 3's pair bound per
//!   unit D, 2 C̃_b + H̃_ab C̃_a (D̃ ≤ 2D, attained by inputs of opposite signs), the smaller of
//!   the pair's two orders;
//! - estimation: Σ_y Σ_n |qh_i(0, n)| per unit sup of f against 1/λ (Theorem 1);
//!
//! and cross-checks them against the stationary solve (`steady`) where every kernel is >= 0.
//! `certify` replays the worst-case input through the normal simulation path.

mod certify;
pub(crate) mod impulse;
mod steady;

pub use certify::Certificate;
pub use impulse::Family;

use crate::batch::memory::Footprint;
use crate::discretisation::{Grid, Operators};
use crate::error::{Error, Result};
use crate::model::GainRange;
use crate::model::SystemParams;
use crate::theory::Constants;
use impulse::{LANES, Source, Sums, System};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// The tail criterion: the relative l1 mass gained over the last tenth of the horizon.
pub const TAIL_LIMIT: f64 = 1e-8;

/// What to compute.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GainsSpec {
    pub system: SystemParams,
    pub gains: Vec<f64>,
    /// Grid intervals M.
    pub grid: usize,
    pub dt: f64,
    /// The horizon T; `None`: chosen from the decay rate, doubled until the tail criterion holds.
    pub horizon: Option<f64>,
    /// Also replay the worst-case inputs through the simulation (`--certify`).
    pub certify: bool,
    /// Where the certificates' simulations run (the impulse engine is the CPU's, f64): a GPU
    /// runs the d0 and d1 certificates in f32; f's worst case is per node, which only the CPU
    /// backend takes.
    #[serde(default = "cpu_choice")]
    pub backend: crate::backend::BackendChoice,
    #[serde(default = "f64_precision")]
    pub precision: crate::Precision,
    pub allow_unproven: bool,
}

impl GainsSpec {
    /// The gains of `gains` on grid M with step dt; the horizon chosen automatically, no
    /// certificate (certificates on the CPU in f64 when asked for), gains in (0, l).
    pub fn new(system: SystemParams, gains: Vec<f64>, grid: usize, dt: f64) -> GainsSpec {
        GainsSpec {
            system,
            gains,
            grid,
            dt,
            horizon: None,
            certify: false,
            backend: cpu_choice(),
            precision: f64_precision(),
            allow_unproven: false,
        }
    }
}

fn cpu_choice() -> crate::backend::BackendChoice {
    crate::backend::BackendChoice::Cpu
}

fn f64_precision() -> crate::Precision {
    crate::Precision::F64
}

/// One number per family.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PerFamily<T> {
    pub f: T,
    pub d0: T,
    pub d1: T,
}

impl<T> PerFamily<T> {
    pub fn get(&self, family: Family) -> &T {
        match family {
            Family::F => &self.f,
            Family::D0 => &self.d0,
            Family::D1 => &self.d1,
        }
    }
    fn get_mut(&mut self, family: Family) -> &mut T {
        match family {
            Family::F => &mut self.f,
            Family::D0 => &mut self.d0,
            Family::D1 => &mut self.d1,
        }
    }
}

/// Where an agent's gamma is attained.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Argmax {
    pub family: &'static str,
    /// Node j (x = j h).
    pub node: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct Tracking {
    /// `G[F][i]`: worst-case sup |u_i - u_ref| per unit sup-norm of family F.
    pub G: PerFamily<Vec<f64>>,
    /// The node attaining `G[F][i]`.
    pub node: PerFamily<Vec<usize>>,
    /// gamma_i = max((λ/2) `G[f][i]`, `G[d0][i]`, l `G[d1][i]`).
    pub gamma: Vec<f64>,
    pub argmax: Vec<Argmax>,
    pub C_tilde: Vec<f64>,
    /// C̃_i / gamma_i.
    pub ratio: Vec<f64>,
    /// C̃_i per unit of each family's share of D: C̃_i / ((λ/2) `G[f][i]`), C̃_i / `G[d0][i]`,
    /// C̃_i / (l `G[d1][i]`).
    pub ratio_family: PerFamily<Vec<f64>>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct Synchronisation {
    /// max over pairs and nodes of the family's l1 gain of u_a - u_b.
    pub G: PerFamily<f64>,
    /// max over pairs of max((λ/2) `G[f]`, `G[d0]`, l `G[d1]`) of the pair.
    pub gamma: f64,
    /// The pair attaining gamma (agents 1-based).
    pub worst_pair: [usize; 2],
    /// Theorem 3's bound per unit D for that pair: min over its two orders of
    /// 2 C̃_b + H̃_ab C̃_a.
    pub bound: f64,
    pub ratio: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct Estimation {
    /// Worst-case sup |q_i - qh_i(0,t)| per unit sup-norm of f.
    pub G: Vec<f64>,
    /// Theorem 1's gain 1/λ (σ → 0).
    pub bound: f64,
    pub ratio: Vec<f64>,
    pub min_kernel: f64,
}

/// The stationary cross-check (see `steady`).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct SteadyCheck {
    /// max_x |u_i| of the stationary solution under unit constant inputs of each family.
    pub G: PerFamily<Vec<f64>>,
    pub estimation: Vec<f64>,
    /// max over families and agents of |G_l1 - G_dc| / G_dc (tracking and estimation); meaningful
    /// where the kernels are >= 0, where it must be rounding plus the tail.
    pub max_rel_difference: f64,
}

/// The result of [`compute`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GainsReport {
    pub parameters: GainsSpec,
    pub horizon: f64,
    pub steps: usize,
    /// How the horizon was chosen.
    pub horizon_rule: String,
    /// The homogeneous map's decay rate -ln(rho)/dt (power iteration).
    pub decay_rate: f64,
    pub tracking: Tracking,
    pub synchronisation: Synchronisation,
    pub estimation: Estimation,
    /// The smallest tracking impulse-response value seen, and the largest.
    pub min_kernel: f64,
    pub max_kernel: f64,
    /// min_kernel >= -1e-12 max_kernel: the loop is positive from these inputs, the l1 gain is
    /// the DC gain and the worst input a constant.
    pub positive: bool,
    /// max over the reported gains of the relative l1 mass of the last tenth of the horizon.
    pub tail: f64,
    pub steady_state: SteadyCheck,
    pub certificate: Option<Vec<Certificate>>,
    pub warnings: Vec<String>,
    pub wall_s: f64,
}

/// The l1 sums of every family over one horizon.
struct Run {
    all: PerFamily<Sums>,
    early: PerFamily<Sums>,
    min_track: f64,
    max_track: f64,
    min_est: f64,
}

fn run_families(sys: &System, steps: usize) -> Run {
    let jobs: Vec<(Family, Vec<Source>)> = Family::ALL
        .iter()
        .flat_map(|&fam| {
            Source::of_family(fam, sys.n, sys.m)
                .chunks(LANES)
                .map(|c| (fam, c.to_vec()))
                .collect::<Vec<_>>()
        })
        .collect();
    let results: Vec<(Family, impulse::ChunkSums)> = jobs
        .par_iter()
        .map(|(fam, sources)| (*fam, impulse::run_chunk(sys, sources, steps, None)))
        .collect();
    let mut run = Run {
        all: PerFamily::default(),
        early: PerFamily::default(),
        min_track: f64::INFINITY,
        max_track: 0.0,
        min_est: f64::INFINITY,
    };
    // summed in the fixed order of the jobs: the same bits for any thread count
    for (fam, r) in &results {
        run.all.get_mut(*fam).add(&r.all);
        run.early.get_mut(*fam).add(&r.early);
        run.min_track = run.min_track.min(r.min_track);
        run.min_est = run.min_est.min(r.min_est);
        run.max_track = run.max_track.max(r.max_track);
    }
    run
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, &x| a.max(x.abs()))
}

/// (max value, its index) of a row.
fn argmax(row: &[f64]) -> (f64, usize) {
    row.iter()
        .enumerate()
        .fold((f64::NEG_INFINITY, 0), |(best, at), (j, &x)| {
            if x > best { (x, j) } else { (best, at) }
        })
}

/// Validates a spec into the error system and its grid.
fn system(spec: &GainsSpec) -> Result<(System, Constants)> {
    spec.system.validate()?;
    let n = spec.system.n_agents;
    if spec.gains.len() != n {
        return Err(Error::input(format!(
            "expected {n} gains (one per agent), got {}",
            spec.gains.len()
        )));
    }
    let constants = Constants::new(
        &spec.gains,
        spec.system.l,
        GainRange::allowing_unproven(spec.allow_unproven),
    )?;
    if spec.grid < 2 {
        return Err(Error::input(format!(
            "grid must be at least 2 intervals, got {}",
            spec.grid
        )));
    }
    crate::model::positive("dt", spec.dt)?;
    let grid = Grid::new(spec.grid, spec.dt, spec.dt)?;
    let ops = Operators::new(spec.system.alpha, spec.system.lambda, spec.system.l, &grid);
    Ok((System::new(ops, &spec.gains), constants))
}

/// What [`compute`] allocates for `steps` steps (the horizon is known after the decay estimate,
/// `None`: the part that does not depend on it).
pub fn footprint(spec: &GainsSpec, steps: Option<usize>) -> Footprint {
    // (saturating: the spec is not validated yet, and nothing should overflow on the way to
    // refusing it)
    let mul = |xs: &[u64]| xs.iter().fold(1u64, |a, &x| a.saturating_mul(x));
    let (n, nodes) = (
        spec.system.n_agents as u64,
        (spec.grid as u64).saturating_add(1),
    );
    let lanes = LANES as u64;
    let in_flight = rayon::current_num_threads() as u64;
    let pairs = mul(&[n, n.saturating_sub(1)]) / 2;
    let sums = mul(&[
        mul(&[n, nodes])
            .saturating_add(mul(&[pairs, nodes]))
            .saturating_add(n),
        8,
    ]);
    let mut f = Footprint::default();
    // per chunk: u, w, qh of L lanes, its own and its early sums; every chunk's sums are kept
    // until they are added in order
    f.add("impulse state", mul(&[in_flight, 3, n, nodes, lanes, 8]));
    let chunks = mul(&[n, nodes]).div_ceil(lanes).saturating_add(5);
    f.add("l1 sums", mul(&[2, sums, chunks]));
    // the stationary check: two dense (M+1)^2 matrices and their LU factors
    f.add("stationary check", mul(&[4, nodes, nodes, 8]));
    if spec.certify
        && let Some(steps) = steps
    {
        // every f source's recorded kernel, the worst-case table and its resolved copy
        let sources = mul(&[n, nodes.saturating_sub(1)]);
        f.add("certificate", mul(&[3, sources, steps as u64 + 1, 8]));
    }
    f
}

/// Computes the exact gains (and, with `spec.certify`, their certificates).
pub fn compute(spec: &GainsSpec) -> Result<GainsReport> {
    let started = Instant::now();
    let lower = "--grid or --agents";
    footprint(spec, None).check("this gains computation", lower)?;
    let (sys, constants) = system(spec)?;
    let (n, m, dt) = (sys.n, sys.m, spec.dt);
    let nodes = m + 1;
    let lambda = spec.system.lambda;
    let l = spec.system.l;
    let rho = impulse::decay_per_step(&sys, 4000.min(((40.0 / dt) as usize).max(400)), 200);
    let decay_rate = -rho.ln() / dt;
    if !(rho < 1.0) {
        return Err(Error::input(format!(
            "the closed loop does not decay (spectral radius estimate {rho}): no finite gain"
        )));
    }
    let mut warnings = Vec::new();
    // relative tail of a geometric sequence over the last tenth ~ rho^(0.9 steps): aim at 1e-10
    let (mut steps, horizon_rule) = match spec.horizon {
        Some(t) => {
            crate::model::positive("horizon", t)?;
            (
                crate::discretisation::steps_in("horizon", t, dt)?,
                "given".to_string(),
            )
        }
        None => {
            let s = ((1e-10f64).ln() / (0.9 * rho.ln())).ceil().max(100.0) as usize;
            (
                s,
                format!("ln(1e-10) / (0.9 ln rho), rho = {rho:.12} per step"),
            )
        }
    };
    let mut horizon_rule = horizon_rule;
    footprint(spec, Some(steps)).check("this gains computation", lower)?;
    let (run, tail) = loop {
        let run = run_families(&sys, steps);
        let tail = tail_of(&run, n, nodes, sys.pairs());
        if tail <= TAIL_LIMIT || spec.horizon.is_some() || steps > 1 << 26 {
            if tail > TAIL_LIMIT {
                warnings.push(format!(
                    "tail {tail:.3e} > {TAIL_LIMIT:e}: the horizon {} is too short for the gains to have converged; raise --horizon",
                    steps as f64 * dt
                ));
            }
            break (run, tail);
        }
        steps *= 2;
        horizon_rule.push_str("; doubled (tail criterion)");
    };

    // tracking
    let mut g = PerFamily::<Vec<f64>>::default();
    let mut node = PerFamily::<Vec<usize>>::default();
    for fam in Family::ALL {
        let sums = &run.all.get(fam).track;
        for i in 0..n {
            let (v, j) = argmax(&sums[i * nodes..(i + 1) * nodes]);
            g.get_mut(fam).push(v);
            node.get_mut(fam).push(j);
        }
    }
    let weights = PerFamily {
        f: lambda / 2.0,
        d0: 1.0,
        d1: l,
    };
    let mut gamma = Vec::with_capacity(n);
    let mut arg = Vec::with_capacity(n);
    for i in 0..n {
        let (mut best, mut at) = (f64::NEG_INFINITY, Family::F);
        for fam in Family::ALL {
            let v = weights.get(fam) * g.get(fam)[i];
            if v > best {
                (best, at) = (v, fam);
            }
        }
        gamma.push(best);
        arg.push(Argmax {
            family: at.name(),
            node: node.get(at)[i],
        });
    }
    let c_tilde = constants.c_tilde.clone();
    let ratio = (0..n).map(|i| c_tilde[i] / gamma[i]).collect();
    let mut ratio_family = PerFamily::<Vec<f64>>::default();
    for fam in Family::ALL {
        *ratio_family.get_mut(fam) = (0..n)
            .map(|i| c_tilde[i] / (weights.get(fam) * g.get(fam)[i]))
            .collect();
    }

    // synchronisation: per pair (a < b, lexicographic)
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect();
    let pair_g =
        |fam: Family, p: usize| argmax(&run.all.get(fam).sync[p * nodes..(p + 1) * nodes]).0;
    let mut sync_g = PerFamily::<f64>::default();
    let (mut sync_gamma, mut worst) = (f64::NEG_INFINITY, 0);
    for p in 0..pairs.len() {
        let mut gp = f64::NEG_INFINITY;
        for fam in Family::ALL {
            let v = pair_g(fam, p);
            let slot = sync_g.get_mut(fam);
            *slot = f64::max(*slot, v);
            gp = gp.max(weights.get(fam) * v);
        }
        if gp > sync_gamma {
            (sync_gamma, worst) = (gp, p);
        }
    }
    let (a, b) = pairs[worst];
    let pair_bound = |i: usize, j: usize| 2.0 * c_tilde[j] + constants.h_tilde[i][j] * c_tilde[i];
    let bound = pair_bound(a, b).min(pair_bound(b, a));
    let synchronisation = Synchronisation {
        G: sync_g,
        gamma: sync_gamma,
        worst_pair: [a + 1, b + 1],
        bound,
        ratio: bound / sync_gamma,
    };

    // estimation (f only: d0 and d1 do not reach the observer)
    let est_g = run.all.f.est.clone();
    let estimation = Estimation {
        ratio: est_g.iter().map(|&x| (1.0 / lambda) / x).collect(),
        G: est_g,
        bound: 1.0 / lambda,
        min_kernel: run.min_est,
    };

    // the stationary cross-check
    let mut dc = PerFamily::<Vec<f64>>::default();
    let mut dc_est = Vec::new();
    let mut max_rel = 0.0f64;
    for fam in Family::ALL {
        let s = steady::solve(&sys, fam)?;
        let v: Vec<f64> = s.u.iter().map(|u| max_abs(u)).collect();
        for i in 0..n {
            max_rel = max_rel.max((g.get(fam)[i] - v[i]).abs() / v[i]);
        }
        *dc.get_mut(fam) = v;
        if fam == Family::F {
            dc_est = s.est.iter().map(|x| x.abs()).collect();
            for i in 0..n {
                max_rel = max_rel.max((estimation.G[i] - dc_est[i]).abs() / dc_est[i]);
            }
        }
    }
    let positive = run.min_track >= -1e-12 * run.max_track;

    let mut report = GainsReport {
        parameters: spec.clone(),
        horizon: steps as f64 * dt,
        steps,
        horizon_rule,
        decay_rate,
        tracking: Tracking {
            G: g,
            node,
            gamma,
            argmax: arg,
            C_tilde: c_tilde,
            ratio,
            ratio_family,
        },
        synchronisation,
        estimation,
        min_kernel: run.min_track,
        max_kernel: run.max_track,
        positive,
        tail,
        steady_state: SteadyCheck {
            G: dc,
            estimation: dc_est,
            max_rel_difference: max_rel,
        },
        certificate: None,
        warnings,
        wall_s: 0.0,
    };
    if spec.certify {
        let (engine, notice) = crate::backend::Engine::select(spec.backend, None, spec.precision)?;
        if let Some(n) = notice {
            report.warnings.push(n);
        }
        let certs = Family::ALL
            .iter()
            .map(|&fam| certify::certify(spec, &sys, &report, fam, &engine))
            .collect::<Result<Vec<_>>>()?;
        report.certificate = Some(certs);
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// max over every reported gain (tracking, synchronisation, estimation; per family and agent or
/// pair, at its argmax node) of (G - G before the last tenth) / G.
fn tail_of(run: &Run, n: usize, nodes: usize, pairs: usize) -> f64 {
    let mut tail = 0.0f64;
    let mut rel = |all: &[f64], early: &[f64]| {
        let (g, j) = argmax(all);
        if g > 0.0 {
            tail = tail.max((g - early[j]) / g);
        }
    };
    for fam in Family::ALL {
        let (a, e) = (run.all.get(fam), run.early.get(fam));
        for i in 0..n {
            rel(
                &a.track[i * nodes..(i + 1) * nodes],
                &e.track[i * nodes..(i + 1) * nodes],
            );
        }
        for p in 0..pairs {
            rel(
                &a.sync[p * nodes..(p + 1) * nodes],
                &e.sync[p * nodes..(p + 1) * nodes],
            );
        }
    }
    for i in 0..n {
        rel(&run.all.f.est[i..i + 1], &run.early.f.est[i..i + 1]);
    }
    tail
}
