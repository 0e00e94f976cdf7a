//! The closed-loop step of DESIGN.md §2 for one instance, written out as the design states it:
//! solve by solve, with the plain f64 Thomas solves of [`Operators`].

use crate::discretisation::Operators;

/// The state of one instance on the nodes j = 0..M.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// The reference u_ref (eq. `reference_system`).
    pub uref: Vec<f64>,
    /// The plants u_i (eq. `muti-agent`).
    pub u: Vec<Vec<f64>>,
    /// The controller states v_i (eq. `v(x,t)`).
    pub v: Vec<Vec<f64>>,
    /// The observers qh_i (eq. `disturbances-observer`).
    pub qh: Vec<Vec<f64>>,
}

/// The inputs of one instance at one time: r, and per agent q_i, f_i on the grid, d0_i, d1_i.
#[derive(Clone, Debug, PartialEq)]
pub struct Inputs {
    pub r: f64,
    pub q: Vec<f64>,
    /// f_i(x_j) for j = 0..M.
    pub f: Vec<Vec<f64>>,
    pub d0: Vec<f64>,
    pub d1: Vec<f64>,
}

/// Advances `s` from t_n to t_{n+1} with the inputs at t_{n+1} (backward Euler), the six steps
/// of DESIGN.md §2 with the boundary coupling fully implicit. `gains` are k_1..k_N.
pub fn step(ops: &Operators, gains: &[f64], s: &mut State, inp: &Inputs) {
    let (n, m, dt) = (s.u.len(), ops.m, ops.dt);

    // 1. u_ref with Dirichlet r(t') and flux 0 (the reference has no boundary control)
    s.uref = ops.dr_solve(&s.uref, inp.r, 0.0);

    // 2. the particular parts: uhat_i (Dirichlet q_i, source f_i), vhat_i (Dirichlet 0)
    let mut uhat = Vec::with_capacity(n);
    let mut vhat = Vec::with_capacity(n);
    for i in 0..n {
        let rhs: Vec<f64> = (0..=m).map(|j| s.u[i][j] + dt * inp.f[i][j]).collect();
        uhat.push(ops.dr_solve(&rhs, inp.q[i], 0.0));
        vhat.push(ops.dr_solve(&s.v[i], 0.0, 0.0));
    }

    // 3.-4. the observer: its Neumann datum is the measured y_i - yv_i = D0(uhat_i - vhat_i)
    // (u_i - v_i does not depend on U0_i or U1_i); then U0_i = r - qh_i(0) + d0_i
    let mut u0 = vec![0.0; n];
    for i in 0..n {
        let w = |j: usize| uhat[i][j] - vhat[i][j];
        let g0 = ops.dx0(w(0), w(1), w(2));
        s.qh[i] = ops.nr_solve(&s.qh[i], g0);
        u0[i] = inp.r - s.qh[i][0] + inp.d0[i];
    }

    // 5. z_i = u_i(1) = a_i + b_i z_{i-1} around the cycle (agent 1 listens to agent N):
    // unrolled once from z = 0, the last value is z_N (1 - prod b_i); then swept
    let (phi_m, psi_m, uref_m) = (ops.phi[m], ops.psi[m], s.uref[m]);
    let a: Vec<f64> = (0..n)
        .map(|i| uhat[i][m] + u0[i] * phi_m + psi_m * (inp.d1[i] - gains[i] * uref_m))
        .collect();
    let b: Vec<f64> = gains.iter().map(|&k| psi_m * k).collect();
    let mut z_last = 0.0;
    for i in 0..n {
        z_last = a[i] + b[i] * z_last;
    }
    z_last /= 1.0 - b.iter().product::<f64>();
    let mut z = vec![0.0; n];
    let mut prev = z_last;
    for i in 0..n {
        prev = a[i] + b[i] * prev;
        z[i] = prev;
    }

    // 6. U1_i = k_i (z_{i-1} - u_ref(1)) + d1_i; u_i and v_i are the particular parts plus the
    // unit responses (phi_0 = 1 and psi_0 = 0 give u_i(0) = q_i + U0_i, v_i(0) = U0_i)
    for i in 0..n {
        let u1 = gains[i] * (z[(i + n - 1) % n] - uref_m) + inp.d1[i];
        for j in 0..=m {
            let control = u0[i] * ops.phi[j] + u1 * ops.psi[j];
            s.u[i][j] = uhat[i][j] + control;
            s.v[i][j] = vhat[i][j] + control;
        }
    }
}
