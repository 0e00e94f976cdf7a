//! The printed constants 𝒩, M_i and H_{i,j} of Theorems 2 and 3 in O(N^2), by the recursion the
//! proof unrolls instead of the printed nested sums (which, evaluated as printed, cost O(N^4)).
//!
//! With ρ(j, m) = ∏_{r=0}^{m-1} k_{j-r} / l (cyclic indices, ρ(j, 0) = 1), both printed
//! constants are one cyclic sum (Section 3, `theorem-1` and `original main result`):
//!
//! - M_i = Σ_{m=0}^{N-1} ρ(i, m), plus ρ(N, N) = 𝒩 for i = N (the printed first sum runs to
//!   m = i, the second from m = i + 1 to N - 1, and its product (∏_{r<i} k_{i-r})
//!   (∏_{s<m-i} k_{N-s}) is ρ(i, m) read around the cycle);
//! - H_{i,j} = Σ_{m=0}^{N-1} ρ(j, m) a_{j-m}, plus 𝒩 a_N for j = N, with a_p = |k_{p+d} - k_p| / l
//!   along the diagonal d = i - j (the printed 𝒦_{j,m} is l^m ρ(j, m) in the same way);
//!
//! see `docs/theorems.md` for the extra terms "as printed". For one sequence a (a ≡ 1 for M) the
//! sum splits at the wrap from agent 1 to agent N:
//!
//! - F_j = Σ_{m=0}^{j-1} ρ(j, m) a_{j-m} = a_j + (k_j / l) F_{j-1}, F_0 = 0: the recursion
//!   X_j <= a_j + (k_j / l) X_{j-1} of the proof (eq-24 for M, eq. `36` for H), not yet wrapped;
//! - the terms m = j..N-1 are ρ(j, j) ρ(N, m - j) a_{N-(m-j)} = Π_j G_{N-1-j} with the prefix
//!   product Π_j = ∏_{p<=j} k_p / l and G_q = Σ_{s=0}^{q} ρ(N, s) a_{N-s};
//!
//! so the printed value is F_j + Π_j G_{N-1-j} for j < N and F_N + Π_N G_0 (= F_N + 𝒩 a_N) for
//! j = N: O(N) per sequence, O(N^2) for the N diagonals of H. No subtraction enters (the shorter
//! recursion T_j = (1 - 𝒩) a_j + (k_j / l) T_{j-1} would lose precision as 𝒩 -> 1).
//!
//! Range: every product and sum is carried as a [`Scaled`] (mantissa and binary exponent), so a
//! partial product never over- or underflows; rounding is that of the plain f64 operations
//! (scaling by powers of two is exact). Only the final value is converted to f64, which gives 0
//! (or a subnormal, there within one unit of the plain product) exactly where the true value is
//! below f64's normal range, and inf only where it is above it (gains far beyond l, `--allow-unproven`). For gains in (0, l) every term is at most
//! the term m = 0, so the constants are finite.

/// x = m · 2^e with 2^-500 <= |m| < 2^500, or m = 0 or non-finite (e = 0). The exponent moves
/// only when the mantissa leaves that window, so while values stay in it (gains in (0, l) and
/// moderate N: always) every operation is the plain f64 one plus a range test; a product of two
/// mantissas in the window is a normal f64, so its rounding is the plain product's.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scaled {
    m: f64,
    e: i64,
}

/// 2^e for e in [-1022, 1023], exactly.
fn pow2(e: i64) -> f64 {
    debug_assert!((-1022..=1023).contains(&e));
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// 2^-500 <= |m| < 2^500 (false for 0, subnormals and non-finite m).
#[inline]
fn in_window(m: f64) -> bool {
    let biased = ((m.to_bits() >> 52) & 0x7ff) as u32;
    biased.wrapping_sub(1023 - 500) < 1000
}

impl Scaled {
    pub const ZERO: Scaled = Scaled { m: 0.0, e: 0 };
    pub const ONE: Scaled = Scaled { m: 1.0, e: 0 };

    /// Exact: x = m 2^e.
    #[cfg(test)]
    pub fn new(x: f64) -> Scaled {
        Scaled::norm(x, 0)
    }

    /// m 2^e, exactly, with m brought into the window if it left it.
    #[inline]
    fn norm(m: f64, e: i64) -> Scaled {
        if in_window(m) {
            Scaled { m, e }
        } else {
            Scaled::unit(m, e)
        }
    }

    /// m 2^e with the mantissa in [1, 2), exactly (only the exponent changes).
    #[cold]
    fn unit(m: f64, e: i64) -> Scaled {
        if m == 0.0 || !m.is_finite() {
            return Scaled { m, e: 0 };
        }
        let bits = m.to_bits();
        let biased = ((bits >> 52) & 0x7ff) as i64;
        if biased == 0 {
            // subnormal: 2^64 m is normal and exact
            return Scaled::unit(m * pow2(64), e - 64);
        }
        Scaled {
            m: f64::from_bits((bits & !(0x7ff << 52)) | (1023 << 52)),
            e: e + biased - 1023,
        }
    }

    /// x / y for finite y != 0, rounded once (as f64 division would be, without its range).
    pub fn ratio(x: f64, y: f64) -> Scaled {
        if in_window(x) && in_window(y) {
            // the quotient lies in (2^-1000, 2^1000): a normal f64
            return Scaled::norm(x / y, 0);
        }
        let (a, b) = (Scaled::unit(x, 0), Scaled::unit(y, 0));
        Scaled::norm(a.m / b.m, a.e - b.e)
    }

    #[inline]
    pub fn mul(self, o: Scaled) -> Scaled {
        Scaled::norm(self.m * o.m, self.e + o.e)
    }

    /// self + o, rounded once.
    #[inline]
    pub fn add(self, o: Scaled) -> Scaled {
        if self.e == o.e {
            // both in the window (or 0 with e = 0): the sum is 0 or at least ulp(2^-500)
            return Scaled::norm(self.m + o.m, self.e);
        }
        self.add_apart(o)
    }

    #[cold]
    fn add_apart(self, o: Scaled) -> Scaled {
        if self.m == 0.0 || !o.m.is_finite() {
            return o;
        }
        if o.m == 0.0 || !self.m.is_finite() {
            return self;
        }
        // both mantissas are normal: |x| in [2^(p - 1023), 2^(p - 1022)) with p = e + biased
        // exponent; 55 binades apart the smaller is below a quarter of the larger's ulp
        let p = |x: Scaled| x.e + ((x.m.to_bits() >> 52) & 0x7ff) as i64;
        if p(self) > p(o) + 55 {
            return self;
        }
        if p(o) > p(self) + 55 {
            return o;
        }
        let (a, b) = (Scaled::unit(self.m, self.e), Scaled::unit(o.m, o.e));
        let (big, small) = if a.e >= b.e { (a, b) } else { (b, a) };
        let d = small.e - big.e;
        if d < -55 {
            // |small| < 2^-54 <= a quarter of big's ulp: the rounded sum is big
            return big;
        }
        // small.m 2^d >= 2^-55 is normal, so the scaling is exact
        Scaled::norm(big.m + small.m * pow2(d), big.e)
    }

    /// The nearest f64 (0 below its range, inf above it), rounded once.
    #[inline]
    pub fn to_f64(self) -> f64 {
        if self.e == 0 {
            return self.m;
        }
        let u = Scaled::unit(self.m, self.e);
        if u.e > 1023 {
            u.m * f64::INFINITY
        } else if u.e >= -1022 {
            u.m * pow2(u.e)
        } else if u.e < -1080 {
            u.m * 0.0
        } else {
            // m 2^-1022 is normal and exact; the second factor rounds into the subnormals once
            u.m * pow2(-1022) * pow2(u.e + 1022)
        }
    }
}

/// The gain ratios of one cycle and the products every cyclic sum shares.
pub(crate) struct Cycle {
    /// k_p / l, p = 1..N (0-based).
    ratio: Vec<Scaled>,
    /// Π_p = ∏_{q<=p} k_q / l (0-based p; Π_N = 𝒩).
    prefix: Vec<Scaled>,
    /// ρ(N, s) = ∏_{r<s} k_{N-r} / l, s = 0..N-1.
    from_n: Vec<Scaled>,
}

impl Cycle {
    /// For finite gains and finite l > 0.
    pub fn new(gains: &[f64], l: f64) -> Cycle {
        let ratio: Vec<Scaled> = gains.iter().map(|&k| Scaled::ratio(k, l)).collect();
        let mut prefix = Vec::with_capacity(ratio.len());
        let mut p = Scaled::ONE;
        for &r in &ratio {
            p = p.mul(r);
            prefix.push(p);
        }
        let mut from_n = Vec::with_capacity(ratio.len());
        let mut p = Scaled::ONE;
        for &r in ratio.iter().rev() {
            from_n.push(p);
            p = p.mul(r);
        }
        Cycle {
            ratio,
            prefix,
            from_n,
        }
    }

    /// 𝒩 = ∏ k_i / l^N.
    pub fn cal_n(&self) -> f64 {
        self.prefix.last().map_or(1.0, |p| p.to_f64())
    }

    /// out[j] = the printed cyclic sum of a (0-based j): Σ_{m=0}^{N-1} ρ(j, m) a_{j-m}, plus
    /// 𝒩 a_N for the last agent. `g` is scratch.
    pub fn printed_sums(&self, a: &[Scaled], g: &mut Vec<Scaled>, out: &mut [f64]) {
        let n = self.ratio.len();
        debug_assert!(a.len() == n && out.len() == n && n >= 2);
        // G_q = Σ_{s=0}^{q} ρ(N, s) a_{N-s}, q = 0..N-2
        g.clear();
        let mut acc = Scaled::ZERO;
        for s in 0..n - 1 {
            acc = acc.add(self.from_n[s].mul(a[n - 1 - s]));
            g.push(acc);
        }
        let mut f = Scaled::ZERO;
        for j in 0..n {
            f = a[j].add(self.ratio[j].mul(f));
            // 1-based j + 1 < N: G_{N-1-(j+1)} = g[n - 2 - j]; j + 1 = N: G_0 (the printed extra)
            let wrap = if j + 1 < n { g[n - 2 - j] } else { g[0] };
            out[j] = f.add(self.prefix[j].mul(wrap)).to_f64();
        }
    }

    /// M_i as printed (Section 3, `track-error`), i = 1..N.
    pub fn m(&self) -> Vec<f64> {
        let n = self.ratio.len();
        let mut out = vec![0.0; n];
        self.printed_sums(&vec![Scaled::ONE; n], &mut Vec::new(), &mut out);
        out
    }

    /// H_{i,j} as printed (Section 3, `original main result`), row i, column j: one printed
    /// sum per diagonal d = i - j, with a_p = |k_{p+d} - k_p| / l.
    pub fn h(&self, gains: &[f64], l: f64) -> Vec<Vec<f64>> {
        let n = self.ratio.len();
        let mut h = vec![vec![0.0; n]; n];
        let (mut a, mut g, mut out) = (vec![Scaled::ZERO; n], Vec::new(), vec![0.0; n]);
        for d in 0..n {
            for (p, ap) in a.iter_mut().enumerate() {
                *ap = Scaled::ratio((gains[(p + d) % n] - gains[p]).abs(), l);
            }
            self.printed_sums(&a, &mut g, &mut out);
            for (j, &v) in out.iter().enumerate() {
                h[(j + d) % n][j] = v;
            }
        }
        h
    }
}

/// Today's O(N^4) evaluation of the printed formulas, term by term, kept as the tests' reference.
#[cfg(test)]
pub(crate) mod reference {
    /// (𝒩, M, H) exactly as `Constants::new` computed them before the O(N^2) recursion.
    pub fn printed(gains: &[f64], l: f64) -> (f64, Vec<f64>, Vec<Vec<f64>>) {
        let n = gains.len();
        let k = |i: isize| gains[(i - 1).rem_euclid(n as isize) as usize];
        let ni = n as isize;
        let cal_n = gains.iter().product::<f64>() / l.powi(n as i32);
        // M_i = 1 + sum_{m=1}^{i} prod_{r=0}^{m-1} k_{i-r} / l^m
        //         + sum_{m=i+1}^{N-1} (prod_{r=0}^{i-1} k_{i-r})(prod_{s=0}^{m-i-1} k_{N-s}) / l^m
        let m: Vec<f64> = (1..=ni)
            .map(|i| {
                let first: f64 = (1..=i)
                    .map(|mm| (0..mm).map(|r| k(i - r)).product::<f64>() / l.powi(mm as i32))
                    .sum();
                let head: f64 = (0..i).map(|r| k(i - r)).product();
                let second: f64 = (i + 1..=ni - 1)
                    .map(|mm| {
                        head * (0..mm - i).map(|s| k(ni - s)).product::<f64>() / l.powi(mm as i32)
                    })
                    .sum();
                1.0 + first + second
            })
            .collect();
        // K_{j,m} = (prod_{r=0}^{j-1} k_{j-r}) (prod_{s=1}^{m-j} k_{N+1-s})
        let cal_k = |j: isize, mm: isize| -> f64 {
            (0..j).map(|r| k(j - r)).product::<f64>()
                * (1..=mm - j).map(|s| k(ni + 1 - s)).product::<f64>()
        };
        // H_{i,j} = |k_i - k_j|/l + sum_{m=1}^{j} (prod_{r=0}^{m-1} k_{j-r}) |k_{i-m} - k_{j-m}| / l^{m+1}
        //         + sum_{m=j+1}^{N-1} K_{j,m} |k_{i-m+N} - k_{j-m+N}| / l^{m+1}
        let h_of = |i: isize, j: isize| -> f64 {
            let first: f64 = (1..=j)
                .map(|mm| {
                    (0..mm).map(|r| k(j - r)).product::<f64>() * (k(i - mm) - k(j - mm)).abs()
                        / l.powi(mm as i32 + 1)
                })
                .sum();
            let second: f64 = (j + 1..=ni - 1)
                .map(|mm| {
                    cal_k(j, mm) * (k(i - mm + ni) - k(j - mm + ni)).abs() / l.powi(mm as i32 + 1)
                })
                .sum();
            (k(i) - k(j)).abs() / l + first + second
        };
        let h: Vec<Vec<f64>> = (1..=ni)
            .map(|i| (1..=ni).map(|j| h_of(i, j)).collect())
            .collect();
        (cal_n, m, h)
    }

    /// H~_{i,j} from H as `Constants::new` computes it.
    pub fn h_tilde(gains: &[f64], l: f64, cal_n: f64, h: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = gains.len();
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        gains[j] * h[(i + n - 1) % n][(j + n - 1) % n] / (l * (1.0 - cal_n))
                            + (gains[i] - gains[j]).abs() / l
                    })
                    .collect()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::GainRange;
    use crate::theory::Constants;

    /// SplitMix64, uniform in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn close(got: f64, want: f64, tol: f64) -> bool {
        if want == 0.0 {
            got == 0.0
        } else {
            (got - want).abs() <= tol * want.abs()
        }
    }

    /// Every constant against today's O(N^4) formulas, relative 1e-12 (zeros exactly).
    fn assert_matches_reference(gains: &[f64], l: f64, what: &str) {
        let n = gains.len();
        let c = Constants::new(gains, l, GainRange::Unproven).unwrap();
        let (cal_n, m, h) = reference::printed(gains, l);
        let tol = 1e-12;
        assert!(
            close(c.cal_n, cal_n, tol),
            "{what}: calN {} vs {cal_n}",
            c.cal_n
        );
        for i in 0..n {
            assert!(
                close(c.m[i], m[i], tol),
                "{what}: M_{} {} vs {}",
                i + 1,
                c.m[i],
                m[i]
            );
            let ci = m[i] / (1.0 - cal_n);
            assert!(close(c.c[i], ci, tol), "{what}: C_{}", i + 1);
            let ct = 1.0 + gains[i] / l * m[(i + n - 1) % n] / (1.0 - cal_n);
            assert!(close(c.c_tilde[i], ct, tol), "{what}: C~_{}", i + 1);
        }
        let ht = reference::h_tilde(gains, l, cal_n, &h);
        for i in 0..n {
            for j in 0..n {
                assert!(
                    close(c.h[i][j], h[i][j], tol),
                    "{what}: H_{},{} {} vs {}",
                    i + 1,
                    j + 1,
                    c.h[i][j],
                    h[i][j]
                );
                assert!(
                    close(c.h_tilde[i][j], ht[i][j], tol),
                    "{what}: H~_{},{} {} vs {}",
                    i + 1,
                    j + 1,
                    c.h_tilde[i][j],
                    ht[i][j]
                );
            }
        }
    }

    #[test]
    fn recursion_matches_the_printed_formulas_for_n_up_to_12() {
        for seed in [1, 2, 3, 2024, 99] {
            let mut rng = Rng(seed);
            for n in 2..=12 {
                let l = rng.range(0.2, 4.0);
                let gains: Vec<f64> = (0..n).map(|_| rng.range(0.01, 0.99) * l).collect();
                assert_matches_reference(&gains, l, &format!("seed {seed} N {n} l {l}"));
                // gains beyond l (--allow-unproven) with 𝒩 < 1: partial products above 1
                let mut wide: Vec<f64> = (0..n).map(|_| rng.range(0.01, 2.5) * l).collect();
                wide[0] = 0.05 * l;
                if Cycle::new(&wide, l).cal_n() < 0.95 {
                    assert_matches_reference(&wide, l, &format!("seed {seed} N {n} wide"));
                }
                // repeated gains: zeros off the diagonal of H
                let rep: Vec<f64> = (0..n).map(|i| gains[i % 2]).collect();
                assert_matches_reference(&rep, l, &format!("seed {seed} N {n} repeated"));
            }
        }
    }

    #[test]
    fn recursion_matches_the_printed_formulas_for_the_paper() {
        assert_matches_reference(&[0.1, 0.2, 0.3, 0.4, 0.5], 1.0, "paper");
        assert_matches_reference(&[0.1, 0.2, 0.3, 0.4, 0.5], 0.7, "paper gains, l = 0.7");
        // the paper's M_i (DESIGN.md): the extra 𝒩 = 0.0012 in M_5
        let c = Cycle::new(&[0.1, 0.2, 0.3, 0.4, 0.5], 1.0);
        let m = c.m();
        assert!((m[4] - 1.7732).abs() < 1e-14, "{}", m[4]);
        assert!((m[0] - 1.176).abs() < 1e-14, "{}", m[0]);
    }

    #[test]
    fn scaled_arithmetic_rounds_like_f64_without_its_range() {
        let mut rng = Rng(7);
        for _ in 0..10_000 {
            let x = rng.range(-3.0, 3.0) * 10f64.powi((rng.next() * 40.0) as i32 - 20);
            let y = rng.range(0.01, 3.0) * 10f64.powi((rng.next() * 40.0) as i32 - 20);
            let (sx, sy) = (Scaled::new(x), Scaled::new(y));
            assert_eq!(sx.to_f64(), x);
            assert_eq!(sx.mul(sy).to_f64(), x * y);
            assert_eq!(sx.add(sy).to_f64(), x + y);
            assert_eq!(Scaled::ratio(x, y).to_f64(), x / y);
        }
        // a product that leaves f64's range and comes back
        let tiny = Scaled::new(1e-300);
        let back = tiny
            .mul(tiny)
            .mul(Scaled::new(1e300))
            .mul(Scaled::new(1e300));
        assert!((back.to_f64() - 1.0).abs() < 1e-15);
        assert_eq!(tiny.mul(tiny).to_f64(), 0.0);
        assert_eq!(
            Scaled::new(1e300).mul(Scaled::new(1e300)).to_f64(),
            f64::INFINITY
        );
        // the subnormals, rounded once
        for x in [3e-310, -5e-320, 2.2250738585072014e-308, 4.9e-324] {
            assert_eq!(Scaled::new(x).to_f64(), x);
            // rounded to 53 bits, then into the subnormals: at most one unit from x * 0.3
            let p = Scaled::new(x).mul(Scaled::new(0.3)).to_f64();
            assert!((p - x * 0.3).abs() <= 4.95e-324, "{p:e} vs {:e}", x * 0.3);
        }
        let big = Scaled::new(1e-200).mul(Scaled::new(1e-200));
        assert_eq!(big.add(Scaled::new(1.0)).to_f64(), 1.0);
        assert_eq!(Scaled::new(1.0).add(Scaled::new(-1.0)).to_f64(), 0.0);
        assert_eq!(Scaled::ratio(1e300, 1e-300).to_f64(), f64::INFINITY);
        assert!(
            (Scaled::ratio(1e300, 1e-300)
                .mul(Scaled::new(1e-300))
                .mul(Scaled::new(1e-300))
                .to_f64()
                - 1.0)
                .abs()
                < 1e-15
        );
    }
}
