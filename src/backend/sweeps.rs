//! The Thomas sweeps' row operations (DESIGN.md §2: every solve is a forward elimination and a
//! back substitution with the factors of `discretisation::Factors`), shared by the CPU kernel
//! (`backend::cpu`) and the impulse responses of the exact gains (`gains::impulse`). Each acts
//! on whole rows of lanes (one node's values of any number of lanes or fields), element by
//! element.
//!
//! `FUSED` picks the rounding: the kernel fuses the multiply-add into one operation (as its GPU
//! twin does), the impulse engine keeps the product and the sum apart, as its gains and
//! certificates were always computed; each is the exact twin of its callers' earlier loops.

use super::Real;

/// `cur += a * prev` (one forward elimination step).
#[inline(always)]
pub(crate) fn add_scaled<R: Real, const FUSED: bool>(cur: &mut [R], prev: &[R], a: R) {
    for (c, &p) in cur.iter_mut().zip(prev) {
        *c = if FUSED { a.mul_add(p, *c) } else { *c + a * p };
    }
}

/// `cur = p * cur + s * next` (one back substitution step), with `FUSED` the first product
/// fused into the sum.
#[inline(always)]
pub(crate) fn back_substitute<R: Real, const FUSED: bool>(cur: &mut [R], next: &[R], p: R, s: R) {
    let n = cur.len().min(next.len());
    let (cur, next) = (&mut cur[..n], &next[..n]);
    for k in 0..n {
        cur[k] = if FUSED {
            p.mul_add(cur[k], s * next[k])
        } else {
            p * cur[k] + s * next[k]
        };
    }
}

/// `v *= a`, element by element (the last row's factor before a back substitution).
#[inline(always)]
pub(crate) fn scale<R: Real>(v: &mut [R], a: R) {
    for x in v {
        *x *= a;
    }
}
