//! `LaneCheck::observe` timed at the paper's size (`crate::probes::lane_check_observe`, for
//! `benches/stages.rs`).

use super::fixtures::{check_of, decaying, some_initial};
use super::*;
use crate::theory::SigmaGrid;

/// The kernel's instruction set (`backend::cpu`'s AVX2 path).
#[target_feature(enable = "avx2")]
fn observe_avx2<const L: usize>(
    lc: &mut LaneCheck<L>,
    spec: &CheckSpec,
    obs: &LaneObservation,
    inp: &LaneMeasures,
) {
    lc.observe(spec, 0.0, obs, |m: &mut LaneMeasures| m.clone_from(inp), 0);
}

/// ns per lane and step of `LaneCheck::observe`: 64 lanes, N = 5, 64 sigmas, 20 000 steps of
/// observations decaying faster than the bounds, so that after the first steps no worst
/// ratio moves, as in a run (`bench` at the paper's size: 0.2 % of the comparisons move one).
pub(crate) fn observe_ns() -> crate::error::Result<f64> {
    if !std::arch::is_x86_feature_detected!("avx2") {
        return Err(crate::error::Error::Input(
            "the lane check probe runs the kernel's AVX2 path; this processor has no AVX2".into(),
        ));
    }
    const L: usize = 64;
    let n = 5;
    let sigma = SigmaGrid::even(2.0, 64)?;
    let spec = CheckSpec::new(sigma, None)?;
    let checks: Vec<Option<TheoremCheck>> = (0..L)
        .map(|lane| {
            let gains: Vec<f64> = (0..n)
                .map(|i| 0.1 + 0.15 * i as f64 + 0.001 * lane as f64)
                .collect();
            Some(check_of(&gains, 64))
        })
        .collect();
    let checks: Vec<Option<&TheoremCheck>> = checks.iter().map(Option::as_ref).collect();
    let mut lc = LaneCheck::<L>::new(n, 0.01, 1.0, &spec, &checks);
    for lane in 0..L {
        lc.set_initial(lane, &some_initial(n));
    }
    let mut inp = LaneMeasures::zeros(n, L);
    inp.f.fill(2.0);
    inp.q.fill(1.0);
    inp.r.fill(1.0);
    inp.f_max.fill(2.0);
    inp.d0_max.fill(3.0);
    inp.d1_max.fill(3.0);
    inp.f_spread.fill(1.0);
    inp.d0_spread.fill(1.0);
    inp.d1_spread.fill(1.0);
    let (mut obs_v, mut sync) = (vec![0.0; n * L], vec![0.0; L]);
    let steps = 20000;
    let start = std::time::Instant::now();
    for step in 0..steps {
        let obs = decaying(1e-4 * step as f64, &mut obs_v, &mut sync);
        // SAFETY: this runs only where the processor has AVX2 (checked above)
        unsafe { observe_avx2(&mut lc, &spec, &obs, &inp) };
    }
    Ok(start.elapsed().as_secs_f64() * 1e9 / (steps * L) as f64)
}
