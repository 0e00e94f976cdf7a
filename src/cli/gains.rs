//! `pdesync gains`: the exact worst-case ISS gains (library: [`crate::gains`]).

use super::ModelArgs;
use crate::Precision;
use crate::backend::BackendChoice;
use crate::error::Result;
use crate::gains::{GainsReport, GainsSpec, compute};
use crate::reports;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct GainsArgs {
    #[command(flatten)]
    pub model: ModelArgs,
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
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write gains.json into this directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write into --out even when it holds another command's output (not a sweep's: there
    /// gains.json joins the sweep when N, alpha, lambda, l, M and dt match) or files pdesync did
    /// not write.
    #[arg(long)]
    pub force: bool,
}

impl GainsArgs {
    pub fn spec(&self) -> Result<GainsSpec> {
        let m = &self.model;
        let sc = m.scenario()?;
        Ok(GainsSpec {
            horizon: self.horizon,
            certify: self.certify,
            backend: self.backend,
            precision: self.precision,
            allow_unproven: m.allow_unproven,
            ..GainsSpec::new(sc.system, m.gains(&sc), m.grid, m.dt)
        })
    }
}

pub fn gains(a: &GainsArgs) -> Result<()> {
    let spec = a.spec()?;
    if let Some(dir) = &a.out {
        reports::dir_kind::check_dir(dir, "gains", a.force)?;
        crate::sweep::check_gains_fit(dir, &spec)?;
    }
    let report = compute(&spec)?;
    let json = serde_json::to_value(&report).map_err(|e| crate::Error::input(e.to_string()))?;
    if let Some(dir) = &a.out {
        reports::prepare_dir(dir)?;
        reports::dir_kind::mark_dir(dir, "gains")?;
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
        "  tracking |u_i - u_ref| per unit sup of each family, and per unit D = (2/lambda)F + D0 + D1/l (Theorem 2);\n  C~/f, C~/d0, C~/d1: Theorem 2's bound over the exact gain for that family alone (C~ (2/lambda) / G[f], C~ / G[d0], C~ / (l G[d1])):\n  {:>3} {:>8} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10} {:>10} {:>9} {:>9} {:>9}\n",
        "i",
        "k_i",
        "G[f]",
        "G[d0]",
        "G[d1]",
        "gamma",
        "at",
        "C~_i",
        "C~/gamma",
        "C~/f",
        "C~/d0",
        "C~/d1"
    );
    let rf = &t.ratio_family;
    for i in 0..n {
        s += &format!(
            "  {:>3} {:>8} {:>12.6e} {:>12.6e} {:>12.6e} {:>12.6e} {:>10} {:>10.6} {:>10.4} {:>9.4} {:>9.4} {:>9.4}\n",
            i + 1,
            p.gains[i],
            t.G.f[i],
            t.G.d0[i],
            t.G.d1[i],
            t.gamma[i],
            format!("{} x{}", t.argmax[i].family, t.argmax[i].node),
            t.C_tilde[i],
            t.ratio[i],
            rf.f[i],
            rf.d0[i],
            rf.d1[i]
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
