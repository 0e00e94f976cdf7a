//! The paper's Theorems 1-4: their constants and bounds, exactly as printed (Section 3,
//! `theorem-1`, `track-error`, `original main result`, `theorem 4`).
//!
//! Indices are 1-based in the paper and cyclic (agent 0 is agent N); here agents are 0-based and
//! `k(i)` wraps. sigma in (0, lambda) is free in every theorem, so a bound is evaluated as the
//! minimum over a grid of sigma values: the tightest bound the theorem gives at that time.

pub mod check;
mod constants;

use crate::error::{Error, Result};
use crate::model::GainRange;
use serde::Serialize;

/// The constants of Theorems 2 and 3 for gains k_1..k_N and Robin coefficient l.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Constants {
    /// 𝒩 = prod k_i / l^N
    #[serde(rename = "calN")]
    pub cal_n: f64,
    /// M_i as printed (for i = N it includes the term 𝒩, see `docs/theorems.md`).
    #[serde(rename = "M")]
    pub m: Vec<f64>,
    /// C_i = M_i / (1 - 𝒩)
    #[serde(rename = "C")]
    pub c: Vec<f64>,
    /// C̃_i = 1 + (k_i / l) C_{i-1}
    #[serde(rename = "C_tilde")]
    pub c_tilde: Vec<f64>,
    /// H_{i,j} (row i, column j)
    #[serde(rename = "H")]
    pub h: Vec<Vec<f64>>,
    /// H̃_{i,j} = k_j H_{i-1,j-1} / (l (1 - 𝒩)) + |k_i - k_j| / l
    #[serde(rename = "H_tilde")]
    pub h_tilde: Vec<Vec<f64>>,
}

impl Constants {
    /// The constants for `gains` (k_i in (0, l) unless `range` is `Unproven`; 𝒩 < 1 always).
    pub fn new(gains: &[f64], l: f64, range: GainRange) -> Result<Constants> {
        let n = gains.len();
        if n < 2 {
            return Err(Error::invalid(
                "agents",
                format!("the network needs at least 2 agents, got {n}"),
            ));
        }
        crate::model::positive("l", l)?;
        for (i, &k) in gains.iter().enumerate() {
            range.check(i, k, l)?;
        }
        // O(N^2) by the proof's recursion, every product range-safe (see `constants`)
        let cycle = constants::Cycle::new(gains, l);
        let cal_n = cycle.cal_n();
        if !(cal_n.abs() < 1.0) {
            return Err(Error::invalid(
                "gains",
                format!(
                    "prod k_i / l^N = {cal_n} is not below 1: the cycle does not contract and the theorems give no bound"
                ),
            ));
        }
        let m = cycle.m();
        let c: Vec<f64> = m.iter().map(|&mi| mi / (1.0 - cal_n)).collect();
        // C~_i = 1 + (k_i / l) C_{i-1}, cyclic
        let c_tilde: Vec<f64> = (0..n)
            .map(|i| 1.0 + gains[i] / l * c[(i + n - 1) % n])
            .collect();
        let h = cycle.h(gains, l);
        // H~_{i,j} = k_j H_{i-1,j-1} / (l (1 - calN)) + |k_i - k_j| / l, cyclic
        let h_tilde: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                let hm = &h[(i + n - 1) % n];
                (0..n)
                    .map(|j| {
                        gains[j] * hm[(j + n - 1) % n] / (l * (1.0 - cal_n))
                            + (gains[i] - gains[j]).abs() / l
                    })
                    .collect()
            })
            .collect();
        Ok(Constants {
            cal_n,
            m,
            c,
            c_tilde,
            h,
            h_tilde,
        })
    }

    pub fn n(&self) -> usize {
        self.m.len()
    }
}

/// `pdesync constants --json`: the constants of Theorems 2-3 for `gains` and `l` (as
/// [`Constants`] serialises them), the inputs, and the well-posedness determinant det(M) —
/// its value where f64 holds it (null beyond), always its sign and log10 |det|.
pub fn constants_report(
    gains: &[f64],
    l: f64,
    alpha: f64,
    range: GainRange,
) -> Result<serde_json::Value> {
    crate::model::positive("alpha", alpha)?;
    let c = Constants::new(gains, l, range)?;
    let det = LogDet::new(gains, l, alpha);
    let mut v = serde_json::to_value(&c).expect("plain numbers serialise");
    v["gains"] = serde_json::json!(gains);
    v["l"] = serde_json::json!(l);
    v["alpha"] = serde_json::json!(alpha);
    let value = det.value();
    v["det_M"] = serde_json::json!(value.is_finite().then_some(value));
    v["det_M_sign"] = serde_json::json!(det.sign);
    v["det_M_log10_abs"] = serde_json::json!(det.log10_abs);
    Ok(v)
}

/// det(M) for M = gamma cosh(gamma) I - sinh(gamma) B, gamma = 1/sqrt(alpha) (Section 4,
/// proof of Proposition `matchala`), by the paper's closed form
/// sinh^N(gamma) ((gamma coth gamma + l)^N - prod k_i). Positive means M is invertible.
pub fn well_posedness_det(gains: &[f64], l: f64, alpha: f64) -> f64 {
    let n = gains.len() as i32;
    let g = 1.0 / alpha.sqrt();
    g.sinh().powi(n) * ((g / g.tanh() + l).powi(n) - gains.iter().product::<f64>())
}

/// det(M) as a sign and a base-10 logarithm of its magnitude: the closed form of
/// [`well_posedness_det`] evaluated in logs, so that large N neither overflows (sinh^N and
/// (γ coth γ + l)^N pass 1e308 near N = 450 at α = 1) nor loses the sign to inf - inf:
/// ln|det| = N ln sinh γ + N ln c + ln|1 - P / c^N|, c = γ coth γ + l, P = ∏ k_i, with
/// P / c^N = ±exp(Σ ln|k_i| - N ln c) and ln|1 - x| by ln_1p.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LogDet {
    /// -1, 0 or 1.
    pub sign: f64,
    /// log10 |det(M)| (-inf when det(M) = 0).
    pub log10_abs: f64,
}

impl LogDet {
    pub fn new(gains: &[f64], l: f64, alpha: f64) -> LogDet {
        let n = gains.len() as f64;
        let g = 1.0 / alpha.sqrt();
        // ln sinh γ without overflow: γ + ln(1 - e^{-2γ}) - ln 2
        let ln_sinh = g + (-(-2.0 * g).exp()).ln_1p() - std::f64::consts::LN_2;
        let c = g / g.tanh() + l;
        let p_sign = gains.iter().fold(1.0, |s, &k| s * k.signum());
        let ln_p: f64 = gains.iter().map(|k| k.abs().ln()).sum();
        // x = P / c^N, c > 0 for l > -γ coth γ
        let x = p_sign * (ln_p - n * c.ln()).exp();
        let (one_minus_x_sign, ln_one_minus_x) = if x < 1.0 {
            (1.0, (-x).ln_1p())
        } else if x == 1.0 {
            (0.0, f64::NEG_INFINITY)
        } else {
            // |1 - x| = x - 1 = x (1 - 1/x)
            (-1.0, x.ln() + (-1.0 / x).ln_1p())
        };
        let ln_abs = n * ln_sinh + n * c.ln() + ln_one_minus_x;
        LogDet {
            sign: one_minus_x_sign,
            log10_abs: ln_abs / std::f64::consts::LN_10,
        }
    }

    /// det(M) itself (±inf where it exceeds f64's range).
    pub fn value(&self) -> f64 {
        self.sign * 10f64.powf(self.log10_abs)
    }

    /// M is invertible and the problem well posed.
    pub fn positive(&self) -> bool {
        self.sign > 0.0
    }

    /// `1.234567e+4567`, also beyond f64's range.
    pub fn display(&self) -> String {
        if self.sign == 0.0 {
            return "0".into();
        }
        let e = self.log10_abs.floor();
        let mantissa = 10f64.powf(self.log10_abs - e);
        let sign = if self.sign < 0.0 { "-" } else { "" };
        format!("{sign}{mantissa:.6}e{e}")
    }
}

/// The matrix B of Section 4: -l on the diagonal, k_1 at (1, N), k_i at (i, i-1).
pub fn coupling_matrix(gains: &[f64], l: f64) -> nalgebra::DMatrix<f64> {
    let n = gains.len();
    let mut b = nalgebra::DMatrix::from_element(n, n, 0.0);
    for i in 0..n {
        b[(i, i)] = -l;
        b[(i, (i + n - 1) % n)] += gains[i];
    }
    b
}

/// The sigma values over which every bound is minimised (with g = 1/(lambda - sigma)):
/// `points` values evenly inside
/// (0, lambda), sigma_k = lambda (k + 1) / (points + 1).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SigmaGrid {
    pub sigma: Vec<f64>,
    /// 1 / (lambda - sigma_k), the weight of the in-domain disturbance in every bound.
    #[serde(skip)]
    pub inv_gap: Vec<f64>,
}

impl SigmaGrid {
    pub const DEFAULT_POINTS: usize = 64;

    pub fn even(lambda: f64, points: usize) -> Result<SigmaGrid> {
        if points == 0 {
            return Err(Error::invalid(
                "sigma-points",
                "the sigma grid needs at least one point",
            ));
        }
        SigmaGrid::from_values(
            (1..=points)
                .map(|k| lambda * k as f64 / (points + 1) as f64)
                .collect(),
            lambda,
        )
    }

    /// An explicit grid; every point must lie in (0, lambda). Sorted and deduplicated.
    pub fn from_values(mut sigma: Vec<f64>, lambda: f64) -> Result<SigmaGrid> {
        if sigma.is_empty() {
            return Err(Error::invalid(
                "sigma",
                "the sigma grid needs at least one point",
            ));
        }
        if let Some(bad) = sigma.iter().find(|&&s| !(s > 0.0 && s < lambda)) {
            return Err(Error::invalid(
                "sigma",
                format!("sigma = {bad} is outside (0, lambda) = (0, {lambda})"),
            ));
        }
        sigma.sort_by(f64::total_cmp);
        sigma.dedup();
        let inv_gap = sigma.iter().map(|s| 1.0 / (lambda - s)).collect();
        Ok(SigmaGrid { sigma, inv_gap })
    }
}

/// Norms of the initial data that enter the bounds (max norms on the grid).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct InitialNorms {
    /// ||u0_i - v0_i - qh0_i|| per agent (Theorem 1).
    pub q_tilde: Vec<f64>,
    /// max_i ||u0_i - uref0||
    pub track_max: f64,
    /// max_i ||q~0_i||
    pub q_tilde_max: f64,
    /// max_{i,j} ||u0_i - u0_j||
    pub sync_max: f64,
    /// max_{i,j} ||q~0_i - q~0_j||
    pub q_tilde_sync_max: f64,
    /// max_i ||u0_i||, ||uref0||, max_i ||v0_i||, max_i ||qh0_i||
    pub u_max: f64,
    pub uref: f64,
    pub v_max: f64,
    pub qh_max: f64,
}

impl InitialNorms {
    /// From the initial profiles on the grid: `u[i][j]`, `v[i][j]`, `qh[i][j]`, `uref[j]`.
    pub fn new(u: &[Vec<f64>], v: &[Vec<f64>], qh: &[Vec<f64>], uref: &[f64]) -> InitialNorms {
        let n = u.len();
        let norm = |f: &dyn Fn(usize) -> f64, len: usize| {
            (0..len).map(f).fold(0.0, |a: f64, b| a.max(b.abs()))
        };
        let len = uref.len();
        let qt: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..len).map(|j| u[i][j] - v[i][j] - qh[i][j]).collect())
            .collect();
        let mut s = InitialNorms {
            q_tilde: qt.iter().map(|q| norm(&|j| q[j], len)).collect(),
            uref: norm(&|j| uref[j], len),
            ..Default::default()
        };
        for i in 0..n {
            s.track_max = s.track_max.max(norm(&|j| u[i][j] - uref[j], len));
            s.q_tilde_max = s.q_tilde_max.max(s.q_tilde[i]);
            s.u_max = s.u_max.max(norm(&|j| u[i][j], len));
            s.v_max = s.v_max.max(norm(&|j| v[i][j], len));
            s.qh_max = s.qh_max.max(norm(&|j| qh[i][j], len));
        }
        // max_{i,i'} |u_i(x) - u_i'(x)| = max_i u_i(x) - min_i u_i(x) at every node, also as
        // rounded (the rounded difference is monotone in both operands): O(N M), not O(N^2 M).
        // f64::max and min skip NaN as the pairwise fold did; a node with no number adds nothing.
        let spread = |f: &dyn Fn(usize) -> f64| {
            let (hi, lo) = (0..n).fold((f64::NEG_INFINITY, f64::INFINITY), |(hi, lo), i| {
                (hi.max(f(i)), lo.min(f(i)))
            });
            if hi >= lo { hi - lo } else { 0.0 }
        };
        for j in 0..len {
            s.sync_max = s.sync_max.max(spread(&|i| u[i][j]));
            s.q_tilde_sync_max = s.q_tilde_sync_max.max(spread(&|i| qt[i][j]));
        }
        s
    }
}

/// Running sups over [0, t] of the inputs, as the bounds use them.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct InputMeasures {
    /// ||f_i||_{C(Q_t)} per agent.
    pub f: Vec<f64>,
    /// ||q_i|| over C([0, t]) per agent.
    pub q: Vec<f64>,
    /// ||r|| over C([0, t])
    pub r: f64,
    /// max_i ||f_i||, max_i ||d0_i||, max_i ||d1_i||
    pub f_max: f64,
    pub d0_max: f64,
    pub d1_max: f64,
    /// max_{i,j} ||f_i - f_j||, ||d0_i - d0_j||, ||d1_i - d1_j|| (pairwise spreads)
    pub f_spread: f64,
    pub d0_spread: f64,
    pub d1_spread: f64,
}

/// The inputs of the bound formulas that do not change during a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoundData {
    pub lambda: f64,
    pub l: f64,
    pub constants: Constants,
    pub initial: InitialNorms,
}

impl BoundData {
    /// D(t) = 2/(lambda - sigma) max_i ||f_i|| + max_i ||d0_i|| + (1/l) max_i ||d1_i||.
    /// Every bound takes sigma through `g = 1 / (lambda - sigma)` and `decay = e^{-sigma t}`.
    pub fn d(&self, g: f64, inp: &InputMeasures) -> f64 {
        2.0 * g * inp.f_max + inp.d0_max + inp.d1_max / self.l
    }

    /// D̃(t): the same with the pairwise differences.
    pub fn d_tilde(&self, g: f64, inp: &InputMeasures) -> f64 {
        2.0 * g * inp.f_spread + inp.d0_spread + inp.d1_spread / self.l
    }

    /// Theorem 1: |q_i - qh_i(0,t)| <= e^{-sigma t} ||u0_i - v0_i - qh0_i|| + ||f_i|| / (lambda - sigma).
    pub fn theorem1(&self, i: usize, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        decay * self.initial.q_tilde[i] + inp.f[i] * g
    }

    /// Theorem 2: ||u_i - u_ref|| <= C̃_i D(t) + C̃_i e^{-sigma t}(max ||ũ0|| + max ||q~0||).
    pub fn theorem2(&self, i: usize, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        self.constants.c_tilde[i] * self.theorem2_factor(g, decay, inp)
    }

    /// D(t) + e^{-sigma t}(max ||ũ0|| + max ||q~0||), the agent-independent factor of Theorem 2.
    pub fn theorem2_factor(&self, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        self.d(g, inp) + decay * (self.initial.track_max + self.initial.q_tilde_max)
    }

    /// Theorem 3 for the pair (i, j): ||u_i - u_j|| <= C̃_j D̃ + C̃_j e^{-sigma t}(max ||ũ0^{ij}||
    /// + max ||q~0^{ij}||) + H̃_ij C̃_i {D + e^{-sigma t}(max ||ũ0|| + max ||q~0||)}.
    pub fn theorem3(&self, i: usize, j: usize, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        let c = &self.constants;
        c.c_tilde[j] * self.theorem3_pair_factor(g, decay, inp)
            + c.h_tilde[i][j] * c.c_tilde[i] * self.theorem2_factor(g, decay, inp)
    }

    /// D̃ + e^{-sigma t}(max ||ũ0^{ij}|| + max ||q~0^{ij}||), the factor of C̃_j in Theorem 3.
    pub fn theorem3_pair_factor(&self, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        self.d_tilde(g, inp) + decay * (self.initial.sync_max + self.initial.q_tilde_sync_max)
    }

    /// Theorem 4: J_i(t) <= (1 + 2C̃_i) e^{-sigma t}(2 max ||u0|| + ||uref0||)
    /// + (4 + 2C̃_i) e^{-sigma t}(max ||v0|| + max ||qh0||) + 3||r|| + 2||q_i|| + (1 + 2C̃_i) D(t).
    pub fn theorem4(&self, i: usize, g: f64, decay: f64, inp: &InputMeasures) -> f64 {
        let ct = self.constants.c_tilde[i];
        let ini = &self.initial;
        (1.0 + 2.0 * ct) * decay * (2.0 * ini.u_max + ini.uref)
            + (4.0 + 2.0 * ct) * decay * (ini.v_max + ini.qh_max)
            + 3.0 * inp.r
            + 2.0 * inp.q[i]
            + (1.0 + 2.0 * ct) * self.d(g, inp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const PAPER: [f64; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

    #[test]
    fn paper_constants_match_design() {
        let c = Constants::new(&PAPER, 1.0, GainRange::Proven).unwrap();
        assert_relative_eq!(c.cal_n, 0.0012, epsilon = 1e-15);
        for (got, want) in c.m.iter().zip([1.176, 1.234, 1.369, 1.5464, 1.7732]) {
            assert_relative_eq!(*got, want, epsilon = 1e-12);
        }
        for (got, want) in c
            .c_tilde
            .iter()
            .zip([1.177533, 1.235483, 1.370645, 1.548258, 1.774129])
        {
            assert!((got - want).abs() < 5e-7, "{got} vs {want}");
        }
    }

    /// InitialNorms::new before the per-node spreads: every pair of agents at every node.
    fn sync_norms_brute_force(u: &[Vec<f64>], v: &[Vec<f64>], qh: &[Vec<f64>]) -> (f64, f64) {
        let n = u.len();
        let len = u[0].len();
        let norm = |f: &dyn Fn(usize) -> f64| (0..len).map(f).fold(0.0, |a: f64, b| a.max(b.abs()));
        let qt = |i: usize, j: usize| u[i][j] - v[i][j] - qh[i][j];
        let (mut sync, mut qt_sync) = (0.0f64, 0.0f64);
        for i in 0..n {
            for ii in 0..n {
                sync = sync.max(norm(&|j| u[i][j] - u[ii][j]));
                qt_sync = qt_sync.max(norm(&|j| qt(i, j) - qt(ii, j)));
            }
        }
        (sync, qt_sync)
    }

    #[test]
    fn initial_spreads_equal_the_pairwise_maxima() {
        let mut seed = 5u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for case in 0..200 {
            let (n, len) = (2 + case % 9, 1 + case % 13);
            let mut field = |n: usize| -> Vec<Vec<f64>> {
                (0..n).map(|_| (0..len).map(|_| next()).collect()).collect()
            };
            let (mut u, v, qh) = (field(n), field(n), field(n));
            let uref = field(1).remove(0);
            if case % 7 == 3 {
                // non-numbers are skipped, as by the pairwise fold
                u[0][0] = f64::NAN;
                u[1 % n][len - 1] = f64::INFINITY;
            }
            let s = InitialNorms::new(&u, &v, &qh, &uref);
            let (sync, qt_sync) = sync_norms_brute_force(&u, &v, &qh);
            assert_eq!(s.sync_max, sync, "case {case}");
            assert_eq!(s.q_tilde_sync_max, qt_sync, "case {case}");
            assert!(sync > 0.0);
        }
    }

    #[test]
    fn det_formula_matches_the_matrix() {
        for (gains, l, alpha) in [
            (PAPER.to_vec(), 1.0, 1.0),
            (vec![0.3, 1.1, 0.05], 1.5, 0.2),
            (vec![0.9, 0.2], 1.0, 3.0),
        ] {
            let g = 1.0 / f64::sqrt(alpha);
            let n = gains.len();
            let mat = nalgebra::DMatrix::identity(n, n) * (g * g.cosh())
                - coupling_matrix(&gains, l) * g.sinh();
            let direct = mat.determinant();
            let formula = well_posedness_det(&gains, l, alpha);
            assert_relative_eq!(direct, formula, max_relative = 1e-10);
            assert!(formula > 0.0);
            let log = LogDet::new(&gains, l, alpha);
            assert!(log.positive());
            assert_relative_eq!(log.value(), direct, max_relative = 1e-10);
        }
    }

    #[test]
    fn the_determinant_in_logs_survives_large_n() {
        // N = 1000 at alpha = 1: sinh^N and c^N overflow f64, the closed form gives inf (or NaN)
        let gains = vec![0.5; 1000];
        let direct = well_posedness_det(&gains, 1.0, 1.0);
        assert!(!direct.is_finite());
        let log = LogDet::new(&gains, 1.0, 1.0);
        assert!(log.positive());
        // 1000 (ln sinh 1 + ln(coth 1 + 1)) + ln(1 - (0.5 / (coth 1 + 1))^1000), in log10
        let c = 1.0 / 1.0f64.tanh() + 1.0;
        let want = 1000.0 * (1.0f64.sinh().log10() + c.log10());
        assert_relative_eq!(log.log10_abs, want, max_relative = 1e-12);
        assert!(
            log.display().ends_with(&format!("e{}", want.floor())),
            "{}",
            log.display()
        );
        // a product of gains above c^N: negative; equal to it: zero
        let big = vec![1.0 / 1.0f64.tanh() + 1.5; 3];
        let neg = LogDet::new(&big, 1.0, 1.0);
        assert_eq!(neg.sign, -1.0);
        assert_relative_eq!(
            neg.value(),
            well_posedness_det(&big, 1.0, 1.0),
            max_relative = 1e-10
        );
        let tiny_alpha = LogDet::new(&[0.5, 0.5], 1.0, 1e-7);
        assert!(tiny_alpha.positive() && tiny_alpha.log10_abs.is_finite());
    }

    #[test]
    fn bad_gains_and_grids_are_refused() {
        assert!(Constants::new(&[0.1], 1.0, GainRange::Proven).is_err());
        assert!(Constants::new(&[0.1, 1.0], 1.0, GainRange::Proven).is_err());
        assert!(Constants::new(&[0.1, -0.2], 1.0, GainRange::Proven).is_err());
        assert!(Constants::new(&[0.1, 1.5], 1.0, GainRange::Unproven).is_ok());
        assert!(
            Constants::new(&[3.0, 1.5], 1.0, GainRange::Unproven).is_err(),
            "prod k / l^N >= 1"
        );
        assert!(SigmaGrid::even(5.0, 0).is_err());
        assert!(SigmaGrid::from_values(vec![], 5.0).is_err());
        assert!(SigmaGrid::from_values(vec![0.0], 5.0).is_err());
        assert!(SigmaGrid::from_values(vec![5.0], 5.0).is_err());
        assert!(SigmaGrid::from_values(vec![f64::NAN], 5.0).is_err());
        let g = SigmaGrid::even(5.0, 64).unwrap();
        assert_eq!(g.sigma.len(), 64);
        assert!(g.sigma[0] > 0.0 && g.sigma[63] < 5.0);
    }
}
