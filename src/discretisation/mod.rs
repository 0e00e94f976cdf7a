//! The scheme of DESIGN.md §2: backward Euler on the grid x_j = j h, h = 1/M, with the two
//! constant tridiagonal operators factored once (Thomas multipliers) and shared by a batch.
//!
//! With r = alpha dt / h^2 and c = 1 + 2r + lambda dt:
//! - Dirichlet-Robin (u_i, v_i, u_ref; unknowns j = 1..M): rows j < M are
//!   `-r x_{j-1} + c x_j - r x_{j+1} = x_j^n (+ dt f_j)` with the Dirichlet value b entering row 1
//!   as `+r b`; row M uses the ghost point x_{M+1} = x_{M-1} + 2h(-l x_M + g):
//!   `-2r x_{M-1} + (c + 2rhl) x_M = x_M^n + 2rh g`.
//! - Neumann-Robin (qh_i; unknowns j = 0..M): row 0 uses x_{-1} = x_1 - 2h g0:
//!   `c x_0 - 2r x_1 = x_0^n - 2rh g0`; the other rows as above with g = 0.
//!
//! Both are M-matrices: the factors below are all positive, so each sweep is a positive
//! combination and the scheme obeys the discrete maximum principle.
//!
//! Every solve is one forward and one backward sweep in the form used by all backends:
//! forward `y_j = rhs_j + m_j y_{j-1}`, backward `x_M = p_M y_M`, `x_j = p_j y_j + s_j x_{j+1}`.
//! For the Dirichlet-Robin operator `y_0` holds the Dirichlet value b and `m_1 = r`, which folds
//! the `+r b` of row 1 into the same recurrence.

use crate::error::{Error, Result};
use crate::model::positive;
use serde::Serialize;

/// Space and time grid shared by every instance of a batch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// Number of intervals M (nodes j = 0..M).
    pub m: usize,
    /// Time step.
    pub dt: f64,
    /// Number of steps; the final time is `steps * dt`.
    pub steps: usize,
}

impl Grid {
    /// Validates M >= 3, dt > 0, t_end >= dt and that t_end is a whole number of steps.
    pub fn new(m: usize, dt: f64, t_end: f64) -> Result<Grid> {
        if m < 3 {
            return Err(Error::invalid(
                "grid",
                format!("grid M must be at least 3, got {m}"),
            ));
        }
        positive("dt", dt)?;
        positive("t-end", t_end)?;
        if t_end < dt {
            return Err(Error::invalid(
                "t-end",
                format!("t-end = {t_end} is shorter than one step dt = {dt}"),
            ));
        }
        let steps = steps_in("t-end", t_end, dt)?;
        Ok(Grid { m, dt, steps })
    }

    pub fn h(&self) -> f64 {
        1.0 / self.m as f64
    }
    pub fn x(&self, j: usize) -> f64 {
        j as f64 / self.m as f64
    }
    pub fn t_end(&self) -> f64 {
        self.steps as f64 * self.dt
    }
    pub fn t(&self, step: usize) -> f64 {
        step as f64 * self.dt
    }
}

/// The number of steps of length dt in `span`, which must be a whole number of them
/// (to a relative 1e-9, the rounding of decimal inputs).
pub fn steps_in(name: &str, span: f64, dt: f64) -> Result<usize> {
    let ratio = span / dt;
    let steps = ratio.round();
    if (ratio - steps).abs() > 1e-9 * ratio.max(1.0) || steps < 1.0 {
        return Err(Error::invalid(
            name,
            format!("{name} = {span} is not a whole number of steps dt = {dt}"),
        ));
    }
    if steps > u32::MAX as f64 {
        return Err(Error::invalid(
            name,
            format!("{name} = {span} needs {steps} steps of dt = {dt}, more than 2^32"),
        ));
    }
    Ok(steps as usize)
}

/// Thomas factors of one operator, indexed by node j = 0..M (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Factors {
    pub m: Vec<f64>,
    pub p: Vec<f64>,
    pub s: Vec<f64>,
}

/// Everything a backend needs to advance one step: the factored operators, the unit responses
/// phi and psi, and the constants of the boundary formulas.
#[derive(Clone, Debug)]
pub struct Operators {
    pub m: usize,
    pub h: f64,
    pub dt: f64,
    /// r = alpha dt / h^2
    pub r: f64,
    /// c = 1 + 2r + lambda dt
    pub c: f64,
    /// Robin coefficient l.
    pub l: f64,
    /// 2 r h: weight of a boundary flux in the boundary row.
    pub two_rh: f64,
    /// Dirichlet-Robin factors (u_i, v_i, u_ref); entry 0 of p and s is unused.
    pub dr: Factors,
    /// Neumann-Robin factors (qh_i).
    pub nr: Factors,
    /// Response of the Dirichlet-Robin step to a unit Dirichlet value from zero state (phi_0 = 1).
    pub phi: Vec<f64>,
    /// Response to a unit Robin flux g at x = 1 from zero state (psi_0 = 0).
    pub psi: Vec<f64>,
}

impl Operators {
    pub fn new(alpha: f64, lambda: f64, l: f64, grid: &Grid) -> Operators {
        let m = grid.m;
        let h = grid.h();
        let dt = grid.dt;
        let r = alpha * dt / (h * h);
        let c = 1.0 + 2.0 * r + lambda * dt;
        let two_rh = 2.0 * r * h;

        // Dirichlet-Robin: unknowns 1..M; sub-diagonal -r (row M: -2r), super-diagonal -r.
        let mut dr = Factors {
            m: vec![0.0; m + 1],
            p: vec![0.0; m + 1],
            s: vec![0.0; m + 1],
        };
        let mut dp_prev = 1.0; // the Dirichlet node acts as a unit pivot
        for j in 1..=m {
            let sub = if j == m { 2.0 * r } else { r }; // minus the sub-diagonal
            let diag = if j == m { c + two_rh * l } else { c };
            let sup = if j == m { 0.0 } else { r }; // minus the super-diagonal
            dr.m[j] = sub / dp_prev;
            // previous row's super-diagonal (-r) times the multiplier
            let dp = if j == 1 { diag } else { diag - dr.m[j] * r };
            dr.p[j] = 1.0 / dp;
            dr.s[j] = sup / dp;
            dp_prev = dp;
        }

        // Neumann-Robin: unknowns 0..M; row 0: c x0 - 2r x1; row M: -2r x_{M-1} + (c+2rhl) x_M.
        let mut nr = Factors {
            m: vec![0.0; m + 1],
            p: vec![0.0; m + 1],
            s: vec![0.0; m + 1],
        };
        let mut sup_prev = 0.0;
        let mut dp_prev = 1.0;
        for j in 0..=m {
            let sub = match j {
                0 => 0.0,
                j if j == m => 2.0 * r,
                _ => r,
            };
            let diag = if j == m { c + two_rh * l } else { c };
            let sup = match j {
                0 => 2.0 * r,
                j if j == m => 0.0,
                _ => r,
            };
            nr.m[j] = sub / dp_prev;
            let dp = diag - nr.m[j] * sup_prev;
            nr.p[j] = 1.0 / dp;
            nr.s[j] = sup / dp;
            dp_prev = dp;
            sup_prev = sup;
        }

        let mut ops = Operators {
            m,
            h,
            dt,
            r,
            c,
            l,
            two_rh,
            dr,
            nr,
            phi: vec![],
            psi: vec![],
        };
        let zero = vec![0.0; m + 1];
        ops.phi = ops.dr_solve(&zero, 1.0, 0.0);
        ops.psi = ops.dr_solve(&zero, 0.0, 1.0);
        ops
    }

    /// One Dirichlet-Robin step: `rhs[1..=M]` holds x^n (+ dt f), b is the Dirichlet value at
    /// x = 0 and g the Robin flux at x = 1. Returns x^{n+1} on j = 0..M (x_0 = b).
    pub fn dr_solve(&self, rhs: &[f64], b: f64, g: f64) -> Vec<f64> {
        let m = self.m;
        let f = &self.dr;
        let mut y = rhs.to_vec();
        y[0] = b;
        y[m] += self.two_rh * g;
        for j in 1..=m {
            y[j] += f.m[j] * y[j - 1];
        }
        y[m] *= f.p[m];
        for j in (1..m).rev() {
            y[j] = f.p[j] * y[j] + f.s[j] * y[j + 1];
        }
        y
    }

    /// One Neumann-Robin step with qh_x(0) = g0: `rhs[0..=M]` holds x^n.
    pub fn nr_solve(&self, rhs: &[f64], g0: f64) -> Vec<f64> {
        let m = self.m;
        let f = &self.nr;
        let mut y = rhs.to_vec();
        y[0] -= self.two_rh * g0;
        for j in 1..=m {
            y[j] += f.m[j] * y[j - 1];
        }
        y[m] *= f.p[m];
        for j in (0..m).rev() {
            y[j] = f.p[j] * y[j] + f.s[j] * y[j + 1];
        }
        y
    }

    /// Second-order one-sided derivative at x = 0: (-3 w_0 + 4 w_1 - w_2) / (2h).
    pub fn dx0(&self, w0: f64, w1: f64, w2: f64) -> f64 {
        (-3.0 * w0 + 4.0 * w1 - w2) / (2.0 * self.h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn ops(m: usize, dt: f64) -> Operators {
        Operators::new(1.0, 5.0, 1.0, &Grid::new(m, dt, 1.0).unwrap())
    }

    /// Applies the Dirichlet-Robin operator to x (x_0 = b) and returns the left-hand sides
    /// of rows 1..M, the independent check of the factored solve.
    fn apply_dr(o: &Operators, x: &[f64]) -> Vec<f64> {
        let (m, r, c) = (o.m, o.r, o.c);
        let mut out = vec![0.0; m + 1];
        for j in 1..m {
            out[j] = -r * x[j - 1] + c * x[j] - r * x[j + 1];
        }
        out[m] = -2.0 * r * x[m - 1] + (c + o.two_rh * o.l) * x[m];
        out
    }

    fn apply_nr(o: &Operators, x: &[f64]) -> Vec<f64> {
        let mut out = apply_dr(o, x);
        out[0] = o.c * x[0] - 2.0 * o.r * x[1];
        out
    }

    #[test]
    fn factored_solves_satisfy_every_row() {
        for &(m, dt) in &[(3, 0.1), (10, 1e-3), (100, 1e-3), (257, 1e-4)] {
            let o = ops(m, dt);
            let rhs: Vec<f64> = (0..=m).map(|j| (0.7 * j as f64).sin() + 0.3).collect();
            let (b, g) = (0.8, -1.3);
            let x = o.dr_solve(&rhs, b, g);
            assert_eq!(x[0], b);
            // with x_0 = b in the stencil, row 1's "+r b" is accounted for on the left
            let lhs = apply_dr(&o, &x);
            for j in 1..=m {
                let mut expect = rhs[j];
                if j == m {
                    expect += o.two_rh * g;
                }
                assert_relative_eq!(lhs[j], expect, epsilon = 1e-10, max_relative = 1e-12);
            }
            let g0 = 0.6;
            let q = o.nr_solve(&rhs, g0);
            let lhs = apply_nr(&o, &q);
            for j in 0..=m {
                let expect = if j == 0 {
                    rhs[0] - o.two_rh * g0
                } else {
                    rhs[j]
                };
                assert_relative_eq!(lhs[j], expect, epsilon = 1e-10, max_relative = 1e-12);
            }
        }
    }

    #[test]
    fn factors_are_positive_and_responses_bounded() {
        // M-matrix: all multipliers positive; phi, psi are positive and phi <= 1 (max principle).
        let o = ops(100, 1e-3);
        for j in 1..=o.m {
            assert!(o.dr.m[j] > 0.0 && o.dr.p[j] > 0.0 && o.dr.s[j] >= 0.0);
            assert!(o.nr.m[j] > 0.0 && o.nr.p[j] > 0.0 && o.nr.s[j] >= 0.0);
            assert!(o.phi[j] > 0.0 && o.phi[j] < 1.0);
            assert!(o.psi[j] >= 0.0);
        }
        assert_eq!(o.phi[0], 1.0);
        assert_eq!(o.psi[0], 0.0);
        // the cycle closes: k psi_M < 1 for every k in (0, l)
        assert!(o.psi[o.m] * o.l < 1.0);
    }

    #[test]
    fn one_sided_derivative_is_exact_for_quadratics() {
        let o = ops(50, 1e-3);
        let h = o.h;
        let w = |x: f64| 2.0 - 3.0 * x + 7.0 * x * x;
        assert_relative_eq!(o.dx0(w(0.0), w(h), w(2.0 * h)), -3.0, epsilon = 1e-9);
    }

    #[test]
    fn bad_grids_are_refused() {
        assert!(Grid::new(2, 1e-3, 1.0).is_err());
        assert!(Grid::new(10, 0.0, 1.0).is_err());
        assert!(Grid::new(10, -1e-3, 1.0).is_err());
        assert!(Grid::new(10, f64::NAN, 1.0).is_err());
        assert!(Grid::new(10, 1e-3, 0.0).is_err());
        assert!(Grid::new(10, 1e-2, 1e-3).is_err());
        assert!(Grid::new(10, 3e-3, 1.0).is_err());
        assert_eq!(Grid::new(10, 1e-3, 10.0).unwrap().steps, 10_000);
    }
}
