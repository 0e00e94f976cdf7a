//! Batches of closed-loop instances: what to simulate, and what comes back — the type every
//! backend consumes, below the backends.
//!
//! A batch shares (scenario shape, N, alpha, lambda, l, M, dt, T); each instance has its own
//! gains, amplitudes and phase shifts. Memory is O(B N M) for the running states of the chunks
//! in flight plus O(B N) for the metrics: no trajectory is stored beyond the requested traces.

pub mod cancel;
pub mod memory;

pub use cancel::Cancel;

use crate::discretisation::{Grid, steps_in};
use crate::error::{Error, Result};
use crate::metrics::{InstanceMetrics, Trace};
use crate::model::{GainRange, Instance, Scenario};
use crate::signals::noise::NoiseSpec;
use crate::signals::table::{InputTable, StepInputs};
use crate::theory::SigmaGrid;
use crate::theory::check::CheckSpec;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Floating-point precision of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// Which instances to trace, and how often.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TraceSpec {
    /// Global indices of the traced instances.
    pub instances: Vec<usize>,
    /// Record every `every` steps (and at t = 0); 0 = no trace.
    pub every: usize,
    /// Also record the profiles of every field (for surfaces u(x,t)).
    pub fields: bool,
}

#[derive(Clone, Debug)]
pub struct Batch {
    pub scenario: Scenario,
    pub grid: Grid,
    pub instances: Vec<Instance>,
    /// First step counted in the settled sups (t >= t_settle).
    pub settle_step: usize,
    pub trace: TraceSpec,
    /// The on-the-fly check of Theorems 1-4 (on by default, with the default sigma grid).
    pub theorems: Option<CheckSpec>,
    /// Key and hold time of the bounded random disturbance term (its amplitudes are per
    /// instance, zero by default).
    pub noise: NoiseSpec,
    /// Global id of instance 0: instance b draws its noise as instance `first_id + b`, so a
    /// sweep's chunks draw what one batch of all instances would.
    pub first_id: u64,
    /// Tabulated inputs added to every instance's signals (the same for all instances), resolved
    /// on the batch's grid; see [`crate::signals::table`].
    pub inputs: Option<Arc<StepInputs>>,
    /// Set from another thread to stop the run early with [`Error::Interrupted`].
    pub cancel: Option<Cancel>,
}

/// What [`Batch::with_options`] takes beyond the scenario, grid and instances.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BatchOptions {
    /// Start of the settled window [t_settle, T] (default T/2); must lie in [0, T), rounded up
    /// to the next step.
    pub t_settle: Option<f64>,
    /// Which gains the instances may have (default: the theorems' range (0, l)).
    pub gains: GainRange,
}

impl Batch {
    /// Validates everything and builds the batch, with the default [`BatchOptions`] (settled
    /// window from T/2, gains in (0, l)).
    pub fn new(scenario: Scenario, grid: Grid, instances: Vec<Instance>) -> Result<Batch> {
        Batch::with_options(scenario, grid, instances, BatchOptions::default())
    }

    /// Validates everything and builds the batch.
    pub fn with_options(
        scenario: Scenario,
        grid: Grid,
        instances: Vec<Instance>,
        options: BatchOptions,
    ) -> Result<Batch> {
        scenario.validate()?;
        if instances.is_empty() {
            return Err(Error::input("a batch needs at least one instance"));
        }
        for (b, inst) in instances.iter().enumerate() {
            inst.validate(&scenario.system, options.gains)
                .map_err(|e| match instances.len() {
                    1 => e,
                    _ => e.in_context(format_args!("instance {b}")),
                })?;
        }
        let t_end = grid.t_end();
        let t_settle = options.t_settle.unwrap_or(t_end / 2.0);
        if !t_settle.is_finite() || t_settle < 0.0 || t_settle >= t_end {
            return Err(Error::invalid(
                "t-settle",
                format!("t-settle = {t_settle} must lie in [0, t-end) = [0, {t_end})"),
            ));
        }
        let settle_step = (t_settle / grid.dt - 1e-9).ceil().max(0.0) as usize;
        let sigma = SigmaGrid::even(scenario.system.lambda, SigmaGrid::DEFAULT_POINTS)?;
        Ok(Batch {
            scenario,
            grid,
            instances,
            settle_step,
            trace: TraceSpec::default(),
            theorems: Some(CheckSpec::new(sigma, None)?),
            noise: NoiseSpec::default(),
            first_id: 0,
            inputs: None,
            cancel: None,
        })
    }

    /// The first step the theorem check applies, t0 = step dt (>= 1): the spec's `start_step`,
    /// else [`CheckSpec::default_start_step`]; `None` without the check. Both backends start
    /// their checks here.
    pub fn check_start_step(&self) -> Option<usize> {
        self.theorems.as_ref().map(|s| {
            s.start_step
                .unwrap_or_else(|| {
                    CheckSpec::default_start_step(
                        self.grid.h(),
                        self.scenario.system.alpha,
                        self.grid.dt,
                    )
                })
                .max(1)
        })
    }

    /// Draws the noise with key `seed`, each value held for `hold` time units (a whole number
    /// of steps); instance b is instance `first_id + b` of the generator.
    pub fn with_noise(mut self, seed: u64, hold: f64, first_id: u64) -> Result<Batch> {
        crate::model::positive("noise hold", hold)?;
        let hold_steps = steps_in("noise hold", hold, self.grid.dt)?;
        self.noise = NoiseSpec {
            seed,
            hold_steps: hold_steps as u32,
        };
        if first_id.checked_add(self.instances.len() as u64).is_none() {
            return Err(Error::invalid(
                "first_id",
                format!("instance id {first_id} is too large"),
            ));
        }
        self.first_id = first_id;
        Ok(self)
    }

    /// Adds tabulated inputs to every instance's d0, d1 and f (checked against N, M and the
    /// number of steps). f per node (`f_i_j` columns) runs on the CPU backend only.
    pub fn with_inputs(mut self, table: &InputTable) -> Result<Batch> {
        let resolved =
            table.resolve(self.n_agents(), self.grid.m, self.grid.steps, self.grid.dt)?;
        self.inputs = Some(Arc::new(resolved));
        Ok(self)
    }

    /// Why only the CPU backend takes this batch, if it does ([`StepInputs::cpu_only`]):
    /// [`Engine::select_for`](crate::Engine::select_for) routes `auto` to the CPU by it, and
    /// the GPU backend refuses such a batch with this text.
    pub fn cpu_only(&self) -> Option<String> {
        self.inputs.as_deref().and_then(StepInputs::cpu_only)
    }

    /// Stops the run with [`Error::Interrupted`] once `cancel` is set (polled, see [`Cancel`]).
    pub fn with_cancel(mut self, cancel: Cancel) -> Batch {
        self.cancel = Some(cancel);
        self
    }

    /// Traces the given instances every `sample_every` time units (a whole number of steps).
    pub fn with_trace(
        mut self,
        instances: Vec<usize>,
        sample_every: f64,
        fields: bool,
    ) -> Result<Batch> {
        crate::model::positive("sample-every", sample_every)?;
        let every = steps_in("sample-every", sample_every, self.grid.dt)?;
        if let Some(&bad) = instances.iter().find(|&&i| i >= self.instances.len()) {
            return Err(Error::invalid(
                "trace",
                format!(
                    "traced instance {bad} does not exist (batch of {})",
                    self.instances.len()
                ),
            ));
        }
        self.trace = TraceSpec {
            instances,
            every,
            fields,
        };
        Ok(self)
    }

    pub fn n_agents(&self) -> usize {
        self.scenario.system.n_agents
    }

    /// What running this batch allocates: `lanes` instances per chunk, `in_flight` chunks at
    /// once (0 where the state lives on a device).
    pub fn footprint(
        &self,
        precision: Precision,
        lanes: usize,
        in_flight: usize,
    ) -> memory::Footprint {
        let waves = self.scenario.signals.f_waves();
        let tr = &self.trace;
        let samples = if tr.every == 0 {
            0
        } else {
            self.grid.steps / tr.every + 1
        };
        let tabulated = self.inputs.as_ref().map_or(0, |t| {
            [&t.d0, &t.d1, &t.f, &t.f_node]
                .iter()
                .map(|v| v.as_ref().map_or(0, |v| v.len()))
                .sum::<usize>()
                + t.row_of_step.len() / 2
        });
        memory::footprint(&memory::Shape {
            agents: self.n_agents(),
            grid: self.grid.m,
            instances: self.instances.len(),
            waves,
            value_bytes: match precision {
                Precision::F32 => 4,
                Precision::F64 => 8,
            },
            lanes,
            in_flight,
            theorems: self.theorems.is_some(),
            traced: tr.instances.len(),
            samples,
            profiles: tr.fields,
            tabulated,
        })
    }

    /// Node-updates per step: B (3N + 1) M, one grid value of one field advanced by one step.
    pub fn node_updates_per_step(&self) -> u64 {
        self.instances.len() as u64 * (3 * self.n_agents() as u64 + 1) * self.grid.m as u64
    }
}

/// The outcome of a batch.
#[derive(Clone, Debug)]
pub struct BatchResult {
    pub metrics: Vec<InstanceMetrics>,
    pub traces: Vec<Trace>,
    pub precision: Precision,
    /// Instances per SIMD chunk on the CPU.
    pub lanes: usize,
    /// Instruction set the CPU kernel ran with.
    pub isa: &'static str,
    pub threads: usize,
    pub wall_s: f64,
    /// "cpu" or "gpu".
    pub backend: &'static str,
    /// The GPU adapter's name (None on the CPU).
    pub adapter: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Amplitudes, PhaseShifts};

    fn paper_batch(m: usize, dt: f64) -> Batch {
        let sc = Scenario::paper(5).unwrap();
        let inst = Instance {
            gains: sc.gains.clone(),
            amplitudes: Amplitudes::default(),
            phases: PhaseShifts::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        };
        Batch::new(sc, Grid::new(m, dt, 10.0 * dt).unwrap(), vec![inst]).unwrap()
    }

    /// The check starts at t0 = max(2 dt, 25 h^2 / alpha) by default, at an explicit step
    /// (at least 1) when given, and nowhere without the check.
    #[test]
    fn the_check_starts_where_the_spec_or_the_default_says() {
        let mut b = paper_batch(100, 1e-3);
        let alpha = b.scenario.system.alpha;
        // 25 h^2 / alpha / dt steps, rounded up, at least 2
        let want = ((25.0 * 1e-4 / alpha / 1e-3 - 1e-9_f64).ceil() as usize).max(2);
        assert_eq!(b.check_start_step(), Some(want));
        // a time step far above 25 h^2 / alpha: 2 dt
        assert!(25.0 * 0.0625 / alpha < 10.0);
        assert_eq!(paper_batch(4, 10.0).check_start_step(), Some(2));
        b.theorems.as_mut().unwrap().start_step = Some(7);
        assert_eq!(b.check_start_step(), Some(7));
        b.theorems.as_mut().unwrap().start_step = Some(0);
        assert_eq!(b.check_start_step(), Some(1));
        b.theorems = None;
        assert_eq!(b.check_start_step(), None);
    }
}
