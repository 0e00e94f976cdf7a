//! An instance's results out of the chunk's accumulator and state words, at the typed offsets
//! of the layout: snapshots, sups, the inputs' measures, the theorem check's report.

use super::super::layout::Layout;
use super::plan::Plan;
use crate::metrics::{Inputs, InstanceMetrics, Snapshot, Sups};
use crate::theory::check::{TheoremCheck, TheoremOutcome};
use crate::theory::{BoundData, Constants, InitialNorms, InputMeasures};

/// Reads one instance's slots out of the accumulator and state arrays.
pub(super) struct AccView<'a> {
    pub(super) acc: &'a [f32],
    pub(super) state: &'a [u32],
    pub(super) layout: &'a Layout,
    pub(super) stride: usize,
    pub(super) n: usize,
}

impl AccView<'_> {
    fn f(&self, slot: usize, lane: usize) -> f64 {
        self.acc[slot * self.stride + lane] as f64
    }
    fn fv(&self, slot: usize, lane: usize) -> Vec<f64> {
        (0..self.n)
            .map(|i| self.acc[(slot + i) * self.stride + lane] as f64)
            .collect()
    }
    fn u(&self, slot: usize, k: usize, lane: usize) -> u32 {
        self.state[(slot + k) * self.stride + lane]
    }

    /// The bounds the check wrote at `Dims::bounds_step` (the bound slots).
    pub(super) fn bounds(&self, lane: usize) -> crate::theory::check::Bounds {
        let b = &self.layout.bounds;
        crate::theory::check::Bounds {
            est: self.fv(b.b_est, lane),
            track: self.fv(b.b_track, lane),
            sync: self.f(b.b_sync, lane),
            closed_loop: self.fv(b.b_closed_loop, lane),
            tol: self.f(b.b_tol, lane),
        }
    }

    pub(super) fn snapshot(&self, lane: usize, t: f64) -> Snapshot {
        let a = &self.layout.acc;
        Snapshot {
            t,
            track: self.fv(a.a_track, lane),
            est: self.fv(a.a_est, lane),
            closed_loop: self.fv(a.a_closed_loop, lane),
            norm_u: self.fv(a.a_norm_u, lane),
            norm_v: self.fv(a.a_norm_v, lane),
            norm_qh: self.fv(a.a_norm_qh, lane),
            norm_uref: self.f(a.a_norm_uref, lane),
            sync: self.f(a.a_sync, lane),
            j: self.f(a.a_j, lane),
            inputs: Inputs {
                r: self.f(a.a_in_r, lane),
                q: self.fv(a.a_in_q, lane),
                f: self.fv(a.a_in_f, lane),
                d0: self.fv(a.a_in_d0, lane),
                d1: self.fv(a.a_in_d1, lane),
            },
        }
    }

    /// The sups over [0, T] (`settled` false) or over [t_settle, T].
    fn sups(&self, settled: bool, lane: usize) -> Sups {
        let a = &self.layout.acc;
        let [track, est, closed_loop, sync, j] = if settled {
            [a.t_track, a.t_est, a.t_closed_loop, a.t_sync, a.t_j]
        } else {
            [a.s_track, a.s_est, a.s_closed_loop, a.s_sync, a.s_j]
        };
        Sups {
            track: self.fv(track, lane),
            est: self.fv(est, lane),
            closed_loop: self.fv(closed_loop, lane),
            sync: self.f(sync, lane),
            j: self.f(j, lane),
        }
    }

    fn inputs(&self, lane: usize) -> Inputs {
        let a = &self.layout.acc;
        Inputs {
            r: self.f(a.i_r, lane),
            q: self.fv(a.i_q, lane),
            f: self.fv(a.i_f, lane),
            d0: self.fv(a.i_d0, lane),
            d1: self.fv(a.i_d1, lane),
        }
    }

    fn measures(&self, lane: usize, i: Inputs) -> InputMeasures {
        let a = &self.layout.acc;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        InputMeasures {
            f_max: max(&i.f),
            d0_max: max(&i.d0),
            d1_max: max(&i.d1),
            f: i.f,
            q: i.q,
            r: i.r,
            f_spread: self.f(a.i_f_spread, lane),
            d0_spread: self.f(a.i_d0_spread, lane),
            d1_spread: self.f(a.i_d1_spread, lane),
        }
    }

    fn initial_norms(&self, lane: usize) -> InitialNorms {
        let a = &self.layout.acc;
        InitialNorms {
            q_tilde: self.fv(a.n_q_tilde, lane),
            track_max: self.f(a.n_track_max, lane),
            q_tilde_max: self.f(a.n_q_tilde_max, lane),
            sync_max: self.f(a.n_sync_max, lane),
            q_tilde_sync_max: self.f(a.n_q_tilde_sync_max, lane),
            u_max: self.f(a.n_u_max, lane),
            uref: self.f(a.n_uref, lane),
            v_max: self.f(a.n_v_max, lane),
            qh_max: self.f(a.n_qh_max, lane),
        }
    }

    pub(super) fn metrics(
        &self,
        plan: &Plan,
        lane: usize,
        constants: Option<Constants>,
        t_end: f64,
    ) -> InstanceMetrics {
        let settled = self.sups(true, lane);
        let inputs = self.inputs(lane);
        let (a, st) = (&self.layout.acc, &self.layout.state);
        let dt = plan.sh.t0_dt;
        let theorems = constants.map(|constants| {
            let spec = plan.spec.expect("constants exist only with a spec");
            let data = BoundData {
                lambda: plan.sh.lambda,
                l: plan.sh.l,
                constants,
                initial: self.initial_norms(lane),
            };
            let mut check = TheoremCheck::new(data, plan.sh.h, plan.sigma_points);
            for (th, o) in check.outcomes.iter_mut().enumerate() {
                let agent = self.u(st.worst_agent, th, lane) as usize;
                *o = TheoremOutcome {
                    worst_ratio: self.f(a.o_worst + th, lane),
                    worst_t: self.u(st.worst_step, th, lane) as f64 * dt,
                    worst_ratio_with_tol: self.f(a.o_worst_tol + th, lane),
                    worst_t_with_tol: self.u(st.worst_step_tol, th, lane) as f64 * dt,
                    worst_agent: (agent > 0).then_some(agent),
                    violations: self.u(st.violations, th, lane) as u64,
                };
            }
            check.finish(
                spec,
                &settled.est,
                &settled.track,
                settled.sync,
                &settled.closed_loop,
                &self.measures(lane, inputs.clone()),
            )
        });
        InstanceMetrics {
            sup: self.sups(false, lane),
            settled,
            inputs,
            last: self.snapshot(lane, t_end),
            theorems,
        }
    }
}
