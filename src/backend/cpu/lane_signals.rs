//! Signals evaluated for the L lanes of a chunk at once.
//!
//! Lanes share a signal's terms and differ by an amplitude and a phase shift. Every sine is
//! expanded by the angle-addition formula, a sin(wt + p + s_l) =
//! a (sin wt cos(p + s_l) + cos wt sin(p + s_l)), with the per-lane cos/sin of the phases
//! computed once per chunk: each step then costs one sin_cos per term for the whole chunk instead
//! of one sin per term and lane (the difference is rounding, ~1e-16 relative).

use super::super::Real;
use crate::signals::{Signal, Term};

struct LaneSine<const L: usize> {
    amp: f64,
    omega: f64,
    cos_ph: [f64; L],
    sin_ph: [f64; L],
}

impl<const L: usize> LaneSine<L> {
    fn new(amp: f64, omega: f64, phase: f64, shifts: &[f64; L]) -> Self {
        let mut cos_ph = [0.0; L];
        let mut sin_ph = [0.0; L];
        for lane in 0..L {
            let (s, c) = (phase + shifts[lane]).sin_cos();
            cos_ph[lane] = c;
            sin_ph[lane] = s;
        }
        LaneSine {
            amp,
            omega,
            cos_ph,
            sin_ph,
        }
    }
}

/// An x-independent signal (a sum of constant, ramp, exponential and sine terms) scaled per lane.
pub(crate) struct LaneSignal<const L: usize> {
    scale: [f64; L],
    active: bool,
    constant: f64,
    slope: f64,
    exps: Vec<(f64, f64)>,
    sines: Vec<LaneSine<L>>,
}

impl<const L: usize> LaneSignal<L> {
    /// `signal` must not depend on x (its wave terms, if any, are ignored here).
    pub(crate) fn new(signal: &Signal, scale: [f64; L], shifts: [f64; L]) -> Self {
        let mut s = LaneSignal {
            scale,
            active: scale.iter().any(|&a| a != 0.0) && !signal.terms.is_empty(),
            constant: 0.0,
            slope: 0.0,
            exps: Vec::new(),
            sines: Vec::new(),
        };
        for term in &signal.terms {
            match *term {
                Term::Const { value } => s.constant += value,
                Term::Ramp { slope } => s.slope += slope,
                Term::Exp { amp, rate } => s.exps.push((amp, rate)),
                Term::Sin {
                    amp,
                    kappa: 0.0,
                    omega,
                    phase,
                } => s.sines.push(LaneSine::new(amp, omega, phase, &shifts)),
                Term::Sin { .. } => {}
            }
        }
        s
    }

    /// Writes the L values at time t into `out`.
    #[inline(always)]
    pub(crate) fn eval<R: Real>(&self, t: f64, out: &mut [R]) {
        if !self.active {
            out[..L].fill(R::ZERO);
            return;
        }
        let base = self.constant
            + self.slope * t
            + self
                .exps
                .iter()
                .map(|&(a, rate)| a * (-rate * t).exp())
                .sum::<f64>();
        let mut v = [base; L];
        for s in &self.sines {
            let (st, ct) = (s.omega * t).sin_cos();
            for lane in 0..L {
                v[lane] += s.amp * (st * s.cos_ph[lane] + ct * s.sin_ph[lane]);
            }
        }
        for lane in 0..L {
            out[lane] = R::of(self.scale[lane] * v[lane]);
        }
    }
}

/// A travelling wave A amp sin(kappa x + w t + p + s_l) of f, as the coefficients of its
/// precomputed spatial parts: A amp cos(theta) sin(kappa x) + A amp sin(theta) cos(kappa x).
pub(crate) struct LaneWave<const L: usize> {
    scale: [f64; L],
    sine: LaneSine<L>,
}

impl<const L: usize> LaneWave<L> {
    pub(crate) fn new(amp: f64, omega: f64, phase: f64, scale: [f64; L], shifts: [f64; L]) -> Self {
        LaneWave {
            scale,
            sine: LaneSine::new(amp, omega, phase, &shifts),
        }
    }

    /// The coefficients of sin(kappa x) and cos(kappa x) at time t.
    #[inline(always)]
    pub(crate) fn eval<R: Real>(&self, t: f64, sin_coef: &mut [R], cos_coef: &mut [R]) {
        let s = &self.sine;
        let (st, ct) = (s.omega * t).sin_cos();
        for lane in 0..L {
            let a = self.scale[lane] * s.amp;
            // theta = w t + p + s_l
            let cos_theta = ct * s.cos_ph[lane] - st * s.sin_ph[lane];
            let sin_theta = st * s.cos_ph[lane] + ct * s.sin_ph[lane];
            sin_coef[lane] = R::of(a * cos_theta);
            cos_coef[lane] = R::of(a * sin_theta);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_agree_with_direct_evaluation() {
        let sig = Signal::new(vec![
            Term::constant(2.0),
            Term::exp(-1.0, 1.0),
            Term::ramp(0.1),
            Term::sin(0.5, 10.0, 1.0),
            Term::cos(0.3, 2.0, 0.2),
        ]);
        let scale = [1.0, 0.0, 3.0, -2.0];
        let shifts = [0.0, 1.0, 2.5, -0.7];
        let ls = LaneSignal::<4>::new(&sig, scale, shifts);
        let mut out = [0.0f64; 4];
        for &t in &[0.0, 0.013, 1.7, 9.99] {
            ls.eval(t, &mut out);
            for lane in 0..4 {
                let direct = scale[lane] * sig.at(t, shifts[lane]);
                assert!(
                    (out[lane] - direct).abs() < 1e-14,
                    "t {t} lane {lane}: {} vs {direct}",
                    out[lane]
                );
            }
        }
    }

    #[test]
    fn wave_coefficients_rebuild_the_wave() {
        let (amp, kappa, omega, phase) = (1.3, 2.0, 10.0, 0.4);
        let scale = [2.0, 4.0];
        let shifts = [0.0, 0.9];
        let w = LaneWave::<2>::new(amp, omega, phase, scale, shifts);
        let (mut sc, mut cc) = ([0.0f64; 2], [0.0f64; 2]);
        for &t in &[0.0, 0.31, 7.2] {
            w.eval(t, &mut sc, &mut cc);
            for &x in &[0.0, 0.25, 1.0] {
                for lane in 0..2 {
                    let direct =
                        scale[lane] * amp * (kappa * x + omega * t + phase + shifts[lane]).sin();
                    let rebuilt = sc[lane] * (kappa * x).sin() + cc[lane] * (kappa * x).cos();
                    assert!((rebuilt - direct).abs() < 1e-13);
                }
            }
        }
    }
}
