//! The bounded random disturbance term (beyond the paper): the paper's "unobservable
//! disturbances without any prior information", modelled as i.i.d. values uniform in [-a, a],
//! each held for `hold_steps` steps, added to d0_i, d1_i and (uniformly in x) to f_i.
//!
//! Values come from Philox4x32-10 ([`crate::rng`]) with key = seed and counter =
//! (instance id low word, high word, `STREAM | agent`, hold interval k): one call gives agent i's
//! three values of interval k, words 0, 1, 2 for d0, d1, f. The value at step s (time s dt)
//! belongs to interval k = s / hold_steps, so it is held on [k hold dt, (k + 1) hold dt).
//!
//! A word w becomes the unit variate e = (w >> 8) 2^-23 - 1 in [-1, 1): 24 random bits, exact
//! in f32 and f64, so the CPU and the GPU (`shaders/philox.wgsl`, same functions) draw the same
//! bits. The disturbance is a e, rounded once in the kernel's precision (a rounded to it first).

use crate::rng::{key_of, philox4x32_10};
use serde::{Deserialize, Serialize};

/// Third counter word of the noise draws, `STREAM | agent`: far from the sweep's parameter
/// streams (< 2^17), distinct for every agent below 2^24 (far more than any network here).
pub const STREAM: u32 = 0x4E00_0000;

/// How a batch draws its noise (the amplitudes are per instance, see
/// [`crate::model::NoiseAmplitudes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct NoiseSpec {
    /// The generator's key (a sweep's seed).
    pub seed: u64,
    /// Steps each value is held (>= 1).
    pub hold_steps: u32,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            seed: 0,
            hold_steps: 1,
        }
    }
}

impl NoiseSpec {
    /// The hold interval of step `step`.
    #[inline]
    pub fn interval(&self, step: usize) -> u32 {
        (step / self.hold_steps.max(1) as usize) as u32
    }

    /// The three raw words (d0, d1, f) of `agent` of instance `id` in hold interval `k`.
    #[inline]
    pub fn words(&self, id: u64, agent: usize, k: u32) -> [u32; 4] {
        philox4x32_10(
            [id as u32, (id >> 32) as u32, STREAM | agent as u32, k],
            key_of(self.seed),
        )
    }

    /// The unit variates (d0, d1, f) of `agent` of instance `id` at step `step`, in [-1, 1).
    #[inline]
    pub fn units(&self, id: u64, agent: usize, step: usize) -> [f64; 3] {
        let w = self.words(id, agent, self.interval(step));
        [unit_signed(w[0]), unit_signed(w[1]), unit_signed(w[2])]
    }
}

/// A word as a uniform variate in [-1, 1) on the 2^24 points j 2^-23 - 1 (exact in f32).
#[inline]
pub fn unit_signed(w: u32) -> f64 {
    (w >> 8) as f64 * (1.0 / (1u32 << 23) as f64) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_variates_are_exact_in_f32_and_cover_the_interval() {
        assert_eq!(unit_signed(0), -1.0);
        assert_eq!(unit_signed(u32::MAX), 1.0 - 1.0 / (1u32 << 23) as f64);
        assert_eq!(unit_signed(0x8000_0000), 0.0);
        for w in [1u32, 0x1234_5678, 0xdead_beef, 0x7fff_ffff, 0xffff_ff00] {
            let e = unit_signed(w);
            assert_eq!(e as f32 as f64, e, "{w:#x}");
        }
    }

    #[test]
    fn values_are_held_for_hold_steps_and_independent_across_streams() {
        let s = NoiseSpec {
            seed: 11,
            hold_steps: 4,
        };
        assert_eq!(s.units(3, 1, 0), s.units(3, 1, 3));
        assert_ne!(s.units(3, 1, 3), s.units(3, 1, 4));
        assert_ne!(s.units(3, 1, 0), s.units(3, 2, 0));
        assert_ne!(s.units(3, 1, 0), s.units(4, 1, 0));
        assert_ne!(s.units(3, 1, 0), NoiseSpec { seed: 12, ..s }.units(3, 1, 0));
        // ids above 2^32 use the high word
        assert_ne!(s.units(1 << 32, 0, 0), s.units(0, 0, 0));
    }

    #[test]
    fn draws_are_uniform_on_minus_one_one() {
        let s = NoiseSpec::default();
        let n = 30_000;
        let mut sums = [0.0; 3];
        let mut sq = [0.0; 3];
        for step in 0..n {
            let e = s.units(7, 2, step);
            for c in 0..3 {
                assert!((-1.0..1.0).contains(&e[c]));
                sums[c] += e[c];
                sq[c] += e[c] * e[c];
            }
        }
        for c in 0..3 {
            let mean = sums[c] / n as f64;
            let var = sq[c] / n as f64 - mean * mean;
            // mean 0 (up to the -2^-24 offset of the lattice) and variance 1/3, within 5
            // standard errors: sd(mean) = sqrt(1/(3n)), sd(e^2) = sqrt(4/45)
            assert!(
                mean.abs() < 5.0 * (1.0 / (3.0 * n as f64)).sqrt(),
                "{c}: {mean}"
            );
            assert!(
                (var - 1.0 / 3.0).abs() < 5.0 * (4.0 / 45.0 / n as f64).sqrt(),
                "{c}: {var}"
            );
        }
    }
}
