//! What every chunk of a batch shares, whichever backend runs it: the factored operators, the
//! boundary combination, the travelling waves of f with their spatial parts, the initial data on
//! the grid and its norms, converted once to the kernel's precision. The CPU kernel and the GPU
//! driver both start from it.

use super::Real;
use crate::batch::Batch;
use crate::discretisation::Operators;
use crate::signals::{Signal, Term};
use crate::theory::InitialNorms;

/// One travelling-wave term A amp sin(kappa x + omega t + phase) of some f_i, with its spatial
/// parts precomputed: sin(kx + th) = sin kx cos th + cos kx sin th.
pub(crate) struct Wave<R> {
    pub(crate) amp: f64,
    pub(crate) omega: f64,
    pub(crate) phase: f64,
    pub(crate) sin_kx: Vec<R>,
    pub(crate) cos_kx: Vec<R>,
}

/// What every chunk of a batch shares, converted once to the kernel's precision.
pub(crate) struct Shared<R> {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) dt: R,
    pub(crate) t0_dt: f64,
    pub(crate) two_rh: R,
    pub(crate) inv_2h: R,
    pub(crate) dr_m: Vec<R>,
    pub(crate) dr_p: Vec<R>,
    pub(crate) dr_s: Vec<R>,
    pub(crate) nr_m: Vec<R>,
    pub(crate) nr_p: Vec<R>,
    pub(crate) nr_s: Vec<R>,
    pub(crate) phi: Vec<R>,
    pub(crate) psi: Vec<R>,
    /// Waves of all agents; agent i owns `waves[wave_range[i].0..wave_range[i].1]`.
    pub(crate) waves: Vec<Wave<R>>,
    pub(crate) wave_range: Vec<(usize, usize)>,
    /// The x-independent terms of each f_i.
    pub(crate) f_time: Vec<Signal>,
    /// Tabulated inputs (f64, rounded to the kernel's precision where they are added).
    pub(crate) inputs: Option<std::sync::Arc<crate::signals::table::StepInputs>>,
    /// Initial data on the grid (f64, j = 0..M): u_ref, then u_i, w_i, qh_i per agent.
    pub(crate) init_uref: Vec<f64>,
    pub(crate) init_u: Vec<Vec<f64>>,
    pub(crate) init_w: Vec<Vec<f64>>,
    pub(crate) init_qh: Vec<Vec<f64>>,
    /// Norms of the initial data for the theorems' bounds.
    pub(crate) initial_norms: InitialNorms,
    pub(crate) lambda: f64,
    pub(crate) l: f64,
    pub(crate) h: f64,
}

impl<R: Real> Shared<R> {
    pub(crate) fn new(batch: &Batch) -> Shared<R> {
        let sc = &batch.scenario;
        let sys = &sc.system;
        let grid = &batch.grid;
        let ops = Operators::new(sys.alpha, sys.lambda, sys.l, grid);
        let m = grid.m;
        let xs: Vec<f64> = (0..=m).map(|j| grid.x(j)).collect();
        let cast = |v: &[f64]| v.iter().map(|&x| R::of(x)).collect::<Vec<R>>();
        let on_grid = |p: &Signal| {
            xs.iter()
                .map(|&x| p.eval(x, 0.0, 0.0))
                .collect::<Vec<f64>>()
        };

        let mut waves = Vec::new();
        let mut wave_range = Vec::new();
        let mut f_time = Vec::new();
        for f in &sc.signals.f {
            let start = waves.len();
            let mut time_terms = Vec::new();
            for term in &f.terms {
                match *term {
                    Term::Sin {
                        amp,
                        kappa,
                        omega,
                        phase,
                    } if kappa != 0.0 => waves.push(Wave {
                        amp,
                        omega,
                        phase,
                        sin_kx: xs.iter().map(|&x| R::of((kappa * x).sin())).collect(),
                        cos_kx: xs.iter().map(|&x| R::of((kappa * x).cos())).collect(),
                    }),
                    other => time_terms.push(other),
                }
            }
            wave_range.push((start, waves.len()));
            f_time.push(Signal::new(time_terms));
        }

        let init_u: Vec<Vec<f64>> = sc.initial.u.iter().map(on_grid).collect();
        let init_w = sc
            .initial
            .v
            .iter()
            .zip(&init_u)
            .map(|(v, u)| u.iter().zip(on_grid(v)).map(|(a, b)| a - b).collect())
            .collect();
        let mut shared = Shared {
            n: sys.n_agents,
            m,
            dt: R::of(grid.dt),
            t0_dt: grid.dt,
            two_rh: R::of(ops.two_rh),
            inv_2h: R::of(1.0 / (2.0 * ops.h)),
            dr_m: cast(&ops.dr.m),
            dr_p: cast(&ops.dr.p),
            dr_s: cast(&ops.dr.s),
            nr_m: cast(&ops.nr.m),
            nr_p: cast(&ops.nr.p),
            nr_s: cast(&ops.nr.s),
            phi: cast(&ops.phi),
            psi: cast(&ops.psi),
            waves,
            wave_range,
            f_time,
            inputs: batch.inputs.clone(),
            init_uref: on_grid(&sc.initial.u_ref),
            init_u,
            init_w,
            init_qh: sc.initial.qh.iter().map(on_grid).collect(),
            initial_norms: InitialNorms::default(),
            lambda: sys.lambda,
            l: sys.l,
            h: ops.h,
        };
        let v: Vec<Vec<f64>> = shared
            .init_u
            .iter()
            .zip(&shared.init_w)
            .map(|(u, w)| u.iter().zip(w).map(|(a, b)| a - b).collect())
            .collect();
        shared.initial_norms =
            InitialNorms::new(&shared.init_u, &v, &shared.init_qh, &shared.init_uref);
        shared
    }
}
