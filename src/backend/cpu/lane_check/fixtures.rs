//! Checks and observations the lane check's tests and its speed probe share.

use super::*;
use crate::model::GainRange;
use crate::theory::{BoundData, Constants};

/// The check of one instance with `gains` (l = 1, lambda = 2, h = 0.01) on a grid of
/// `points` sigmas, its initial data to follow (`set_initial`).
pub(super) fn check_of(gains: &[f64], points: usize) -> TheoremCheck {
    let data = BoundData {
        lambda: 2.0,
        l: 1.0,
        constants: Constants::new(gains, 1.0, GainRange::Proven).expect("gains in (0, l)"),
        initial: InitialNorms::default(),
    };
    TheoremCheck::new(data, 0.01, points)
}

/// Observations decaying faster than the bounds (0.1 e^{-50 t}, the same for every agent and
/// lane), written into `v` (per agent and lane) and `sync` (per lane).
pub(super) fn decaying<'a>(t: f64, v: &'a mut [f64], sync: &'a mut [f64]) -> LaneObservation<'a> {
    v.fill(0.1 * (-50.0 * t).exp());
    sync.fill(0.1 * (-50.0 * t).exp());
    let (v, sync): (&[f64], &[f64]) = (v, sync);
    LaneObservation {
        t,
        est: v,
        track: v,
        sync,
        closed_loop: v,
    }
}

/// Initial norms of the order of a paper run's.
pub(super) fn some_initial(n: usize) -> InitialNorms {
    InitialNorms {
        q_tilde: vec![0.5; n],
        track_max: 1.0,
        q_tilde_max: 0.5,
        sync_max: 1.0,
        q_tilde_sync_max: 0.3,
        u_max: 2.0,
        uref: 1.0,
        v_max: 1.0,
        qh_max: 1.0,
    }
}
