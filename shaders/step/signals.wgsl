// Stage file of shaders/step (src/backend/gpu/layout.rs concatenates them in order): the
// signals of a step and the source term f_i (CPU twin: src/backend/cpu/kernel/signals.rs,
// source.rs).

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

