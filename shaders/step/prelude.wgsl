// The closed-loop step of DESIGN.md §2 and the on-the-fly metrics and theorem check, in f32,
// per instance, in stage files concatenated in this order (src/backend/gpu/layout.rs, `SHADER`):
// prelude (this file: the uniform, the bindings, helpers), signals, dirichlet_robin, observer,
// controls, combine, metrics, theorems, driver. The Rust side prepends a header of `const`
// declarations: the sizes N, M, F = 2N + 1, W (travelling waves of f), P (sigma points),
// NOUT (signal outputs) and their offsets (O_R, O_Q, O_D0, O_D1, O_F, O_FS, O_FC), the column
// offsets of the coefficient table (C_*), of the shared buffer (SH_*), of the accumulators
// (A_*, S_*, T_*, I_*, N_*, O_WORST*), of the u32 state (U_*) and of the on-chip variant's
// workgroup memory (W_*); and appends a variant, shaders/global.wgsl or shaders/onchip.wgsl,
// which defines the accessors the functions here reach the state through (dr_get, dr_set,
// qh_get, qh_set, acc_get, acc_set, st_get, st_set, cf) and the entry points.
//
// A function marked "Twin of `Chunk::x`" computes what the CPU kernel's stage of that name
// computes (src/backend/cpu/kernel/, one file per stage, mostly named as these) in the same
// order of operations per value; the CPU's production stages are fused and blocked for speed
// (its plain node-by-node forms, such as `source_at`, are test references now, in
// kernel/reference.rs), and both are held to the reference scheme (src/scheme, tests/gpu.rs).
// The CPU kernel keeps L lanes of a pack side by side, this one keeps `d.stride` instances side
// by side in memory (instance-fastest: value `(j * F + field) * stride + lane`), so
// neighbouring invocations touch neighbouring words and every access is coalesced.
//
// Like the CPU kernel, it carries w_i = u_i - v_i instead of v_i (paper eq. `w=u-v`): the
// observer's input D0(u_i - v_i) is then not a difference of two rounded fields. The reference
// scheme (src/scheme) carries v_i, as DESIGN.md §2 states the step.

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

