//! The local descents to each wanted lane's grid minimum, WINDOW grid points at a time.

use super::*;

/// [`TheoremCheck`](crate::theory::check)'s local descent to the grid minimum of a convex
/// function, for the lanes of `want`: `k[lane]` is the lane's minimiser from the previous step,
/// `best[lane]` receives the minimum, `bound` evaluates the lanes' functions at grid points. The
/// minimisers move only in the lanes of `keep`; the other lanes' `best` is left as it was.
#[inline(always)]
pub(super) fn descend_lanes<const L: usize, B: LaneBound>(
    k: &mut [u32],
    best: &mut [f64],
    grid: Grid,
    bound: &B,
    want: &[Mask; L],
    keep: &[Mask; L],
) {
    // the wanted lanes as bits (a vector reduction), visited set bit by set bit: a branch per
    // descending lane rather than one per lane
    let mut lanes = (0..L).fold(0u64, |bits, lane| bits | (want[lane] & 1) << lane);
    while lanes != 0 {
        let lane = lanes.trailing_zeros() as usize;
        lanes &= lanes - 1;
        let (to, min) = descend_lane(bound, lane, grid, k[lane]);
        if keep[lane] != 0 {
            k[lane] = to;
        }
        best[lane] = min;
    }
}

/// The descent's test for a move: false where either value is NaN (the scalar's `<`).
#[inline(always)]
pub(super) fn smaller(value: f64, than: f64) -> bool {
    value < than
}

/// One lane's descent from grid point `from` (clamped to the grid): the scalar descent moves
/// left while the left value is smaller, else right while the right one is, and stops where
/// neither is — having moved left, its right neighbour is the larger point it came from, so it
/// walks in one direction while the values fall strictly. Here the values come WINDOW points
/// at a time (one vector across the points: the first window around `from`, then the next
/// ones in the walk's direction), and are walked in the scalar order, so the descent ends on
/// the scalar's point with its value (each point's value is the same expression of the same
/// operands). Returns the minimiser and the minimum.
///
/// Across points, not across lanes: the lanes that want a descent at a step are few and
/// scattered where they differ (random phases), and their walks are of different lengths
/// (measured about 10 points where a lane's last descent was many steps ago); a group of lanes
/// descending together loops as long as its longest walk.
#[inline(always)]
pub(super) fn descend_lane<B: LaneBound>(
    bound: &B,
    lane: usize,
    grid: Grid,
    from: u32,
) -> (u32, f64) {
    const MID: usize = WINDOW / 2;
    let here = Grid::PAD + (from as usize).min(grid.last);
    let mut v = [0.0; WINDOW];
    // the window around `from`: v[MID] is its value, v[MID - 1] and v[MID + 1] its neighbours
    bound.eval::<WINDOW, 0>(lane, grid.window(here - MID), &mut v);
    tally::window();
    let mut walk = Walk {
        at: here,
        min: v[MID],
    };
    let left = smaller(v[MID - 1], walk.min);
    let mut stopped = if left {
        walk.left(v[..MID].iter().rev())
    } else {
        walk.right(v[MID + 1..].iter())
    };
    // the walk goes on past the window: the next WINDOW points in its direction (beyond an end
    // they repeat the end's value, so it stops there)
    while !stopped {
        let start = if left { walk.at - WINDOW } else { walk.at + 1 };
        bound.eval::<WINDOW, 0>(lane, grid.window(start), &mut v);
        tally::window();
        stopped = if left {
            walk.left(v.iter().rev())
        } else {
            walk.right(v.iter())
        };
    }
    (walk.at as u32 - Grid::PAD as u32, walk.min)
}

/// A descent's position on the padded grid and the value there.
struct Walk {
    at: usize,
    min: f64,
}

impl Walk {
    /// Moves left onto each of `values` (the points left of `at`, nearest first) while it is
    /// smaller; true where the walk stops.
    #[inline(always)]
    fn left<'v>(&mut self, values: impl Iterator<Item = &'v f64>) -> bool {
        for &value in values {
            if !smaller(value, self.min) {
                return true;
            }
            (self.at, self.min) = (self.at - 1, value);
        }
        false
    }

    /// `left` to the right.
    #[inline(always)]
    fn right<'v>(&mut self, values: impl Iterator<Item = &'v f64>) -> bool {
        for &value in values {
            if !smaller(value, self.min) {
                return true;
            }
            (self.at, self.min) = (self.at + 1, value);
        }
        false
    }
}
