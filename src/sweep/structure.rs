//! Structure sweeps: the `[structure]` table varies the model (N, α, λ, l) and the scheme (M, dt,
//! T) over finite distributions. Their Cartesian product are the sweep's *cells*; every cell holds
//! `instances` instances drawn from the other distributions as in a plain sweep, and a chunk never
//! mixes cells, so every backend keeps running homogeneous batches (one GPU shader per distinct
//! shape, compiled once by the engine's pipeline cache).
//!
//! Ids: the table's `instance` of instance j of cell c is c·instances + j (the rows are cell-major);
//! its draws use the counter id c·2⁴⁰ + j ([`draw_id`]), so they depend only on (seed, c, j) and
//! cell 0 of a structure sweep draws exactly what the plain sweep draws.

use super::spec::{Dist, SweepSpec};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

pub use crate::reports::sweep_table::{CELL, CELL_KEYS as KEYS};

/// Instances per cell at most, so that a draw id c·2⁴⁰ + j keeps the cell in its high bits.
pub const MAX_CELL_INSTANCES: u64 = 1 << 40;

/// At most this many cells (each runs its own batches; a larger product is a typo).
pub const MAX_CELLS: u64 = 10_000;

/// `[structure]`: a finite distribution (fixed, choice, grid) per parameter, or none (the
/// spec's top-level value).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agents: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub l: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<Dist>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_end: Option<Dist>,
}

impl StructureSpec {
    /// No key given: a plain sweep (the table has no cell columns).
    pub fn is_empty(&self) -> bool {
        self.entries().iter().all(|(_, d)| d.is_none())
    }

    fn entries(&self) -> [(&'static str, Option<&Dist>); 7] {
        [
            ("agents", self.agents.as_ref()),
            ("alpha", self.alpha.as_ref()),
            ("lambda", self.lambda.as_ref()),
            ("l", self.l.as_ref()),
            ("grid", self.grid.as_ref()),
            ("dt", self.dt.as_ref()),
            ("t_end", self.t_end.as_ref()),
        ]
    }

    /// The keys given in `[structure]`, in the order of [`KEYS`].
    pub fn keys(&self) -> Vec<&'static str> {
        self.entries()
            .iter()
            .filter(|(_, d)| d.is_some())
            .map(|(k, _)| *k)
            .collect()
    }

    /// The number of cells (the product of the value counts; 1 without structure), without
    /// validating the values.
    pub fn cell_count(&self) -> u64 {
        self.entries()
            .iter()
            .filter_map(|(_, d)| d.map(|d| d.finite_len().unwrap_or(1) as u64))
            .fold(1u64, |a, b| a.saturating_mul(b))
    }
}

/// The parameters of one cell: the model's N, α, λ, l and the scheme's M, dt, T.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellParams {
    pub agents: usize,
    pub alpha: f64,
    pub lambda: f64,
    pub l: f64,
    pub grid: usize,
    pub dt: f64,
    pub t_end: f64,
}

impl CellParams {
    /// The parameters a plain spec gives: its scenario's N, α, λ, l (with the overrides) and
    /// its M, dt, T.
    pub fn of(sc: &crate::model::Scenario, spec: &SweepSpec) -> CellParams {
        CellParams {
            agents: sc.system.n_agents,
            alpha: sc.system.alpha,
            lambda: sc.system.lambda,
            l: sc.system.l,
            grid: spec.grid,
            dt: spec.dt,
            t_end: spec.t_end,
        }
    }

    /// The values in the order of [`KEYS`] (the table's cell columns).
    pub fn values(&self) -> [f64; 7] {
        [
            self.agents as f64,
            self.alpha,
            self.lambda,
            self.l,
            self.grid as f64,
            self.dt,
            self.t_end,
        ]
    }

    /// `N = 5, alpha = 1, lambda = 5, l = 1, M = 100, dt = 0.001, T = 10` (short numbers).
    pub fn describe(&self) -> String {
        self.describe_keys(&KEYS)
    }

    /// The values of `keys` only (e.g. those a structure varies): `N = 5, M = 40`.
    pub fn describe_keys(&self, keys: &[&str]) -> String {
        KEYS.iter()
            .zip(self.values())
            .filter(|(k, _)| keys.contains(k))
            .map(|(k, v)| format!("{} = {v}", crate::reports::sweep_table::cell_symbol(k)))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The counter id of instance j of cell c: the cell in the high bits, so the draws depend only
/// on (seed, c, j), and cell 0 draws what a plain sweep draws.
pub fn draw_id(cell: u64, j: u64) -> u64 {
    (cell << 40) | j
}

/// The cells of `spec`: the Cartesian product of `[structure]` over the spec's own values
/// (`base`: N, α, λ, l of its scenario with the top-level overrides), the first key varying
/// fastest. Refuses distributions that are not finite, non-integer N or M, a key given both at
/// the top level and in `[structure]`, and products beyond [`MAX_CELLS`].
pub fn cells(spec: &SweepSpec, base: CellParams) -> Result<Vec<CellParams>> {
    let s = &spec.structure;
    for (key, top) in [
        ("agents", spec.agents.is_some()),
        ("alpha", spec.alpha.is_some()),
        ("lambda", spec.lambda.is_some()),
        ("l", spec.l.is_some()),
    ] {
        let varied = s.entries().iter().any(|(k, d)| *k == key && d.is_some());
        if top && varied {
            return Err(Error::invalid(
                format!("structure.{key}"),
                format!(
                    "structure.{key}: '{key}' is also given at the top level; give it in one place"
                ),
            ));
        }
    }
    let mut axes: Vec<Vec<f64>> = Vec::with_capacity(KEYS.len());
    for ((key, d), own) in s.entries().into_iter().zip(base.values()) {
        let values = match d {
            None => vec![own],
            Some(d) => {
                let v = d.finite_values().ok_or_else(|| {
                    Error::invalid(format!("structure.{key}"), format!(
                        "structure.{key}: must be a finite distribution (fixed, choice or grid), got {}",
                        d.kind()
                    ))
                })?;
                if v.is_empty() {
                    return Err(Error::invalid(
                        format!("structure.{key}"),
                        format!("structure.{key}: no values"),
                    ));
                }
                if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                    return Err(Error::invalid(
                        format!("structure.{key}"),
                        format!("structure.{key}: values must be finite, got {bad}"),
                    ));
                }
                if matches!(key, "agents" | "grid")
                    && let Some(bad) = v.iter().find(|x| x.fract() != 0.0 || **x < 1.0)
                {
                    return Err(Error::invalid(
                        format!("structure.{key}"),
                        format!(
                            "structure.{key}: values must be whole numbers of at least 1, got {bad}"
                        ),
                    ));
                }
                v
            }
        };
        axes.push(values);
    }
    let count = axes
        .iter()
        .fold(1u64, |a, v| a.saturating_mul(v.len() as u64));
    if count > MAX_CELLS {
        return Err(Error::input(format!(
            "structure: {count} cells, more than {MAX_CELLS}; sweep fewer values per key"
        )));
    }
    if count > 1 && spec.instances > MAX_CELL_INSTANCES {
        return Err(Error::input(format!(
            "instances: at most {MAX_CELL_INSTANCES} per cell in a structure sweep, got {}",
            spec.instances
        )));
    }
    let cells = (0..count)
        .map(|c| {
            let mut rest = c;
            let v: Vec<f64> = axes
                .iter()
                .map(|a| {
                    let x = a[(rest % a.len() as u64) as usize];
                    rest /= a.len() as u64;
                    x
                })
                .collect();
            CellParams {
                agents: v[0] as usize,
                alpha: v[1],
                lambda: v[2],
                l: v[3],
                grid: v[4] as usize,
                dt: v[5],
                t_end: v[6],
            }
        })
        .collect();
    Ok(cells)
}

/// The plain spec of one cell: the cell's values at the top level, no `[structure]`.
pub fn cell_spec(spec: &SweepSpec, p: &CellParams) -> SweepSpec {
    SweepSpec {
        agents: Some(p.agents),
        alpha: Some(p.alpha),
        lambda: Some(p.lambda),
        l: Some(p.l),
        grid: p.grid,
        dt: p.dt,
        t_end: p.t_end,
        structure: StructureSpec::default(),
        ..spec.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<SweepSpec> {
        SweepSpec::parse(text, &[], "test.toml")
    }

    const BASE: CellParams = CellParams {
        agents: 5,
        alpha: 1.0,
        lambda: 5.0,
        l: 1.0,
        grid: 100,
        dt: 1e-3,
        t_end: 10.0,
    };

    #[test]
    fn cells_are_the_cartesian_product_first_key_fastest() {
        let s = spec(
            "instances = 3\n[structure]\ngrid = { dist = \"choice\", values = [40, 80] }\nalpha = { dist = \"grid\", low = 1, high = 2, points = 2 }\nlambda = { dist = \"fixed\", value = 3 }",
        )
        .unwrap();
        assert_eq!(s.structure.cell_count(), 4);
        let c = cells(&s, BASE).unwrap();
        let got: Vec<(f64, usize, f64)> = c.iter().map(|p| (p.alpha, p.grid, p.lambda)).collect();
        assert_eq!(
            got,
            vec![
                (1.0, 40, 3.0),
                (2.0, 40, 3.0),
                (1.0, 80, 3.0),
                (2.0, 80, 3.0)
            ]
        );
        assert!(c.iter().all(|p| p.agents == 5 && p.dt == 1e-3));
        let one = cell_spec(&s, &c[3]);
        assert!(one.structure.is_empty());
        assert_eq!(
            (one.grid, one.alpha, one.lambda),
            (80, Some(2.0), Some(3.0))
        );
    }

    #[test]
    fn bad_structures_are_refused_naming_the_key() {
        for (text, key) in [
            (
                "[structure]\nalpha = { dist = \"uniform\", low = 1, high = 2 }",
                "structure.alpha: must be a finite distribution",
            ),
            (
                "[structure]\ngrid = { dist = \"choice\", values = [40.5] }",
                "structure.grid: values must be whole numbers",
            ),
            (
                "agents = 3\n[structure]\nagents = { dist = \"choice\", values = [2, 3] }",
                "structure.agents: 'agents' is also given",
            ),
            (
                "[structure]\nbogus = { dist = \"fixed\", value = 1 }",
                "bogus",
            ),
        ] {
            let e = spec(&format!("instances = 2\n{text}"))
                .and_then(|s| cells(&s, BASE))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{text:?}: {e}");
        }
    }

    #[test]
    fn draw_ids_keep_the_cell_apart() {
        assert_eq!(draw_id(0, 17), 17);
        assert_eq!(draw_id(3, 17), 3 * (1 << 40) + 17);
    }
}
