//! Column statistics of a table too large to hold: count, mean, standard deviation, min, max and
//! exact quantiles, from a few streaming passes over the rows, in memory independent of the
//! number of rows.
//!
//! Quantiles use linear interpolation between the closest ranks (NumPy's default), so they need
//! the order statistics of ranks floor(p (n - 1)) and ceil(p (n - 1)). Each is located by
//! refining a value interval: a pass histograms the values inside it, the bin holding the rank
//! becomes the next interval, until the bin holds few enough values to collect and sort.
//! The passes read the rows in the same order every time, so the results are deterministic.

use crate::error::Result;

/// Values a bin may hold before they are collected and sorted.
const COLLECT_CAP: u64 = 1 << 16;
const BINS: usize = 512;

/// Streaming moments of one column (NaN and infinite values are left out; infinities counted).
#[derive(Clone, Debug, Default)]
struct Moments {
    count: u64,
    infinite: u64,
    sum: f64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    fn push(&mut self, x: f64) {
        if !x.is_finite() {
            self.infinite += x.is_infinite() as u64;
            return;
        }
        if self.count == 0 {
            self.min = x;
            self.max = x;
        }
        self.count += 1;
        self.sum += x;
        let d = x - self.mean;
        self.mean += d / self.count as f64;
        self.m2 += d * (x - self.mean);
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }
}

/// One order statistic being located: the k-th smallest value (0-based).
#[derive(Clone, Debug)]
struct Search {
    k: u64,
    /// The value lies in [lo, hi]; `below` values are < lo.
    lo: f64,
    hi: f64,
    below: u64,
    found: Option<f64>,
}

/// The statistics of one column.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnSummary {
    /// Finite values (the statistics are over these).
    pub count: u64,
    /// Infinite values (e.g. a ratio to a zero bound), left out of the statistics.
    pub infinite: u64,
    /// Plain sum in row order (exact for integer columns below 2^53).
    pub sum: f64,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    /// The requested quantiles, in order.
    pub quantiles: Vec<f64>,
}

/// `rows(f)` must call `f` once per row, in the same order on every call.
pub fn summarize(
    columns: usize,
    probabilities: &[f64],
    rows: &mut dyn FnMut(&mut dyn FnMut(&[f64])) -> Result<()>,
) -> Result<Vec<ColumnSummary>> {
    let mut moments = vec![Moments::default(); columns];
    rows(&mut |r| {
        for (m, &x) in moments.iter_mut().zip(r) {
            m.push(x);
        }
    })?;
    // the ranks each column needs
    let mut searches: Vec<Vec<Search>> = moments
        .iter()
        .map(|m| {
            if m.count == 0 {
                return vec![];
            }
            let mut ks: Vec<u64> = probabilities
                .iter()
                .flat_map(|p| {
                    let pos = p * (m.count - 1) as f64;
                    [pos.floor() as u64, pos.ceil() as u64]
                })
                .collect();
            ks.sort();
            ks.dedup();
            ks.into_iter()
                .map(|k| Search {
                    k,
                    lo: m.min,
                    hi: m.max,
                    below: 0,
                    found: None,
                })
                .collect()
        })
        .collect();
    for s in searches.iter_mut().flatten() {
        if s.lo == s.hi {
            s.found = Some(s.lo);
        }
    }
    // Refine until every search can collect its candidates. A pass records, per bin of each
    // pending search, the count and the smallest and largest value; the bin map is monotone in
    // x, so the values of a bin are exactly those in [its min, its max].
    for _ in 0..64 {
        if searches.iter().flatten().all(|s| s.found.is_some()) {
            break;
        }
        let fresh = || vec![(0u64, f64::INFINITY, f64::NEG_INFINITY); BINS];
        let mut hist: Vec<Vec<Vec<(u64, f64, f64)>>> = searches
            .iter()
            .map(|c| c.iter().map(|_| fresh()).collect())
            .collect();
        let bin = |s: &Search, x: f64| -> usize {
            (((x - s.lo) / (s.hi - s.lo) * BINS as f64) as usize).min(BINS - 1)
        };
        rows(&mut |r| {
            for (c, col) in searches.iter().enumerate() {
                let x = r[c];
                for (k, s) in col.iter().enumerate() {
                    if s.found.is_none() && x >= s.lo && x <= s.hi {
                        let h = &mut hist[c][k][bin(s, x)];
                        h.0 += 1;
                        h.1 = h.1.min(x);
                        h.2 = h.2.max(x);
                    }
                }
            }
        })?;
        // narrow each pending search to the bin holding its rank; mark small bins for collection
        let mut collect: Vec<Vec<bool>> = Vec::new();
        for (c, col) in searches.iter_mut().enumerate() {
            let mut marks = Vec::new();
            for (k, s) in col.iter_mut().enumerate() {
                if s.found.is_some() {
                    marks.push(false);
                    continue;
                }
                let mut below = s.below;
                let mut chosen = None;
                for &(n, lo, hi) in &hist[c][k] {
                    if s.k < below + n {
                        chosen = Some((n, lo, hi));
                        break;
                    }
                    below += n;
                }
                let (n, lo, hi) = chosen.expect("the rank lies inside the interval");
                s.lo = lo;
                s.hi = hi;
                s.below = below;
                if lo == hi {
                    s.found = Some(lo);
                }
                marks.push(s.found.is_none() && n <= COLLECT_CAP);
            }
            collect.push(marks);
        }
        if !collect.iter().flatten().any(|&m| m) {
            continue;
        }
        let mut values: Vec<Vec<Vec<f64>>> = collect
            .iter()
            .map(|r| r.iter().map(|_| Vec::new()).collect())
            .collect();
        rows(&mut |r| {
            for (c, marks) in collect.iter().enumerate() {
                for (k, &m) in marks.iter().enumerate() {
                    let s = &searches[c][k];
                    if m && r[c] >= s.lo && r[c] <= s.hi {
                        values[c][k].push(r[c]);
                    }
                }
            }
        })?;
        for (c, marks) in collect.iter().enumerate() {
            for (k, &m) in marks.iter().enumerate() {
                if m {
                    let v = &mut values[c][k];
                    v.sort_by(f64::total_cmp);
                    let s = &mut searches[c][k];
                    s.found = v.get((s.k - s.below) as usize).copied();
                }
            }
        }
    }
    Ok(moments
        .iter()
        .zip(&searches)
        .map(|(m, col)| {
            let order = |k: u64| {
                col.iter()
                    .find(|s| s.k == k)
                    .and_then(|s| s.found)
                    .unwrap_or(f64::NAN)
            };
            let quantiles = probabilities
                .iter()
                .map(|p| {
                    if m.count == 0 {
                        return f64::NAN;
                    }
                    let pos = p * (m.count - 1) as f64;
                    let (a, b) = (order(pos.floor() as u64), order(pos.ceil() as u64));
                    a + (b - a) * (pos - pos.floor())
                })
                .collect();
            ColumnSummary {
                count: m.count,
                infinite: m.infinite,
                sum: m.sum,
                mean: if m.count > 0 { m.mean } else { f64::NAN },
                std: if m.count > 0 {
                    (m.m2 / m.count as f64).sqrt()
                } else {
                    f64::NAN
                },
                min: if m.count > 0 { m.min } else { f64::NAN },
                max: if m.count > 0 { m.max } else { f64::NAN },
                quantiles,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exact(mut v: Vec<f64>, p: f64) -> f64 {
        v.sort_by(f64::total_cmp);
        let pos = p * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    }

    #[test]
    fn quantiles_are_exact_on_hard_columns() {
        let n = 300_000usize;
        let mut state = 1u64;
        let mut rnd = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // uniform with a few infinities; heavy-tailed (forces refinement past the first
        // histogram); many ties; constant
        let cols: Vec<Vec<f64>> = vec![
            (0..n)
                .map(|i| if i % 1000 == 7 { f64::INFINITY } else { rnd() })
                .collect(),
            (0..n)
                .map(|_| {
                    let u = rnd();
                    1e-6 / (1.0 - u).powi(3)
                })
                .collect(),
            (0..n).map(|_| (rnd() * 4.0).floor()).collect(),
            vec![2.5; n],
        ];
        let ps = [0.05, 0.5, 0.95];
        let mut rows = |f: &mut dyn FnMut(&[f64])| -> Result<()> {
            for i in 0..n {
                f(&[cols[0][i], cols[1][i], cols[2][i], cols[3][i]]);
            }
            Ok(())
        };
        let out = summarize(4, &ps, &mut rows).unwrap();
        assert_eq!(out[0].infinite, 300);
        for (c, col) in cols.iter().enumerate() {
            let col: Vec<f64> = col.iter().copied().filter(|x| x.is_finite()).collect();
            for (q, &p) in ps.iter().enumerate() {
                assert_eq!(
                    out[c].quantiles[q],
                    exact(col.clone(), p),
                    "column {c}, p {p}"
                );
            }
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            assert!((out[c].mean - mean).abs() <= 1e-12 * mean.abs().max(1.0));
            assert_eq!(
                out[c].max,
                col.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            );
            assert_eq!(out[c].count, col.len() as u64);
        }
    }
}
