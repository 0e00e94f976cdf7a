//! A small sweep driven from Rust: 64 instances of the paper's scenario with random gains and
//! disturbance amplitudes, run into a directory, then its summary read back.
//!
//! `cargo run --release --example library_sweep [OUT_DIR]`

use pdesync::sweep::{Event, Summary, Sweep, SweepSpec};

const SPEC: &str = r#"
instances = 64
chunk = 16
seed = 7
grid = 40
t_end = 2.0
backend = "cpu"

[amplitudes]
A0 = { dist = "uniform", low = 0, high = 3 }
A1 = { dist = "uniform", low = 0, high = 3 }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }
"#;

fn main() -> pdesync::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "out/library_sweep".into());
    let _ = std::fs::remove_dir_all(&out);
    let spec = SweepSpec::parse(SPEC, &[], "library_sweep.rs")?;
    let sweep = Sweep::new(spec, &out)?;
    let outcome = sweep.run(false, &|e| {
        if let Event::Progress { done, total } = e {
            eprint!("\r{done}/{total} instances");
        }
    })?;
    eprintln!();
    println!(
        "{} chunks on the {} backend in {:.2} s -> {out}",
        outcome.chunks, outcome.backend, outcome.total_s
    );
    let summary = Summary::read(sweep.dir())?;
    let track = &summary.columns[pdesync::reports::sweep_table::TRACK_MAX_SETTLED];
    println!(
        "{} instances; settled tracking error q50 {:.3e}, max {:.3e}; violations {:?}",
        summary.instances,
        track.q50.unwrap_or(f64::NAN),
        track.max.unwrap_or(f64::NAN),
        summary.violations
    );
    Ok(())
}
