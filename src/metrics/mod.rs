//! What is measured (DESIGN.md §3), on the fly: max norms over all nodes j = 0..M, boundary
//! values included. Nothing of the trajectory is stored except the requested traces.

use serde::Serialize;

/// The inputs of one instance at one time, for the theorems' D(t): |q_i|, max_j |f_i(x_j)|,
/// |d0_i|, |d1_i| per agent and |r|.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Inputs {
    pub r: f64,
    pub q: Vec<f64>,
    pub f: Vec<f64>,
    pub d0: Vec<f64>,
    pub d1: Vec<f64>,
}

impl Inputs {
    pub fn zeros(n: usize) -> Self {
        Inputs {
            r: 0.0,
            q: vec![0.0; n],
            f: vec![0.0; n],
            d0: vec![0.0; n],
            d1: vec![0.0; n],
        }
    }
}

/// The observables of one instance at one time t.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Snapshot {
    pub t: f64,
    /// track_i = max_j |u_i - u_ref|
    pub track: Vec<f64>,
    /// est_i = |q_i(t) - qh_i(0,t)|
    pub est: Vec<f64>,
    /// J_i = ||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||  (the summand of the paper's J, Fig. 8)
    pub closed_loop: Vec<f64>,
    pub norm_u: Vec<f64>,
    pub norm_v: Vec<f64>,
    pub norm_qh: Vec<f64>,
    pub norm_uref: f64,
    /// sync = max_j (max_i u_i - min_i u_i)
    pub sync: f64,
    /// J = max_i J_i
    pub j: f64,
    pub inputs: Inputs,
}

impl Snapshot {
    pub fn zeros(n: usize) -> Self {
        Snapshot {
            t: 0.0,
            track: vec![0.0; n],
            est: vec![0.0; n],
            closed_loop: vec![0.0; n],
            norm_u: vec![0.0; n],
            norm_v: vec![0.0; n],
            norm_qh: vec![0.0; n],
            norm_uref: 0.0,
            sync: 0.0,
            j: 0.0,
            inputs: Inputs::zeros(n),
        }
    }

    pub fn track_max(&self) -> f64 {
        max_of(&self.track)
    }
    pub fn est_max(&self) -> f64 {
        max_of(&self.est)
    }
}

/// Sups over a time window of the error observables.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Sups {
    pub track: Vec<f64>,
    pub est: Vec<f64>,
    pub closed_loop: Vec<f64>,
    pub sync: f64,
    pub j: f64,
}

/// Everything kept of one instance after a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InstanceMetrics {
    /// Sups over [0, T].
    pub sup: Sups,
    /// Sups over [t_settle, T].
    pub settled: Sups,
    /// Running sups of the inputs over [0, T].
    pub inputs: Inputs,
    /// The observables at t = T.
    pub last: Snapshot,
    /// The empirical check of Theorems 1-4 (None when not requested or not applicable).
    pub theorems: Option<crate::theory::check::TheoremReport>,
}

/// Largest entry of a slice (0 for an empty one; entries are norms, so >= 0).
pub fn max_of(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

/// The profiles of every field of one instance at one time, for the figures.
/// `fields` is laid out field by field, each M+1 values: u_ref, u_1..u_N, v_1..v_N, qh_1..qh_N.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FieldSample {
    pub t: f64,
    pub fields: Vec<f64>,
}

/// The decimated record of one traced instance.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Trace {
    pub instance: usize,
    pub samples: Vec<Snapshot>,
    pub fields: Vec<FieldSample>,
    /// Each theorem's bound at every sample (NaN before the check starts); empty where the
    /// check is off or the backend does not report them (the GPU computes its check on chip).
    pub bounds: Vec<crate::theory::check::Bounds>,
}
