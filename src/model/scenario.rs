//! Built-in scenarios. `paper` is the simulation of the paper's Section 6 (`Sec. VI`).

use super::SystemParams;
use crate::error::{Error, Result};
use crate::signals::{Profile, Signal, Term};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// The signal families, per agent where the paper indexes them by i. Each family is multiplied
/// by its instance amplitude: r by D0, q by D1, f by A, d0 by A0, d1 by A1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SignalSet {
    pub r: Signal,
    pub q: Vec<Signal>,
    pub f: Vec<Signal>,
    pub d0: Vec<Signal>,
    pub d1: Vec<Signal>,
}

impl SignalSet {
    /// The travelling-wave terms of f (kappa != 0), which keep profiles on the grid.
    pub fn f_waves(&self) -> usize {
        self.f
            .iter()
            .flat_map(|s| &s.terms)
            .filter(|t| t.kappa() != 0.0)
            .count()
    }
}

/// Initial data u_i(x,0), v_i(x,0), qh_i(x,0), u_ref(x,0). They need not satisfy the
/// compatibility conditions (eq. `CC`): boundary values are imposed from the first step on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitialData {
    pub u: Vec<Profile>,
    pub v: Vec<Profile>,
    pub qh: Vec<Profile>,
    pub u_ref: Profile,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    pub system: SystemParams,
    pub signals: SignalSet,
    pub initial: InitialData,
    /// The scenario's own gains k_1..k_N.
    pub gains: Vec<f64>,
}

/// The paper's gains k_1..k_5 (Section 6).
pub const PAPER_GAINS: [f64; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

/// Names accepted by [`Scenario::by_name`].
pub const SCENARIOS: &[&str] = &["paper"];

impl Scenario {
    /// A built-in scenario with `n_agents` agents (`None`: the scenario's own N).
    pub fn by_name(name: &str, n_agents: Option<usize>) -> Result<Scenario> {
        match name {
            "paper" => Scenario::paper(n_agents.unwrap_or(5)),
            other => Err(Error::invalid(
                "scenario",
                format!(
                    "unknown scenario '{other}' (known: {})",
                    SCENARIOS.join(", ")
                ),
            )),
        }
    }

    /// A built-in scenario with optional overrides of N, alpha, lambda and l, validated.
    pub fn with_overrides(
        name: &str,
        n_agents: Option<usize>,
        alpha: Option<f64>,
        lambda: Option<f64>,
        l: Option<f64>,
    ) -> Result<Scenario> {
        let mut sc = Scenario::by_name(name, n_agents)?;
        if let Some(a) = alpha {
            sc.system.alpha = a;
        }
        if let Some(a) = lambda {
            sc.system.lambda = a;
        }
        if let Some(a) = l {
            sc.system.l = a;
        }
        sc.validate()?;
        Ok(sc)
    }

    /// The paper's Section 6: N = 5, alpha = 1, lambda = 5, l = 1, k = (0.1, .., 0.5), with its
    /// signals and initial data. For other N the five agents' data repeat cyclically (agent i
    /// takes the paper's agent ((i-1) mod 5) + 1); N = 5 is exactly the paper.
    pub fn paper(n_agents: usize) -> Result<Scenario> {
        let system = SystemParams {
            n_agents,
            alpha: 1.0,
            lambda: 5.0,
            l: 1.0,
        };
        system.validate()?;
        let pick = |all: [Signal; 5]| -> Vec<Signal> {
            (0..n_agents).map(|i| all[i % 5].clone()).collect()
        };
        let s = |terms: Vec<Term>| Signal::new(terms);

        // q = D1 (sin 2t, 0.5 cos 5t, 0.1t + sin t, 2 - e^{-t}, 0.5 sin(2t + 1))
        let q = pick([
            s(vec![Term::sin(1.0, 2.0, 0.0)]),
            s(vec![Term::cos(0.5, 5.0, 0.0)]),
            s(vec![Term::ramp(0.1), Term::sin(1.0, 1.0, 0.0)]),
            s(vec![Term::constant(2.0), Term::exp(-1.0, 1.0)]),
            s(vec![Term::sin(0.5, 2.0, 1.0)]),
        ]);
        // f = A (-1 + sin(x+10t), 1.2 + cos(x+10t), 0.8 + sin(x+10t), -1 + sin(2x+10t), 1 + cos(2x+10t))
        let f = pick([
            s(vec![Term::constant(-1.0), Term::wave(1.0, 1.0, 10.0, 0.0)]),
            s(vec![
                Term::constant(1.2),
                Term::wave(1.0, 1.0, 10.0, FRAC_PI_2),
            ]),
            s(vec![Term::constant(0.8), Term::wave(1.0, 1.0, 10.0, 0.0)]),
            s(vec![Term::constant(-1.0), Term::wave(1.0, 2.0, 10.0, 0.0)]),
            s(vec![
                Term::constant(1.0),
                Term::wave(1.0, 2.0, 10.0, FRAC_PI_2),
            ]),
        ]);
        // d0 = A0 (sin(5+10t), cos(2+10t), sin(1+10t), cos(2+10t), sin(4+10t))
        let d0 = pick([
            s(vec![Term::sin(1.0, 10.0, 5.0)]),
            s(vec![Term::cos(1.0, 10.0, 2.0)]),
            s(vec![Term::sin(1.0, 10.0, 1.0)]),
            s(vec![Term::cos(1.0, 10.0, 2.0)]),
            s(vec![Term::sin(1.0, 10.0, 4.0)]),
        ]);
        // d1 = A1 (sin(1+10t), sin(2+10t), cos 10t, sin 10t, sin(1+10t))
        let d1 = pick([
            s(vec![Term::sin(1.0, 10.0, 1.0)]),
            s(vec![Term::sin(1.0, 10.0, 2.0)]),
            s(vec![Term::cos(1.0, 10.0, 0.0)]),
            s(vec![Term::sin(1.0, 10.0, 0.0)]),
            s(vec![Term::sin(1.0, 10.0, 1.0)]),
        ]);

        // a cos(kappa x + phase) as a profile term
        let wave_cos =
            |a: f64, kappa: f64, phase: f64| Term::wave(a, kappa, 0.0, phase + FRAC_PI_2);
        let wave_sin = |a: f64, kappa: f64, phase: f64| Term::wave(a, kappa, 0.0, phase);
        // u_0 = (-0.2 sin(pi(x-0.5)), 5 sin(1.5pi(x-0.5)), 4 sin(pi(2x-0.5)), 3.5 cos(pi(x-1)), 4 cos(pi(2x-1)))
        let u0 = [
            wave_sin(-0.2, PI, -0.5 * PI),
            wave_sin(5.0, 1.5 * PI, -0.75 * PI),
            wave_sin(4.0, 2.0 * PI, -0.5 * PI),
            wave_cos(3.5, PI, -PI),
            wave_cos(4.0, 2.0 * PI, -PI),
        ];
        // q~_0 = u_0 - v_0 - qh_0 = (-1.6 sin(pi(x-0.5)), 2 sin(1.5pi(x-0.5)), 2 sin(pi(2x-0.5)),
        //                           1.6 cos(2pi x + 1.2), 1.2 cos(pi(2x-1)))
        let q_tilde0 = [
            wave_sin(-1.6, PI, -0.5 * PI),
            wave_sin(2.0, 1.5 * PI, -0.75 * PI),
            wave_sin(2.0, 2.0 * PI, -0.5 * PI),
            wave_cos(1.6, 2.0 * PI, 1.2),
            wave_cos(1.2, 2.0 * PI, -PI),
        ];
        // qh_0 = 0, so v_0 = u_0 - q~_0.
        let negate = |t: Term| match t {
            Term::Sin {
                amp,
                kappa,
                omega,
                phase,
            } => Term::Sin {
                amp: -amp,
                kappa,
                omega,
                phase,
            },
            other => other,
        };
        let initial = InitialData {
            u: (0..n_agents).map(|i| s(vec![u0[i % 5]])).collect(),
            v: (0..n_agents)
                .map(|i| s(vec![u0[i % 5], negate(q_tilde0[i % 5])]))
                .collect(),
            qh: vec![Signal::zero(); n_agents],
            // u_ref,0 = 2.8 sin(0.5 pi (x - 0.5))
            u_ref: s(vec![wave_sin(2.8, 0.5 * PI, -0.25 * PI)]),
        };
        Ok(Scenario {
            name: "paper".into(),
            system,
            signals: SignalSet {
                r: s(vec![Term::sin(1.0, 10.0, 0.0)]),
                q,
                f,
                d0,
                d1,
            },
            initial,
            gains: (0..n_agents).map(|i| PAPER_GAINS[i % 5]).collect(),
        })
    }

    /// Checks that every family has one signal per agent, that time signals do not depend on x,
    /// and that every number is finite.
    pub fn validate(&self) -> Result<()> {
        self.system.validate()?;
        let n = self.system.n_agents;
        let sig = &self.signals;
        let init = &self.initial;
        for (name, family) in [
            ("q", &sig.q),
            ("f", &sig.f),
            ("d0", &sig.d0),
            ("d1", &sig.d1),
            ("initial u", &init.u),
            ("initial v", &init.v),
            ("initial qh", &init.qh),
        ] {
            if family.len() != n {
                return Err(Error::invalid(
                    "scenario",
                    format!(
                        "scenario '{}': {name} has {} signals for {n} agents",
                        self.name,
                        family.len()
                    ),
                ));
            }
            if let Some(i) = family.iter().position(|s| !s.is_finite()) {
                return Err(Error::invalid(
                    "scenario",
                    format!(
                        "scenario '{}': {name}_{} has a non-finite number",
                        self.name,
                        i + 1
                    ),
                ));
            }
        }
        for (name, family) in [("q", &sig.q), ("d0", &sig.d0), ("d1", &sig.d1)] {
            if let Some(i) = family.iter().position(|s| !s.is_time_only()) {
                return Err(Error::invalid(
                    "scenario",
                    format!(
                        "scenario '{}': {name}_{} depends on x but is a boundary signal",
                        self.name,
                        i + 1
                    ),
                ));
            }
        }
        if !sig.r.is_time_only() || !sig.r.is_finite() || !init.u_ref.is_finite() {
            return Err(Error::invalid(
                "scenario",
                format!(
                    "scenario '{}': r must be finite and independent of x",
                    self.name
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Every term of the paper's Section 6, checked against the formula as printed.
    #[test]
    fn paper_signals_match_section_6() {
        let sc = Scenario::paper(5).unwrap();
        sc.validate().unwrap();
        for &t in &[0.0, 0.37, 2.0, 7.5] {
            let x = 0.61;
            let sig = &sc.signals;
            assert_relative_eq!(sig.r.at(t, 0.0), (10.0 * t).sin(), epsilon = 1e-14);
            let q = [
                (2.0 * t).sin(),
                0.5 * (5.0 * t).cos(),
                0.1 * t + t.sin(),
                2.0 - (-t).exp(),
                0.5 * (2.0 * t + 1.0).sin(),
            ];
            let f = [
                -1.0 + (x + 10.0 * t).sin(),
                1.2 + (x + 10.0 * t).cos(),
                0.8 + (x + 10.0 * t).sin(),
                -1.0 + (2.0 * x + 10.0 * t).sin(),
                1.0 + (2.0 * x + 10.0 * t).cos(),
            ];
            let d0 = [
                (5.0 + 10.0 * t).sin(),
                (2.0 + 10.0 * t).cos(),
                (1.0 + 10.0 * t).sin(),
                (2.0 + 10.0 * t).cos(),
                (4.0 + 10.0 * t).sin(),
            ];
            let d1 = [
                (1.0 + 10.0 * t).sin(),
                (2.0 + 10.0 * t).sin(),
                (10.0 * t).cos(),
                (10.0 * t).sin(),
                (1.0 + 10.0 * t).sin(),
            ];
            for i in 0..5 {
                assert_relative_eq!(sig.q[i].at(t, 0.0), q[i], epsilon = 1e-14);
                assert_relative_eq!(sig.f[i].eval(x, t, 0.0), f[i], epsilon = 1e-14);
                assert_relative_eq!(sig.d0[i].at(t, 0.0), d0[i], epsilon = 1e-14);
                assert_relative_eq!(sig.d1[i].at(t, 0.0), d1[i], epsilon = 1e-14);
            }
        }
    }

    #[test]
    fn paper_initial_data_match_section_6() {
        let sc = Scenario::paper(5).unwrap();
        let init = &sc.initial;
        for &x in &[0.0, 0.13, 0.5, 0.77, 1.0] {
            let u0 = [
                -0.2 * (PI * (x - 0.5)).sin(),
                5.0 * (1.5 * PI * (x - 0.5)).sin(),
                4.0 * (PI * (2.0 * x - 0.5)).sin(),
                3.5 * (PI * (x - 1.0)).cos(),
                4.0 * (PI * (2.0 * x - 1.0)).cos(),
            ];
            let qt0 = [
                -1.6 * (PI * (x - 0.5)).sin(),
                2.0 * (1.5 * PI * (x - 0.5)).sin(),
                2.0 * (PI * (2.0 * x - 0.5)).sin(),
                1.6 * (2.0 * PI * x + 1.2).cos(),
                1.2 * (PI * (2.0 * x - 1.0)).cos(),
            ];
            for i in 0..5 {
                assert_relative_eq!(init.u[i].eval(x, 0.0, 0.0), u0[i], epsilon = 1e-14);
                assert_relative_eq!(init.v[i].eval(x, 0.0, 0.0), u0[i] - qt0[i], epsilon = 1e-14);
                assert_eq!(init.qh[i].eval(x, 0.0, 0.0), 0.0);
            }
            assert_relative_eq!(
                init.u_ref.eval(x, 0.0, 0.0),
                2.8 * (0.5 * PI * (x - 0.5)).sin(),
                epsilon = 1e-14
            );
        }
        assert_eq!(sc.gains, vec![0.1, 0.2, 0.3, 0.4, 0.5]);
    }

    #[test]
    fn unknown_scenario_and_small_networks_are_refused() {
        assert!(Scenario::by_name("nope", None).is_err());
        assert!(Scenario::by_name("paper", Some(1)).is_err());
        assert_eq!(Scenario::by_name("paper", Some(7)).unwrap().gains.len(), 7);
    }
}
