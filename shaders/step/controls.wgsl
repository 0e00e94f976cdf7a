// Stage file of shaders/step: the boundary controls and the cycle solve (CPU twin:
// src/backend/cpu/kernel/observer.rs, `controls`).

// Twin of `Chunk::controls`: steps 4-5, U0_i, the boundary cycle z_i = a_i + b_i z_{i-1}
// solved in O(N), then U1_i (eq. `control lawv`).
fn controls() {
    let phi_m = shared_data[SH_PHI + M];
    let psi_m = shared_data[SH_PSI + M];
    let uref_m = dr_get(M, 0u);
    for (var i = 0u; i < N; i++) {
        u0[i] = sig[O_R] - qh_get(0u, i) + sig[O_D0 + i];
    }
    for (var i = 0u; i < N; i++) {
        let g = cf(C_GAIN + i);
        let uhat_m = dr_get(M, 1u + i);
        let a = uhat_m + u0[i] * phi_m + psi_m * (sig[O_D1 + i] - g * uref_m);
        let b = psi_m * g;
        if i == 0u {
            z[i] = a;
            cyc_b[i] = b;
        } else {
            z[i] = a + b * z[i - 1u];
            cyc_b[i] = b * cyc_b[i - 1u];
        }
    }
    let last = N - 1u;
    z[last] = z[last] / (1.0 - cyc_b[last]);
    for (var i = 0u; i < last; i++) {
        z[i] = z[i] + cyc_b[i] * z[last];
    }
    for (var i = 0u; i < N; i++) {
        let prev = select(i - 1u, last, i == 0u);
        let g = cf(C_GAIN + i);
        u1[i] = g * (z[prev] - uref_m) + sig[O_D1 + i];
    }
}

