//! One readable reference of the scheme: one instance, in f64, node by node, as DESIGN.md
//! states it. The backends are specialised for speed (lanes, fused sweeps, shaders); this is
//! what they compute, and what the tests hold them to ([`simulate`]).
//!
//! - [`step`]: the closed-loop step of DESIGN.md §2 (reference, agents, observer, boundary
//!   coupling), on [`Operators`]' Thomas solves;
//! - [`inputs_at`]: the instance's signals at one time, the source f_i on the grid;
//! - [`Observed`]: what DESIGN.md §3 measures of one state;
//! - [`simulate_instance`]: the run from t = 0 to T, with its sups, the running input sups and
//!   the theorems' check from t0 (`CheckSpec::start_step`) through the scalar
//!   [`TheoremCheck`] (the bounds of Theorems 1-4, `theory::BoundData`).
//!
//! It covers the closed-form signals of a scenario; random disturbances (`Batch::noise`) and
//! tabulated inputs (`Batch::inputs`) are refused with an error.

mod step;

pub use step::{Inputs, State, step};

use crate::batch::Batch;
use crate::discretisation::Operators;
use crate::error::{Error, Result};
use crate::metrics::{self, InstanceMetrics, Snapshot, Sups};
use crate::model::GainRange;
use crate::theory::check::{Observation, TheoremCheck};
use crate::theory::{BoundData, Constants, InitialNorms, InputMeasures};

/// The inputs of instance `b` at time t: each family's signal with the instance's amplitude
/// and phase shift (r: D0, q: D1, f: A, d0: A0, d1: A1; DESIGN.md §1), f_i on x_j = j h.
pub fn inputs_at(batch: &Batch, b: usize, t: f64) -> Inputs {
    let sig = &batch.scenario.signals;
    let inst = &batch.instances[b];
    let (a, ph) = (&inst.amplitudes, &inst.phases);
    let grid = &batch.grid;
    Inputs {
        r: a.D0 * sig.r.at(t, ph.r),
        q: sig.q.iter().map(|s| a.D1 * s.at(t, ph.q)).collect(),
        f: sig
            .f
            .iter()
            .map(|s| {
                (0..=grid.m)
                    .map(|j| a.A * s.eval(grid.x(j), t, ph.f))
                    .collect()
            })
            .collect(),
        d0: sig.d0.iter().map(|s| a.A0 * s.at(t, ph.d0)).collect(),
        d1: sig.d1.iter().map(|s| a.A1 * s.at(t, ph.d1)).collect(),
    }
}

/// The initial state: the scenario's profiles on the grid.
pub fn initial_state(batch: &Batch) -> State {
    let grid = &batch.grid;
    let init = &batch.scenario.initial;
    let on_grid = |p: &crate::signals::Profile| -> Vec<f64> {
        (0..=grid.m).map(|j| p.eval(grid.x(j), 0.0, 0.0)).collect()
    };
    State {
        uref: on_grid(&init.u_ref),
        u: init.u.iter().map(on_grid).collect(),
        v: init.v.iter().map(on_grid).collect(),
        qh: init.qh.iter().map(on_grid).collect(),
    }
}

/// max_j |x_j|
fn norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |a, &v| a.max(v.abs()))
}

/// max_j (max_i x_i(j) - min_i x_i(j)) over the nodes j, for fields x_i on the same nodes.
fn spread_over_agents(x: &[Vec<f64>]) -> f64 {
    (0..x[0].len())
        .map(|j| {
            let (hi, lo) = x.iter().fold((f64::MIN, f64::MAX), |(hi, lo), xi| {
                (hi.max(xi[j]), lo.min(xi[j]))
            });
            hi - lo
        })
        .fold(0.0, f64::max)
}

/// max_i x_i - min_i x_i
fn spread(x: &[f64]) -> f64 {
    spread_over_agents(&x.iter().map(|&v| vec![v]).collect::<Vec<_>>())
}

/// What DESIGN.md §3 measures of one state (max norms over j = 0..M, boundary values
/// included), with the inputs q at the same time.
#[derive(Clone, Debug, PartialEq)]
pub struct Observed {
    /// track_i = ||u_i - u_ref||
    pub track: Vec<f64>,
    /// est_i = |q_i - qh_i(0)|
    pub est: Vec<f64>,
    /// sync = max_j (max_i u_i - min_i u_i)
    pub sync: f64,
    /// J_i = ||u_i|| + ||u_ref|| + ||v_i|| + ||qh_i||, J = max_i J_i
    pub closed_loop: Vec<f64>,
    pub j: f64,
    pub norm_u: Vec<f64>,
    pub norm_v: Vec<f64>,
    pub norm_qh: Vec<f64>,
    pub norm_uref: f64,
}

impl Observed {
    pub fn of(s: &State, q: &[f64]) -> Observed {
        let n = s.u.len();
        let norm_uref = norm(&s.uref);
        let norm_u: Vec<f64> = s.u.iter().map(|u| norm(u)).collect();
        let norm_v: Vec<f64> = s.v.iter().map(|v| norm(v)).collect();
        let norm_qh: Vec<f64> = s.qh.iter().map(|qh| norm(qh)).collect();
        let closed_loop: Vec<f64> = (0..n)
            .map(|i| norm_u[i] + norm_uref + norm_v[i] + norm_qh[i])
            .collect();
        Observed {
            track: s
                .u
                .iter()
                .map(|u| {
                    u.iter()
                        .zip(&s.uref)
                        .fold(0.0f64, |a, (x, r)| a.max((x - r).abs()))
                })
                .collect(),
            est: (0..n).map(|i| (q[i] - s.qh[i][0]).abs()).collect(),
            sync: spread_over_agents(&s.u),
            j: metrics::max_of(&closed_loop),
            closed_loop,
            norm_u,
            norm_v,
            norm_qh,
            norm_uref,
        }
    }

    fn raise(&self, sups: &mut Sups) {
        let up = |acc: &mut Vec<f64>, x: &[f64]| {
            for (a, &v) in acc.iter_mut().zip(x) {
                *a = a.max(v);
            }
        };
        up(&mut sups.track, &self.track);
        up(&mut sups.est, &self.est);
        up(&mut sups.closed_loop, &self.closed_loop);
        sups.sync = sups.sync.max(self.sync);
        sups.j = sups.j.max(self.j);
    }
}

/// The running sups of the inputs over [0, t] (DESIGN.md §3, the theorems' D(t)): per agent
/// ||f_i|| on [0, t] x grid and |q_i|, |d0_i|, |d1_i|; |r|; the spreads over agents.
fn raise_input_sups(m: &mut InputMeasures, d0: &mut [f64], d1: &mut [f64], inp: &Inputs) {
    m.r = m.r.max(inp.r.abs());
    for i in 0..inp.q.len() {
        m.q[i] = m.q[i].max(inp.q[i].abs());
        m.f[i] = m.f[i].max(norm(&inp.f[i]));
        d0[i] = d0[i].max(inp.d0[i].abs());
        d1[i] = d1[i].max(inp.d1[i].abs());
    }
    m.f_max = metrics::max_of(&m.f);
    m.d0_max = metrics::max_of(d0);
    m.d1_max = metrics::max_of(d1);
    m.f_spread = m.f_spread.max(spread_over_agents(&inp.f));
    m.d0_spread = m.d0_spread.max(spread(&inp.d0));
    m.d1_spread = m.d1_spread.max(spread(&inp.d1));
}

/// Instance `b` of `batch` from t = 0 to T: the sups over [0, T] and over [t_settle, T], the
/// input sups, the last observation and, where the batch checks them, the theorems' report.
pub fn simulate_instance(batch: &Batch, b: usize) -> Result<InstanceMetrics> {
    if batch.inputs.is_some() {
        return Err(Error::input(
            "the reference scheme takes closed-form signals only, not tabulated inputs",
        ));
    }
    let inst = &batch.instances[b];
    if !inst.noise.is_zero() {
        return Err(Error::input(
            "the reference scheme takes closed-form signals only, not random disturbances",
        ));
    }
    let sys = &batch.scenario.system;
    let (grid, n) = (&batch.grid, sys.n_agents);
    let ops = Operators::new(sys.alpha, sys.lambda, sys.l, grid);
    let gains = &inst.gains;

    let mut state = initial_state(batch);
    let zero_sups = || Sups {
        track: vec![0.0; n],
        est: vec![0.0; n],
        closed_loop: vec![0.0; n],
        sync: 0.0,
        j: 0.0,
    };
    let (mut sup, mut settled) = (zero_sups(), zero_sups());
    let mut measures = InputMeasures {
        f: vec![0.0; n],
        q: vec![0.0; n],
        ..Default::default()
    };
    let (mut d0_sup, mut d1_sup) = (vec![0.0; n], vec![0.0; n]);

    // the theorems from t0 = start_step dt, with the state at t0 as initial data (the check
    // of a lane whose gains give no constants is skipped, as on every backend)
    let spec = batch.theorems.as_ref();
    let start_step = batch.check_start_step().unwrap_or(1);
    let mut check = spec.and_then(|spec| {
        let constants = Constants::new(gains, sys.l, GainRange::Unproven).ok()?;
        let s = &state;
        let data = BoundData {
            lambda: sys.lambda,
            l: sys.l,
            constants,
            initial: InitialNorms::new(&s.u, &s.v, &s.qh, &s.uref),
        };
        Some(TheoremCheck::new(data, grid.h(), spec.sigma.sigma.len()))
    });

    let mut last = None;
    for n_step in 0..=grid.steps {
        let t = grid.t(n_step);
        let inp = inputs_at(batch, b, t);
        if n_step > 0 {
            step(&ops, gains, &mut state, &inp);
            let finite = |v: &Vec<f64>| v.iter().all(|x| x.is_finite());
            let all = state.u.iter().chain(&state.v).chain(&state.qh);
            if !(all.clone().all(finite) && state.uref.iter().all(|x| x.is_finite())) {
                return Err(Error::NonFinite {
                    instance: b,
                    t,
                    step: n_step,
                });
            }
        }
        let obs = Observed::of(&state, &inp.q);
        obs.raise(&mut sup);
        if n_step >= batch.settle_step {
            obs.raise(&mut settled);
        }
        raise_input_sups(&mut measures, &mut d0_sup, &mut d1_sup, &inp);

        if let (Some(spec), Some(check)) = (spec, check.as_mut())
            && n_step >= start_step
        {
            let t0 = grid.t(start_step);
            if n_step == start_step {
                let s = &state;
                check.set_initial(InitialNorms::new(&s.u, &s.v, &s.qh, &s.uref));
            }
            let decay: Vec<f64> = spec
                .sigma
                .sigma
                .iter()
                .map(|s| (-s * (t - t0)).exp())
                .collect();
            check.observe(
                spec,
                &decay,
                &Observation {
                    t,
                    est: &obs.est,
                    track: &obs.track,
                    sync: obs.sync,
                    closed_loop: &obs.closed_loop,
                    inputs: &measures,
                },
            );
        }
        last = Some((t, obs, inp));
    }

    let (t, obs, inp) = last.expect("a grid has at least one step");
    let snapshot = Snapshot {
        t,
        track: obs.track,
        est: obs.est,
        closed_loop: obs.closed_loop,
        norm_u: obs.norm_u,
        norm_v: obs.norm_v,
        norm_qh: obs.norm_qh,
        norm_uref: obs.norm_uref,
        sync: obs.sync,
        j: obs.j,
        inputs: metrics::Inputs {
            r: inp.r.abs(),
            q: inp.q.iter().map(|x| x.abs()).collect(),
            f: inp.f.iter().map(|f| norm(f)).collect(),
            d0: inp.d0.iter().map(|x| x.abs()).collect(),
            d1: inp.d1.iter().map(|x| x.abs()).collect(),
        },
    };
    let theorems = match (spec, check) {
        (Some(spec), Some(check)) => Some(check.finish(
            spec,
            &settled.est,
            &settled.track,
            settled.sync,
            &settled.closed_loop,
            &measures,
        )),
        _ => None,
    };
    Ok(InstanceMetrics {
        sup,
        settled,
        inputs: metrics::Inputs {
            r: measures.r,
            q: measures.q.clone(),
            f: measures.f.clone(),
            d0: d0_sup,
            d1: d1_sup,
        },
        last: snapshot,
        theorems,
    })
}

/// Every instance of `batch` ([`simulate_instance`]), in order.
pub fn simulate(batch: &Batch) -> Result<Vec<InstanceMetrics>> {
    (0..batch.instances.len())
        .map(|b| simulate_instance(batch, b))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretisation::Grid;
    use crate::gains::impulse;

    /// The exact gains' homogeneous map (`gains::impulse::step_plain`, on u, w = u - v and qh)
    /// is this step with every input zero: the same solves in another order of operations, so
    /// equal to 1e-13 of the state's norm over many steps.
    #[test]
    fn the_impulse_engines_plain_step_is_the_reference_step_without_inputs() {
        let (n, m) = (4, 20);
        let ops = Operators::new(1.0, 5.0, 1.0, &Grid::new(m, 1e-3, 1.0).unwrap());
        let gains = [0.1, 0.4, 0.7, 0.9];
        let profile = |i: usize, c: f64| -> Vec<f64> {
            (0..=m)
                .map(|j| c + (0.3 * (i + 1) as f64 * j as f64).sin())
                .collect()
        };
        let mut s = State {
            uref: vec![0.0; m + 1],
            u: (0..n).map(|i| profile(i, 1.0)).collect(),
            v: (0..n).map(|i| profile(i, 0.5)).collect(),
            qh: (0..n).map(|i| profile(i, -0.2)).collect(),
        };
        let mut plain = impulse::State {
            u: s.u.clone(),
            w: (0..n)
                .map(|i| (0..=m).map(|j| s.u[i][j] - s.v[i][j]).collect())
                .collect(),
            qh: s.qh.clone(),
        };
        let sys = impulse::System::new(ops.clone(), &gains);
        let zero = Inputs {
            r: 0.0,
            q: vec![0.0; n],
            f: vec![vec![0.0; m + 1]; n],
            d0: vec![0.0; n],
            d1: vec![0.0; n],
        };
        for k in 0..200 {
            step(&ops, &gains, &mut s, &zero);
            impulse::step_plain(&sys, &mut plain);
            let scale = plain.norm().max(1e-300);
            for i in 0..n {
                for j in 0..=m {
                    let v = s.u[i][j] - plain.w[i][j];
                    for (a, b) in [
                        (s.u[i][j], plain.u[i][j]),
                        (v, s.v[i][j]),
                        (s.qh[i][j], plain.qh[i][j]),
                    ] {
                        assert!(
                            (a - b).abs() <= 1e-13 * scale,
                            "step {k}, agent {i}, node {j}: {a} vs {b}"
                        );
                    }
                }
            }
            assert!(s.uref.iter().all(|&x| x == 0.0));
        }
    }
}
