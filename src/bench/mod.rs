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
    };
    let grid = Grid::new(m, spec.dt, steps as f64 * spec.dt)?;
    let mut batch = Batch::new(sc, grid, vec![inst; b], None, false)?;
    if !theorems {
        batch.theorems = None;
    }
    Ok(batch)
}

#[cfg(test)]
mod tests {
    use super::*;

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
