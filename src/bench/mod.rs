//! Throughput measurements: one batch timed (best of repetitions after a warm-up), and the
//! scaling study of `pdesync bench --scaling`: node-updates/s against the batch size B, the grid
//! M, the number of agents N and the horizon, with the theorem check on and off, in f32 and f64.
//!
//! Each point does about the same work (`ScalingSpec::work` node-updates), so small batches run
//! long horizons and large ones short, but never fewer than `ScalingSpec::min_steps` steps: the
//! t = 0 observation pass and the per-instance set-up (theorem constants, check state, metrics)
//! cost about one step each, so a horizon of a few steps would measure start-up, not the engine
//! (the `steps` axis shows that cost).

use crate::backend::Engine;
use crate::batch::{Batch, Precision};
use crate::discretisation::Grid;
use crate::error::{Error, Result};
use crate::model::{Amplitudes, Instance, PhaseShifts, Scenario};
use serde::Serialize;

/// How `pdesync bench` varies its batch's instances, so that a throughput cannot come from
/// instances happening to share their signals: a uniform phase in [0, 2π) per signal family
/// and instance (as a sweep's `random_phases`), and each amplitude uniform in [0, its value]
/// per instance. Draws are counter-based (`crate::rng::uniform`, keyed by `seed`, instance b
/// of the batch as the counter), so a batch is the same on every run and machine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Variation {
    pub random_phases: bool,
    pub random_amplitudes: bool,
    pub seed: u64,
}

/// The draws' streams (their own: apart from the noise's counters and a sweep's).
const STREAM_VARIED_PHASE: u32 = 0xBE00_0000; // + family 0..5
const STREAM_VARIED_AMPLITUDE: u32 = 0xBE01_0000; // + family 0..5

impl Variation {
    /// Varies `instances` in place (families r, q, f, d0, d1 in the amplitudes' order D0, D1,
    /// A, A0, A1). Amplitudes stay in [0, their value], so a valid batch stays valid.
    pub fn apply(&self, instances: &mut [Instance]) {
        use std::f64::consts::TAU;
        for (b, inst) in instances.iter_mut().enumerate() {
            let u = |stream: u32| crate::rng::uniform(self.seed, b as u64, stream, 0);
            if self.random_phases {
                let ph = |f: u32| TAU * u(STREAM_VARIED_PHASE + f);
                inst.phases = PhaseShifts {
                    r: ph(0),
                    q: ph(1),
                    f: ph(2),
                    d0: ph(3),
                    d1: ph(4),
                };
            }
            if self.random_amplitudes {
                let a = &mut inst.amplitudes;
                for (f, x) in [&mut a.D0, &mut a.D1, &mut a.A, &mut a.A0, &mut a.A1]
                    .into_iter()
                    .enumerate()
                {
                    *x *= u(STREAM_VARIED_AMPLITUDE + f as u32);
                }
            }
        }
    }
}

/// The best of `repeat` timed runs of `batch`, after one untimed run of `warm`.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    pub wall_s: f64,
    pub wall_s_all: Vec<f64>,
    pub node_updates: f64,
    pub node_updates_per_s: f64,
    pub instance_steps_per_s: f64,
    pub threads: usize,
    pub isa: &'static str,
    pub lanes: usize,
    pub backend: &'static str,
}

pub fn measure(
    engine: &Engine,
    batch: &Batch,
    warm: Option<&Batch>,
    precision: Precision,
    repeat: usize,
) -> Result<Measurement> {
    if repeat == 0 {
        return Err(Error::input("--repeat must be at least 1"));
    }
    if let Some(w) = warm {
        engine.simulate(w, precision, None)?;
    }
    let mut walls = Vec::with_capacity(repeat);
    let mut last = None;
    for _ in 0..repeat {
        let res = engine.simulate(batch, precision, None)?;
        walls.push(res.wall_s);
        last = Some(res);
    }
    let last = last.expect("repeat >= 1");
    let wall = walls.iter().copied().fold(f64::INFINITY, f64::min);
    let steps = batch.grid.steps as f64;
    let node_updates = batch.node_updates_per_step() as f64 * steps;
    Ok(Measurement {
        wall_s: wall,
        wall_s_all: walls,
        node_updates,
        node_updates_per_s: node_updates / wall,
        instance_steps_per_s: batch.instances.len() as f64 * steps / wall,
        threads: last.threads,
        isa: last.isa,
        lanes: last.lanes,
        backend: last.backend,
    })
}

/// The study: a base point and the values of each axis.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingSpec {
    pub batch: usize,
    pub grid: usize,
    pub agents: usize,
    pub steps: usize,
    pub dt: f64,
    /// Node-updates per point (sets the horizon of each point).
    pub work: f64,
    /// The shortest horizon of a point on the B, M and N axes.
    pub min_steps: usize,
    pub repeat: usize,
    pub amplitudes: Amplitudes,
    pub batches: Vec<usize>,
    pub grids: Vec<usize>,
    pub agent_counts: Vec<usize>,
    pub step_counts: Vec<usize>,
    pub precisions: Vec<Precision>,
}

impl Default for ScalingSpec {
    /// B = 4096, M = 100, N = 5 at the centre; B from 16 to 65 536, M from 25 to 800, N from 2
    /// to 1000, horizons of 25 to 800 steps; 2·10⁸ node-updates per point, at least 100 steps;
    /// A = 2, A0 = A1 = 3 (issue 14's setting).
    fn default() -> Self {
        ScalingSpec {
            batch: 4096,
            grid: 100,
            agents: 5,
            steps: 0,
            dt: 1e-3,
            work: 2e8,
            min_steps: 100,
            repeat: 2,
            amplitudes: Amplitudes {
                D0: 1.0,
                D1: 1.0,
                A: 2.0,
                A0: 3.0,
                A1: 3.0,
            },
            batches: vec![16, 64, 256, 1024, 4096, 16384, 65536],
            grids: vec![25, 50, 100, 200, 400, 800],
            agent_counts: vec![2, 5, 10, 20, 50, 100, 200, 500, 1000],
            step_counts: vec![25, 50, 100, 200, 400, 800],
            precisions: vec![Precision::F32, Precision::F64],
        }
    }
}

/// One measured point.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingPoint {
    /// Which axis this point varies: "B", "M", "N" or "steps".
    pub axis: &'static str,
    pub value: usize,
    pub precision: &'static str,
    pub theorems: bool,
    pub batch: usize,
    pub grid: usize,
    pub agents: usize,
    pub steps: usize,
    pub node_updates_per_s: f64,
    pub wall_s: f64,
}

/// The points of a `scaling.json` that `bench --scaling --out` wrote (for `pdesync plot`).
pub fn read_scaling(path: &std::path::Path) -> Result<Vec<ScalingPoint>> {
    let bad = |what: &str| Error::input(format!("{}: {what}", path.display()));
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(&format!("not JSON ({e})")))?;
    let points = doc["points"]
        .as_array()
        .ok_or_else(|| bad("no 'points' array"))?;
    let one_of = |v: &serde_json::Value, names: &[&'static str], key: &str| {
        names
            .iter()
            .copied()
            .find(|n| v.as_str() == Some(*n))
            .ok_or_else(|| bad(&format!("'{key}' must be one of {names:?}, got {v}")))
    };
    points
        .iter()
        .map(|p| {
            let int = |key: &str| {
                p[key]
                    .as_u64()
                    .map(|x| x as usize)
                    .ok_or_else(|| bad(&format!("'{key}' is not a whole number in {p}")))
            };
            let num = |key: &str| {
                p[key]
                    .as_f64()
                    .ok_or_else(|| bad(&format!("'{key}' is not a number in {p}")))
            };
            Ok(ScalingPoint {
                axis: one_of(&p["axis"], &["B", "M", "N", "steps"], "axis")?,
                value: int("value")?,
                precision: one_of(&p["precision"], &["f32", "f64"], "precision")?,
                theorems: p["theorems"]
                    .as_bool()
                    .ok_or_else(|| bad(&format!("'theorems' is not true/false in {p}")))?,
                batch: int("batch")?,
                grid: int("grid")?,
                agents: int("agents")?,
                steps: int("steps")?,
                node_updates_per_s: num("node_updates_per_s")?,
                wall_s: num("wall_s")?,
            })
        })
        .collect()
}

/// Runs the study on the CPU; `on_point` sees each point as it is measured.
pub fn scaling(
    spec: &ScalingSpec,
    engine: &Engine,
    on_point: &dyn Fn(&ScalingPoint),
) -> Result<Vec<ScalingPoint>> {
    let mut points = Vec::new();
    let mut plan: Vec<(&'static str, usize, usize, usize, usize, Option<usize>)> = Vec::new();
    for &b in &spec.batches {
        plan.push(("B", b, b, spec.grid, spec.agents, None));
    }
    for &m in &spec.grids {
        plan.push(("M", m, spec.batch, m, spec.agents, None));
    }
    for &n in &spec.agent_counts {
        // the same work per step: fewer instances for more agents (whole chunks of 16)
        let b = (spec.batch * spec.agents / n).div_ceil(16).max(1) * 16;
        plan.push(("N", n, b, spec.grid, n, None));
    }
    for &s in &spec.step_counts {
        plan.push(("steps", s, spec.batch, spec.grid, spec.agents, Some(s)));
    }
    for &(axis, value, b, m, n, fixed_steps) in &plan {
        let per_step = b as f64 * (3 * n + 1) as f64 * m as f64;
        let steps = fixed_steps.unwrap_or_else(|| {
            ((spec.work / per_step).round() as usize).clamp(spec.min_steps, 20_000)
        });
        for &precision in &spec.precisions {
            for theorems in [true, false] {
                let batch = scaling_batch(spec, b, m, n, steps, theorems)?;
                let warm = scaling_batch(spec, (b / 10).max(1), m, n, steps.min(50), theorems)?;
                let r = measure(engine, &batch, Some(&warm), precision, spec.repeat)?;
                let p = ScalingPoint {
                    axis,
                    value,
                    precision: precision.name(),
                    theorems,
                    batch: b,
                    grid: m,
                    agents: n,
                    steps,
                    node_updates_per_s: r.node_updates_per_s,
                    wall_s: r.wall_s,
                };
                on_point(&p);
                points.push(p);
            }
        }
    }
    Ok(points)
}

fn scaling_batch(
    spec: &ScalingSpec,
    b: usize,
    m: usize,
    n: usize,
    steps: usize,
    theorems: bool,
) -> Result<Batch> {
    let sc = Scenario::paper(n)?;
    let inst = Instance {
        gains: sc.gains.clone(),
        amplitudes: spec.amplitudes,
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    let grid = Grid::new(m, spec.dt, steps as f64 * spec.dt)?;
    let mut batch = Batch::new(sc, grid, vec![inst; b])?;
    if !theorems {
        batch.theorems = None;
    }
    Ok(batch)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Phases uniform in [0, 2π) and amplitudes in [0, their value], different per instance
    /// and family, the same on every call; nothing changes when neither is asked for, and a
    /// varied batch stays valid (it builds and runs).
    #[test]
    fn variation_draws_per_instance_and_family_within_the_ranges() {
        use std::f64::consts::TAU;
        let sc = Scenario::paper(3).unwrap();
        let base = Instance {
            gains: sc.gains.clone(),
            amplitudes: Amplitudes {
                D0: 1.0,
                D1: 2.0,
                A: 3.0,
                A0: 4.0,
                A1: 5.0,
            },
            phases: PhaseShifts::default(),
            noise: Default::default(),
            inputs_scale: 1.0,
        };
        let alike = vec![base.clone(); 200];
        let vary = |phases, amplitudes, seed| {
            let mut v = alike.clone();
            Variation {
                random_phases: phases,
                random_amplitudes: amplitudes,
                seed,
            }
            .apply(&mut v);
            v
        };
        assert_eq!(vary(false, false, 1), alike);
        let v = vary(true, true, 1);
        assert_eq!(v, vary(true, true, 1), "deterministic");
        assert_ne!(v, vary(true, true, 2), "the seed matters");
        let amps = |i: &Instance| {
            let a = i.amplitudes;
            [a.D0, a.D1, a.A, a.A0, a.A1]
        };
        let phases = |i: &Instance| {
            let p = i.phases;
            [p.r, p.q, p.f, p.d0, p.d1]
        };
        for i in &v {
            for (x, top) in amps(i).into_iter().zip(amps(&base)) {
                assert!((0.0..=top).contains(&x), "{x} of {top}");
            }
            assert!(
                phases(i).iter().all(|p| (0.0..TAU).contains(p)),
                "{:?}",
                i.phases
            );
            let p = phases(i);
            for a in 0..5 {
                assert!((a + 1..5).all(|b| p[a] != p[b]), "families alike: {p:?}");
            }
            assert_eq!(i.gains, base.gains);
        }
        assert!(
            v.windows(2)
                .all(|w| w[0].phases != w[1].phases && w[0].amplitudes != w[1].amplitudes)
        );
        // spread over the ranges: every family's mean near the middle (200 draws: the
        // standard error of a uniform mean is 0.29/sqrt(200) = 0.02 of the range)
        for f in 0..5 {
            let mean_a = v.iter().map(|i| amps(i)[f] / amps(&base)[f]).sum::<f64>() / 200.0;
            let mean_p = v.iter().map(|i| phases(i)[f] / TAU).sum::<f64>() / 200.0;
            assert!(
                (mean_a - 0.5).abs() < 0.1 && (mean_p - 0.5).abs() < 0.1,
                "{f}"
            );
        }
        // only what is asked for changes
        assert!(
            vary(true, false, 1)
                .iter()
                .all(|i| i.amplitudes == base.amplitudes)
        );
        assert!(vary(false, true, 1).iter().all(|i| i.phases == base.phases));
        let grid = Grid::new(10, 1e-3, 0.003).unwrap();
        let batch = Batch::new(sc, grid, v).unwrap();
        let r = Engine::Cpu.simulate(&batch, Precision::F64, None).unwrap();
        assert_eq!(r.metrics.len(), 200);
        assert!(r.metrics.windows(2).any(|w| w[0].sup.j != w[1].sup.j));
    }

    #[test]
    fn a_small_study_measures_every_axis_point_in_both_settings() {
        let spec = ScalingSpec {
            work: 1e5,
            min_steps: 3,
            repeat: 1,
            batches: vec![16, 32],
            grids: vec![8],
            agent_counts: vec![2, 3],
            step_counts: vec![4],
            precisions: vec![Precision::F64],
            grid: 8,
            batch: 32,
            ..ScalingSpec::default()
        };
        let seen = std::sync::Mutex::new(0);
        let points = scaling(&spec, &Engine::Cpu, &|_| *seen.lock().unwrap() += 1).unwrap();
        // (2 + 1 + 2 + 1) axis points, check on and off
        assert_eq!(points.len(), 12);
        assert_eq!(*seen.lock().unwrap(), 12);
        for p in &points {
            assert!(p.node_updates_per_s > 0.0 && p.wall_s > 0.0, "{p:?}");
            assert!(p.steps >= 3);
        }
        // the N axis keeps the work per step: B N stays near the centre's B N, in whole chunks
        let n3 = points
            .iter()
            .find(|p| p.axis == "N" && p.value == 3)
            .unwrap();
        assert_eq!((n3.agents, n3.batch % 16), (3, 0));
        assert_eq!(points.iter().find(|p| p.axis == "steps").unwrap().steps, 4);
        let dir = std::env::temp_dir().join(format!("pdesync-scaling-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let [png, svg] =
            crate::reports::plots::write_scaling_plot(&dir.join("s"), &points).unwrap();
        assert!(png.exists() && svg.exists());
        // what `bench --scaling --out` writes, `pdesync plot` reads back
        let json = dir.join("scaling.json");
        crate::reports::write_json(&json, &serde_json::json!({ "points": &points })).unwrap();
        let back = read_scaling(&json).unwrap();
        assert_eq!(format!("{back:?}"), format!("{points:?}"));
        std::fs::write(&json, r#"{"points": [{"axis": "Q"}]}"#).unwrap();
        let err = read_scaling(&json).unwrap_err().to_string();
        assert!(err.contains("'axis' must be one of"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
