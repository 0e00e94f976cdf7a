//! The chunk driver: one chunk of up to L instances from its initial state to its results,
//! step by step, with the theorem check, traces, snapshots and cancellation.

use super::*;
use crate::model::GainRange;

/// Runs instances `first..first + count` (count <= L) over the whole horizon; `ISA`: the
/// instruction set the caller is compiled for and the processor has (`simd`).
#[inline(always)]
pub(crate) fn run_chunk<R: Real, const L: usize, const ISA: u8>(
    sh: &Shared<R>,
    batch: &Batch,
    first: usize,
    count: usize,
) -> Result<ChunkOutput> {
    debug_assert!(count >= 1 && count <= L);
    let n = sh.n;
    let steps = batch.grid.steps;
    let mut chunk = Chunk::<R, L>::new(sh, batch, first, count);
    let tr = &batch.trace;
    let traced: Vec<(usize, usize)> = tr
        .instances
        .iter()
        .filter(|&&b| b >= first && b < first + count && tr.every > 0)
        .map(|&b| b - first)
        .enumerate()
        .map(|(k, lane)| (lane, k))
        .collect();
    let mut traces: Vec<Trace> = traced
        .iter()
        .map(|&(lane, _)| Trace {
            instance: first + lane,
            ..Trace::default()
        })
        .collect();

    // the theorem check: its constants and Theorem 3's pairs per gain vector, shared by the
    // lanes with those gains (a lane with its predecessor's gains, bit for bit, uses its check:
    // most batches share one gain vector); the per-step state of every lane is `LaneCheck`'s
    let spec = batch.theorems.as_ref();
    let mut distinct: Vec<TheoremCheck> = Vec::new();
    let mut check_of: Vec<Option<usize>> = Vec::with_capacity(count);
    for lane in 0..count {
        let gains = &batch.instances[first + lane].gains;
        let same = lane > 0 && {
            let before = &batch.instances[first + lane - 1].gains;
            before.len() == gains.len()
                && before
                    .iter()
                    .zip(gains)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        };
        let check = if same {
            check_of[lane - 1]
        } else {
            spec.and_then(|spec| {
                let constants = Constants::new(gains, sh.l, GainRange::Unproven).ok()?;
                let data = BoundData {
                    lambda: sh.lambda,
                    l: sh.l,
                    constants,
                    initial: sh.initial_norms.clone(),
                };
                distinct.push(TheoremCheck::new(data, sh.h, spec.sigma.sigma.len()));
                Some(distinct.len() - 1)
            })
        };
        check_of.push(check);
    }
    let checks: Vec<Option<&TheoremCheck>> =
        check_of.iter().map(|k| k.map(|k| &distinct[k])).collect();
    let start_step = batch.check_start_step().unwrap_or(1);
    let mut measures = InputMeasures {
        f: vec![0.0; n],
        q: vec![0.0; n],
        ..Default::default()
    };
    // the per-step check runs across the chunk's lanes (`cpu::lane_check`, the same bits as
    // `TheoremCheck::observe`); the scalar checks keep the constants for the report
    let mut lane_check = spec
        .filter(|_| checks.iter().any(|c| c.is_some()))
        .map(|spec| LaneCheck::<L>::new(n, sh.h, sh.l, spec, &checks));

    for step in 0..=steps {
        let t = step as f64 * sh.t0_dt;
        if step % Cancel::POLL_STEPS == 0 {
            cancel::check(batch.cancel.as_ref())?;
        }
        if step == 0 {
            chunk.eval_signals(0.0, 0);
            chunk.f_max_on_grid();
            chunk.combine_and_observe::<ISA>(false);
        } else {
            chunk.step::<ISA>(t, step);
            if let Some(lane) = chunk.non_finite_lane() {
                return Err(Error::NonFinite {
                    instance: first + lane,
                    t,
                    step,
                });
            }
        }
        chunk.absorb(step >= batch.settle_step);
        // The theorems assume compatible initial data (eq. `CC`); the given data need not be,
        // and the scheme imposes the boundary values from the first step on. So each theorem
        // is applied to the trajectory from t0 = start_step dt (default max(2 dt, 25 h^2 / alpha),
        // docs/theorems.md), with the state at t0 as its initial data
        // (the system is autonomous: a bound from t0 holds for every t >= t0).
        if let (Some(spec), Some(lc)) = (spec, lane_check.as_mut())
            && step >= start_step
        {
            let t0 = start_step as f64 * sh.t0_dt;
            if step == start_step {
                // one vector of f64 per block: 512 bits on the AVX-512 path, 256 elsewhere
                let initial = if ISA == simd::AVX512 {
                    chunk.initial_norms_lanes::<8>()
                } else {
                    chunk.initial_norms_lanes::<4>()
                };
                for ((lane, check), initial) in checks.iter().enumerate().zip(initial) {
                    if check.is_some() {
                        lc.set_initial(lane, &initial);
                    }
                }
            }
            let o = &chunk.obs;
            let obs = LaneObservation {
                t,
                est: &o.est,
                track: &o.track,
                sync: &o.sync,
                closed_loop: &o.closed_loop,
            };
            // the traced lanes' bounds of this step, if it is traced (`LaneCheck::last`)
            let wanted = if !traced.is_empty() && step % tr.every == 0 {
                traced.iter().fold(0u64, |m, &(lane, _)| m | 1 << lane)
            } else {
                0
            };
            let inputs = SupsOf::<R, L>(&chunk.inputs);
            lc.observe(spec, t0, &obs, inputs, wanted);
        }
        if !traced.is_empty() && step % tr.every == 0 {
            for &(lane, k) in &traced {
                chunk.snapshot(lane, t);
                traces[k].samples.push(chunk.snap.clone());
                if let (Some(_), Some(lc)) = (&checks[lane], &lane_check) {
                    let active = step >= start_step;
                    traces[k].bounds.push(if active {
                        lc.last(lane)
                    } else {
                        crate::theory::check::Bounds::none(n)
                    });
                }
                if tr.fields {
                    let sample = chunk.field_sample(lane, t);
                    traces[k].fields.push(sample);
                }
            }
        }
    }
    let metrics = (0..count)
        .map(|lane| {
            chunk.snapshot(lane, steps as f64 * sh.t0_dt);
            let settled = chunk.settled.lane(lane, L);
            let theorems = checks[lane].map(|check| {
                let outcomes = lane_check
                    .as_ref()
                    .map_or_else(|| check.outcomes.clone(), |lc| lc.outcomes(lane));
                chunk.inputs.measures(lane, L, &mut measures);
                check.report(
                    outcomes,
                    spec.expect("a check exists only with a spec"),
                    &settled.est,
                    &settled.track,
                    settled.sync,
                    &settled.closed_loop,
                    &measures,
                )
            });
            InstanceMetrics {
                sup: chunk.sup.lane(lane, L),
                settled,
                inputs: chunk.inputs.lane(lane, L),
                last: chunk.snap.clone(),
                theorems,
            }
        })
        .collect();
    Ok(ChunkOutput { metrics, traces })
}
