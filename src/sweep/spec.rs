//! Monte Carlo sweeps: a TOML spec of distributions over amplitudes, gains and phases, sampled
//! per instance from Philox4x32-10 so that an instance depends only on (seed, instance id).

use super::structure::{self, StructureSpec};
use crate::backend::gpu::GpuKernel;
use crate::backend::{BackendChoice, Precision};
use crate::error::{Error, Result};
use crate::model::{Amplitudes, Instance, NoiseAmplitudes, PhaseShifts, Scenario};
use crate::rng::uniform;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// A distribution of one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    Fixed {
        value: f64,
    },
    Uniform {
        low: f64,
        high: f64,
    },
    LogUniform {
        low: f64,
        high: f64,
    },
    Choice {
        values: Vec<f64>,
    },
    /// `points` evenly spaced values from `low` to `high`; several grids form a Cartesian
    /// product (the first grid varies fastest with the instance id).
    Grid {
        low: f64,
        high: f64,
        points: usize,
    },
}

impl Dist {
    fn fixed(value: f64) -> Dist {
        Dist::Fixed { value }
    }

    /// Checks the distribution; every value it can produce lies in [lo, hi) or [lo, hi]
    /// (`open_hi`), with `lo` excluded when `open_lo`.
    fn validate(&self, key: &str, lo: f64, hi: f64, open_lo: bool, open_hi: bool) -> Result<()> {
        let bad = |m: String| Err(Error::invalid(key, format!("{key}: {m}")));
        let inside = |v: f64| {
            v.is_finite()
                && (if open_lo { v > lo } else { v >= lo })
                && (if open_hi { v < hi } else { v <= hi })
        };
        // the unbounded ends in short form (f64::MAX stands for "no upper limit")
        let end = |x: f64| match x {
            f64::MAX => "inf".to_string(),
            f64::MIN => "-inf".to_string(),
            x => x.to_string(),
        };
        let range = format!(
            "{}{}, {}{}",
            if open_lo { "(" } else { "[" },
            end(lo),
            end(hi),
            if open_hi || hi == f64::MAX { ")" } else { "]" }
        );
        let (a, b) = match self {
            Dist::Fixed { value } => (*value, *value),
            Dist::Uniform { low, high }
            | Dist::LogUniform { low, high }
            | Dist::Grid { low, high, .. } => (*low, *high),
            Dist::Choice { values } => {
                if values.is_empty() {
                    return bad("choice needs at least one value".into());
                }
                let lo_v = values.iter().copied().fold(f64::INFINITY, f64::min);
                let hi_v = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if values.iter().any(|v| !v.is_finite()) {
                    return bad("values must be finite".into());
                }
                (lo_v, hi_v)
            }
        };
        if !a.is_finite() || !b.is_finite() {
            return bad(format!("bounds must be finite, got {a} and {b}"));
        }
        if a > b {
            return bad(format!("low = {a} is above high = {b}"));
        }
        if let Dist::LogUniform { low, .. } = self
            && *low <= 0.0
        {
            return bad(format!("log_uniform needs low > 0, got {low}"));
        }
        if let Dist::Grid { points, .. } = self
            && *points == 0
        {
            return bad("grid needs at least one point".into());
        }
        if !inside(a) || !inside(b) {
            return bad(format!("values must lie in {range}, got [{a}, {b}]"));
        }
        Ok(())
    }

    /// The values of a finite distribution (fixed, choice, grid), else None.
    pub fn finite_values(&self) -> Option<Vec<f64>> {
        match self {
            Dist::Fixed { value } => Some(vec![*value]),
            Dist::Choice { values } => Some(values.clone()),
            Dist::Grid { points, .. } => Some((0..*points).map(|g| self.value(0.0, g)).collect()),
            Dist::Uniform { .. } | Dist::LogUniform { .. } => None,
        }
    }

    /// How many values a finite distribution has.
    pub fn finite_len(&self) -> Option<usize> {
        match self {
            Dist::Fixed { .. } => Some(1),
            Dist::Choice { values } => Some(values.len()),
            Dist::Grid { points, .. } => Some(*points),
            Dist::Uniform { .. } | Dist::LogUniform { .. } => None,
        }
    }

    /// The `dist` tag: fixed, uniform, log_uniform, choice, grid.
    pub fn kind(&self) -> &'static str {
        match self {
            Dist::Fixed { .. } => "fixed",
            Dist::Uniform { .. } => "uniform",
            Dist::LogUniform { .. } => "log_uniform",
            Dist::Choice { .. } => "choice",
            Dist::Grid { .. } => "grid",
        }
    }

    fn grid_points(&self) -> Option<usize> {
        match self {
            Dist::Grid { points, .. } => Some(*points),
            _ => None,
        }
    }

    /// The value for uniform draw `u` in [0, 1), or grid index `g`.
    fn value(&self, u: f64, g: usize) -> f64 {
        match self {
            Dist::Fixed { value } => *value,
            Dist::Uniform { low, high } => low + (high - low) * u,
            Dist::LogUniform { low, high } => (low.ln() + (high.ln() - low.ln()) * u).exp(),
            Dist::Choice { values } => {
                values[((u * values.len() as f64) as usize).min(values.len() - 1)]
            }
            Dist::Grid { low, high, points } => {
                if *points == 1 {
                    *low
                } else {
                    low + (high - low) * g as f64 / (*points - 1) as f64
                }
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct AmplitudeSpec {
    #[serde(default = "one")]
    pub D0: Dist,
    #[serde(default = "one")]
    pub D1: Dist,
    #[serde(default = "zero")]
    pub A: Dist,
    #[serde(default = "zero")]
    pub A0: Dist,
    #[serde(default = "zero")]
    pub A1: Dist,
    /// The factor of the tabulated inputs (`inputs = "file.csv"`) per instance (default 1: as
    /// tabulated); not written when 1, so that specs without inputs keep their fingerprint.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub inputs: Dist,
}

fn one() -> Dist {
    Dist::fixed(1.0)
}
fn zero() -> Dist {
    Dist::fixed(0.0)
}
fn is_one(d: &Dist) -> bool {
    *d == one()
}

impl Default for AmplitudeSpec {
    fn default() -> Self {
        AmplitudeSpec {
            D0: one(),
            D1: one(),
            A: zero(),
            A0: zero(),
            A1: zero(),
            inputs: one(),
        }
    }
}

/// The bounded random disturbance term (beyond the paper): per-instance amplitude
/// distributions for d0, d1 and f (default zero) and the time each value is held.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSettings {
    /// Time each value is held, a whole number of steps (default: one step).
    pub hold: Option<f64>,
    #[serde(default = "zero")]
    pub d0: Dist,
    #[serde(default = "zero")]
    pub d1: Dist,
    #[serde(default = "zero")]
    pub f: Dist,
}

impl Default for NoiseSettings {
    fn default() -> Self {
        NoiseSettings {
            hold: None,
            d0: zero(),
            d1: zero(),
            f: zero(),
        }
    }
}

/// Gains: one distribution shared by every agent (drawn independently per agent), one value
/// common to all agents (`common`: k_1 = .. = k_N, e.g. a grid for a gain curve), or one
/// distribution per agent; none = the scenario's gains.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainSpec {
    pub shared: Option<Dist>,
    pub per_agent: Option<Vec<Dist>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub common: Option<Dist>,
}

/// The theorem check of a sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckSettings {
    #[serde(default = "sigma_points")]
    pub sigma_points: usize,
    pub tol: Option<f64>,
    #[serde(default = "yes")]
    pub enabled: bool,
    /// First checked step (default: t0 = max(2 dt, 25 h^2 / alpha)).
    pub from_step: Option<usize>,
}

fn sigma_points() -> usize {
    crate::theory::SigmaGrid::DEFAULT_POINTS
}
fn yes() -> bool {
    true
}

impl Default for CheckSettings {
    fn default() -> Self {
        CheckSettings {
            sigma_points: sigma_points(),
            tol: None,
            enabled: true,
            from_step: None,
        }
    }
}

/// A sweep specification (the TOML file, after `--set` overrides).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    #[serde(default = "paper")]
    pub scenario: String,
    pub agents: Option<usize>,
    pub alpha: Option<f64>,
    pub lambda: Option<f64>,
    pub l: Option<f64>,
    pub instances: u64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "grid")]
    pub grid: usize,
    #[serde(default = "dt")]
    pub dt: f64,
    #[serde(default = "t_end")]
    pub t_end: f64,
    pub t_settle: Option<f64>,
    #[serde(default = "f32p")]
    pub precision: Precision,
    /// auto, cpu or gpu (written as those words, so the fingerprint is a string's).
    #[serde(default = "auto_backend")]
    pub backend: BackendChoice,
    /// The GPU kernel variant: auto, global, onchip (docs/gpu.md); not written when auto, so
    /// that the specs of earlier sweeps keep their fingerprint.
    #[serde(default, skip_serializing_if = "is_auto")]
    pub gpu_kernel: GpuKernel,
    /// Instances per chunk: the unit of work, of output files and of resumption.
    #[serde(default = "chunk")]
    pub chunk: u64,
    #[serde(default)]
    pub amplitudes: AmplitudeSpec,
    /// Tabulated inputs (the `run --inputs` CSV format) added to every instance's signals,
    /// scaled by its `[amplitudes] inputs` draw; a relative path is taken from the spec file's
    /// directory (`SweepSpec::parse` resolves it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<String>,
    /// The CRC-32 of the inputs file's bytes, set by the sweep when it reads the file (not a key
    /// to write): the spec's fingerprint and `--resume`'s comparison include the table itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs_crc32: Option<String>,
    #[serde(default)]
    pub gains: GainSpec,
    #[serde(default)]
    pub noise: NoiseSettings,
    /// Uniform phase shifts in [0, 2 pi) for every family (else the paper's phases).
    #[serde(default)]
    pub random_phases: bool,
    #[serde(default)]
    pub allow_unproven: bool,
    #[serde(default)]
    pub theorems: CheckSettings,
    /// What an instance is: a simulation (the default) or, with `"gains"`, one gain vector whose
    /// exact worst-case gains are computed (`crate::gains`; amplitudes, noise and the theorem
    /// check do not apply, t_end is not used).
    #[serde(default, skip_serializing_if = "Analysis::is_simulate")]
    pub analysis: Analysis,
    /// Horizon of the impulse responses with `analysis = "gains"` (default: chosen per gain
    /// vector from its decay rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<f64>,
    /// `[structure]`: the model's and the scheme's parameters varied over cells
    /// ([`super::structure`]); not written when empty, so that plain specs keep their fingerprint.
    #[serde(default, skip_serializing_if = "StructureSpec::is_empty")]
    pub structure: StructureSpec,
    /// `[trace]`: instances simulated again with a trace at the end ([`super::traces`]); not
    /// part of the fingerprint (the parts do not depend on it), so it may change on `--resume`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<super::traces::TraceSpec>,
}

/// What each instance of a sweep computes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Analysis {
    /// Simulate the instance and check the theorems on the fly (one row of `sweep_table`).
    #[default]
    Simulate,
    /// The exact gains of the instance's gain vector (one row of `gains_table`).
    Gains,
}

impl Analysis {
    pub fn is_simulate(&self) -> bool {
        *self == Analysis::Simulate
    }
}

fn paper() -> String {
    "paper".into()
}
fn grid() -> usize {
    100
}
fn dt() -> f64 {
    1e-3
}
fn t_end() -> f64 {
    10.0
}
fn f32p() -> Precision {
    Precision::F32
}
fn is_auto(k: &GpuKernel) -> bool {
    *k == GpuKernel::Auto
}

fn auto_backend() -> BackendChoice {
    BackendChoice::Auto
}
fn chunk() -> u64 {
    4096
}

/// Streams of the counter (third word): which parameter a draw is for.
const STREAM_AMPLITUDE: u32 = 0; // + family 0..5 (5: the tabulated inputs' factor)
const STREAM_GAIN: u32 = 16; // + agent
const STREAM_PHASE: u32 = 1 << 16; // + family 0..5
const STREAM_NOISE_AMPLITUDE: u32 = 8; // + d0, d1, f

impl SweepSpec {
    /// Parses TOML text with `--set key=value` overrides (dotted keys, TOML values; a value
    /// that is not valid TOML is taken as a string). `origin` names the file in errors.
    pub fn parse(text: &str, sets: &[String], origin: &str) -> Result<SweepSpec> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            Error::input(format!("{origin}: {}", one_line(&e.to_string())))
        })?;
        for set in sets {
            let (key, value) = set
                .split_once('=')
                .ok_or_else(|| Error::input(format!("--set {set}: expected key=value")))?;
            let value: toml::Value = format!("v = {value}")
                .parse::<toml::Table>()
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(value.to_string()));
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut at = &mut table;
            for p in &parts[..parts.len() - 1] {
                at = at
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(Default::default()))
                    .as_table_mut()
                    .ok_or_else(|| Error::input(format!("--set {set}: '{p}' is not a table")))?;
            }
            at.insert(parts[parts.len() - 1].to_string(), value);
        }
        // a parameter varied by [structure] cannot also have a top-level value
        if let Some(toml::Value::Table(st)) = table.get("structure") {
            for key in structure::KEYS {
                if st.contains_key(key) && table.contains_key(key) {
                    return Err(Error::invalid(
                        format!("structure.{key}"),
                        format!(
                            "{origin}: structure.{key}: '{key}' is also given at the top level; give it in one place"
                        ),
                    ));
                }
            }
        }
        let mut spec: SweepSpec =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    Error::input(format!("{origin}: {}", one_line(&e.to_string())))
                })?;
        if spec.inputs_crc32.is_some() {
            return Err(Error::invalid(
                "inputs_crc32",
                format!(
                    "{origin}: inputs_crc32 is set by the sweep from the inputs file; remove it"
                ),
            ));
        }
        // a relative inputs path names a file beside the spec
        if let Some(p) = &spec.inputs {
            let path = std::path::Path::new(p);
            if path.is_relative()
                && let Some(dir) = std::path::Path::new(origin).parent()
            {
                spec.inputs = Some(dir.join(path).to_string_lossy().into_owned());
            }
        }
        Ok(spec)
    }

    /// The scenario with the spec's overrides, validated along with every distribution.
    pub fn scenario(&self) -> Result<Scenario> {
        let sc =
            Scenario::with_overrides(&self.scenario, self.agents, self.alpha, self.lambda, self.l)?;
        if self.instances == 0 {
            return Err(Error::invalid("instances", "instances: must be at least 1"));
        }
        if self.chunk == 0 {
            return Err(Error::invalid("chunk", "chunk: must be at least 1"));
        }
        if self.theorems.from_step == Some(0) {
            return Err(Error::invalid(
                "theorems.from_step",
                "theorems.from_step: must be at least 1",
            ));
        }
        let a = &self.amplitudes;
        for (name, d) in [
            ("D0", &a.D0),
            ("D1", &a.D1),
            ("A", &a.A),
            ("A0", &a.A0),
            ("A1", &a.A1),
            ("inputs", &a.inputs),
        ] {
            d.validate(&format!("amplitudes.{name}"), 0.0, f64::MAX, false, false)?;
        }
        if self.inputs.is_none() && !is_one(&a.inputs) {
            return Err(Error::invalid(
                "amplitudes.inputs",
                "amplitudes.inputs scales tabulated inputs: give the table with inputs = \"file.csv\"",
            ));
        }
        let z = &self.noise;
        for (name, d) in [("d0", &z.d0), ("d1", &z.d1), ("f", &z.f)] {
            d.validate(&format!("noise.{name}"), 0.0, f64::MAX, false, false)?;
        }
        if let Some(hold) = z.hold {
            crate::model::positive("noise.hold", hold)?;
            crate::discretisation::steps_in("noise.hold", hold, self.dt)?;
        }
        let l = sc.system.l;
        let (lo, hi) = if self.allow_unproven {
            (f64::MIN, f64::MAX)
        } else {
            (0.0, l)
        };
        let open = !self.allow_unproven;
        if let Some(d) = &self.gains.shared {
            d.validate("gains.shared", lo, hi, open, open)?;
        }
        if let Some(d) = &self.gains.common {
            d.validate("gains.common", lo, hi, open, open)?;
        }
        if let Some(v) = &self.gains.per_agent {
            if v.len() != sc.system.n_agents {
                return Err(Error::invalid(
                    "gains.per_agent",
                    format!(
                        "gains.per_agent: expected {} distributions (one per agent), got {}",
                        sc.system.n_agents,
                        v.len()
                    ),
                ));
            }
            for (i, d) in v.iter().enumerate() {
                d.validate(&format!("gains.per_agent[{i}]"), lo, hi, open, open)?;
            }
        }
        if let Some(t) = self.horizon {
            if self.analysis != Analysis::Gains {
                return Err(Error::invalid(
                    "horizon",
                    "horizon: applies to analysis = \"gains\" only (a simulation runs to t_end)",
                ));
            }
            crate::model::positive("horizon", t)?;
            crate::discretisation::steps_in("horizon", t, self.dt)?;
        }
        let given = [
            self.gains.shared.is_some(),
            self.gains.per_agent.is_some(),
            self.gains.common.is_some(),
        ];
        if given.iter().filter(|&&g| g).count() > 1 {
            return Err(Error::invalid(
                "gains",
                "gains: give one of shared, per_agent and common",
            ));
        }
        Ok(sc)
    }

    /// The parameters of instance `b`: a pure function of (seed, b).
    pub fn instance(&self, sc: &Scenario, b: u64) -> Instance {
        self.instance_drawn(sc, b, b)
    }

    /// The parameters of the instance at position `b` of its cell (which grid point it takes),
    /// drawn with counter id `draw` (`structure::draw_id`; `b` itself in a plain sweep).
    pub fn instance_drawn(&self, sc: &Scenario, b: u64, draw: u64) -> Instance {
        let n = sc.system.n_agents;
        let a = &self.amplitudes;
        let g = &self.gains;
        let gain_dists: Vec<&Dist> = match (&g.shared, &g.per_agent, &g.common) {
            (Some(d), _, _) => vec![d; n],
            (None, Some(v), _) => v.iter().collect(),
            // one value for every agent: one grid dimension, one draw
            (None, None, Some(d)) => vec![d],
            (None, None, None) => vec![],
        };
        // grid strides, in the order D0, D1, A, A0, A1, k_1..k_N, noise d0, d1, f, inputs
        let z = &self.noise;
        // (the inputs' factor last, so that every earlier spec keeps its grid strides)
        let dists: Vec<&Dist> = [&a.D0, &a.D1, &a.A, &a.A0, &a.A1]
            .into_iter()
            .chain(gain_dists.iter().copied())
            .chain([&z.d0, &z.d1, &z.f, &a.inputs])
            .collect();
        let nz = dists.len() - 4;
        let mut stride = 1u64;
        let grid_index: Vec<usize> = dists
            .iter()
            .map(|d| match d.grid_points() {
                Some(p) => {
                    let g = ((b / stride) % p as u64) as usize;
                    stride = stride.saturating_mul(p as u64);
                    g
                }
                None => 0,
            })
            .collect();
        let draw_at = draw;
        let draw =
            |stream: u32, d: &Dist, g: usize| d.value(uniform(self.seed, draw_at, stream, 0), g);
        let amp = |f: usize| draw(STREAM_AMPLITUDE + f as u32, dists[f], grid_index[f]);
        let noise = |c: usize| {
            draw(
                STREAM_NOISE_AMPLITUDE + c as u32,
                dists[nz + c],
                grid_index[nz + c],
            )
        };
        let gains = if gain_dists.is_empty() {
            sc.gains.clone()
        } else if g.common.is_some() {
            vec![draw(STREAM_GAIN, dists[5], grid_index[5]); n]
        } else {
            (0..n)
                .map(|i| draw(STREAM_GAIN + i as u32, dists[5 + i], grid_index[5 + i]))
                .collect()
        };
        let phase = |f: u32| {
            if self.random_phases {
                TAU * uniform(self.seed, draw_at, STREAM_PHASE + f, 0)
            } else {
                0.0
            }
        };
        Instance {
            gains,
            amplitudes: Amplitudes {
                D0: amp(0),
                D1: amp(1),
                A: amp(2),
                A0: amp(3),
                A1: amp(4),
            },
            phases: PhaseShifts {
                r: phase(0),
                q: phase(1),
                f: phase(2),
                d0: phase(3),
                d1: phase(4),
            },
            noise: NoiseAmplitudes {
                d0: noise(0),
                d1: noise(1),
                f: noise(2),
            },
            inputs_scale: draw(STREAM_AMPLITUDE + 5, dists[nz + 3], grid_index[nz + 3]),
        }
    }

    /// The time each noise value is held (default: one step).
    pub fn noise_hold(&self) -> f64 {
        self.noise.hold.unwrap_or(self.dt)
    }

    /// Chunks of one cell (a chunk never mixes cells).
    pub fn chunks_per_cell(&self) -> u64 {
        self.instances.div_ceil(self.chunk)
    }

    /// Chunks of the whole sweep: those of every cell, cell after cell.
    pub fn chunks(&self) -> u64 {
        self.chunks_per_cell()
            .saturating_mul(self.structure.cell_count())
    }

    /// Instances of the whole sweep: `instances` in every cell.
    pub fn total_instances(&self) -> u64 {
        self.instances.saturating_mul(self.structure.cell_count())
    }
}

/// The first line of a (possibly multi-line) message, with its line/column note if any.
fn one_line(msg: &str) -> String {
    let mut lines = msg.lines().filter(|l| !l.trim().is_empty());
    let first = lines.next().unwrap_or("invalid spec").trim().to_string();
    let last = msg
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('|') && !l.contains("-->"))
        .unwrap_or("")
        .trim();
    if last.is_empty() || last == first {
        first
    } else {
        format!("{first}: {last}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<SweepSpec> {
        SweepSpec::parse(text, &[], "test.toml")
    }

    #[test]
    fn defaults_and_overrides() {
        let s = spec("instances = 10").unwrap();
        assert_eq!(s.scenario, "paper");
        assert_eq!(s.grid, 100);
        assert_eq!(s.amplitudes.D0, Dist::Fixed { value: 1.0 });
        let s = SweepSpec::parse(
            "instances = 10",
            &[
                "seed=5".into(),
                "amplitudes.A={ dist = \"uniform\", low = 0, high = 4 }".into(),
            ],
            "x",
        )
        .unwrap();
        assert_eq!(s.seed, 5);
        assert_eq!(
            s.amplitudes.A,
            Dist::Uniform {
                low: 0.0,
                high: 4.0
            }
        );
    }

    #[test]
    fn bad_specs_name_the_key() {
        for (text, key) in [
            ("instances = 10\nbogus = 1", "bogus"),
            (
                "instances = 10\n[amplitudes]\nD1 = { dist = \"uniform\", low = 3, high = 1 }",
                "amplitudes.D1",
            ),
            (
                "instances = 10\n[amplitudes]\nA = { dist = \"fixed\", value = -1 }",
                "amplitudes.A",
            ),
            (
                "instances = 10\n[gains]\nshared = { dist = \"uniform\", low = 0.1, high = 1.5 }",
                "gains.shared",
            ),
            ("instances = 0", "instances"),
            (
                "instances = 10\n[amplitudes]\nA = { dist = \"uniform\", low = 0, hgh = 1 }",
                "hgh",
            ),
        ] {
            let e = spec(text)
                .and_then(|s| s.scenario().map(|_| ()))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{text:?}: {e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }

    #[test]
    fn instances_depend_only_on_seed_and_id() {
        let s = spec(
            "instances = 100\nseed = 9\nrandom_phases = true\n[amplitudes]\nD1 = { dist = \"uniform\", low = 0, high = 5 }\n[gains]\nshared = { dist = \"uniform\", low = 0.05, high = 0.95 }",
        )
        .unwrap();
        let sc = s.scenario().unwrap();
        let a = s.instance(&sc, 37);
        let mut other = s.clone();
        other.instances = 5;
        other.chunk = 3;
        assert_eq!(other.instance(&sc, 37), a);
        assert_ne!(s.instance(&sc, 38), a);
        assert!(a.gains.iter().all(|&k| k > 0.05 && k < 0.95));
    }

    #[test]
    fn grids_form_a_cartesian_product() {
        let s = spec(
            "instances = 6\n[amplitudes]\nA = { dist = \"grid\", low = 0, high = 4, points = 3 }\nA0 = { dist = \"grid\", low = 0, high = 5, points = 2 }",
        )
        .unwrap();
        let sc = s.scenario().unwrap();
        let pts: Vec<(f64, f64)> = (0..6)
            .map(|b| {
                let i = s.instance(&sc, b);
                (i.amplitudes.A, i.amplitudes.A0)
            })
            .collect();
        assert_eq!(
            pts,
            vec![
                (0.0, 0.0),
                (2.0, 0.0),
                (4.0, 0.0),
                (0.0, 5.0),
                (2.0, 5.0),
                (4.0, 5.0)
            ]
        );
    }
}
