//! Tabulated inputs: d0_i, d1_i and f_i given as piecewise-constant time series (recorded
//! disturbances, or the worst-case inputs of [`crate::gains`]), added to the scenario's closed-form
//! signals.
//!
//! A table has one row per step, or one row per hold interval:
//! - without a `t` column, row n is the value at t_n = n dt, n = 0..steps (steps + 1 rows; row 0
//!   enters only the input measures at t = 0, since backward Euler uses the inputs at t_{n+1});
//! - with a `t` column of increasing hold start times (the first 0), a row holds on
//!   [t_k, t_{k+1}) and the last one to the end of the run.
//!
//! Columns (agents 1-based as in the paper, any subset, a missing one is zero):
//! `d0_i`, `d1_i`, `f_i` (uniform in x) and `f_i_j` (f_i at node j = 0..M).

use crate::error::{Error, Result};
use std::path::Path;

/// What one column of a table feeds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Channel {
    /// d0 of agent i (0-based).
    D0(usize),
    /// d1 of agent i.
    D1(usize),
    /// f of agent i, uniform in x.
    F(usize),
    /// f of agent i at node j.
    FNode(usize, usize),
}

impl Channel {
    /// The CSV column name (agents 1-based).
    pub fn name(self) -> String {
        match self {
            Channel::D0(i) => format!("d0_{}", i + 1),
            Channel::D1(i) => format!("d1_{}", i + 1),
            Channel::F(i) => format!("f_{}", i + 1),
            Channel::FNode(i, j) => format!("f_{}_{j}", i + 1),
        }
    }

    /// Parses a column name (`d0_2`, `f_1`, `f_3_17`).
    pub fn parse(name: &str) -> Option<Channel> {
        let agent = |s: &str| s.parse::<usize>().ok().filter(|&i| i >= 1).map(|i| i - 1);
        if let Some(rest) = name.strip_prefix("d0_") {
            return agent(rest).map(Channel::D0);
        }
        if let Some(rest) = name.strip_prefix("d1_") {
            return agent(rest).map(Channel::D1);
        }
        let rest = name.strip_prefix("f_")?;
        match rest.split_once('_') {
            None => agent(rest).map(Channel::F),
            Some((i, j)) => Some(Channel::FNode(agent(i)?, j.parse().ok()?)),
        }
    }

    fn agent(self) -> usize {
        match self {
            Channel::D0(i) | Channel::D1(i) | Channel::F(i) | Channel::FNode(i, _) => i,
        }
    }
}

/// A table of piecewise-constant inputs (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct InputTable {
    /// Hold start times, or `None` for one row per step.
    pub t: Option<Vec<f64>>,
    /// The columns, each with one value per row.
    pub columns: Vec<(Channel, Vec<f64>)>,
    /// Where the table came from (a file name, for error messages and the manifest).
    pub origin: String,
}

impl InputTable {
    /// A table with one row per step: `columns[c].1[n]` is the value at t_n = n dt.
    pub fn per_step(columns: Vec<(Channel, Vec<f64>)>, origin: &str) -> Result<InputTable> {
        let table = InputTable {
            t: None,
            columns,
            origin: origin.into(),
        };
        table.check_shape()?;
        Ok(table)
    }

    pub fn rows(&self) -> usize {
        match &self.t {
            Some(t) => t.len(),
            None => self.columns.first().map_or(0, |c| c.1.len()),
        }
    }

    /// Reads a CSV table (header row of column names, then numbers).
    pub fn read_csv(path: &Path) -> Result<InputTable> {
        let origin = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
        Self::from_csv_reader(file, &origin)
    }

    /// Parses CSV text; `origin` names it in errors.
    pub fn from_csv_reader(reader: impl std::io::Read, origin: &str) -> Result<InputTable> {
        let mut rd = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(reader);
        let bad = |msg: String| Error::input(format!("inputs '{origin}': {msg}"));
        let header = rd
            .headers()
            .map_err(|e| bad(format!("cannot read the header: {e}")))?
            .clone();
        let mut time_col = None;
        let mut channels = Vec::new();
        for (c, name) in header.iter().enumerate() {
            if name == "t" {
                if time_col.replace(c).is_some() {
                    return Err(bad("column 't' appears twice".into()));
                }
                continue;
            }
            let ch = Channel::parse(name).ok_or_else(|| {
                bad(format!(
                    "unknown column '{name}' (known: t, d0_i, d1_i, f_i, f_i_j with agents i from 1 and nodes j from 0)"
                ))
            })?;
            if channels.iter().any(|&(_, other)| other == ch) {
                return Err(bad(format!("column '{name}' appears twice")));
            }
            channels.push((c, ch));
        }
        if channels.is_empty() {
            return Err(bad("no input column (d0_i, d1_i, f_i or f_i_j)".into()));
        }
        let mut t = time_col.map(|_| Vec::new());
        let mut columns: Vec<(Channel, Vec<f64>)> =
            channels.iter().map(|&(_, ch)| (ch, Vec::new())).collect();
        for (row, record) in rd.records().enumerate() {
            let record = record.map_err(|e| bad(format!("row {}: {e}", row + 1)))?;
            if record.len() != header.len() {
                return Err(bad(format!(
                    "row {} has {} fields, the header {}",
                    row + 1,
                    record.len(),
                    header.len()
                )));
            }
            let number = |c: usize| -> Result<f64> {
                let text = &record[c];
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    _ => Err(bad(format!(
                        "row {}, column '{}': '{text}' is not a finite number",
                        row + 1,
                        &header[c]
                    ))),
                }
            };
            if let (Some(c), Some(t)) = (time_col, t.as_mut()) {
                t.push(number(c)?);
            }
            for (k, &(c, _)) in channels.iter().enumerate() {
                columns[k].1.push(number(c)?);
            }
        }
        let table = InputTable {
            t,
            columns,
            origin: origin.into(),
        };
        table.check_shape()?;
        Ok(table)
    }

    fn check_shape(&self) -> Result<()> {
        let bad = |msg: String| Error::input(format!("inputs '{}': {msg}", self.origin));
        let rows = self.rows();
        if rows == 0 {
            return Err(bad("the table has no rows".into()));
        }
        for (ch, values) in &self.columns {
            if values.len() != rows {
                return Err(bad(format!(
                    "column '{}' has {} values for {rows} rows",
                    ch.name(),
                    values.len()
                )));
            }
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "row {}, column '{}' is not finite ({})",
                    k + 1,
                    ch.name(),
                    values[k]
                )));
            }
        }
        if let Some(t) = &self.t {
            if t[0] != 0.0 {
                return Err(bad(format!("the first hold starts at t = {}, not 0", t[0])));
            }
            if let Some(k) = (1..rows).find(|&k| !(t[k] > t[k - 1])) {
                return Err(bad(format!(
                    "t must increase: row {} has t = {} after {}",
                    k + 1,
                    t[k],
                    t[k - 1]
                )));
            }
        }
        Ok(())
    }

    /// Resolves the table on a run's grid: N agents, M intervals, `steps` steps of `dt`.
    pub fn resolve(&self, n: usize, m: usize, steps: usize, dt: f64) -> Result<StepInputs> {
        let bad = |msg: String| Error::input(format!("inputs '{}': {msg}", self.origin));
        for &(ch, _) in &self.columns {
            if ch.agent() >= n {
                return Err(bad(format!(
                    "column '{}' names agent {} of a network of {n}",
                    ch.name(),
                    ch.agent() + 1
                )));
            }
            if let Channel::FNode(_, j) = ch
                && j > m
            {
                return Err(bad(format!(
                    "column '{}' names node {j} of a grid with nodes 0..{m}",
                    ch.name()
                )));
            }
        }
        let rows = self.rows();
        let row_of_step: Vec<u32> = match &self.t {
            None => {
                if rows != steps + 1 {
                    return Err(bad(format!(
                        "{rows} rows; a table without a 't' column needs one row per step plus one for t = 0: {} rows for {steps} steps (or add a 't' column of hold start times)",
                        steps + 1
                    )));
                }
                (0..=steps as u32).collect()
            }
            Some(t) => {
                let mut k = 0usize;
                (0..=steps)
                    .map(|s| {
                        let ts = s as f64 * dt * (1.0 + 1e-12);
                        while k + 1 < rows && t[k + 1] <= ts {
                            k += 1;
                        }
                        k as u32
                    })
                    .collect()
            }
        };
        let mut out = StepInputs {
            origin: self.origin.clone(),
            n,
            nodes: m + 1,
            row_of_step,
            d0: None,
            d1: None,
            f: None,
            f_node: None,
        };
        let dense = |slot: &mut Option<Vec<f64>>, width: usize, at: usize, values: &[f64]| {
            let v = slot.get_or_insert_with(|| vec![0.0; rows * width]);
            for (row, &x) in values.iter().enumerate() {
                v[row * width + at] = x;
            }
        };
        let nodes = m + 1;
        for (ch, values) in &self.columns {
            match *ch {
                Channel::D0(i) => dense(&mut out.d0, n, i, values),
                Channel::D1(i) => dense(&mut out.d1, n, i, values),
                Channel::F(i) => dense(&mut out.f, n, i, values),
                Channel::FNode(i, j) => dense(&mut out.f_node, n * nodes, i * nodes + j, values),
            }
        }
        Ok(out)
    }
}

/// A table resolved on a run's grid: dense rows and the row each step uses.
#[derive(Clone, Debug, PartialEq)]
pub struct StepInputs {
    /// The table's origin (a file name).
    pub origin: String,
    pub n: usize,
    /// Nodes per f profile (M + 1).
    pub nodes: usize,
    /// The row step s (t = s dt, s = 0..steps) uses.
    pub row_of_step: Vec<u32>,
    /// `row * N + i`
    pub d0: Option<Vec<f64>>,
    pub d1: Option<Vec<f64>>,
    pub f: Option<Vec<f64>>,
    /// `(row * N + i) * nodes + j`
    pub f_node: Option<Vec<f64>>,
}

impl StepInputs {
    /// True when some f value is tabulated (the kernels then take their f path).
    pub fn has_f(&self) -> bool {
        self.f.is_some() || self.f_node.is_some()
    }

    /// Why only the CPU backend takes these inputs, if it does: f per node (`f_i_j` columns;
    /// the GPU kernels form f from waves and per-step values only). The one place of this
    /// rule: `Engine::select_for` routes `auto` to the CPU by it (through
    /// `Batch::cpu_only`), and the GPU backend refuses such a batch with this text.
    pub fn cpu_only(&self) -> Option<String> {
        self.f_node.as_ref().map(|_| {
            format!(
                "tabulated f per node (f_i_j columns of '{}') runs on the cpu backend only: use --backend cpu",
                self.origin
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<InputTable> {
        InputTable::from_csv_reader(text.as_bytes(), "test.csv")
    }

    #[test]
    fn column_names_round_trip() {
        for ch in [
            Channel::D0(0),
            Channel::D1(4),
            Channel::F(2),
            Channel::FNode(1, 0),
            Channel::FNode(0, 100),
        ] {
            assert_eq!(Channel::parse(&ch.name()), Some(ch));
        }
        for bad in ["d0_0", "d2_1", "f_", "f_1_", "f_x", "u_1", "d0_-1"] {
            assert_eq!(Channel::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn hold_intervals_map_to_steps() {
        let t = parse("t,d0_1\n0,1\n0.002,2\n0.005,3\n").unwrap();
        let s = t.resolve(2, 4, 7, 1e-3).unwrap();
        // steps 0..=7 at t = 0, 1e-3, ..: rows 0,0,1,1,1,2,2,2
        assert_eq!(s.row_of_step, vec![0, 0, 1, 1, 1, 2, 2, 2]);
        assert_eq!(s.d0.as_deref(), Some(&[1.0, 0.0, 2.0, 0.0, 3.0, 0.0][..]));
        assert!(s.d1.is_none() && !s.has_f());
    }

    #[test]
    fn per_step_tables_need_one_row_per_step_and_one_for_t0() {
        let t = parse("d1_2,f_1_3\n1,2\n3,4\n5,6\n").unwrap();
        let s = t.resolve(2, 4, 2, 0.5).unwrap();
        assert_eq!(s.row_of_step, vec![0, 1, 2]);
        assert_eq!(s.d1.as_deref(), Some(&[0.0, 1.0, 0.0, 3.0, 0.0, 5.0][..]));
        let f = s.f_node.unwrap();
        assert_eq!(f.len(), 3 * 2 * 5);
        assert_eq!((f[3], f[10 + 3], f[20 + 3]), (2.0, 4.0, 6.0));
        let e = t.resolve(2, 4, 3, 0.5).unwrap_err().to_string();
        assert!(
            e.contains("3 rows") && e.contains("4 rows for 3 steps"),
            "{e}"
        );
    }

    #[test]
    fn bad_tables_are_refused_with_the_reason() {
        let cases = [
            ("d0_1\n", "no rows"),
            ("t\n0\n", "no input column"),
            ("d0_1,x\n1,2\n", "unknown column 'x'"),
            ("d0_1,d0_1\n1,2\n", "appears twice"),
            (
                "d0_1\nnan\n",
                "row 1, column 'd0_1': 'nan' is not a finite number",
            ),
            ("d0_1\n1\ninf\n", "row 2"),
            ("d0_1\nabc\n", "'abc' is not a finite number"),
            ("t,d0_1\n0.1,1\n", "first hold starts at t = 0.1"),
            ("t,d0_1\n0,1\n0,2\n", "t must increase"),
            ("d0_1,d1_1\n1,2\n3\n", "row 2"),
        ];
        for (text, want) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
            assert!(e.contains("test.csv"), "{e}");
        }
        let t = parse("d0_3\n1\n2\n").unwrap();
        let e = t.resolve(2, 4, 1, 1.0).unwrap_err().to_string();
        assert!(e.contains("agent 3 of a network of 2"), "{e}");
        let t = parse("f_1_5\n1\n2\n").unwrap();
        let e = t.resolve(2, 4, 1, 1.0).unwrap_err().to_string();
        assert!(e.contains("node 5 of a grid with nodes 0..4"), "{e}");
    }
}
