//! Arrays aligned to 64 bytes, for the CPU kernel and the lane-wise theorem check: every block
//! of 64 bytes they load as one vector (one 512-bit or two 256-bit registers) is then one cache
//! line. A `Vec` starts wherever the allocator puts it (16 bytes past a line in most chunks of
//! a run with the theorem check on, whose allocations come first), and then every such load
//! straddles two lines, which cost a measurable share of a run (docs/benchmarks-log.md, "CPU kernel:
//! aligned arrays").

use aligned_vec::{AVec, ConstAlign};

/// The alignment in bytes: one cache line, one 512-bit vector.
pub(crate) const ALIGN: usize = 64;

/// A vector whose first element starts on a cache line.
pub(crate) type Aligned<T> = AVec<T, ConstAlign<ALIGN>>;

/// `len` copies of `value`, aligned.
pub(crate) fn filled<T: Copy>(len: usize, value: T) -> Aligned<T> {
    AVec::from_iter(ALIGN, std::iter::repeat_n(value, len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_on_a_cache_line_whatever_the_allocations_before() {
        // odd-sized allocations in between move the allocator's next address off the line
        let mut keep = Vec::new();
        for len in [1usize, 3, 17, 1000, 40_000, 70_001] {
            keep.push(vec![0u8; len]);
            let v = filled(len, 0.5f32);
            assert_eq!(v.as_ptr() as usize % ALIGN, 0, "{len}");
            assert_eq!(v.len(), len);
            assert!(v.iter().all(|&x| x == 0.5));
            let w = v.clone();
            assert_eq!(w.as_ptr() as usize % ALIGN, 0, "a clone, {len}");
        }
    }
}
