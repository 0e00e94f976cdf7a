//! The per-gain-vector table of a sweep with `analysis = "gains"`: the gains, C̃_i, the exact
//! gains per family and agent, gamma_i, the conservatism ratios and the horizon's quality. One
//! definition of the schema, as [`super::sweep_table`] is for simulated sweeps.

use crate::gains::GainsReport;

/// Prefix of the per-agent exact gain columns (`gamma_1` .. `gamma_N`); its presence marks a
/// gains table.
pub const GAMMA_PREFIX: &str = "gamma_";
/// Prefix of the conservatism ratios C̃_i / gamma_i.
pub const RATIO_PREFIX: &str = "ratio_";

/// The columns for N agents, in order.
pub fn columns(n: usize) -> Vec<String> {
    let mut c = vec![super::sweep_table::INSTANCE.to_string()];
    let per_agent =
        |c: &mut Vec<String>, name: &str| c.extend((1..=n).map(|i| format!("{name}{i}")));
    per_agent(&mut c, "k_");
    per_agent(&mut c, super::sweep_table::C_TILDE_PREFIX);
    per_agent(&mut c, "G_f_");
    per_agent(&mut c, "G_d0_");
    per_agent(&mut c, "G_d1_");
    per_agent(&mut c, GAMMA_PREFIX);
    per_agent(&mut c, RATIO_PREFIX);
    per_agent(&mut c, "est_G_");
    c.extend(
        [
            "sync_gamma",
            "sync_bound",
            "sync_ratio",
            "min_kernel",
            "tail",
            "steady_rel_difference",
            "horizon",
        ]
        .map(String::from),
    );
    c
}

/// One row for global instance `b`; its length is `columns(n).len()`.
pub fn row(b: u64, r: &GainsReport) -> Vec<f64> {
    let t = &r.tracking;
    let mut row = vec![b as f64];
    for v in [
        &r.parameters.gains,
        &t.C_tilde,
        &t.G.f,
        &t.G.d0,
        &t.G.d1,
        &t.gamma,
        &t.ratio,
        &r.estimation.G,
    ] {
        row.extend(v);
    }
    let s = &r.synchronisation;
    row.extend([
        s.gamma,
        s.bound,
        s.ratio,
        r.min_kernel,
        r.tail,
        r.steady_state.max_rel_difference,
        r.horizon,
    ]);
    row
}
