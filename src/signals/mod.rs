//! Serialisable input signals: sums of a few closed-form terms.
//!
//! A signal is data, not a closure, so that every backend (and later a WGSL shader) can evaluate
//! it from the same description. Time signals (r, q, d0, d1) use `kappa = 0`; the in-domain
//! disturbance f and the initial profiles may use a spatial wave number `kappa`.
//!
//! A term `Sin { amp, kappa, omega, phase }` is `amp * sin(kappa x + omega t + phase)`; a cosine is
//! a sine with `phase + pi/2` (see [`Term::cos`]). Instances of a batch share the terms of a
//! signal and differ by an amplitude (D0, D1, A, A0, A1) and a phase shift added to every sine.

pub mod noise;
pub mod table;

use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// One closed-form term of a signal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Term {
    /// `value`
    Const { value: f64 },
    /// `slope * t`
    Ramp { slope: f64 },
    /// `amp * sin(kappa x + omega t + phase)`
    Sin {
        amp: f64,
        kappa: f64,
        omega: f64,
        phase: f64,
    },
    /// `amp * exp(-rate t)`
    Exp { amp: f64, rate: f64 },
}

impl Term {
    pub fn constant(value: f64) -> Self {
        Term::Const { value }
    }
    pub fn ramp(slope: f64) -> Self {
        Term::Ramp { slope }
    }
    /// `amp * sin(omega t + phase)`
    pub fn sin(amp: f64, omega: f64, phase: f64) -> Self {
        Term::Sin {
            amp,
            kappa: 0.0,
            omega,
            phase,
        }
    }
    /// `amp * cos(omega t + phase)`, stored as a sine shifted by pi/2.
    pub fn cos(amp: f64, omega: f64, phase: f64) -> Self {
        Self::sin(amp, omega, phase + FRAC_PI_2)
    }
    /// `amp * sin(kappa x + omega t + phase)`
    pub fn wave(amp: f64, kappa: f64, omega: f64, phase: f64) -> Self {
        Term::Sin {
            amp,
            kappa,
            omega,
            phase,
        }
    }
    pub fn exp(amp: f64, rate: f64) -> Self {
        Term::Exp { amp, rate }
    }

    /// Value at (x, t) with an extra phase shift applied to sines.
    #[inline]
    pub fn eval(&self, x: f64, t: f64, phase_shift: f64) -> f64 {
        match *self {
            Term::Const { value } => value,
            Term::Ramp { slope } => slope * t,
            Term::Sin {
                amp,
                kappa,
                omega,
                phase,
            } => amp * (kappa * x + omega * t + phase + phase_shift).sin(),
            Term::Exp { amp, rate } => amp * (-rate * t).exp(),
        }
    }

    /// The spatial wave number, 0 for terms constant in x.
    pub fn kappa(&self) -> f64 {
        match *self {
            Term::Sin { kappa, .. } => kappa,
            _ => 0.0,
        }
    }

    fn numbers(&self) -> Vec<f64> {
        match *self {
            Term::Const { value } => vec![value],
            Term::Ramp { slope } => vec![slope],
            Term::Sin {
                amp,
                kappa,
                omega,
                phase,
            } => vec![amp, kappa, omega, phase],
            Term::Exp { amp, rate } => vec![amp, rate],
        }
    }
}

/// A sum of terms. The empty signal is identically zero.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Signal {
    pub terms: Vec<Term>,
}

impl Signal {
    pub fn new(terms: Vec<Term>) -> Self {
        Signal { terms }
    }
    pub fn zero() -> Self {
        Signal::default()
    }

    /// Value at (x, t).
    pub fn eval(&self, x: f64, t: f64, phase_shift: f64) -> f64 {
        self.terms
            .iter()
            .map(|term| term.eval(x, t, phase_shift))
            .sum()
    }

    /// Value of a signal that does not depend on x.
    pub fn at(&self, t: f64, phase_shift: f64) -> f64 {
        self.eval(0.0, t, phase_shift)
    }

    /// True when no term depends on x.
    pub fn is_time_only(&self) -> bool {
        self.terms.iter().all(|term| term.kappa() == 0.0)
    }

    /// Every number in the description is finite.
    pub fn is_finite(&self) -> bool {
        self.terms
            .iter()
            .all(|term| term.numbers().iter().all(|v| v.is_finite()))
    }
}

/// A profile over x (initial data): a signal evaluated at t = 0.
pub type Profile = Signal;

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn cosine_is_a_shifted_sine() {
        let s = Signal::new(vec![Term::cos(0.5, 5.0, 0.0)]);
        for &t in &[0.0, 0.3, 1.7, 9.9] {
            assert_relative_eq!(s.at(t, 0.0), 0.5 * (5.0 * t).cos(), epsilon = 1e-15);
        }
    }

    #[test]
    fn terms_evaluate_as_documented() {
        let s = Signal::new(vec![
            Term::constant(2.0),
            Term::exp(-1.0, 1.0),
            Term::ramp(0.1),
            Term::wave(1.0, 2.0, 10.0, 0.25),
        ]);
        let (x, t): (f64, f64) = (0.3, 1.2);
        let expect = 2.0 - (-t).exp() + 0.1 * t + (2.0 * x + 10.0 * t + 0.25).sin();
        assert_relative_eq!(s.eval(x, t, 0.0), expect, epsilon = 1e-14);
        assert!(!s.is_time_only());
        // the phase shift moves sines only
        let shifted = s.eval(x, t, 1.0) - s.eval(x, t, 0.0);
        let expect_shift = (2.0 * x + 10.0 * t + 1.25).sin() - (2.0 * x + 10.0 * t + 0.25).sin();
        assert_relative_eq!(shifted, expect_shift, epsilon = 1e-14);
    }

    #[test]
    fn non_finite_numbers_are_detected() {
        assert!(Signal::new(vec![Term::sin(1.0, 2.0, 0.0)]).is_finite());
        assert!(!Signal::new(vec![Term::sin(f64::NAN, 2.0, 0.0)]).is_finite());
        assert!(!Signal::new(vec![Term::exp(1.0, f64::INFINITY)]).is_finite());
    }

    #[test]
    fn serde_round_trip() {
        let s = Signal::new(vec![Term::constant(1.0), Term::sin(2.0, 3.0, 0.5)]);
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"kind\":\"sin\""));
        let back: Signal = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }
}
