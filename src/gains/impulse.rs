//! Discrete impulse responses of the closed loop's error system, L sources at once (SIMD lanes =
//! sources), with the l1 norms over steps accumulated on the fly.
//!
//! With r = q = 0 and zero initial data, u_ref = 0 and the scheme of DESIGN.md §2 reduces to, per
//! step and agent (w_i = u_i - v_i as in the CPU kernel, eq. `w=u-v`):
//! û_i = DR⁻¹(u_i + dt f_i), w_i ← DR⁻¹(w_i + dt f_i) (Dirichlet 0, flux 0);
//! qh_i ← NR⁻¹(qh_i) with qh_x(0) = w_x(0); U0_i = -qh_i(0) + d0_i; the boundary cycle
//! z_i = û_i(M) + U0_i φ_M + ψ_M (k_i z_{i-1} + d1_i); u_i = û_i + U0_i φ + U1_i ψ.
//! A source is one unit input in the first step only: d0_j = 1, d1_j = 1, or f_j = 1 at node y
//! (which adds dt to row y). The response is linear and time-invariant, so the worst case over
//! inputs of sup-norm 1 of an output's value at step n is Σ_{k<=n} |h(k)|.

use crate::backend::sweeps;
use crate::discretisation::Operators;

/// One tridiagonal solve of a field of L lanes per node (`field[j * L + lane]`) in place: the
/// forward elimination `row_j += m_j row_{j-1}` for j = 1..=M, then `row_M *= p_M` and the
/// back substitution `row_j = p_j row_j + s_j row_{j+1}` down to j = `first` (1 for the
/// Dirichlet-Robin operator, whose row 0 is the boundary value; 0 for the Neumann-Robin one).
/// The kernel's row operations (`backend::sweeps`), unfused: the bits this engine always had.
fn thomas(field: &mut [f64], (m_, p, s): (&[f64], &[f64], &[f64]), m: usize, first: usize) {
    const L: usize = LANES;
    for j in 1..=m {
        let (prev, cur) = field.split_at_mut(j * L);
        sweeps::add_scaled::<f64, false>(&mut cur[..L], &prev[(j - 1) * L..][..L], m_[j]);
    }
    sweeps::scale(&mut field[m * L..(m + 1) * L], p[m]);
    for j in (first..m).rev() {
        let (cur, next) = field.split_at_mut((j + 1) * L);
        sweeps::back_substitute::<f64, false>(&mut cur[j * L..][..L], &next[..L], p[j], s[j]);
    }
}

/// Sources per chunk (f64 lanes of the CPU kernel).
pub(crate) const LANES: usize = 8;

/// The input families of the theorems' measure D = (2/λ)F + D0 + D1/l.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    F,
    D0,
    D1,
}

impl Family {
    pub const ALL: [Family; 3] = [Family::F, Family::D0, Family::D1];
    pub fn name(self) -> &'static str {
        match self {
            Family::F => "f",
            Family::D0 => "d0",
            Family::D1 => "d1",
        }
    }
}

/// One unit impulse in the first step, or nothing (a padding lane).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// f of agent j at node y (1..=M).
    F {
        agent: usize,
        node: usize,
    },
    D0(usize),
    D1(usize),
    None,
}

impl Source {
    /// Every source of a family for N agents and M intervals, in a fixed order.
    pub fn of_family(family: Family, n: usize, m: usize) -> Vec<Source> {
        match family {
            Family::F => (0..n)
                .flat_map(|agent| (1..=m).map(move |node| Source::F { agent, node }))
                .collect(),
            Family::D0 => (0..n).map(Source::D0).collect(),
            Family::D1 => (0..n).map(Source::D1).collect(),
        }
    }
}

/// The closed loop's error system: operators, gains and the boundary cycle.
pub(crate) struct System {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) ops: Operators,
    pub(crate) gains: Vec<f64>,
    /// b_i = ψ_M k_i, and 1 / (1 - ∏ b_i).
    cyc_b: Vec<f64>,
    inv_one_minus_prod: f64,
}

impl System {
    pub(crate) fn new(ops: Operators, gains: &[f64]) -> System {
        let psi_m = ops.psi[ops.m];
        let cyc_b: Vec<f64> = gains.iter().map(|&k| psi_m * k).collect();
        let prod: f64 = cyc_b.iter().product();
        System {
            n: gains.len(),
            m: ops.m,
            ops,
            gains: gains.to_vec(),
            cyc_b,
            inv_one_minus_prod: 1.0 / (1.0 - prod),
        }
    }

    pub(crate) fn pairs(&self) -> usize {
        self.n * (self.n - 1) / 2
    }
}

/// l1 sums over steps of |h| per output, for the lanes of one chunk (summed over its lanes).
#[derive(Clone, Debug, Default)]
pub(crate) struct Sums {
    /// Σ |u_i(x_j)|, index i (M+1) + j.
    pub(crate) track: Vec<f64>,
    /// Σ |u_a - u_b| over pairs a < b (index p (M+1) + j, pairs in lexicographic order).
    pub(crate) sync: Vec<f64>,
    /// Σ |q_i - qh_i(0)| = Σ |qh_i(0)|.
    pub(crate) est: Vec<f64>,
}

impl Sums {
    fn zeros(sys: &System) -> Sums {
        let nodes = sys.m + 1;
        Sums {
            track: vec![0.0; sys.n * nodes],
            sync: vec![0.0; sys.pairs() * nodes],
            est: vec![0.0; sys.n],
        }
    }

    pub(crate) fn add(&mut self, o: &Sums) {
        for (a, b) in [
            (&mut self.track, &o.track),
            (&mut self.sync, &o.sync),
            (&mut self.est, &o.est),
        ] {
            if a.is_empty() {
                *a = b.clone();
            } else {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
            }
        }
    }
}

/// What one chunk returns.
pub(crate) struct ChunkSums {
    /// Over all steps, and over the steps before the last tenth of the horizon.
    pub(crate) all: Sums,
    pub(crate) early: Sums,
    /// Smallest tracking and estimation kernel values seen.
    pub(crate) min_track: f64,
    pub(crate) min_est: f64,
    /// Largest |tracking kernel| value seen.
    pub(crate) max_track: f64,
    /// h(record, n) per lane and step (lane-major), when a tracking output was recorded.
    pub(crate) recorded: Vec<f64>,
}

/// Runs the impulse responses of up to `LANES` sources for `steps` steps. `record` = (agent,
/// node) whose tracking kernel is kept per lane and step.
pub(crate) fn run_chunk(
    sys: &System,
    sources: &[Source],
    steps: usize,
    record: Option<(usize, usize)>,
) -> ChunkSums {
    const L: usize = LANES;
    debug_assert!(sources.len() <= L);
    let (n, m) = (sys.n, sys.m);
    let nodes = m + 1;
    let ops = &sys.ops;
    let (dm, dp, ds) = (&ops.dr.m, &ops.dr.p, &ops.dr.s);
    let (nm, np, ns) = (&ops.nr.m, &ops.nr.p, &ops.nr.s);
    let src = |lane: usize| sources.get(lane).copied().unwrap_or(Source::None);
    // state per agent: node-major, lane-fastest (j L + lane)
    let mut u = vec![vec![0.0f64; nodes * L]; n];
    let mut w = vec![vec![0.0f64; nodes * L]; n];
    let mut qh = vec![vec![0.0f64; nodes * L]; n];
    let (mut u0, mut z) = (vec![[0.0f64; L]; n], vec![[0.0f64; L]; n]);
    let mut d1 = vec![[0.0f64; L]; n];
    let mut all = Sums::zeros(sys);
    let mut early = Sums::zeros(sys);
    // the last tenth of the horizon, at least the last step (so a short horizon cannot pass
    // the tail criterion by having no tail)
    let early_steps = steps - (steps / 10).max(1);
    let (mut min_track, mut min_est) = (f64::INFINITY, f64::INFINITY);
    let mut max_track = 0.0f64;
    let mut recorded = if record.is_some() {
        vec![0.0; L * steps]
    } else {
        Vec::new()
    };
    let inv_2h = 1.0 / (2.0 * ops.h);
    let mut track_lane = vec![0.0f64; nodes * L];

    for step in 1..=steps {
        let first = step == 1;
        for i in 0..n {
            // particular parts: forward sweeps of û_i and w_i (Dirichlet 0), the f impulse in row y
            if first {
                for lane in 0..L {
                    if let Source::F { agent, node } = src(lane)
                        && agent == i
                    {
                        u[i][node * L + lane] += ops.dt;
                        w[i][node * L + lane] += ops.dt;
                    }
                }
            }
            for field in [&mut u[i], &mut w[i]] {
                field[..L].fill(0.0);
                thomas(field, (dm, dp, ds), m, 1);
            }
            // observer: qh_x(0) = w_x(0) with w_0 = 0
            let q = &mut qh[i];
            for lane in 0..L {
                let g0 = (4.0 * w[i][L + lane] - w[i][2 * L + lane]) * inv_2h;
                q[lane] -= ops.two_rh * g0;
            }
            thomas(q, (nm, np, ns), m, 0);
            for lane in 0..L {
                let d0 = if first && src(lane) == Source::D0(i) {
                    1.0
                } else {
                    0.0
                };
                u0[i][lane] = -q[lane] + d0;
                d1[i][lane] = if first && src(lane) == Source::D1(i) {
                    1.0
                } else {
                    0.0
                };
            }
        }
        // the boundary cycle z_i = a_i + b_i z_{i-1}: once around from z_N = 0, then close it
        let (phi_m, psi_m) = (ops.phi[m], ops.psi[m]);
        let a =
            |i: usize, lane: usize| u[i][m * L + lane] + u0[i][lane] * phi_m + psi_m * d1[i][lane];
        for lane in 0..L {
            let mut zz = 0.0;
            for i in 0..n {
                zz = a(i, lane) + sys.cyc_b[i] * zz;
            }
            let mut prev = zz * sys.inv_one_minus_prod;
            for i in 0..n {
                prev = a(i, lane) + sys.cyc_b[i] * prev;
                z[i][lane] = prev;
            }
        }
        // controls and the plants u_i = û_i + U0_i φ + U1_i ψ
        for i in 0..n {
            let im = (i + n - 1) % n;
            let mut u1 = [0.0f64; L];
            for lane in 0..L {
                u1[lane] = sys.gains[i] * z[im][lane] + d1[i][lane];
            }
            let ui = &mut u[i];
            for j in 0..=m {
                let (ph, ps) = (ops.phi[j], ops.psi[j]);
                for lane in 0..L {
                    let k = j * L + lane;
                    ui[k] = if j == 0 {
                        u0[i][lane]
                    } else {
                        ui[k] + u0[i][lane] * ph + u1[lane] * ps
                    };
                }
            }
        }
        // l1 sums and the smallest kernel values
        for i in 0..n {
            let ui = &u[i];
            for (k, &x) in ui.iter().enumerate() {
                track_lane[k] = x.abs();
                min_track = min_track.min(x);
                max_track = max_track.max(x.abs());
            }
            let row = &mut all.track[i * nodes..(i + 1) * nodes];
            for j in 0..nodes {
                let s: f64 = track_lane[j * L..(j + 1) * L].iter().sum();
                row[j] += s;
            }
            let e: f64 = (0..L).map(|lane| qh[i][lane].abs()).sum();
            all.est[i] += e;
            for lane in 0..L {
                min_est = min_est.min(-qh[i][lane]);
            }
        }
        let mut p = 0;
        for a in 0..n {
            for b in a + 1..n {
                let row = &mut all.sync[p * nodes..(p + 1) * nodes];
                let (ua, ub) = (&u[a], &u[b]);
                for j in 0..nodes {
                    let mut s = 0.0;
                    for lane in 0..L {
                        s += (ua[j * L + lane] - ub[j * L + lane]).abs();
                    }
                    row[j] += s;
                }
                p += 1;
            }
        }
        if step == early_steps {
            early = all.clone();
        }
        if let Some((agent, node)) = record {
            for lane in 0..L {
                recorded[lane * steps + step - 1] = u[agent][node * L + lane];
            }
        }
    }
    ChunkSums {
        all,
        early,
        min_track,
        min_est,
        max_track,
        recorded,
    }
}

/// One step of the same map for a single state, plainly (for the decay rate and as a reference
/// in tests): fields u, w, qh per agent on nodes 0..M.
pub(crate) struct State {
    pub(crate) u: Vec<Vec<f64>>,
    pub(crate) w: Vec<Vec<f64>>,
    pub(crate) qh: Vec<Vec<f64>>,
}

impl State {
    pub(crate) fn norm(&self) -> f64 {
        self.u
            .iter()
            .chain(&self.w)
            .chain(&self.qh)
            .flatten()
            .fold(0.0f64, |a, &x| a.max(x.abs()))
    }
}

/// Advances `s` by one step without inputs.
pub(crate) fn step_plain(sys: &System, s: &mut State) {
    let (n, m, ops) = (sys.n, sys.m, &sys.ops);
    let mut u0 = vec![0.0; n];
    for i in 0..n {
        s.u[i] = ops.dr_solve(&s.u[i], 0.0, 0.0);
        s.w[i] = ops.dr_solve(&s.w[i], 0.0, 0.0);
        let g0 = ops.dx0(0.0, s.w[i][1], s.w[i][2]);
        s.qh[i] = ops.nr_solve(&s.qh[i], g0);
        u0[i] = -s.qh[i][0];
    }
    let a: Vec<f64> = (0..n).map(|i| s.u[i][m] + u0[i] * ops.phi[m]).collect();
    let mut zz = 0.0;
    for i in 0..n {
        zz = a[i] + sys.cyc_b[i] * zz;
    }
    let mut z = vec![0.0; n];
    let mut prev = zz * sys.inv_one_minus_prod;
    for i in 0..n {
        prev = a[i] + sys.cyc_b[i] * prev;
        z[i] = prev;
    }
    for i in 0..n {
        let u1 = sys.gains[i] * z[(i + n - 1) % n];
        for j in 0..=m {
            s.u[i][j] += u0[i] * ops.phi[j] + u1 * ops.psi[j];
        }
    }
}

/// The asymptotic decay factor per step of the homogeneous map (its spectral radius), by power
/// iteration from a positive state: the growth ratio over the last `window` of `iters` steps.
pub(crate) fn decay_per_step(sys: &System, iters: usize, window: usize) -> f64 {
    let (n, m) = (sys.n, sys.m);
    // a smooth positive start excites the slowest (Perron) modes of every block
    let profile: Vec<f64> = (0..=m).map(|j| 1.0 + (j as f64 / m as f64)).collect();
    let mut s = State {
        u: vec![profile.clone(); n],
        w: vec![profile.clone(); n],
        qh: vec![profile; n],
    };
    let mut log_norm = 0.0;
    let mut history = Vec::with_capacity(iters);
    for _ in 0..iters {
        step_plain(sys, &mut s);
        let norm = s.norm();
        if !(norm > 0.0) || !norm.is_finite() {
            break;
        }
        // renormalise so that nothing underflows
        log_norm += norm.ln();
        for f in s.u.iter_mut().chain(s.w.iter_mut()).chain(s.qh.iter_mut()) {
            f.iter_mut().for_each(|x| *x /= norm);
        }
        history.push(log_norm);
    }
    let k = history.len();
    if k <= window {
        return 1.0;
    }
    ((history[k - 1] - history[k - 1 - window]) / window as f64).exp()
}
