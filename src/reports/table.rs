//! A CSV table read whole into columns of f64 (empty or unparsable fields are NaN), for the
//! plots of a sweep's `instances.csv` and of a run's `trace.csv`.

use crate::error::{Error, Result};
use std::path::Path;

pub(crate) struct Columns {
    /// The file's name, for errors.
    name: String,
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Columns {
    pub(crate) fn read(path: &Path) -> Result<Columns> {
        let bad = |e: csv::Error| Error::input(format!("{}: {e}", path.display()));
        let mut rd = csv::Reader::from_path(path).map_err(bad)?;
        let header: Vec<String> = rd
            .headers()
            .map_err(bad)?
            .iter()
            .map(String::from)
            .collect();
        let mut rows = Vec::new();
        for rec in rd.records() {
            let rec = rec.map_err(bad)?;
            rows.push(rec.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect());
        }
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        Ok(Columns { name, header, rows })
    }

    pub(crate) fn rows(&self) -> usize {
        self.rows.len()
    }

    pub(crate) fn has(&self, name: &str) -> bool {
        self.header.iter().any(|h| h == name)
    }

    pub(crate) fn col(&self, name: &str) -> Result<Vec<f64>> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::input(format!("{} has no column '{name}'", self.name)))?;
        Ok(self.rows.iter().map(|r| r[k]).collect())
    }

    /// The rows whose column `name` equals `value` (e.g. one cell of a structure sweep).
    pub(crate) fn rows_where(&self, name: &str, value: f64) -> Result<Columns> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::input(format!("{} has no column '{name}'", self.name)))?;
        Ok(Columns {
            name: self.name.clone(),
            header: self.header.clone(),
            rows: self
                .rows
                .iter()
                .filter(|r| r[k] == value)
                .cloned()
                .collect(),
        })
    }

    pub(crate) fn max_of_prefix(&self, prefix: &str) -> Vec<f64> {
        let ks: Vec<usize> = (0..self.header.len())
            .filter(|&k| self.header[k].starts_with(prefix))
            .collect();
        self.rows
            .iter()
            .map(|r| ks.iter().map(|&k| r[k]).fold(f64::NAN, f64::max))
            .collect()
    }
}
