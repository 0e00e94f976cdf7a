// Stage file of shaders/step: the disturbance observer qh_i (CPU twin:
// src/backend/cpu/kernel/observer.rs).

// Twin of `Chunk::observer`: step 3, the observer input g0_i = w_x(0) and the Neumann-Robin
// solve of qh_i.
fn observer() {
    for (var i = 0u; i < N; i++) {
        let w1 = dr_get(1u, 1u + N + i);
        let w2 = dr_get(2u, 1u + N + i);
        let g0 = (4.0 * w1 - 3.0 * sig[O_Q + i] - w2) * d.inv_2h;
        let c = qh_get(0u, i) - d.two_rh * g0;
        qh_set(0u, i, c);
        carry[i] = c;
    }
    for (var j = 1u; j <= M; j++) {
        let mj = shared_data[SH_NR_M + j];
        for (var i = 0u; i < N; i++) {
            row[i] = qh_get(j, i);
        }
        for (var i = 0u; i < N; i++) {
            let c = row[i] + mj * carry[i];
            qh_set(j, i, c);
            carry[i] = c;
        }
    }
    let pm = shared_data[SH_NR_P + M];
    for (var i = 0u; i < N; i++) {
        let c = qh_get(M, i) * pm;
        qh_set(M, i, c);
        carry[i] = c;
    }
    for (var j = i32(M) - 1; j >= 0; j--) {
        let ju = u32(j);
        let p = shared_data[SH_NR_P + ju];
        let s = shared_data[SH_NR_S + ju];
        for (var i = 0u; i < N; i++) {
            row[i] = qh_get(ju, i);
        }
        for (var i = 0u; i < N; i++) {
            let c = p * row[i] + s * carry[i];
            qh_set(ju, i, c);
            carry[i] = c;
        }
    }
}

