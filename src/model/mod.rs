//! The closed-loop system of the paper (Sections 2-3): parameters, instances and scenarios.
//!
//! Per agent i (directed cycle, agent i listens to agent i-1, agent 1 to agent N):
//! plant u_i (eq. `muti-agent`), controller state v_i (eq. `v(x,t)`), observer qh_i
//! (eq. `disturbances-observer`), one reference u_ref per instance (eq. `reference_system`) and the
//! control law with implementation disturbances (eq. `control lawv`):
//! U0_i = r - qh_i(0,t) + d0_i,  U1_i = k_i (u_{i-1}(1,t) - u_ref(1,t)) + d1_i.

mod scenario;

pub use scenario::{InitialData, Scenario, SignalSet};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Parameters shared by all agents of an instance (and by all instances of a batch).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SystemParams {
    /// Number of agents N >= 2.
    pub n_agents: usize,
    /// Diffusion coefficient alpha > 0.
    pub alpha: f64,
    /// Reaction (damping) coefficient lambda > 0.
    pub lambda: f64,
    /// Robin coefficient l > 0 at x = 1.
    pub l: f64,
}

impl SystemParams {
    pub fn validate(&self) -> Result<()> {
        if self.n_agents < 2 {
            return Err(Error::invalid(
                "agents",
                format!("the network needs at least 2 agents, got {}", self.n_agents),
            ));
        }
        positive("alpha", self.alpha)?;
        positive("lambda", self.lambda)?;
        positive("l", self.l)?;
        Ok(())
    }
}

/// A finite, strictly positive number, or a clear error naming it.
pub fn positive(name: &str, value: f64) -> Result<()> {
    finite(name, value)?;
    if value <= 0.0 {
        return Err(Error::invalid(
            name,
            format!("{name} must be > 0, got {value}"),
        ));
    }
    Ok(())
}

/// A finite number, or a clear error naming it.
pub fn finite(name: &str, value: f64) -> Result<()> {
    if !value.is_finite() {
        return Err(Error::invalid(
            name,
            format!("{name} must be finite, got {value}"),
        ));
    }
    Ok(())
}

/// The amplitudes of the five signal families, named as in the paper's Section 6.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct Amplitudes {
    /// Reference input r (paper: r = D0 sin 10t).
    pub D0: f64,
    /// Observable Dirichlet disturbances q_i.
    pub D1: f64,
    /// In-domain disturbances f_i.
    pub A: f64,
    /// Dirichlet implementation disturbances d0_i.
    pub A0: f64,
    /// Robin implementation disturbances d1_i.
    pub A1: f64,
}

impl Default for Amplitudes {
    /// The paper's disturbance-free case: D0 = D1 = 1, A = A0 = A1 = 0.
    fn default() -> Self {
        Amplitudes {
            D0: 1.0,
            D1: 1.0,
            A: 0.0,
            A0: 0.0,
            A1: 0.0,
        }
    }
}

impl Amplitudes {
    /// Every family off (r = q = f = d0 = d1 = 0).
    pub const ZERO: Amplitudes = Amplitudes {
        D0: 0.0,
        D1: 0.0,
        A: 0.0,
        A0: 0.0,
        A1: 0.0,
    };

    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("D0", self.D0),
            ("D1", self.D1),
            ("A", self.A),
            ("A0", self.A0),
            ("A1", self.A1),
        ] {
            finite(name, value)?;
            // as a sweep's amplitude distributions: the sign of a signal is its phase (a shift
            // by pi), not its amplitude
            if value < 0.0 {
                return Err(Error::invalid(
                    name,
                    format!(
                        "{name} must be >= 0, got {value} (an amplitude; a negative sign is a phase shift by pi)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Phase shifts (radians) added to every sine of a family; zero reproduces the paper.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseShifts {
    pub r: f64,
    pub q: f64,
    pub f: f64,
    pub d0: f64,
    pub d1: f64,
}

/// Amplitudes a of the bounded random disturbance term (beyond the paper; see
/// [`crate::signals::noise`]): i.i.d. values uniform in [-a, a] added to d0_i, d1_i and f_i.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NoiseAmplitudes {
    pub d0: f64,
    pub d1: f64,
    pub f: f64,
}

impl NoiseAmplitudes {
    pub fn is_zero(&self) -> bool {
        self.d0 == 0.0 && self.d1 == 0.0 && self.f == 0.0
    }

    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("noise d0", self.d0),
            ("noise d1", self.d1),
            ("noise f", self.f),
        ] {
            finite(name, value)?;
            if value < 0.0 {
                return Err(Error::invalid(
                    name,
                    format!("{name} must be >= 0, got {value}"),
                ));
            }
        }
        Ok(())
    }
}

/// What varies between the instances of a batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Coupling gains k_1..k_N, in (0, l) for the theorems to apply.
    pub gains: Vec<f64>,
    pub amplitudes: Amplitudes,
    pub phases: PhaseShifts,
    /// The bounded random disturbance term (zero in the paper).
    #[serde(default)]
    pub noise: NoiseAmplitudes,
    /// The factor of the batch's tabulated inputs (`Batch::inputs`) for this instance: 1 runs
    /// them as tabulated; a sweep draws it from `[amplitudes] inputs` (issue 29).
    #[serde(default = "one")]
    pub inputs_scale: f64,
}

fn one() -> f64 {
    1.0
}

/// Which coupling gains a batch, the theorem constants or the exact gains accept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GainRange {
    /// k_i in (0, l), what Theorems 1-4 assume (the default).
    #[default]
    Proven,
    /// Any finite gains (`--allow-unproven`): the theorems' formulas outside their assumptions,
    /// as long as the cycle still contracts.
    Unproven,
}

impl GainRange {
    /// `Unproven` where a command's `--allow-unproven` (a spec's or Python's key) is set.
    pub fn allowing_unproven(allow_unproven: bool) -> GainRange {
        if allow_unproven {
            GainRange::Unproven
        } else {
            GainRange::Proven
        }
    }

    /// Checks gain k_{i+1}: finite always, in (0, l) unless `Unproven`.
    pub fn check(self, i: usize, k: f64, l: f64) -> Result<()> {
        finite(&format!("gain k{}", i + 1), k)?;
        if self == GainRange::Proven && !(k > 0.0 && k < l) {
            return Err(Error::invalid(
                "gains",
                format!(
                    "gain k{} = {k} is outside (0, l) = (0, {l}); the theorems assume it (pass --allow-unproven to run anyway)",
                    i + 1
                ),
            ));
        }
        Ok(())
    }
}

impl Instance {
    /// Checks the gains against N and l ([`GainRange::check`]); the cycle must still close
    /// (prod |k_i psi_M| < 1 holds for |k_i| < l only, so gains outside the range may fail
    /// later with a clear error).
    pub fn validate(&self, system: &SystemParams, gains: GainRange) -> Result<()> {
        if self.gains.len() != system.n_agents {
            return Err(Error::invalid(
                "gains",
                format!(
                    "expected {} gains (one per agent), got {}",
                    system.n_agents,
                    self.gains.len()
                ),
            ));
        }
        for (i, &k) in self.gains.iter().enumerate() {
            gains.check(i, k, system.l)?;
        }
        self.amplitudes.validate()?;
        self.noise.validate()?;
        finite("inputs scale", self.inputs_scale)?;
        if self.inputs_scale < 0.0 {
            return Err(Error::invalid(
                "inputs scale",
                format!("the inputs scale must be >= 0, got {}", self.inputs_scale),
            ));
        }
        for (name, value) in [
            ("phase r", self.phases.r),
            ("phase q", self.phases.q),
            ("phase f", self.phases.f),
            ("phase d0", self.phases.d0),
            ("phase d1", self.phases.d1),
        ] {
            finite(name, value)?;
        }
        Ok(())
    }
}
