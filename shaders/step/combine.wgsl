// Stage file of shaders/step: the combination with the unit responses and the step's norms
// (CPU twin: src/backend/cpu/kernel/combine.rs).

// Twin of `Chunk::combine_and_observe`: step 6 (u_i = uhat_i + U0_i phi + U1_i psi) and the max
// norms over j = 0..M, then `errors_and_closed_loop`.
fn combine_and_observe(apply_controls: bool) {
    for (var i = 0u; i < N; i++) {
        o_track[i] = 0.0;
        o_norm_u[i] = 0.0;
        o_norm_v[i] = 0.0;
        o_norm_qh[i] = 0.0;
    }
    o_norm_uref = 0.0;
    o_sync = 0.0;
    for (var j = 0u; j <= M; j++) {
        let phi = shared_data[SH_PHI + j];
        let psi = shared_data[SH_PSI + j];
        // the node's values, loaded before any u_i is stored (independent loads, as in the
        // sweeps)
        for (var f = 0u; f < F; f++) {
            row[f] = dr_get(j, f);
        }
        for (var i = 0u; i < N; i++) {
            qrow[i] = qh_get(j, i);
        }
        let uref = row[0];
        var umax = 0.0;
        var umin = 0.0;
        for (var i = 0u; i < N; i++) {
            var u = row[1u + i];
            if apply_controls {
                u = u + (u0[i] * phi + u1[i] * psi);
                dr_set(j, 1u + i, u);
            }
            let w = row[1u + N + i];
            let q = qrow[i];
            o_norm_u[i] = max(o_norm_u[i], abs(u));
            o_norm_v[i] = max(o_norm_v[i], abs(u - w));
            o_norm_qh[i] = max(o_norm_qh[i], abs(q));
            o_track[i] = max(o_track[i], abs(u - uref));
            if i == 0u {
                umax = u;
                umin = u;
            } else {
                umax = max(umax, u);
                umin = min(umin, u);
            }
        }
        o_norm_uref = max(o_norm_uref, abs(uref));
        o_sync = max(o_sync, umax - umin);
    }
    observe_tail();
}

// The end of `combine_and_observe`: the estimation errors, the closed-loop norms, J.
fn observe_tail() {
    o_j = 0.0;
    for (var i = 0u; i < N; i++) {
        o_est[i] = abs(sig[O_Q + i] - qh_get(0u, i));
        o_closed_loop[i] = o_norm_u[i] + o_norm_uref + o_norm_v[i] + o_norm_qh[i];
        o_j = max(o_j, o_closed_loop[i]);
    }
}

