//! The signals of a step for the chunk's lanes: r, q_i, d0_i, d1_i and the x-independent
//! part and wave coefficients of f_i at t (`LaneSignals`), the bounded random term, and the
//! row of the tabulated inputs.

use super::*;

/// Every signal of the chunk, per family and agent, with the lanes' amplitudes and phases.
pub(super) struct LaneSignals<const L: usize> {
    r: LaneSignal<L>,
    q: Vec<LaneSignal<L>>,
    d0: Vec<LaneSignal<L>>,
    d1: Vec<LaneSignal<L>>,
    /// The x-independent part of each f_i.
    f: Vec<LaneSignal<L>>,
    waves: Vec<LaneWave<L>>,
}

impl<const L: usize> LaneSignals<L> {
    pub(super) fn new<R>(sh: &Shared<R>, batch: &Batch, lanes: &[&Instance; L]) -> Self {
        let per_lane =
            |get: &dyn Fn(&Instance) -> f64| -> [f64; L] { std::array::from_fn(|l| get(lanes[l])) };
        let sig = &batch.scenario.signals;
        let family =
            |signals: &[Signal], amp: &dyn Fn(&Instance) -> f64, ph: &dyn Fn(&Instance) -> f64| {
                signals
                    .iter()
                    .map(|s| LaneSignal::new(s, per_lane(amp), per_lane(ph)))
                    .collect::<Vec<_>>()
            };
        LaneSignals {
            r: LaneSignal::new(
                &sig.r,
                per_lane(&|i| i.amplitudes.D0),
                per_lane(&|i| i.phases.r),
            ),
            q: family(&sig.q, &|i| i.amplitudes.D1, &|i| i.phases.q),
            d0: family(&sig.d0, &|i| i.amplitudes.A0, &|i| i.phases.d0),
            d1: family(&sig.d1, &|i| i.amplitudes.A1, &|i| i.phases.d1),
            f: family(&sh.f_time, &|i| i.amplitudes.A, &|i| i.phases.f),
            waves: sh
                .waves
                .iter()
                .map(|w| {
                    LaneWave::new(
                        w.amp,
                        w.omega,
                        w.phase,
                        per_lane(&|i| i.amplitudes.A),
                        per_lane(&|i| i.phases.f),
                    )
                })
                .collect(),
        }
    }
}

impl<'a, R: Real, const L: usize> Chunk<'a, R, L> {
    /// Evaluates every signal at time t = step dt for every lane (in f64, then rounded), adds
    /// the tabulated inputs of the step (rounded, the same for every lane), then adds the
    /// random term a e (a and e rounded, one product in R: the GPU's operations; drawn once per
    /// hold interval).
    /// Families with a zero amplitude are skipped.
    #[inline(always)]
    pub(super) fn eval_signals(&mut self, t: f64, step: usize) {
        let n = self.sh.n;
        let ls = &self.lane_signals;
        ls.r.eval(t, &mut self.r);
        for i in 0..n {
            let at = i * L..(i + 1) * L;
            ls.q[i].eval(t, &mut self.q[at.clone()]);
            ls.d0[i].eval(t, &mut self.d0[at.clone()]);
            ls.d1[i].eval(t, &mut self.d1[at.clone()]);
            if self.has_f {
                ls.f[i].eval(t, &mut self.f_const[at]);
            }
        }
        if self.has_f {
            for (w, wave) in ls.waves.iter().enumerate() {
                let at = w * L..(w + 1) * L;
                let (fs, fc) = (&mut self.f_sin[at.clone()], &mut self.f_cos[at]);
                wave.eval(t, fs, fc);
            }
        }
        let sh = self.sh;
        if let Some(tab) = sh.inputs.as_deref() {
            let row = tab.row_of_step[step] as usize;
            self.tab_row = row;
            let scale = &self.tab_scale;
            let add = |dst: &mut [R], values: &Option<Vec<f64>>| {
                if let Some(v) = values {
                    for i in 0..n {
                        let x = R::of(v[row * n + i]);
                        for lane in 0..L {
                            dst[i * L + lane] += x * scale[lane];
                        }
                    }
                }
            };
            add(&mut self.d0, &tab.d0);
            add(&mut self.d1, &tab.d1);
            if self.has_f {
                add(&mut self.f_const, &tab.f);
            }
        }
        if let Some(nz) = self.noise.as_mut() {
            let nl = n * L;
            let interval = nz.spec.interval(step);
            if nz.interval != Some(interval) {
                nz.interval = Some(interval);
                for i in 0..n {
                    for lane in 0..L {
                        let w = nz.spec.words(nz.ids[lane], i, interval);
                        let k = i * L + lane;
                        let draw = |a: f64, w: u32| R::of(a) * R::of(unit_signed(w));
                        nz.values[k] = draw(nz.d0[lane], w[0]);
                        nz.values[nl + k] = draw(nz.d1[lane], w[1]);
                        nz.values[2 * nl + k] = draw(nz.f[lane], w[2]);
                    }
                }
            }
            for k in 0..nl {
                self.d0[k] += nz.values[k];
                self.d1[k] += nz.values[nl + k];
                if self.has_f {
                    self.f_const[k] += nz.values[2 * nl + k];
                }
            }
        }
    }
}
