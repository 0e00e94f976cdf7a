// Stage file of shaders/step: the theorems' initial data, bounds, descents and check
// (twins: src/theory/check.rs, src/backend/cpu/lane_check/).

// Twin of `Chunk::initial_norms` and `InitialNorms::new`: the norms of the state at t0, the
// initial data of the theorems' bounds.
fn initial_norms() {
    var uv: array<f32, N>;
    var qt: array<f32, N>;
    var q_tilde: array<f32, N>;
    var track = 0.0;
    var sync = 0.0;
    var qt_sync = 0.0;
    var u_max = 0.0;
    var v_max = 0.0;
    var qh_max = 0.0;
    var uref_n = 0.0;
    for (var i = 0u; i < N; i++) {
        q_tilde[i] = 0.0;
    }
    for (var j = 0u; j <= M; j++) {
        let uref = dr_get(j, 0u);
        uref_n = max(uref_n, abs(uref));
        for (var i = 0u; i < N; i++) {
            let u = dr_get(j, 1u + i);
            let v = u - dr_get(j, 1u + N + i);
            let q = qh_get(j, i);
            uv[i] = u;
            qt[i] = u - v - q;
            q_tilde[i] = max(q_tilde[i], abs(qt[i]));
            track = max(track, abs(u - uref));
            u_max = max(u_max, abs(u));
            v_max = max(v_max, abs(v));
            qh_max = max(qh_max, abs(q));
        }
        for (var i = 0u; i < N; i++) {
            for (var k = 0u; k < N; k++) {
                sync = max(sync, abs(uv[i] - uv[k]));
                qt_sync = max(qt_sync, abs(qt[i] - qt[k]));
            }
        }
    }
    var qt_max = 0.0;
    for (var i = 0u; i < N; i++) {
        acc_set(N_Q_TILDE + i, q_tilde[i]);
        qt_max = max(qt_max, q_tilde[i]);
    }
    acc_set(N_TRACK_MAX, track);
    acc_set(N_Q_TILDE_MAX, qt_max);
    acc_set(N_SYNC_MAX, sync);
    acc_set(N_Q_TILDE_SYNC_MAX, qt_sync);
    acc_set(N_U_MAX, u_max);
    acc_set(N_UREF, uref_n);
    acc_set(N_V_MAX, v_max);
    acc_set(N_QH_MAX, qh_max);
}

// The input measures of the bounds (twin of `LaneInputs::measures`).
struct Measures {
    r: f32,
    f_max: f32,
    d0_max: f32,
    d1_max: f32,
    f_spread: f32,
    d0_spread: f32,
    d1_spread: f32,
    q_max: f32,
}

var<private> inp: Measures;
var<private> decay_row: u32;

fn measures() {
    inp.r = acc_get(I_R);
    inp.f_max = 0.0;
    inp.d0_max = 0.0;
    inp.d1_max = 0.0;
    inp.q_max = 0.0;
    for (var i = 0u; i < N; i++) {
        inp.f_max = max(inp.f_max, acc_get(I_F + i));
        inp.d0_max = max(inp.d0_max, acc_get(I_D0 + i));
        inp.d1_max = max(inp.d1_max, acc_get(I_D1 + i));
        inp.q_max = max(inp.q_max, acc_get(I_Q + i));
    }
    inp.f_spread = acc_get(I_F_SPREAD);
    inp.d0_spread = acc_get(I_D0_SPREAD);
    inp.d1_spread = acc_get(I_D1_SPREAD);
}

// BoundData::d and d_tilde.
fn bound_d(g: f32) -> f32 {
    return 2.0 * g * inp.f_max + inp.d0_max + inp.d1_max * d.inv_l;
}

fn bound_d_tilde(g: f32) -> f32 {
    return 2.0 * g * inp.f_spread + inp.d0_spread + inp.d1_spread * d.inv_l;
}

fn theorem2_factor(g: f32, decay: f32) -> f32 {
    return bound_d(g) + decay * (acc_get(N_TRACK_MAX) + acc_get(N_Q_TILDE_MAX));
}

// The bound of family `fam` (0: Theorem 1 of agent i, 1: Theorem 2's factor, 2: Theorem 3 as
// max over ordered pairs, 3: Theorem 4 of agent i) at sigma point k (twin of BoundData).
fn bound(fam: u32, i: u32, k: u32) -> f32 {
    let g = shared_data[SH_INV_GAP + k];
    let decay = table[decay_row + k];
    switch fam {
        case 0u: {
            return decay * acc_get(N_Q_TILDE + i) + acc_get(I_F + i) * g;
        }
        case 1u: {
            return theorem2_factor(g, decay);
        }
        case 2u: {
            let a = bound_d_tilde(g) + decay * (acc_get(N_SYNC_MAX) + acc_get(N_Q_TILDE_SYNC_MAX));
            let b = theorem2_factor(g, decay);
            var best = 0.0;
            // the instance's non-dominated pairs (the host packs them first; same max)
            let pairs = u32(cf(C_PAIRS));
            for (var p = 0u; p < pairs; p++) {
                let ca = cf(C_PAIR_A + p);
                let cb = cf(C_PAIR_B + p);
                best = max(best, ca * a + cb * b);
            }
            return best;
        }
        default: {
            let ct = cf(C_C_TILDE + i);
            return (1.0 + 2.0 * ct) * decay * (2.0 * acc_get(N_U_MAX) + acc_get(N_UREF))
                + (4.0 + 2.0 * ct) * decay * (acc_get(N_V_MAX) + acc_get(N_QH_MAX))
                + 3.0 * inp.r
                + 2.0 * acc_get(I_Q + i)
                + (1.0 + 2.0 * ct) * bound_d(g);
        }
    }
}

// Twin of `descend` in src/theory/check.rs: local descent on the sigma grid from the previous
// minimiser (kept in the state buffer).
fn descend(s: u32, fam: u32, i: u32) -> f32 {
    var k = st_get(U_ARGMIN + s);
    var best = bound(fam, i, k);
    loop {
        if k > 0u {
            let left = bound(fam, i, k - 1u);
            if left < best {
                k -= 1u;
                best = left;
                continue;
            }
        }
        if k + 1u < P {
            let right = bound(fam, i, k + 1u);
            if right < best {
                k += 1u;
                best = right;
                continue;
            }
        }
        break;
    }
    st_set(U_ARGMIN + s, k);
    return best;
}

// Twin of `TheoremOutcome::record`; times are kept as steps.
fn record(th: u32, observed: f32, b: f32, tol: f32, step: u32, agent: u32) {
    let slack = b + tol;
    if slack > 0.0 && observed > acc_get(O_WORST_TOL + th) * slack {
        acc_set(O_WORST_TOL + th, observed / slack);
        st_set(U_WORST_STEP_TOL + th, step);
    }
    if observed > acc_get(O_WORST + th) * b {
        if b > 0.0 {
            acc_set(O_WORST + th, observed / b);
        } else {
            acc_set(O_WORST + th, bitcast<f32>(0x7f800000u));
        }
        st_set(U_WORST_STEP + th, step);
        st_set(U_WORST_AGENT + th, agent);
    }
}

// Bound slot `s` (B_*) of this instance: in the accumulator buffer after the ACC_SLOTS, written
// directly in both variants (the on-chip one keeps only the ACC_SLOTS in private memory).
fn bound_out(s: u32, v: f32) {
    acc[s * d.stride + lane] = v;
}

// Twin of `TheoremCheck::observe`; at `d.bounds_step` the bounds go to the bound slots (the
// traces' bound columns, twin of `LaneCheck::last`).
fn theorem_check(step: u32, row: u32) {
    let keep = step == d.bounds_step;
    measures();
    decay_row = row + K;
    var tol = d.tol;
    if tol < 0.0 {
        let s = max(max(max(1.0, inp.r), max(inp.f_max, inp.d0_max)), max(inp.d1_max, inp.q_max));
        tol = d.tol_h2 * s;
    }
    let scale = d.bound_scale;
    var violated = array<bool, 4>(false, false, false, false);
    for (var i = 0u; i < N; i++) {
        let b = scale * descend(i, 0u, i);
        record(0u, o_est[i], b, tol, step, i + 1u);
        violated[0] = violated[0] || o_est[i] > b + tol;
        if keep {
            bound_out(B_EST + i, b);
        }
    }
    let factor = descend(N, 1u, 0u);
    for (var i = 0u; i < N; i++) {
        let b = scale * cf(C_C_TILDE + i) * factor;
        record(1u, o_track[i], b, tol, step, i + 1u);
        violated[1] = violated[1] || o_track[i] > b + tol;
        if keep {
            bound_out(B_TRACK + i, b);
        }
    }
    let b3 = scale * descend(N + 1u, 2u, 0u);
    record(2u, o_sync, b3, tol, step, 0u);
    violated[2] = o_sync > b3 + tol;
    for (var i = 0u; i < N; i++) {
        let b = scale * descend(N + 2u + i, 3u, i);
        record(3u, o_closed_loop[i], b, tol, step, i + 1u);
        violated[3] = violated[3] || o_closed_loop[i] > b + tol;
        if keep {
            bound_out(B_CLOSED_LOOP + i, b);
        }
    }
    if keep {
        bound_out(B_SYNC, b3);
        bound_out(B_TOL, tol);
    }
    for (var th = 0u; th < 4u; th++) {
        if violated[th] {
            st_set(U_VIOLATIONS + th, st_get(U_VIOLATIONS + th) + 1u);
        }
    }
}

