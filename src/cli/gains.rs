//! `pdesync gains`: the exact worst-case ISS gains (library: [`crate::gains`]).

use crate::Precision;
use crate::backend::BackendChoice;
use crate::error::Result;
use crate::gains::{GainsReport, GainsSpec, compute};
use crate::model::Scenario;
use crate::reports;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct GainsArgs {
    /// Built-in scenario whose system and gains are the defaults.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Number of agents N (default: the scenario's).
    #[arg(long)]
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
    /// Horizon T of the impulse responses (default: from the decay rate, doubled until the
    /// last tenth adds less than 1e-8 of the l1 mass).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub horizon: Option<f64>,
    /// Replay each family's worst-case input through the simulation (CPU, f64) and check the
    /// attained error against G (to 1e-9 relative).
    #[arg(long)]
    pub certify: bool,
    /// Where the certificates' simulations run (the impulse responses always run on the CPU in
    /// f64): cpu, or gpu (f32; the f family's per-node worst case still runs on the CPU).
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Precision of the certificates' simulations.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// Allow gains outside (0, l), where the theorems do not apply.
    #[arg(long)]
    pub allow_unproven: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write gains.json into this directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

impl GainsArgs {
    pub fn spec(&self) -> Result<GainsSpec> {
        let sc =
            Scenario::with_overrides(&self.scenario, self.agents, self.alpha, self.lambda, self.l)?;
        Ok(GainsSpec {
            system: sc.system,
            gains: self.gains.clone().unwrap_or(sc.gains),
            grid: self.grid,
            dt: self.dt,
            horizon: self.horizon,
            certify: self.certify,
            backend: self.backend,
            precision: self.precision,
            allow_unproven: self.allow_unproven,
        })
    }
}

pub fn gains(a: &GainsArgs) -> Result<()> {
    let report = compute(&a.spec()?)?;
    let json = serde_json::to_value(&report).map_err(|e| crate::Error::input(e.to_string()))?;
    if let Some(dir) = &a.out {
        reports::prepare_dir(dir)?;
        reports::write_json(&dir.join("gains.json"), &json)?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&json).expect("json"));
    } else {
        print!("{}", table(&report));
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(certs) = &report.certificate
        && let Some(bad) = certs.iter().find(|c| !c.ok)
    {
        return Err(crate::Error::input(format!(
            "certificate failed for {}: the worst-case input reaches {} against G = {} (relative {:.3e})",
            bad.family, bad.attained, bad.G, bad.rel_error
        )));
    }
    Ok(())
}

/// The human-readable report.
pub fn table(r: &GainsReport) -> String {
    let p = &r.parameters;
    let t = &r.tracking;
    let n = t.gamma.len();
    let mut s = format!(
        "exact worst-case gains: N = {n}, alpha = {}, lambda = {}, l = {}, M = {}, dt = {}, horizon {} ({} steps, decay rate {:.4}), {:.2} s\n",
        p.system.alpha,
        p.system.lambda,
        p.system.l,
        p.grid,
        p.dt,
        r.horizon,
        r.steps,
        r.decay_rate,
        r.wall_s
    );
    s += &format!(
        "  tracking |u_i - u_ref| per unit sup of each family, and per unit D = (2/lambda)F + D0 + D1/l (Theorem 2):\n  {:>3} {:>8} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10} {:>10}\n",
        "i", "k_i", "G[f]", "G[d0]", "G[d1]", "gamma", "at", "C~_i", "C~/gamma"
    );
    for i in 0..n {
        s += &format!(
            "  {:>3} {:>8} {:>12.6e} {:>12.6e} {:>12.6e} {:>12.6e} {:>10} {:>10.6} {:>10.4}\n",
            i + 1,
            p.gains[i],
            t.G.f[i],
            t.G.d0[i],
            t.G.d1[i],
            t.gamma[i],
            format!("{} x{}", t.argmax[i].family, t.argmax[i].node),
            t.C_tilde[i],
            t.ratio[i]
        );
    }
    let sy = &r.synchronisation;
    s += &format!(
        "  synchronisation |u_a - u_b|: G[f] = {:.6e}, G[d0] = {:.6e}, G[d1] = {:.6e}; gamma = {:.6e} (pair {}-{}), Theorem 3 bound {:.6} ({:.4}x)\n",
        sy.G.f, sy.G.d0, sy.G.d1, sy.gamma, sy.worst_pair[0], sy.worst_pair[1], sy.bound, sy.ratio
    );
    let e = &r.estimation;
    let gmax = e.G.iter().cloned().fold(0.0, f64::max);
    s += &format!(
        "  estimation |q_i - qh_i(0)| per unit sup of f: max_i G = {gmax:.6e} against 1/lambda = {:.6} (Theorem 1, {:.4}x)\n",
        e.bound,
        e.bound / gmax
    );
    s += &format!(
        "  kernels: min {:.3e}, max {:.3e} ({}); tail {:.2e}; stationary cross-check: max relative difference {:.2e}\n",
        r.min_kernel,
        r.max_kernel,
        if r.positive {
            "positive: the l1 gain is the DC gain, the worst input a constant"
        } else {
            "sign-changing: the worst input is not a constant"
        },
        r.tail,
        r.steady_state.max_rel_difference
    );
    if let Some(certs) = &r.certificate {
        for c in certs {
            s += &format!(
                "  certificate {:<2} ({} {}): worst-case input for u_{}(x_{}) reaches {:.12e} at T, G = {:.12e} (relative {:.1e}, tol {:.0e}) {}\n",
                c.family,
                c.backend,
                c.precision,
                c.agent,
                c.node,
                c.attained,
                c.G,
                c.rel_error,
                c.tol,
                if c.ok { "ok" } else { "FAILED" }
            );
        }
    }
    s
}
