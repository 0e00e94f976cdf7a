// Stage file of shaders/step: the Dirichlet-Robin sweeps of u_ref, u_i and w_i (CPU twin:
// src/backend/cpu/kernel/dirichlet_robin.rs and source.rs).

// Twin of `Chunk::forward_dirichlet_robin`: steps 1-2, the forward sweep of u_ref (Dirichlet r),
// u_i and w_i (Dirichlet q_i, source f_i).
fn forward_dirichlet_robin() {
    dr_set(0u, 0u, sig[O_R]);
    carry[0] = sig[O_R];
    for (var i = 0u; i < N; i++) {
        dr_set(0u, 1u + i, sig[O_Q + i]);
        dr_set(0u, 1u + N + i, sig[O_Q + i]);
        carry[1u + i] = sig[O_Q + i];
        carry[1u + N + i] = sig[O_Q + i];
        f_max[i] = 0.0;
    }
    f_spread = 0.0;
    let has_f = d.has_f != 0u;
    if has_f {
        source_at(0u);
    }
    for (var j = 1u; j <= M; j++) {
        let mj = shared_data[SH_DR_M + j];
        for (var f = 0u; f < F; f++) {
            row[f] = dr_get(j, f);
        }
        if has_f {
            source_at(j);
            let c = row[0] + mj * carry[0];
            dr_set(j, 0u, c);
            carry[0] = c;
            // (x + m prev) + dt f, the no-f path's expression plus the source: an instance with
            // f = 0 gets the same bits in an f chunk as in a chunk without f, whatever the
            // compiler contracts (fma(dt, 0, t) = t)
            for (var i = 0u; i < N; i++) {
                let s = d.dt * src[i];
                let cu = (row[1u + i] + mj * carry[1u + i]) + s;
                let cw = (row[1u + N + i] + mj * carry[1u + N + i]) + s;
                dr_set(j, 1u + i, cu);
                dr_set(j, 1u + N + i, cw);
                carry[1u + i] = cu;
                carry[1u + N + i] = cw;
            }
        } else {
            for (var f = 0u; f < F; f++) {
                let c = row[f] + mj * carry[f];
                dr_set(j, f, c);
                carry[f] = c;
            }
        }
    }
}

// Twin of `Chunk::backward_dirichlet_robin`.
fn backward_dirichlet_robin() {
    let pm = shared_data[SH_DR_P + M];
    for (var f = 0u; f < F; f++) {
        let c = dr_get(M, f) * pm;
        dr_set(M, f, c);
        carry[f] = c;
    }
    for (var j = i32(M) - 1; j >= 1; j--) {
        let ju = u32(j);
        let p = shared_data[SH_DR_P + ju];
        let s = shared_data[SH_DR_S + ju];
        for (var f = 0u; f < F; f++) {
            row[f] = dr_get(ju, f);
        }
        for (var f = 0u; f < F; f++) {
            let c = p * row[f] + s * carry[f];
            dr_set(ju, f, c);
            carry[f] = c;
        }
    }
}

