// The closed-loop step of DESIGN.md §2 and the on-the-fly metrics and theorem check, in f32,
// per instance. The Rust side (src/backend/gpu/layout.rs) prepends a header of `const`
// declarations: the sizes N, M, F = 2N + 1, W (travelling waves of f), P (sigma points),
// NOUT (signal outputs) and their offsets (O_R, O_Q, O_D0, O_D1, O_F, O_FS, O_FC), the column
// offsets of the coefficient table (C_*), of the shared buffer (SH_*), of the accumulators
// (A_*, S_*, T_*, I_*, N_*, O_WORST*), of the u32 state (U_*) and of the on-chip variant's
// workgroup memory (W_*); and appends a variant, shaders/global.wgsl or shaders/onchip.wgsl,
// which defines the accessors the functions here reach the state through (dr_get, dr_set,
// qh_get, qh_set, acc_get, acc_set, st_get, st_set, cf) and the entry points.
//
// Every function mirrors the method of the same name of the CPU kernel
// (src/backend/cpu/kernel.rs), with the same operations in the same order; the CPU kernel keeps
// L lanes of a pack side by side, this one keeps `d.stride` instances side by side in memory
// (instance-fastest: value `(j * F + field) * stride + lane`), so neighbouring invocations touch
// neighbouring words and every access is coalesced.
//
// Deviation kept from the CPU kernel: it carries w_i = u_i - v_i instead of v_i (paper eq. `w=u-v`).

// Twin of `Dims` in src/backend/gpu/layout.rs (#[repr(C)], 24 x 4 bytes).
struct Dims {
    stride: u32,
    count: u32,
    first_step: u32,
    steps: u32,
    settle_step: u32,
    check_from: u32,
    has_f: u32,
    row_width: u32,
    dt: f32,
    two_rh: f32,
    inv_2h: f32,
    tol: f32,
    tol_h2: f32,
    bound_scale: f32,
    inv_l: f32,
    sigma_start: u32,
    noise_key_lo: u32,
    noise_key_hi: u32,
    noise_hold: u32,
    has_noise: u32,
    first_id_lo: u32,
    first_id_hi: u32,
    bounds_step: u32,
    pad0: u32,
}

@group(0) @binding(0) var<uniform> d: Dims;
// Thomas factors, phi/psi, wave profiles, initial data, 1 / (lambda - sigma_k).
@group(0) @binding(1) var<storage, read> shared_data: array<f32>;
// Per dispatch: one row per step, the signal columns then exp(-sigma_k (t - t0)).
@group(0) @binding(2) var<storage, read> table: array<f32>;
// Per instance (column-major, instance-fastest): signal coefficients, gains, theorem constants.
@group(0) @binding(3) var<storage, read> coef: array<f32>;
// Output ranges (start, len) of the signal columns, then each agent's wave range (start, end).
@group(0) @binding(4) var<storage, read> index: array<u32>;
@group(0) @binding(5) var<storage, read_write> dr: array<f32>;
@group(0) @binding(6) var<storage, read_write> qh: array<f32>;
@group(0) @binding(7) var<storage, read_write> acc: array<f32>;
@group(0) @binding(8) var<storage, read_write> state: array<u32>;

var<private> lane: u32;
// signal values of the current step: r, q_i, d0_i, d1_i, f_i (x-independent), wave coefficients
var<private> sig: array<f32, NOUT>;
var<private> src: array<f32, N>;
var<private> f_max: array<f32, N>;
var<private> f_spread: f32;
var<private> carry: array<f32, F>;
// the row a sweep step reads, loaded before anything of it is stored: the loads of a row are
// then independent of each other (after a store to dr[j, f] the compiler cannot prove that
// dr[j, f + 1], a runtime multiple of the stride away, is another address, and would keep each
// load behind the previous store)
var<private> row: array<f32, F>;
var<private> qrow: array<f32, N>;
var<private> u0: array<f32, N>;
var<private> u1: array<f32, N>;
var<private> z: array<f32, N>;
var<private> cyc_b: array<f32, N>;
var<private> o_track: array<f32, N>;
var<private> o_norm_u: array<f32, N>;
var<private> o_norm_v: array<f32, N>;
var<private> o_norm_qh: array<f32, N>;
var<private> o_est: array<f32, N>;
var<private> o_closed_loop: array<f32, N>;
var<private> o_norm_uref: f32;
var<private> o_sync: f32;
var<private> o_j: f32;
// the random term's a e of d0, d1, f per agent, and the hold interval they belong to
var<private> noise_vals: array<f32, 3 * N>;
var<private> noise_interval: u32 = 0xffffffffu;


fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Twin of `Chunk::eval_signals` (the CPU evaluates each signal in f64 and rounds once; here
// each output is a dot product of the instance's coefficients with the step's columns, which
// the host computed in f64: same value up to f32 rounding of the sum). The random term
// (src/signals/noise.rs) is drawn here, bit for bit as on the CPU: counter = (global instance
// id, NOISE_STREAM | agent, hold interval), words 0, 1, 2 for d0, d1, f.
fn eval_signals(row: u32, step: u32) {
    for (var o = 0u; o < NOUT; o++) {
        let start = index[2u * o];
        let end = start + index[2u * o + 1u];
        var v = 0.0;
        for (var k = start; k < end; k++) {
            v += cf(k) * table[row + k];
        }
        sig[o] = v;
    }
    if d.has_noise != 0u {
        // drawn once per hold interval, as on the CPU
        let k = step / d.noise_hold;
        if k != noise_interval {
            noise_interval = k;
            let id_lo = d.first_id_lo + lane;
            let id_hi = d.first_id_hi + select(0u, 1u, id_lo < lane);
            let a0 = cf(C_NOISE);
            let a1 = cf(C_NOISE + 1u);
            let af = cf(C_NOISE + 2u);
            for (var i = 0u; i < N; i++) {
                let w = philox4x32_10(
                    vec4<u32>(id_lo, id_hi, NOISE_STREAM | i, k),
                    vec2<u32>(d.noise_key_lo, d.noise_key_hi),
                );
                noise_vals[3u * i] = a0 * unit_signed(w.x);
                noise_vals[3u * i + 1u] = a1 * unit_signed(w.y);
                noise_vals[3u * i + 2u] = af * unit_signed(w.z);
            }
        }
        for (var i = 0u; i < N; i++) {
            sig[O_D0 + i] += noise_vals[3u * i];
            sig[O_D1 + i] += noise_vals[3u * i + 1u];
            if d.has_f != 0u {
                sig[O_F + i] += noise_vals[3u * i + 2u];
            }
        }
    }
}

// f_i at node j from the step's signal values: its x-independent part plus its waves.
fn source_value(i: u32, j: u32) -> f32 {
    var a = sig[O_F + i];
    let ws = index[2u * NOUT + 2u * i];
    let we = index[2u * NOUT + 2u * i + 1u];
    for (var w = ws; w < we; w++) {
        let s = shared_data[SH_SIN_KX + w * (M + 1u) + j];
        let c = shared_data[SH_COS_KX + w * (M + 1u) + j];
        a += sig[O_FS + w] * s + sig[O_FC + w] * c;
    }
    return a;
}

// Twin of `Chunk::source_at`: f_i at node j, folded into f_max and f_spread.
fn source_at(j: u32) {
    var hi = 0.0;
    var lo = 0.0;
    for (var i = 0u; i < N; i++) {
        let a = source_value(i, j);
        src[i] = a;
        f_max[i] = max(f_max[i], abs(a));
        if i == 0u {
            hi = a;
            lo = a;
        } else {
            hi = max(hi, a);
            lo = min(lo, a);
        }
    }
    f_spread = max(f_spread, hi - lo);
}

// Twin of `Chunk::f_max_on_grid` (t = 0 only).
fn f_max_on_grid() {
    for (var i = 0u; i < N; i++) {
        f_max[i] = 0.0;
    }
    f_spread = 0.0;
    if d.has_f != 0u {
        for (var j = 0u; j <= M; j++) {
            source_at(j);
        }
    }
}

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
