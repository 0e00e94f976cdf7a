// Stage file of shaders/step: the running sups of a step (CPU twin:
// src/backend/cpu/kernel/combine.rs, `absorb`, and metrics.rs).

// The running sups S_*, T_*, I_* (consecutive slots from S_TRACK to N_Q_TILDE), loaded all at
// once before `absorb` stores anything (independent loads).
const SUPS: u32 = N_Q_TILDE - S_TRACK;
var<private> old_sups: array<f32, SUPS>;

fn fold(s: u32, v: f32) {
    acc_set(s, max(old_sups[s - S_TRACK], v));
}

// Twin of `Chunk::absorb` (and of `Chunk::snapshot`: the current observations and inputs are
// kept, so after the last step they are the snapshot at t = T).
fn absorb(settled: bool) {
    for (var s = 0u; s < SUPS; s++) {
        old_sups[s] = acc_get(S_TRACK + s);
    }
    var d0_hi = sig[O_D0];
    var d0_lo = sig[O_D0];
    var d1_hi = sig[O_D1];
    var d1_lo = sig[O_D1];
    for (var i = 0u; i < N; i++) {
        acc_set(A_TRACK + i, o_track[i]);
        acc_set(A_EST + i, o_est[i]);
        acc_set(A_CLOSED_LOOP + i, o_closed_loop[i]);
        acc_set(A_NORM_U + i, o_norm_u[i]);
        acc_set(A_NORM_V + i, o_norm_v[i]);
        acc_set(A_NORM_QH + i, o_norm_qh[i]);
        acc_set(A_IN_Q + i, abs(sig[O_Q + i]));
        acc_set(A_IN_F + i, f_max[i]);
        acc_set(A_IN_D0 + i, abs(sig[O_D0 + i]));
        acc_set(A_IN_D1 + i, abs(sig[O_D1 + i]));
        fold(S_TRACK + i, o_track[i]);
        fold(S_EST + i, o_est[i]);
        fold(S_CLOSED_LOOP + i, o_closed_loop[i]);
        if settled {
            fold(T_TRACK + i, o_track[i]);
            fold(T_EST + i, o_est[i]);
            fold(T_CLOSED_LOOP + i, o_closed_loop[i]);
        }
        fold(I_Q + i, abs(sig[O_Q + i]));
        fold(I_F + i, f_max[i]);
        fold(I_D0 + i, abs(sig[O_D0 + i]));
        fold(I_D1 + i, abs(sig[O_D1 + i]));
        d0_hi = max(d0_hi, sig[O_D0 + i]);
        d0_lo = min(d0_lo, sig[O_D0 + i]);
        d1_hi = max(d1_hi, sig[O_D1 + i]);
        d1_lo = min(d1_lo, sig[O_D1 + i]);
    }
    acc_set(A_NORM_UREF, o_norm_uref);
    acc_set(A_SYNC, o_sync);
    acc_set(A_J, o_j);
    acc_set(A_IN_R, abs(sig[O_R]));
    fold(S_SYNC, o_sync);
    fold(S_J, o_j);
    if settled {
        fold(T_SYNC, o_sync);
        fold(T_J, o_j);
    }
    fold(I_R, abs(sig[O_R]));
    fold(I_F_SPREAD, f_spread);
    fold(I_D0_SPREAD, d0_hi - d0_lo);
    fold(I_D1_SPREAD, d1_hi - d1_lo);
}

