//! The paper's Section 6 scenario through the library API: one instance, disturbance-free
//! (D0 = D1 = 1), compared with the reference values of DESIGN.md §4.
//!
//! cargo run --release --example paper

use pdesync::model::PhaseShifts;
use pdesync::{Amplitudes, Batch, Grid, Instance, Precision, Scenario, simulate};

fn main() -> Result<(), pdesync::Error> {
    let scenario = Scenario::paper(5)?;
    let instance = Instance {
        gains: scenario.gains.clone(),
        amplitudes: Amplitudes::default(),
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    let grid = Grid::new(100, 1e-3, 10.0)?;
    let batch = Batch::new(scenario, grid, vec![instance])?.with_trace(vec![0], 0.5, false)?;
    let result = simulate(&batch, Precision::F64, None)?;
    let at = |t: f64| {
        result.traces[0]
            .samples
            .iter()
            .find(|s| (s.t - t).abs() < 1e-9)
            .expect("a sample every 0.5")
    };
    let (s5, s10) = (at(5.0), at(10.0));
    println!("{:<18}{:>14}{:>14}", "quantity", "pdesync", "DESIGN.md");
    for (name, got, reference) in [
        ("max_i est_i(10)", s10.est_max(), 4.94e-4),
        ("max_i track_i(10)", s10.track_max(), 4.94e-4),
        ("sync(10)", s10.sync, 4.18e-4),
        ("J(10)", s10.j, 5.51844),
        ("J(5)", s5.j, 4.90850),
    ] {
        println!("{name:<18}{got:>14.6e}{reference:>14.6e}");
    }
    println!(
        "simulated in {:.3} s on {} ({} lanes)",
        result.wall_s, result.isa, result.lanes
    );
    Ok(())
}
