//! The per-instance table of a sweep (`instances.csv`, `.jsonl`, `.parquet`): its columns and
//! how one row is computed from an instance and its metrics. The one definition of the schema:
//! the sweep engine writes rows with [`row`], the writers take the header from [`columns`], and
//! the plots and summaries name columns through the constants and functions here.

use crate::metrics::{InstanceMetrics, max_of};
use crate::model::Instance;

/// The global instance id (an integer; the Parquet table's only INT64 column).
pub const INSTANCE: &str = "instance";
/// A structure sweep's column of a row's cell index (`crate::sweep::structure`), followed by
/// one column per key of [`CELL_KEYS`].
pub const CELL: &str = "cell";
/// The keys of `[structure]` and the cell's columns, in the order of the Cartesian product (the
/// first varies fastest).
pub const CELL_KEYS: [&str; 7] = ["agents", "alpha", "lambda", "l", "grid", "dt", "t_end"];

/// The symbol a cell key is written with in labels and descriptions (the paper's N, M, T; the
/// others as named).
pub fn cell_symbol(key: &str) -> &str {
    match key {
        "agents" => "N",
        "grid" => "M",
        "t_end" => "T",
        other => other,
    }
}
/// The column of an instance's factor of the sweep's tabulated inputs.
pub const INPUTS_SCALE: &str = "inputs_scale";
/// The theorems' input measure D (σ → 0), see [`d_measure`].
pub const D_MEASURE: &str = "D_measure";
/// sup over [t_settle, T] of max_i ‖u_i − u_ref‖.
pub const TRACK_MAX_SETTLED: &str = "track_max_settled";
/// Prefix of the per-agent C̃_i columns (`C_tilde_1` .. `C_tilde_N`).
pub const C_TILDE_PREFIX: &str = "C_tilde_";

/// The quantities of each theorem's check, per theorem k: `t{k}_{name}`.
const THEOREM_FIELDS: [&str; 5] = [
    "worst_ratio",
    "worst_ratio_with_tol",
    "worst_t",
    "violations",
    "asymptotic_ratio",
];

/// The column of theorem `k` (1..=4) and field `name` (one of `worst_ratio`,
/// `worst_ratio_with_tol`, `worst_t`, `violations`, `asymptotic_ratio`).
pub fn theorem_column(k: usize, name: &str) -> String {
    debug_assert!((1..=4).contains(&k) && THEOREM_FIELDS.contains(&name));
    format!("t{k}_{name}")
}

/// The theorems' input measure D = (2/λ) F + D0 + D1/l from the sups F = max_i ‖f_i‖,
/// D0 = max_i |d0_i|, D1 = max_i |d1_i| (Theorem 2 with σ → 0).
pub fn d_measure(f: f64, d0: f64, d1: f64, lambda: f64, l: f64) -> f64 {
    2.0 / lambda * f + d0 + d1 / l
}

/// The table's columns for N agents, in order; `inputs`: the sweep has tabulated inputs, whose
/// factor per instance follows the noise amplitudes (`inputs_scale`).
pub fn columns(n: usize, inputs: bool) -> Vec<String> {
    let mut c: Vec<String> = [INSTANCE, "D0", "D1", "A", "A0", "A1"]
        .map(String::from)
        .to_vec();
    c.extend((1..=n).map(|i| format!("k_{i}")));
    c.extend(["phase_r", "phase_q", "phase_f", "phase_d0", "phase_d1"].map(String::from));
    c.extend(["noise_d0", "noise_d1", "noise_f"].map(String::from));
    if inputs {
        c.push(INPUTS_SCALE.into());
    }
    c.extend((1..=n).map(|i| format!("{C_TILDE_PREFIX}{i}")));
    for w in ["sup", "settled", "final"] {
        c.extend(["track_max", "est_max", "sync", "J"].map(|m| format!("{m}_{w}")));
    }
    c.extend((1..=n).map(|i| format!("track_{i}_settled")));
    c.extend((1..=n).map(|i| format!("est_{i}_settled")));
    c.extend(["r_sup", "q_sup", "f_sup", "d0_sup", "d1_sup", D_MEASURE].map(String::from));
    for k in 1..=4 {
        c.extend(THEOREM_FIELDS.map(|m| theorem_column(k, m)));
    }
    c
}

/// One row of the table for global instance `b` (NaN where a value does not exist, written as
/// an empty CSV field, null in JSONL and Parquet). Its length is `columns(n, inputs).len()`.
pub fn row(
    b: u64,
    inst: &Instance,
    m: &InstanceMetrics,
    lambda: f64,
    l: f64,
    inputs: bool,
) -> Vec<f64> {
    let mut r = vec![b as f64];
    let a = &inst.amplitudes;
    r.extend([a.D0, a.D1, a.A, a.A0, a.A1]);
    r.extend(&inst.gains);
    let p = &inst.phases;
    r.extend([p.r, p.q, p.f, p.d0, p.d1]);
    let z = &inst.noise;
    r.extend([z.d0, z.d1, z.f]);
    if inputs {
        r.push(inst.inputs_scale);
    }
    let n = inst.gains.len();
    match &m.theorems {
        Some(th) => r.extend(th.asymptotic[1].theorem_gain.clone().unwrap_or_default()),
        None => r.extend(vec![f64::NAN; n]),
    }
    for s in [&m.sup, &m.settled] {
        r.extend([max_of(&s.track), max_of(&s.est), s.sync, s.j]);
    }
    r.extend([m.last.track_max(), m.last.est_max(), m.last.sync, m.last.j]);
    r.extend(&m.settled.track);
    r.extend(&m.settled.est);
    let inp = &m.inputs;
    let (f, d0, d1) = (max_of(&inp.f), max_of(&inp.d0), max_of(&inp.d1));
    r.extend([
        inp.r,
        max_of(&inp.q),
        f,
        d0,
        d1,
        d_measure(f, d0, d1, lambda, l),
    ]);
    for k in 0..4 {
        match &m.theorems {
            Some(th) => {
                let o = &th.outcomes[k];
                let asym = th.asymptotic[k].max_ratio().unwrap_or(f64::NAN);
                r.extend([
                    o.worst_ratio,
                    o.worst_ratio_with_tol,
                    o.worst_t,
                    o.violations as f64,
                    asym,
                ]);
            }
            None => r.extend([f64::NAN; 5]),
        }
    }
    r
}

/// A value as a CSV field: the shortest decimal that reads back to the same bits, empty for NaN.
pub fn field(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        v.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_columns_exist_once() {
        let cols = columns(3, false);
        assert!(!cols.iter().any(|c| c == INPUTS_SCALE));
        assert_eq!(
            columns(3, true)
                .iter()
                .filter(|c| *c == INPUTS_SCALE)
                .count(),
            1
        );
        for name in [INSTANCE, D_MEASURE, TRACK_MAX_SETTLED] {
            assert_eq!(cols.iter().filter(|c| *c == name).count(), 1, "{name}");
        }
        for k in 1..=4 {
            for f in THEOREM_FIELDS {
                assert_eq!(
                    cols.iter().filter(|c| **c == theorem_column(k, f)).count(),
                    1
                );
            }
        }
        assert_eq!(
            cols.iter()
                .filter(|c| c.starts_with(C_TILDE_PREFIX))
                .count(),
            3
        );
        assert_eq!(cols[0], INSTANCE);
    }
}
