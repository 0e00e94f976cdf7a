//! Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC'11), the
//! counter-based generator of Random123: a draw is a pure function of (key, counter), so an
//! instance's parameters depend only on (seed, instance id, what is drawn) — never on batch
//! size, chunking, threads or shards. Floats are derived from the integers by exact
//! scaling, so every backend that reproduces the integers reproduces the floats bit for bit.

const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

#[inline]
fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = a as u64 * b as u64;
    ((p >> 32) as u32, p as u32)
}

/// Philox4x32 with 10 rounds.
pub fn philox4x32_10(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k[0] = k[0].wrapping_add(W0);
            k[1] = k[1].wrapping_add(W1);
        }
        let (hi0, lo0) = mulhilo(M0, c[0]);
        let (hi1, lo1) = mulhilo(M1, c[2]);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
    }
    c
}

/// The key for a 64-bit seed.
pub fn key_of(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// A uniform f64 in [0, 1) with 53 random bits from two words.
pub fn unit_f64(hi: u32, lo: u32) -> f64 {
    (((hi as u64) << 21) ^ ((lo as u64) >> 11)) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Draw `index` of stream `stream` for `instance`: a uniform f64 in [0, 1).
/// Counter layout: (instance low word, instance high word, stream, index).
pub fn uniform(seed: u64, instance: u64, stream: u32, index: u32) -> f64 {
    let w = philox4x32_10(
        [instance as u32, (instance >> 32) as u32, stream, index],
        key_of(seed),
    );
    unit_f64(w[0], w[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random123's tests/kat_vectors, the three philox4x32 10 lines (counter, key, expected).
    #[test]
    fn random123_known_answers() {
        let kat: [([u32; 4], [u32; 2], [u32; 4]); 3] = [
            (
                [0, 0, 0, 0],
                [0, 0],
                [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
            ),
            (
                [0xffffffff; 4],
                [0xffffffff; 2],
                [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
            ),
            (
                [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
                [0xa4093822, 0x299f31d0],
                [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
            ),
        ];
        for (ctr, key, want) in kat {
            assert_eq!(philox4x32_10(ctr, key), want);
        }
    }

    #[test]
    fn uniform_draws_are_in_range_and_well_spread() {
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|b| uniform(7, b, 3, 0)).collect();
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // mean 1/2 and variance 1/12 within 5 standard errors
        assert!((mean - 0.5).abs() < 5.0 * (1.0 / 12.0f64 / n as f64).sqrt());
        assert!((var - 1.0 / 12.0).abs() < 0.005);
        assert_ne!(uniform(7, 0, 3, 0), uniform(8, 0, 3, 0));
        assert_ne!(uniform(7, 0, 3, 0), uniform(7, 0, 4, 0));
        assert_eq!(
            unit_f64(u32::MAX, u32::MAX),
            1.0 - 1.0 / (1u64 << 53) as f64
        );
    }
}
