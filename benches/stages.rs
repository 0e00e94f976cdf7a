//! The CPU kernel's stages one by one, and its lane-wise theorem check, at the paper's size
//! (one thread): `cargo bench --features probes --bench stages`. For profiling, where perf
//! cannot tell the inlined stages apart. `PDESYNC_STAGES_ISA=avx2` times the AVX2 path on a
//! processor with AVX-512; `PDESYNC_STAGES_REPS=8` prints each stage's minimum over 8
//! repetitions (default 3). docs/benchmarks-log.md records what it printed.

use pdesync::Precision;
use pdesync::probes::{STAGES, kernel_stages, lane_check_observe};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let avx2 = std::env::var("PDESYNC_STAGES_ISA").is_ok_and(|v| v == "avx2");
    let reps: usize = match std::env::var("PDESYNC_STAGES_REPS") {
        Ok(v) => v
            .parse()
            .map_err(|e| format!("PDESYNC_STAGES_REPS={v}: {e}"))?,
        Err(_) => 3,
    };
    println!(
        "kernel ISA {}, ns per instance-step, minimum of {reps}: f32 (64 lanes), f64 (32 lanes on avx512, 16 on avx2)",
        if avx2 {
            "avx2"
        } else {
            pdesync::backend::cpu::isa()
        }
    );
    let mut runs = [[f64::INFINITY; 7]; 2];
    for _ in 0..reps {
        for (r, p) in runs.iter_mut().zip([Precision::F32, Precision::F64]) {
            for (a, b) in r.iter_mut().zip(kernel_stages(p, avx2)?) {
                *a = a.min(b);
            }
        }
    }
    for (k, name) in STAGES.iter().enumerate() {
        println!("{name:>9} {:8.1} {:8.1}", runs[0][k], runs[1][k]);
    }
    let total = runs.map(|r| r.iter().sum::<f64>());
    println!("{:>9} {:8.1} {:8.1}", "total", total[0], total[1]);
    let check = (0..reps)
        .map(|_| lane_check_observe())
        .collect::<Result<Vec<_>, _>>()?;
    let best = check.iter().cloned().fold(f64::INFINITY, f64::min);
    println!("lane check observe: {best:.1} ns per lane-step (AVX2 path, minimum of {reps})");
    Ok(())
}
