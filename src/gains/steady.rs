//! The steady state of the discrete closed loop under constant unit inputs of one family, by an
//! independent route: the stationary equations of the scheme (backward Euler's fixed point
//! satisfies the semi-discrete equations A x + f = 0, whatever dt), assembled as dense matrices
//! and solved with nalgebra's LU, the boundary cycle as an N x N system. Where every impulse
//! response of a family is >= 0, the l1 gain equals this DC gain (the worst input is a constant).

use super::impulse::{Family, System};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Stationary u_i (nodes 0..M) and q_i - qh_i(0) per agent under a unit constant input of
/// every source of `family`.
pub(crate) struct SteadyState {
    pub(crate) u: Vec<Vec<f64>>,
    pub(crate) est: Vec<f64>,
}

pub(crate) fn solve(sys: &System, family: Family) -> Result<SteadyState> {
    let (n, m, ops) = (sys.n, sys.m, &sys.ops);
    let (r, cm1, two_rh, l) = (ops.r, ops.c - 1.0, ops.two_rh, ops.l);
    let nodes = m + 1;
    // Dirichlet-Robin stationary operator: row 0 the Dirichlet value, rows 1..M the stencil
    let mut dr = DMatrix::<f64>::zeros(nodes, nodes);
    dr[(0, 0)] = 1.0;
    // Neumann-Robin: row 0 from the ghost point x_{-1} = x_1 - 2h g0
    let mut nr = DMatrix::<f64>::zeros(nodes, nodes);
    nr[(0, 0)] = cm1;
    nr[(0, 1)] = -2.0 * r;
    for a in [&mut dr, &mut nr] {
        for j in 1..m {
            a[(j, j - 1)] = -r;
            a[(j, j)] = cm1;
            a[(j, j + 1)] = -r;
        }
        a[(m, m - 1)] = -2.0 * r;
        a[(m, m)] = cm1 + two_rh * l;
    }
    let singular = || Error::input("the stationary equations are singular");
    let dr = dr.lu();
    let nr = nr.lu();
    let dr_solve = |rhs: DVector<f64>| dr.solve(&rhs).ok_or_else(singular);
    // unit Dirichlet value and unit Robin flux
    let mut e0 = DVector::zeros(nodes);
    e0[0] = 1.0;
    let phi = dr_solve(e0)?;
    let mut em = DVector::zeros(nodes);
    em[m] = two_rh;
    let psi = dr_solve(em)?;

    // particular parts (Dirichlet 0, flux 0): f = 1 at nodes 1..M enters as dt per row
    let (mut part, mut u0, mut d1) = (vec![DVector::zeros(nodes); n], vec![0.0; n], vec![0.0; n]);
    let mut est = vec![0.0; n];
    for i in 0..n {
        match family {
            Family::F => {
                let mut rhs = DVector::from_element(nodes, ops.dt);
                rhs[0] = 0.0;
                let w = dr_solve(rhs)?; // w_i = u_i - v_i sees f and no control
                let g0 = ops.dx0(0.0, w[1], w[2]);
                let mut rhs = DVector::zeros(nodes);
                rhs[0] = -two_rh * g0;
                let qh = nr.solve(&rhs).ok_or_else(singular)?;
                u0[i] = -qh[0];
                est[i] = -qh[0];
                part[i] = w;
            }
            Family::D0 => u0[i] = 1.0,
            Family::D1 => d1[i] = 1.0,
        }
    }
    // z_i = a_i + psi_M k_i z_{i-1}: (I - diag(psi_M k) S) z = a
    let mut cyc = DMatrix::<f64>::identity(n, n);
    let mut a = DVector::zeros(n);
    for i in 0..n {
        cyc[(i, (i + n - 1) % n)] -= psi[m] * sys.gains[i];
        a[i] = part[i][m] + u0[i] * phi[m] + psi[m] * d1[i];
    }
    let z = cyc.lu().solve(&a).ok_or_else(singular)?;
    let u = (0..n)
        .map(|i| {
            let u1 = sys.gains[i] * z[(i + n - 1) % n] + d1[i];
            (0..nodes)
                .map(|j| part[i][j] + u0[i] * phi[j] + u1 * psi[j])
                .collect()
        })
        .collect();
    Ok(SteadyState { u, est })
}
