//! `pdesync bench`: throughput of the batch engine, as instance-steps/s and node-updates/s
//! (one node-update advances one grid value of one field by one step: B (3N+1) M per step).

use super::{BackendArgs, SystemArgs};
use crate::backend::Precision;
use crate::error::{Error, Result};
use clap::Args;
use serde_json::json;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub system: SystemArgs,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Number of instances B.
    #[arg(long, default_value_t = 4096)]
    pub batch: usize,
    /// Simulated time per repetition.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub t_end: f64,
    /// Floating-point precision.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Timed repetitions (after one untimed warm-up on a tenth of the batch); the best counts.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// A uniform phase in [0, 2π) per signal family and instance (as a sweep's
    /// `random_phases`), drawn from --seed.
    #[arg(long)]
    pub random_phases: bool,
    /// Each amplitude (--D0 --D1 --A --A0 --A1) uniform in [0, its value] per instance, drawn
    /// from --seed.
    #[arg(long)]
    pub random_amplitudes: bool,
    /// The scaling study instead of one batch: node-updates/s against B (16 .. 65 536),
    /// M (25 .. 800), N (2 .. 1000) and the horizon, check on and off, f32 and f64 (CPU), with
    /// the amplitude flags given (default D0 = D1 = 1; issue 14 uses --A 2 --A0 3 --A1 3).
    #[arg(long)]
    pub scaling: bool,
    /// With --scaling: also write scaling.csv, scaling.json and scaling.png/.svg here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<std::path::PathBuf>,
    /// With --out: write there even when it holds another command's output or files pdesync
    /// did not write (never into a sweep's directory).
    #[arg(long)]
    pub force: bool,
}

/// The processor's name, for the record.
fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

pub fn bench(a: &BenchArgs) -> Result<()> {
    if a.repeat == 0 {
        return Err(Error::input("--repeat must be at least 1"));
    }
    let variation = crate::bench::Variation {
        random_phases: a.random_phases,
        random_amplitudes: a.random_amplitudes,
        seed: a.system.seed,
    };
    if a.scaling && (a.random_phases || a.random_amplitudes) {
        return Err(Error::input(
            "--random-phases and --random-amplitudes vary one batch; the scaling study keeps its instances alike",
        ));
    }
    if a.scaling {
        return scaling(a);
    }
    let varied = |copies: usize| -> Result<crate::batch::Batch> {
        let mut batch = a.system.batch(a.t_end, None, copies)?;
        variation.apply(&mut batch.instances);
        Ok(batch)
    };
    let batch = varied(a.batch)?;
    let warm = varied((a.batch / 10).max(1))?;
    // on the pool of `--threads` (a flag of every command), else rayon's global one
    let engine = a.backend.engine(a.precision, a.json)?;
    let backend = engine.name();
    let m = crate::bench::measure(&engine, &batch, Some(&warm), a.precision, a.repeat)?;
    let (wall, walls) = (m.wall_s, m.wall_s_all.clone());
    let last = m;
    let steps = batch.grid.steps as f64;
    let node_updates = batch.node_updates_per_step() as f64 * steps;
    let instance_steps = batch.instances.len() as f64 * steps;
    let (m1, n) = (batch.grid.m as f64 + 1.0, batch.n_agents() as f64);
    let word = match a.precision {
        Precision::F32 => 4.0,
        Precision::F64 => 8.0,
    };
    // Memory traffic per instance-step. The scheme must at least read and write every state
    // value once: (M+1)(3N+1) values. The GPU kernel moves more: forward and backward sweeps
    // read and write every field (u_ref, u_i, w_i, qh_i), the combination pass reads the 2N+1
    // Dirichlet-Robin fields and qh_i and writes u_i: (M+1)(5(2N+1) + N + 5N) values.
    let min_bytes = word * 2.0 * m1 * (3.0 * n + 1.0) * instance_steps;
    let kernel_bytes = word * m1 * (5.0 * (2.0 * n + 1.0) + 6.0 * n) * instance_steps;
    // On the GPU: the kernel's own rate from the difference of two horizons (T and 2T: the
    // per-run costs, buffer set-up, uploads, read-backs and host decoding, cancel), the host's
    // share of a run, and the one shader compile (cached on the device after the warm-up).
    let gpu_keys = match engine.shader_compiles() {
        None => json!(null),
        Some((compiles, compile_s)) => {
            let long = a.system.batch(2.0 * a.t_end, None, a.batch)?;
            let m2 = crate::bench::measure(&engine, &long, None, a.precision, a.repeat)?;
            let extra = m2.node_updates - node_updates;
            let two_horizons = extra / (m2.wall_s - wall).max(1e-12);
            let run = engine.gpu_kernel_run();
            let kernel_name = run.as_ref().map_or("global", |r| r.kernel);
            // the device's own clock where the adapter has timestamp queries (every dispatch of
            // the longer run, the initial one included), else the difference of the two horizons
            let timed = run.as_ref().and_then(|r| r.kernel_s).filter(|&s| s > 0.0);
            let (kernel_rate, timing) = match timed {
                Some(s) => (m2.node_updates / s, "timestamps"),
                None => (two_horizons, "two_horizons"),
            };
            json!({
                "kernel_node_updates_per_s": kernel_rate,
                "kernel_timing": timing,
                "kernel_node_updates_per_s_two_horizons": two_horizons,
                "kernel_s": node_updates / kernel_rate,
                "host_s": (wall - node_updates / kernel_rate).max(0.0),
                "compile_s": compile_s,
                "shader_compiles": compiles,
                "two_horizons_wall_s": [wall, m2.wall_s],
                // global traffic of the per-instance buffers per node-update, as the variant
                // moves it (`gpu::kernel::dispatch_bytes`, at the longer horizon's dispatches)
                "bytes_per_node_update": run.as_ref().map(|r| r.bytes_per_node_update),
                "gpu_kernel": kernel_name,
                "instances_per_workgroup": run.as_ref().map(|r| r.instances_per_workgroup),
                "steps_per_dispatch": run.as_ref().map(|r| r.steps_per_dispatch),
            })
        }
    };
    // the GPU's own count of what its variant moved
    let kernel_bytes = gpu_keys
        .get("bytes_per_node_update")
        .and_then(|b| b.as_f64())
        .map_or(kernel_bytes, |b| b * node_updates);
    let mut out = json!({
        "backend": backend,
        "adapter": engine.adapter(),
        "min_bytes_per_s": min_bytes / wall,
        "kernel_bytes_per_s": kernel_bytes / wall,
        "precision": a.precision.name(),
        "batch": batch.instances.len(),
        "agents": batch.n_agents(),
        "grid": batch.grid.m,
        "dt": batch.grid.dt,
        "steps": batch.grid.steps,
        "wall_s": wall,
        "wall_s_all": walls,
        "node_updates": node_updates,
        "node_updates_per_s": node_updates / wall,
        "instance_steps_per_s": instance_steps / wall,
        "threads": last.threads,
        "isa": last.isa,
        "lanes": last.lanes,
        "cpu": cpu_name(),
        "amplitudes": a.system.amplitudes(),
        "noise": batch.instances[0].noise,
        "noise_hold_steps": batch.noise.hold_steps,
        "random_phases": variation.random_phases,
        "random_amplitudes": variation.random_amplitudes,
        "seed": variation.seed,
        "pdesync_version": env!("CARGO_PKG_VERSION"),
    });
    if let Some(keys) = gpu_keys.as_object() {
        for (k, v) in keys {
            out[k] = v.clone();
        }
    }
    if a.json {
        println!("{out}");
    } else {
        match engine.adapter() {
            Some(ad) => println!(
                "pdesync bench: gpu {} on {} ({}, {}; chunks of {} instances)",
                a.precision.name(),
                ad.name,
                ad.backend,
                ad.device_type,
                last.lanes
            ),
            None => println!(
                "pdesync bench: {backend} {} on {} ({}, {} lanes, {} threads)",
                a.precision.name(),
                cpu_name(),
                last.isa,
                last.lanes,
                last.threads
            ),
        }
        println!(
            "  B = {}, N = {}, M = {}, {} steps: best of {} = {:.3} s",
            batch.instances.len(),
            batch.n_agents(),
            batch.grid.m,
            batch.grid.steps,
            a.repeat,
            wall
        );
        println!(
            "  {:.3e} node-updates/s, {:.3e} instance-steps/s",
            node_updates / wall,
            instance_steps / wall
        );
        println!(
            "  memory traffic: {:.1} GB/s as the kernel moves it, {:.1} GB/s of the scheme's minimum",
            kernel_bytes / wall / 1e9,
            min_bytes / wall / 1e9
        );
        if let Some(k) = gpu_keys.get("kernel_node_updates_per_s") {
            println!(
                "  kernel only ({}, {} variant): {:.3e} node-updates/s; host {:.3} s of a run; shader compile {:.3} s ({} compile)",
                gpu_keys["kernel_timing"]
                    .as_str()
                    .unwrap_or("?")
                    .replace('_', " "),
                gpu_keys["gpu_kernel"].as_str().unwrap_or("?"),
                k.as_f64().unwrap_or(f64::NAN),
                gpu_keys["host_s"].as_f64().unwrap_or(f64::NAN),
                gpu_keys["compile_s"].as_f64().unwrap_or(f64::NAN),
                gpu_keys["shader_compiles"]
            );
        }
    }
    Ok(())
}

/// `bench --scaling`: the study of [`crate::bench::scaling`], printed as it goes.
fn scaling(a: &BenchArgs) -> Result<()> {
    use crate::bench::{ScalingPoint, ScalingSpec};
    let spec = ScalingSpec {
        repeat: a.repeat,
        amplitudes: a.system.amplitudes(),
        ..ScalingSpec::default()
    };
    if let Some(dir) = &a.out {
        crate::reports::dir_kind::check_dir(dir, "bench --scaling", a.force)?;
        crate::reports::prepare_dir(dir)?;
        crate::reports::dir_kind::mark_dir(dir, "bench --scaling")?;
    }
    let engine = crate::backend::Engine::Cpu;
    let threads = rayon::current_num_threads();
    if !a.json {
        println!(
            "pdesync bench --scaling: cpu on {} ({} threads), {:.0e} node-updates per point, best of {}",
            cpu_name(),
            threads,
            spec.work,
            spec.repeat
        );
        println!(
            "  {:<6} {:>7} {:>5} {:>6} {:>7} {:>5} {:>6} {:>6} {:>14}",
            "axis", "value", "prec", "check", "B", "M", "N", "steps", "node-updates/s"
        );
    }
    let quiet = a.json;
    let show = |p: &ScalingPoint| {
        if !quiet {
            println!(
                "  {:<6} {:>7} {:>5} {:>6} {:>7} {:>5} {:>6} {:>6} {:>14.3e}",
                p.axis,
                p.value,
                p.precision,
                if p.theorems { "on" } else { "off" },
                p.batch,
                p.grid,
                p.agents,
                p.steps,
                p.node_updates_per_s
            );
        }
    };
    let points = crate::bench::scaling(&spec, &engine, &show)?;
    let out = json!({
        "cpu": cpu_name(),
        "threads": threads,
        "isa": crate::backend::cpu::isa(),
        "spec": spec,
        "points": points,
        "pdesync_version": env!("CARGO_PKG_VERSION"),
    });
    if a.json {
        println!("{out}");
    }
    if let Some(dir) = &a.out {
        crate::reports::write_json(&dir.join("scaling.json"), &out)?;
        let mut w = csv::Writer::from_writer(Vec::new());
        let enc = |e: csv::Error| Error::input(format!("scaling.csv: {e}"));
        for p in &points {
            w.serialize(p).map_err(enc)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| Error::input(format!("scaling.csv: {e}")))?;
        crate::reports::write_atomic(&dir.join("scaling.csv"), &bytes)?;
        crate::reports::plots::write_scaling_plot(&dir.join("scaling"), &points)?;
        if !a.json {
            println!(
                "  wrote {}/{{scaling.csv, scaling.json, scaling.png, scaling.svg}}",
                dir.display()
            );
        }
    }
    Ok(())
}
