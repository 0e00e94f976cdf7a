//! The closed-loop step of DESIGN.md §2 for a chunk of L instances at once (SIMD lanes =
//! instances). Every field value is a pack `[R; L]`; the layout is node-major, then field, then
//! lane, so each sweep advances all fields of all lanes of one node together: the recurrences
//! along x are independent across fields and lanes, which hides their latency and vectorises.
//!
//! Fields of the Dirichlet-Robin group (F = 2N + 1 per node): 0 = u_ref, 1..=N = u_i,
//! N+1..=2N = w_i. Deviation from DESIGN.md, same mathematics: instead of v_i the kernel carries
//! w_i = u_i - v_i (the paper's eq. `w=u-v`), which satisfies w_t = alpha w_xx - lambda w + f,
//! w(0) = q, w_x(1) = -l w(1) and so needs no control terms. The observer input
//! y_i - yv_i = w_x(0) is then read off w directly (no cancellation between two large fields,
//! which matters in f32), and only the N plants need the phi/psi combination; v_i = u_i - w_i
//! enters the metrics only. The observer group holds qh_i, N per node.

use super::super::Real;
use crate::discretisation::Operators;
use crate::ensemble::Batch;
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, InstanceMetrics, Snapshot, Trace};
use crate::model::{Amplitudes, Instance, PhaseShifts};
use crate::signals::{Signal, Term};

type Pack<R, const L: usize> = [R; L];

/// One travelling-wave term A amp sin(kappa x + omega t + phase) of some f_i, with its spatial
/// parts precomputed: sin(kx + th) = sin kx cos th + cos kx sin th.
struct Wave<R> {
    amp: f64,
    omega: f64,
    phase: f64,
    sin_kx: Vec<R>,
    cos_kx: Vec<R>,
}

/// What every chunk of a batch shares, converted once to the kernel's precision.
pub(crate) struct Shared<R> {
    n: usize,
    m: usize,
    dt: R,
    t0_dt: f64,
    two_rh: R,
    inv_2h: R,
    dr_m: Vec<R>,
    dr_p: Vec<R>,
    dr_s: Vec<R>,
    nr_m: Vec<R>,
    nr_p: Vec<R>,
    nr_s: Vec<R>,
    phi: Vec<R>,
    psi: Vec<R>,
    /// Waves of all agents; agent i owns `waves[wave_range[i].0..wave_range[i].1]`.
    waves: Vec<Wave<R>>,
    wave_range: Vec<(usize, usize)>,
    /// The x-independent terms of each f_i.
    f_time: Vec<Signal>,
    /// Initial data on the grid (f64, j = 0..M): u_ref, then u_i, w_i, qh_i per agent.
    init_uref: Vec<f64>,
    init_u: Vec<Vec<f64>>,
    init_w: Vec<Vec<f64>>,
    init_qh: Vec<Vec<f64>>,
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
        Shared {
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
            init_uref: on_grid(&sc.initial.u_ref),
            init_u,
            init_w,
            init_qh: sc.initial.qh.iter().map(on_grid).collect(),
        }
    }
}

/// Results of one chunk.
pub(crate) struct ChunkOutput {
    pub metrics: Vec<InstanceMetrics>,
    pub traces: Vec<Trace>,
}

/// Running maxima of one observation pass, per lane.
struct Observed<R, const L: usize> {
    track: Vec<Pack<R, L>>,
    norm_u: Vec<Pack<R, L>>,
    norm_v: Vec<Pack<R, L>>,
    norm_qh: Vec<Pack<R, L>>,
    norm_uref: Pack<R, L>,
    sync: Pack<R, L>,
}

struct Chunk<'a, R: Real, const L: usize> {
    sh: &'a Shared<R>,
    batch: &'a Batch,
    first: usize,
    count: usize,
    /// Dirichlet-Robin group, index j * F + field.
    dr: Vec<Pack<R, L>>,
    /// Observer group, index j * N + i.
    qh: Vec<Pack<R, L>>,
    gains: Vec<Pack<R, L>>,
    // signals at the current time, per agent (f: x-independent part and wave coefficients)
    r: Pack<R, L>,
    q: Vec<Pack<R, L>>,
    d0: Vec<Pack<R, L>>,
    d1: Vec<Pack<R, L>>,
    f_const: Vec<Pack<R, L>>,
    f_sin: Vec<Pack<R, L>>,
    f_cos: Vec<Pack<R, L>>,
    f_max: Vec<Pack<R, L>>,
    has_f: bool,
    // controls and the boundary cycle
    u0: Vec<Pack<R, L>>,
    u1: Vec<Pack<R, L>>,
    z: Vec<Pack<R, L>>,
    cyc_b: Vec<Pack<R, L>>,
    obs: Observed<R, L>,
    snap: Snapshot,
}

#[inline(always)]
fn max<R: Real>(a: R, b: R) -> R {
    if b > a { b } else { a }
}
#[inline(always)]
fn min<R: Real>(a: R, b: R) -> R {
    if b < a { b } else { a }
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    fn new(sh: &'a Shared<R>, batch: &'a Batch, first: usize, count: usize) -> Self {
        let (n, m) = (sh.n, sh.m);
        let f = 2 * n + 1;
        let zero = [R::ZERO; L];
        let zeros = |k: usize| vec![zero; k];
        let mut dr = zeros((m + 1) * f);
        let mut qh = zeros((m + 1) * n);
        for j in 0..=m {
            dr[j * f] = [R::of(sh.init_uref[j]); L];
            for i in 0..n {
                dr[j * f + 1 + i] = [R::of(sh.init_u[i][j]); L];
                dr[j * f + 1 + n + i] = [R::of(sh.init_w[i][j]); L];
                qh[j * n + i] = [R::of(sh.init_qh[i][j]); L];
            }
        }
        let mut gains = zeros(n);
        for lane in 0..L {
            let inst = &batch.instances[first + lane.min(count - 1)];
            for i in 0..n {
                gains[i][lane] = R::of(inst.gains[i]);
            }
        }
        let has_f = !sh.f_time.iter().all(|s| s.terms.is_empty()) || !sh.waves.is_empty();
        let has_f = has_f && (first..first + count).any(|b| batch.instances[b].amplitudes.A != 0.0);
        Chunk {
            sh,
            batch,
            first,
            count,
            dr,
            qh,
            gains,
            r: zero,
            q: zeros(n),
            d0: zeros(n),
            d1: zeros(n),
            f_const: zeros(n),
            f_sin: zeros(sh.waves.len()),
            f_cos: zeros(sh.waves.len()),
            f_max: zeros(n),
            has_f,
            u0: zeros(n),
            u1: zeros(n),
            z: zeros(n),
            cyc_b: zeros(n),
            obs: Observed {
                track: zeros(n),
                norm_u: zeros(n),
                norm_v: zeros(n),
                norm_qh: zeros(n),
                norm_uref: zero,
                sync: zero,
            },
            snap: Snapshot::zeros(n),
        }
    }

    fn instance(&self, lane: usize) -> &'a Instance {
        &self.batch.instances[self.first + lane.min(self.count - 1)]
    }

    /// Evaluates every signal at time t for every lane (in f64, then rounded).
    #[inline(always)]
    fn eval_signals(&mut self, t: f64) {
        let sig = &self.batch.scenario.signals;
        for lane in 0..L {
            let inst = self.instance(lane);
            let Amplitudes { D0, D1, A, A0, A1 } = inst.amplitudes;
            let PhaseShifts { r, q, f, d0, d1 } = inst.phases;
            let scaled =
                |amp: f64, s: &Signal, ph: f64| if amp == 0.0 { 0.0 } else { amp * s.at(t, ph) };
            self.r[lane] = R::of(scaled(D0, &sig.r, r));
            for i in 0..self.sh.n {
                self.q[i][lane] = R::of(scaled(D1, &sig.q[i], q));
                self.d0[i][lane] = R::of(scaled(A0, &sig.d0[i], d0));
                self.d1[i][lane] = R::of(scaled(A1, &sig.d1[i], d1));
            }
            if self.has_f {
                for i in 0..self.sh.n {
                    self.f_const[i][lane] = R::of(scaled(A, &self.sh.f_time[i], f));
                }
                for (w, wave) in self.sh.waves.iter().enumerate() {
                    let theta = wave.omega * t + wave.phase + f;
                    self.f_sin[w][lane] = R::of(A * wave.amp * theta.cos());
                    self.f_cos[w][lane] = R::of(A * wave.amp * theta.sin());
                }
            }
        }
    }

    /// f_i at node j for every lane.
    #[inline(always)]
    fn f_at(&self, i: usize, j: usize) -> Pack<R, L> {
        let mut v = self.f_const[i];
        let (start, end) = self.sh.wave_range[i];
        for w in start..end {
            let (s, c) = (self.sh.waves[w].sin_kx[j], self.sh.waves[w].cos_kx[j]);
            for lane in 0..L {
                v[lane] += self.f_sin[w][lane] * s + self.f_cos[w][lane] * c;
            }
        }
        v
    }

    /// max_j |f_i(x_j)| over the whole grid (t = 0 only; steps fuse it into the sweep).
    fn f_max_on_grid(&mut self) {
        for i in 0..self.sh.n {
            self.f_max[i] = [R::ZERO; L];
            if self.has_f {
                for j in 0..=self.sh.m {
                    let v = self.f_at(i, j);
                    for lane in 0..L {
                        self.f_max[i][lane] = max(self.f_max[i][lane], v[lane].abs());
                    }
                }
            }
        }
    }

    /// Steps 1-2: forward sweep of u_ref (Dirichlet r), u_i (Dirichlet q_i, source f_i) and
    /// w_i (Dirichlet q_i, source f_i); the Robin fluxes of these particular parts are zero.
    #[inline(always)]
    fn forward_dirichlet_robin(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        self.dr[0] = self.r;
        for i in 0..n {
            self.dr[1 + i] = self.q[i];
            self.dr[1 + n + i] = self.q[i];
            self.f_max[i] = [R::ZERO; L];
        }
        if self.has_f {
            for i in 0..n {
                let v = self.f_at(i, 0);
                for lane in 0..L {
                    self.f_max[i][lane] = max(self.f_max[i][lane], v[lane].abs());
                }
            }
        }
        let dt = self.sh.dt;
        for j in 1..=m {
            let mj = self.sh.dr_m[j];
            let (before, after) = self.dr.split_at_mut(j * nf);
            let prev = &before[(j - 1) * nf..];
            let cur = &mut after[..nf];
            if self.has_f {
                for lane in 0..L {
                    cur[0][lane] += mj * prev[0][lane];
                }
                for i in 0..n {
                    let mut src = self.f_const[i];
                    let (start, end) = self.sh.wave_range[i];
                    for w in start..end {
                        let (s, c) = (self.sh.waves[w].sin_kx[j], self.sh.waves[w].cos_kx[j]);
                        for lane in 0..L {
                            src[lane] += self.f_sin[w][lane] * s + self.f_cos[w][lane] * c;
                        }
                    }
                    for lane in 0..L {
                        self.f_max[i][lane] = max(self.f_max[i][lane], src[lane].abs());
                        let s = dt * src[lane];
                        cur[1 + i][lane] += s + mj * prev[1 + i][lane];
                        cur[1 + n + i][lane] += s + mj * prev[1 + n + i][lane];
                    }
                }
            } else {
                for (c, p) in cur.iter_mut().zip(prev) {
                    for lane in 0..L {
                        c[lane] += mj * p[lane];
                    }
                }
            }
        }
    }

    /// Backward sweep of the whole Dirichlet-Robin group.
    #[inline(always)]
    fn backward_dirichlet_robin(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let pm = self.sh.dr_p[m];
        for c in &mut self.dr[m * nf..(m + 1) * nf] {
            for lane in 0..L {
                c[lane] *= pm;
            }
        }
        for j in (1..m).rev() {
            let (pj, sj) = (self.sh.dr_p[j], self.sh.dr_s[j]);
            let (before, after) = self.dr.split_at_mut((j + 1) * nf);
            let cur = &mut before[j * nf..];
            let next = &after[..nf];
            for (c, x) in cur.iter_mut().zip(next) {
                for lane in 0..L {
                    c[lane] = pj * c[lane] + sj * x[lane];
                }
            }
        }
    }

    /// Step 3: observer input g0_i = w_x(0) (second-order formula, w_i(0) = q_i) and the
    /// Neumann-Robin solve of qh_i.
    #[inline(always)]
    fn observer(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let (two_rh, inv_2h) = (self.sh.two_rh, self.sh.inv_2h);
        let three = R::of(3.0);
        let four = R::of(4.0);
        for i in 0..n {
            let w1 = self.dr[nf + 1 + n + i];
            let w2 = self.dr[2 * nf + 1 + n + i];
            for lane in 0..L {
                let g0 = (four * w1[lane] - three * self.q[i][lane] - w2[lane]) * inv_2h;
                self.qh[i][lane] = self.qh[i][lane] - two_rh * g0;
            }
        }
        for j in 1..=m {
            let mj = self.sh.nr_m[j];
            let (before, after) = self.qh.split_at_mut(j * n);
            let prev = &before[(j - 1) * n..];
            for (c, p) in after[..n].iter_mut().zip(prev) {
                for lane in 0..L {
                    c[lane] += mj * p[lane];
                }
            }
        }
        let pm = self.sh.nr_p[m];
        for c in &mut self.qh[m * n..(m + 1) * n] {
            for lane in 0..L {
                c[lane] *= pm;
            }
        }
        for j in (0..m).rev() {
            let (pj, sj) = (self.sh.nr_p[j], self.sh.nr_s[j]);
            let (before, after) = self.qh.split_at_mut((j + 1) * n);
            for (c, x) in before[j * n..].iter_mut().zip(&after[..n]) {
                for lane in 0..L {
                    c[lane] = pj * c[lane] + sj * x[lane];
                }
            }
        }
    }

    /// Steps 4-5: U0_i, then the boundary values z_i = u_i(1) from the cycle
    /// z_i = a_i + b_i z_{i-1}, solved in O(N), then U1_i (eq. `control lawv`).
    #[inline(always)]
    fn controls(&mut self) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let (phi_m, psi_m) = (self.sh.phi[m], self.sh.psi[m]);
        let uref_m = self.dr[m * nf];
        let one = R::of(1.0);
        for i in 0..n {
            let uhat_m = self.dr[m * nf + 1 + i];
            for lane in 0..L {
                let u0 = self.r[lane] - self.qh[i][lane] + self.d0[i][lane];
                self.u0[i][lane] = u0;
                let k = self.gains[i][lane];
                // a_i, accumulated around the cycle in z; b_i products in cyc_b
                let a = uhat_m[lane] + u0 * phi_m + psi_m * (self.d1[i][lane] - k * uref_m[lane]);
                let b = psi_m * k;
                if i == 0 {
                    self.z[0][lane] = a;
                    self.cyc_b[0][lane] = b;
                } else {
                    self.z[i][lane] = a + b * self.z[i - 1][lane];
                    self.cyc_b[i][lane] = b * self.cyc_b[i - 1][lane];
                }
            }
        }
        // z_i = A_i + B_i z_N with A in z and B in cyc_b; close the cycle at the last agent.
        for lane in 0..L {
            let zn = self.z[n - 1][lane] / (one - self.cyc_b[n - 1][lane]);
            self.z[n - 1][lane] = zn;
            for i in 0..n - 1 {
                self.z[i][lane] = self.z[i][lane] + self.cyc_b[i][lane] * zn;
            }
        }
        for i in 0..n {
            let prev = if i == 0 { n - 1 } else { i - 1 };
            for lane in 0..L {
                self.u1[i][lane] =
                    self.gains[i][lane] * (self.z[prev][lane] - uref_m[lane]) + self.d1[i][lane];
            }
        }
    }

    /// Step 6 and the metrics in one pass: u_i = uhat_i + U0_i phi + U1_i psi (phi_0 = 1 and
    /// psi_0 = 0 give u_i(0) = q_i + U0_i), then the max norms over j = 0..M.
    /// With zero controls it only observes (used at t = 0).
    #[inline(always)]
    fn combine_and_observe(&mut self, apply_controls: bool) {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let zero = [R::ZERO; L];
        let o = &mut self.obs;
        for i in 0..n {
            o.track[i] = zero;
            o.norm_u[i] = zero;
            o.norm_v[i] = zero;
            o.norm_qh[i] = zero;
        }
        o.norm_uref = zero;
        o.sync = zero;
        for j in 0..=m {
            let (phi, psi) = (self.sh.phi[j], self.sh.psi[j]);
            let row = &mut self.dr[j * nf..(j + 1) * nf];
            let uref = row[0];
            let mut umax = [R::ZERO; L];
            let mut umin = [R::ZERO; L];
            for i in 0..n {
                let mut u = row[1 + i];
                if apply_controls {
                    for lane in 0..L {
                        u[lane] += self.u0[i][lane] * phi + self.u1[i][lane] * psi;
                    }
                    row[1 + i] = u;
                }
                let w = row[1 + n + i];
                let qh = self.qh[j * n + i];
                for lane in 0..L {
                    o.track[i][lane] = max(o.track[i][lane], (u[lane] - uref[lane]).abs());
                    o.norm_u[i][lane] = max(o.norm_u[i][lane], u[lane].abs());
                    o.norm_v[i][lane] = max(o.norm_v[i][lane], (u[lane] - w[lane]).abs());
                    o.norm_qh[i][lane] = max(o.norm_qh[i][lane], qh[lane].abs());
                    if i == 0 {
                        umax[lane] = u[lane];
                        umin[lane] = u[lane];
                    } else {
                        umax[lane] = max(umax[lane], u[lane]);
                        umin[lane] = min(umin[lane], u[lane]);
                    }
                }
            }
            for lane in 0..L {
                o.norm_uref[lane] = max(o.norm_uref[lane], uref[lane].abs());
                o.sync[lane] = max(o.sync[lane], umax[lane] - umin[lane]);
            }
        }
    }

    /// One step n -> n+1 at t' = t_{n+1}.
    #[inline(always)]
    fn step(&mut self, t: f64) {
        self.eval_signals(t);
        self.forward_dirichlet_robin();
        self.backward_dirichlet_robin();
        self.observer();
        self.controls();
        self.combine_and_observe(true);
    }

    /// The first lane whose boundary values or controls are not finite. Any non-finite value
    /// reaches z and U0 within the step: each solve is dense (the inverse of an irreducible
    /// M-matrix is positive), so one bad node spoils its whole field.
    fn non_finite_lane(&self) -> Option<usize> {
        (0..self.count).find(|&lane| {
            (0..self.sh.n)
                .any(|i| !(self.z[i][lane] + self.u0[i][lane] + self.qh[i][lane]).is_finite())
        })
    }

    /// Copies the observations of one lane into the snapshot buffer.
    fn snapshot(&mut self, lane: usize, t: f64) {
        let o = &self.obs;
        let s = &mut self.snap;
        s.t = t;
        s.norm_uref = o.norm_uref[lane].f64();
        s.sync = o.sync[lane].f64();
        s.j = 0.0;
        s.inputs.r = self.r[lane].abs().f64();
        for i in 0..self.sh.n {
            s.track[i] = o.track[i][lane].f64();
            s.est[i] = (self.q[i][lane] - self.qh[i][lane]).abs().f64();
            s.norm_u[i] = o.norm_u[i][lane].f64();
            s.norm_v[i] = o.norm_v[i][lane].f64();
            s.norm_qh[i] = o.norm_qh[i][lane].f64();
            s.closed_loop[i] = s.norm_u[i] + s.norm_uref + s.norm_v[i] + s.norm_qh[i];
            s.j = s.j.max(s.closed_loop[i]);
            s.inputs.q[i] = self.q[i][lane].abs().f64();
            s.inputs.f[i] = self.f_max[i][lane].f64();
            s.inputs.d0[i] = self.d0[i][lane].abs().f64();
            s.inputs.d1[i] = self.d1[i][lane].abs().f64();
        }
    }

    fn field_sample(&self, lane: usize, t: f64) -> FieldSample {
        let (n, m) = (self.sh.n, self.sh.m);
        let nf = 2 * n + 1;
        let mut fields = Vec::with_capacity((3 * n + 1) * (m + 1));
        fields.extend((0..=m).map(|j| self.dr[j * nf][lane].f64()));
        for i in 0..n {
            fields.extend((0..=m).map(|j| self.dr[j * nf + 1 + i][lane].f64()));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| {
                (self.dr[j * nf + 1 + i][lane] - self.dr[j * nf + 1 + n + i][lane]).f64()
            }));
        }
        for i in 0..n {
            fields.extend((0..=m).map(|j| self.qh[j * n + i][lane].f64()));
        }
        FieldSample { t, fields }
    }
}

/// Runs instances `first..first + count` (count <= L) over the whole horizon.
#[inline(always)]
pub(crate) fn run_chunk<R: Real, const L: usize>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    debug_assert!(count >= 1 && count <= L);
    let n = sh.n;
    let steps = batch.grid.steps;
    let mut chunk = Chunk::<R, L>::new(sh, batch, first, count);
    let mut metrics: Vec<InstanceMetrics> = (0..count).map(|_| InstanceMetrics::new(n)).collect();
    let tr = &batch.trace;
    let traced: Vec<(usize, usize)> = tr
        .instances
        .iter()
        .filter(|&&b| b >= first && b < first + count && tr.every > 0)
        .map(|&b| b - first)
        .enumerate()
        .map(|(k, lane)| (lane, k))
        .collect();
    let mut traces: Vec<Trace> = traced
        .iter()
        .map(|&(lane, _)| Trace {
            instance: first + lane,
            ..Trace::default()
        })
        .collect();

    for step in 0..=steps {
        let t = step as f64 * sh.t0_dt;
        if step == 0 {
            chunk.eval_signals(0.0);
            chunk.f_max_on_grid();
            chunk.combine_and_observe(false);
        } else {
            chunk.step(t);
            if let Some(lane) = chunk.non_finite_lane() {
                return Err(Error::NonFinite {
                    instance: first + lane,
                    t,
                    step,
                });
            }
        }
        let settled = step >= batch.settle_step;
        let record = !traced.is_empty() && step % tr.every == 0;
        for lane in 0..count {
            chunk.snapshot(lane, t);
            metrics[lane].absorb(&chunk.snap, settled);
            if step == steps {
                metrics[lane].last = chunk.snap.clone();
            }
            if record && let Some(&(_, k)) = traced.iter().find(|&&(l, _)| l == lane) {
                traces[k].samples.push(chunk.snap.clone());
                if tr.fields {
                    let sample = chunk.field_sample(lane, t);
                    traces[k].fields.push(sample);
                }
            }
        }
    }
    Ok(ChunkOutput { metrics, traces })
}
