// The on-chip variant of the step (`--gpu-kernel onchip`): a workgroup holds IPW instances,
// each with G = F + N invocations, one per field (u_ref, u_i, w_i, then qh_i). An instance's
// fields live in workgroup memory for all the steps of a dispatch: read from the storage buffers
// once at its start, written back once at its end. Each invocation runs the Thomas sweeps of its
// own field (the recurrences of shaders/step.wgsl, same operations in the same order); the
// invocation with g = 0 (the lead) does the per-instance work of the global variant with the
// same functions: signals, controls, sups, the theorem check, with the accumulators, the state
// words and the coefficients in its private memory. Barriers separate the phases of a step.
// Maxima are exact in any order, so the column and row passes give the global variant's values.
// Host twin: `GpuKernel::OnChip` in src/backend/gpu/kernel.rs (IPW from the adapter's
// workgroup memory, `Layout::onchip`).

// per instance: W_DR.., W_QH.., W_SIG.., W_CTL.., W_OBS.., W_PART.., W_ACT (layout.rs),
// instance-fastest within the workgroup: word s of local instance li at s * IPW + li
var<workgroup> wk: array<f32, IPW * ONCHIP_WORDS>;
// local instance in the workgroup
var<private> li: u32;
var<private> pacc: array<f32, ACC_SLOTS>;
var<private> pst: array<u32, STATE_SLOTS>;
var<private> pcoef: array<f32, COEF_COLS>;

// offsets in W_OBS
const OB_TRACK: u32 = 0u;
const OB_NORM_U: u32 = N;
const OB_NORM_V: u32 = 2u * N;
const OB_NORM_QH: u32 = 3u * N;
const OB_F_MAX: u32 = 4u * N;
const OB_NORM_UREF: u32 = 5u * N;

fn wi(s: u32) -> u32 {
    return s * IPW + li;
}

fn dr_get(j: u32, f: u32) -> f32 {
    return wk[wi(W_DR + j * F + f)];
}

fn dr_set(j: u32, f: u32, v: f32) {
    wk[wi(W_DR + j * F + f)] = v;
}

fn qh_get(j: u32, i: u32) -> f32 {
    return wk[wi(W_QH + j * N + i)];
}

fn qh_set(j: u32, i: u32, v: f32) {
    wk[wi(W_QH + j * N + i)] = v;
}

fn acc_get(s: u32) -> f32 {
    return pacc[s];
}

fn acc_set(s: u32, v: f32) {
    pacc[s] = v;
}

fn st_get(s: u32) -> u32 {
    return pst[s];
}

fn st_set(s: u32, v: u32) {
    pst[s] = v;
}

fn cf(c: u32) -> f32 {
    return pcoef[c];
}

// The step's signal values as the lead evaluated them, into this invocation's `sig` (the
// step's functions read them there).
fn signals_from_lead() {
    for (var o = 0u; o < NOUT; o++) {
        sig[o] = wk[wi(W_SIG + o)];
    }
}

// Column g of the instance between the storage buffers and workgroup memory.
fn column_in(g: u32) {
    for (var j = 0u; j <= M; j++) {
        if g < F {
            dr_set(j, g, dr[(j * F + g) * d.stride + lane]);
        } else {
            qh_set(j, g - F, qh[(j * N + g - F) * d.stride + lane]);
        }
    }
}

fn column_out(g: u32) {
    for (var j = 0u; j <= M; j++) {
        if g < F {
            dr[(j * F + g) * d.stride + lane] = dr_get(j, g);
        } else {
            qh[(j * N + g - F) * d.stride + lane] = qh_get(j, g - F);
        }
    }
}

fn lead_in() {
    for (var s = 0u; s < ACC_SLOTS; s++) {
        pacc[s] = acc[s * d.stride + lane];
    }
    for (var s = 0u; s < STATE_SLOTS; s++) {
        pst[s] = state[s * d.stride + lane];
    }
}

fn coefficients_in() {
    for (var c = 0u; c < COEF_COLS; c++) {
        pcoef[c] = coef[c * d.stride + lane];
    }
}

fn lead_out() {
    for (var s = 0u; s < ACC_SLOTS; s++) {
        acc[s * d.stride + lane] = pacc[s];
    }
    for (var s = 0u; s < STATE_SLOTS; s++) {
        state[s * d.stride + lane] = pst[s];
    }
}

// Field f's column of `forward_dirichlet_robin` and `backward_dirichlet_robin`; the u_i column
// also keeps f_max_i (the global variant's `source_at` fold over j).
fn column_dirichlet_robin(f: u32) {
    var agent = 0u;
    var top = sig[O_R];
    if f > 0u {
        agent = (f - 1u) % N;
        top = sig[O_Q + agent];
    }
    let with_f = d.has_f != 0u && f > 0u;
    dr_set(0u, f, top);
    var carry = top;
    var fmax = 0.0;
    if with_f {
        fmax = max(fmax, abs(source_value(agent, 0u)));
    }
    for (var j = 1u; j <= M; j++) {
        let mj = shared_data[SH_DR_M + j];
        let x = dr_get(j, f);
        if with_f {
            let a = source_value(agent, j);
            fmax = max(fmax, abs(a));
            let s = d.dt * a;
            carry = (x + mj * carry) + s;
        } else {
            carry = x + mj * carry;
        }
        dr_set(j, f, carry);
    }
    if f >= 1u && f <= N {
        wk[wi(W_OBS + OB_F_MAX + agent)] = fmax;
    }
    let pm = shared_data[SH_DR_P + M];
    carry = dr_get(M, f) * pm;
    dr_set(M, f, carry);
    for (var j = i32(M) - 1; j >= 1; j--) {
        let ju = u32(j);
        let p = shared_data[SH_DR_P + ju];
        let s = shared_data[SH_DR_S + ju];
        carry = p * dr_get(ju, f) + s * carry;
        dr_set(ju, f, carry);
    }
}

// Agent i's column of `observer`.
fn column_observer(i: u32) {
    let w1 = dr_get(1u, 1u + N + i);
    let w2 = dr_get(2u, 1u + N + i);
    let g0 = (4.0 * w1 - 3.0 * sig[O_Q + i] - w2) * d.inv_2h;
    var carry = qh_get(0u, i) - d.two_rh * g0;
    qh_set(0u, i, carry);
    for (var j = 1u; j <= M; j++) {
        let mj = shared_data[SH_NR_M + j];
        carry = qh_get(j, i) + mj * carry;
        qh_set(j, i, carry);
    }
    let pm = shared_data[SH_NR_P + M];
    carry = qh_get(M, i) * pm;
    qh_set(M, i, carry);
    for (var j = i32(M) - 1; j >= 0; j--) {
        let ju = u32(j);
        let p = shared_data[SH_NR_P + ju];
        let s = shared_data[SH_NR_S + ju];
        carry = p * qh_get(ju, i) + s * carry;
        qh_set(ju, i, carry);
    }
}

// Column g's part of `combine_and_observe(true)`: u_i += U0_i phi + U1_i psi and the norms of
// its column (u_i: |u|, |u - w|, |u - u_ref|; qh_i: |qh|; u_ref: |u_ref|).
fn column_combine(g: u32) {
    if g == 0u {
        var n = 0.0;
        for (var j = 0u; j <= M; j++) {
            n = max(n, abs(dr_get(j, 0u)));
        }
        wk[wi(W_OBS + OB_NORM_UREF)] = n;
    } else if g <= N {
        let i = g - 1u;
        let c0 = wk[wi(W_CTL + i)];
        let c1 = wk[wi(W_CTL + N + i)];
        var nu = 0.0;
        var nv = 0.0;
        var tr = 0.0;
        for (var j = 0u; j <= M; j++) {
            let phi = shared_data[SH_PHI + j];
            let psi = shared_data[SH_PSI + j];
            let uref = dr_get(j, 0u);
            let u = dr_get(j, 1u + i) + (c0 * phi + c1 * psi);
            dr_set(j, 1u + i, u);
            let w = dr_get(j, 1u + N + i);
            nu = max(nu, abs(u));
            nv = max(nv, abs(u - w));
            tr = max(tr, abs(u - uref));
        }
        wk[wi(W_OBS + OB_NORM_U + i)] = nu;
        wk[wi(W_OBS + OB_NORM_V + i)] = nv;
        wk[wi(W_OBS + OB_TRACK + i)] = tr;
    } else if g >= F {
        let i = g - F;
        var nq = 0.0;
        for (var j = 0u; j <= M; j++) {
            nq = max(nq, abs(qh_get(j, i)));
        }
        wk[wi(W_OBS + OB_NORM_QH + i)] = nq;
    }
}

// Nodes j = g, g + G, ...: the spread of the u_i (sync) and of the f_i (f_spread) across the
// agents, as `combine_and_observe` and `source_at` fold them.
fn rows_spread(g: u32) {
    var sync = 0.0;
    var spread = 0.0;
    let has_f = d.has_f != 0u;
    for (var j = g; j <= M; j += G) {
        var umax = 0.0;
        var umin = 0.0;
        var hi = 0.0;
        var lo = 0.0;
        for (var i = 0u; i < N; i++) {
            let u = dr_get(j, 1u + i);
            if i == 0u {
                umax = u;
                umin = u;
            } else {
                umax = max(umax, u);
                umin = min(umin, u);
            }
            if has_f {
                let a = source_value(i, j);
                if i == 0u {
                    hi = a;
                    lo = a;
                } else {
                    hi = max(hi, a);
                    lo = min(lo, a);
                }
            }
        }
        sync = max(sync, umax - umin);
        if has_f {
            spread = max(spread, hi - lo);
        }
    }
    wk[wi(W_PART + g)] = sync;
    wk[wi(W_PART + G + g)] = spread;
}

// The lead collects the columns' norms and the rows' partial maxima into the global variant's
// private observations.
fn gather() {
    for (var i = 0u; i < N; i++) {
        o_track[i] = wk[wi(W_OBS + OB_TRACK + i)];
        o_norm_u[i] = wk[wi(W_OBS + OB_NORM_U + i)];
        o_norm_v[i] = wk[wi(W_OBS + OB_NORM_V + i)];
        o_norm_qh[i] = wk[wi(W_OBS + OB_NORM_QH + i)];
        f_max[i] = wk[wi(W_OBS + OB_F_MAX + i)];
    }
    o_norm_uref = wk[wi(W_OBS + OB_NORM_UREF)];
    o_sync = 0.0;
    f_spread = 0.0;
    for (var g = 0u; g < G; g++) {
        o_sync = max(o_sync, wk[wi(W_PART + g)]);
        f_spread = max(f_spread, wk[wi(W_PART + G + g)]);
    }
}

// t = 0: the lead runs the global variant's initialisation on chip, then every invocation writes
// its column back.
@compute @workgroup_size(WGO)
fn init(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    li = lid / G;
    let g = lid % G;
    lane = wid.x * IPW + li;
    let inside = lane < d.count;
    if inside && g == 0u {
        coefficients_in();
        init_instance();
    }
    workgroupBarrier();
    if inside {
        column_out(g);
        if g == 0u {
            lead_out();
        }
    }
}

// Steps first_step .. first_step + steps - 1, the state on chip throughout.
@compute @workgroup_size(WGO)
fn advance(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    li = lid / G;
    let g = lid % G;
    lane = wid.x * IPW + li;
    let inside = lane < d.count;
    let lead = g == 0u;
    if inside {
        column_in(g);
    }
    if lead {
        var live = false;
        if inside {
            lead_in();
            coefficients_in();
            live = st_get(U_BAD_STEP) == 0u;
        }
        wk[wi(W_ACT)] = select(0.0, 1.0, live);
    }
    workgroupBarrier();
    let check = lead && inside && cf(C_CHECK) != 0.0;
    for (var s = 0u; s < d.steps; s++) {
        let step = d.first_step + s;
        let row = s * d.row_width;
        let live = wk[wi(W_ACT)] != 0.0;
        if live && lead {
            eval_signals(row, step);
            for (var o = 0u; o < NOUT; o++) {
                wk[wi(W_SIG + o)] = sig[o];
            }
        }
        workgroupBarrier();
        if live && !lead {
            signals_from_lead();
        }
        if live && g < F {
            column_dirichlet_robin(g);
        }
        workgroupBarrier();
        if live && g >= F {
            column_observer(g - F);
        }
        workgroupBarrier();
        if live && lead {
            controls();
            for (var i = 0u; i < N; i++) {
                wk[wi(W_CTL + i)] = u0[i];
                wk[wi(W_CTL + N + i)] = u1[i];
            }
        }
        workgroupBarrier();
        if live {
            column_combine(g);
        }
        workgroupBarrier();
        if live {
            rows_spread(g);
        }
        workgroupBarrier();
        if live && lead {
            gather();
            observe_tail();
            if !finish_step(step, row, check) {
                wk[wi(W_ACT)] = 0.0;
            }
        }
        workgroupBarrier();
    }
    if inside {
        column_out(g);
        if lead {
            lead_out();
        }
    }
}
