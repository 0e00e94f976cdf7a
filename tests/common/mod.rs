//! Problems shared by the integration tests.
#![allow(dead_code)]

use pdesync::model::PhaseShifts;
use pdesync::{Amplitudes, Batch, Grid, Instance, Scenario};

/// The paper's scenario as one instance, traced every `sample_every`.
pub fn paper_batch(amps: Amplitudes, m: usize, dt: f64, t_end: f64, sample_every: f64) -> Batch {
    let sc = Scenario::paper(5).unwrap();
    let inst = Instance {
        gains: sc.gains.clone(),
        amplitudes: amps,
        phases: PhaseShifts::default(),
    };
    Batch::new(sc, Grid::new(m, dt, t_end).unwrap(), vec![inst], None, false)
        .unwrap()
        .with_trace(vec![0], sample_every, false)
        .unwrap()
}

/// The observables of instance 0 at time t (which must be a sample time).
pub fn at<'a>(res: &'a pdesync::BatchResult, t: f64) -> &'a pdesync::metrics::Snapshot {
    res.traces[0]
        .samples
        .iter()
        .find(|s| (s.t - t).abs() < 1e-9)
        .expect("sample at t")
}
