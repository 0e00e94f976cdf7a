// Stage file of shaders/step: an instance's start and the end of each step (CPU twin:
// src/backend/cpu/kernel/driver.rs).

// t = 0 of instance `lane`: initial data on the grid, the observations of the initial state,
// zeroed accumulators (the body of both variants' `init`).
fn init_instance() {
    for (var j = 0u; j <= M; j++) {
        for (var f = 0u; f < F; f++) {
            dr_set(j, f, shared_data[SH_INIT + j * F + f]);
        }
        for (var i = 0u; i < N; i++) {
            qh_set(j, i, shared_data[SH_INIT + (M + 1u) * F + j * N + i]);
        }
    }
    for (var s = 0u; s < ACC_SLOTS; s++) {
        acc_set(s, 0.0);
    }
    for (var s = 0u; s < STATE_SLOTS; s++) {
        st_set(s, 0u);
    }
    for (var s = 0u; s < 2u * N + 2u; s++) {
        st_set(U_ARGMIN + s, d.sigma_start);
    }
    eval_signals(0u, 0u);
    f_max_on_grid();
    combine_and_observe(false);
    absorb(d.settle_step == 0u);
    // checked by the host like the step counter (see `advance`)
    st_set(U_INIT_DONE, 1u);
}

// The end of a step once the state and the observations are final: the non-finite test, the
// sups, the theorem check, the step counter. Returns false when the instance must stop.
fn finish_step(step: u32, row: u32, check: bool) -> bool {
    // Twin of `Chunk::non_finite_lane`: a non-finite value reaches z, U0 and qh(0) within
    // the step; the instance stops and the host reports the step.
    var bad = false;
    for (var i = 0u; i < N; i++) {
        bad = bad || !is_finite(z[i] + u0[i] + qh_get(0u, i));
    }
    if bad {
        st_set(U_BAD_STEP, step);
        return false;
    }
    absorb(step >= d.settle_step);
    if check && step >= d.check_from {
        if step == d.check_from {
            initial_norms();
        }
        theorem_check(step, row);
    }
    // the host checks that every step ran (llvmpipe ends a shader after 65535 loop
    // iterations without an error)
    st_set(U_STEPS_DONE, st_get(U_STEPS_DONE) + 1u);
    return true;
}
