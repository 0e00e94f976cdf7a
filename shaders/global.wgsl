// The global-memory variant of the step (`--gpu-kernel global`): one invocation per instance,
// the state in the storage buffers for the whole run, instance-fastest so that a warp's
// accesses are coalesced. Appended to shaders/step.wgsl, whose functions reach the state only
// through the accessors below (shaders/onchip.wgsl defines the same names on chip).
// Host twin: `GpuKernel::Global` in src/backend/gpu/kernel.rs.

fn slot(s: u32) -> u32 {
    return s * d.stride + lane;
}

fn dri(j: u32, f: u32) -> u32 {
    return (j * F + f) * d.stride + lane;
}

fn qhi(j: u32, i: u32) -> u32 {
    return (j * N + i) * d.stride + lane;
}

fn dr_get(j: u32, f: u32) -> f32 {
    return dr[dri(j, f)];
}

fn dr_set(j: u32, f: u32, v: f32) {
    dr[dri(j, f)] = v;
}

fn qh_get(j: u32, i: u32) -> f32 {
    return qh[qhi(j, i)];
}

fn qh_set(j: u32, i: u32, v: f32) {
    qh[qhi(j, i)] = v;
}

fn acc_get(s: u32) -> f32 {
    return acc[slot(s)];
}

fn acc_set(s: u32, v: f32) {
    acc[slot(s)] = v;
}

fn st_get(s: u32) -> u32 {
    return state[slot(s)];
}

fn st_set(s: u32, v: u32) {
    state[slot(s)] = v;
}

fn cf(c: u32) -> f32 {
    return coef[c * d.stride + lane];
}

// t = 0: initial data on the grid, the observations of the initial state, zeroed accumulators.
@compute @workgroup_size(WG)
fn init(@builtin(global_invocation_id) gid: vec3<u32>) {
    lane = gid.x;
    if lane >= d.count {
        return;
    }
    init_instance();
}

// Steps first_step .. first_step + steps - 1 of every instance, with no host round trip.
@compute @workgroup_size(WG)
fn advance(@builtin(global_invocation_id) gid: vec3<u32>) {
    lane = gid.x;
    if lane >= d.count || st_get(U_BAD_STEP) != 0u {
        return;
    }
    let check = cf(C_CHECK) != 0.0;
    for (var s = 0u; s < d.steps; s++) {
        let step = d.first_step + s;
        let row = s * d.row_width;
        eval_signals(row, step);
        forward_dirichlet_robin();
        backward_dirichlet_robin();
        observer();
        controls();
        combine_and_observe(true);
        if !finish_step(step, row, check) {
            return;
        }
    }
}
