//! Exact supercover of a segment between voxel centres (paper Section III-A collision rule,
//! III-B voxel-line intersection): a segment that touches a face, an edge or a vertex of a
//! voxel intersects every voxel sharing it. Integer arithmetic, no allocation.
//!
//! Walk: along the segment `p(t) = a + t (b - a)`, `t` in `[0, 1]`, coordinate `x` is on a
//! voxel boundary exactly when it is a half-integer, at `t = (2m - 1) / (2 |d_x|)` for
//! `m = 1..=|d_x|`. At such an event the segment touches every voxel taking, on each axis
//! crossing at that instant, either the value before or the value after the crossing. The
//! voxel with every crossing axis at its value *before* was already touched; every other
//! combination has some axis at a value it never had before (coordinates are monotone), so
//! each voxel is produced once, in order of first touch.

use super::voxel::Voxel;

/// One voxel of a supercover with the event (touch group) at which the segment first
/// touches it: group 0 is the start voxel, group `g >= 1` the `g`-th boundary event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoveredVoxel {
    /// The voxel touched.
    pub voxel: Voxel,
    /// Ordinal of the boundary event that first touches it (0 for the start voxel).
    pub group: u32,
}

/// Iterator over the supercover of the segment between the centres of two voxels.
#[derive(Debug, Clone)]
pub struct Supercover {
    /// Per-axis coordinate before the pending event.
    current: [i32; 3],
    /// Per-axis step direction (-1, 0 or 1).
    step: [i32; 3],
    /// Per-axis |b - a|.
    length: [i64; 3],
    /// Per-axis index `m` of the next half-integer crossing (1-based).
    next_crossing: [i64; 3],
    /// Axes crossing at the pending event (bit per axis); 0 when no event is pending.
    crossing_axes: u8,
    /// Next combination of before/after values to emit for the pending event (1-based).
    combination: u8,
    /// Event ordinal of the pending event.
    group: u32,
    start_pending: bool,
}

impl Supercover {
    /// The supercover of the segment from the centre of `from` to the centre of `to`.
    pub fn new(from: Voxel, to: Voxel) -> Self {
        let a = from.to_array();
        let b = to.to_array();
        let delta: [i64; 3] = core::array::from_fn(|x| i64::from(b[x]) - i64::from(a[x]));
        let mut walk = Self {
            current: a,
            step: core::array::from_fn(|x| delta[x].signum() as i32),
            length: core::array::from_fn(|x| delta[x].abs()),
            next_crossing: [1; 3],
            crossing_axes: 0,
            combination: 1,
            group: 0,
            start_pending: true,
        };
        walk.find_next_event();
        walk
    }

    /// The supercover of a sensor ray: `steps` voxel steps from the centre of `from` along
    /// `direction` (components in {-1, 0, 1}), ending on a voxel centre. For such a ray the
    /// group of a voxel is the step at whose half-way point it is first touched.
    pub fn ray(from: Voxel, direction: [i8; 3], steps: u32) -> Self {
        let s = i64::from(steps);
        let end: [i32; 3] = core::array::from_fn(|x| {
            let target = i64::from(from.to_array()[x]) + i64::from(direction[x].signum()) * s;
            target.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
        });
        Self::new(from, Voxel::from_array(end))
    }

    /// Time of the next crossing on `axis` as the fraction `(2m - 1) / (2 |d|)`, or `None`
    /// when the axis has no crossing left.
    fn next_time(&self, axis: usize) -> Option<(i64, i64)> {
        let length = self.length[axis];
        let m = self.next_crossing[axis];
        (length > 0 && m <= length).then_some((2 * m - 1, 2 * length))
    }

    /// Sets `crossing_axes` to the axes whose next crossing comes first (ties together).
    fn find_next_event(&mut self) {
        let mut earliest: Option<(i64, i64)> = None;
        let mut axes = 0u8;
        for axis in 0..3 {
            let Some((num, den)) = self.next_time(axis) else {
                continue;
            };
            match earliest {
                None => {
                    earliest = Some((num, den));
                    axes = 1 << axis;
                }
                Some((best_num, best_den)) => {
                    // Compare num/den with best_num/best_den exactly (all positive).
                    let lhs = i128::from(num) * i128::from(best_den);
                    let rhs = i128::from(best_num) * i128::from(den);
                    if lhs < rhs {
                        earliest = Some((num, den));
                        axes = 1 << axis;
                    } else if lhs == rhs {
                        axes |= 1 << axis;
                    }
                }
            }
        }
        self.crossing_axes = axes;
        self.combination = 1;
        self.group += 1;
    }

    /// Moves past the pending event: every crossing axis takes its value after the crossing.
    fn finish_event(&mut self) {
        for axis in 0..3 {
            if self.crossing_axes & (1 << axis) != 0
                && let (Some(c), Some(m)) =
                    (self.current.get_mut(axis), self.next_crossing.get_mut(axis))
            {
                *c += self.step[axis];
                *m += 1;
            }
        }
        self.find_next_event();
    }
}

impl Iterator for Supercover {
    type Item = CoveredVoxel;

    fn next(&mut self) -> Option<CoveredVoxel> {
        if self.start_pending {
            self.start_pending = false;
            return Some(CoveredVoxel {
                voxel: Voxel::from_array(self.current),
                group: 0,
            });
        }
        loop {
            if self.crossing_axes == 0 {
                return None;
            }
            let axis_count = self.crossing_axes.count_ones();
            if u32::from(self.combination) >= (1u32 << axis_count) {
                self.finish_event();
                continue;
            }
            // Bit `n` of `combination` selects the after-value of the n-th crossing axis.
            let mut voxel = self.current;
            let mut n = 0;
            for (axis, coordinate) in voxel.iter_mut().enumerate() {
                if self.crossing_axes & (1 << axis) != 0 {
                    if self.combination & (1 << n) != 0 {
                        *coordinate += self.step[axis];
                    }
                    n += 1;
                }
            }
            self.combination += 1;
            return Some(CoveredVoxel {
                voxel: Voxel::from_array(voxel),
                group: self.group,
            });
        }
    }
}

/// Calls `visit` on every voxel the segment between the centres of `from` and `to` touches,
/// stopping early (and returning `false`) as soon as `visit` returns `false`.
pub fn visit_supercover(from: Voxel, to: Voxel, mut visit: impl FnMut(Voxel) -> bool) -> bool {
    Supercover::new(from, to).all(|c| visit(c.voxel))
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;
    use std::collections::BTreeSet;
    use std::vec::Vec;

    /// Brute-force oracle: for every voxel of the padded bounding box, intersect the
    /// per-axis parameter intervals `{t : |a + t d - v| <= 1/2}` with `[0, 1]`, exactly in
    /// rationals (numerator over the common denominator `2 |d|`).
    fn oracle(a: [i64; 3], b: [i64; 3]) -> BTreeSet<[i64; 3]> {
        let d: [i64; 3] = core::array::from_fn(|x| b[x] - a[x]);
        let lo: [i64; 3] = core::array::from_fn(|x| a[x].min(b[x]) - 1);
        let hi: [i64; 3] = core::array::from_fn(|x| a[x].max(b[x]) + 1);
        let mut out = BTreeSet::new();
        for i in lo[0]..=hi[0] {
            for j in lo[1]..=hi[1] {
                for k in lo[2]..=hi[2] {
                    let v = [i, j, k];
                    // t interval as fractions n/q with q > 0: start at [0/1, 1/1].
                    let (mut t0, mut t1) = ((0i64, 1i64), (1i64, 1i64));
                    let mut ok = true;
                    for x in 0..3 {
                        if d[x] == 0 {
                            ok &= 2 * (a[x] - v[x]).abs() <= 1;
                            continue;
                        }
                        // |2a + 2td - 2v| <= 1  <=>  2v - 2a - 1 <= 2td <= 2v - 2a + 1.
                        let (mut n0, mut n1) = (2 * (v[x] - a[x]) - 1, 2 * (v[x] - a[x]) + 1);
                        let mut q = 2 * d[x];
                        if q < 0 {
                            (n0, n1, q) = (-n1, -n0, -q);
                        }
                        if n0 * t0.1 > t0.0 * q {
                            t0 = (n0, q);
                        }
                        if n1 * t1.1 < t1.0 * q {
                            t1 = (n1, q);
                        }
                    }
                    if ok && t0.0 * t1.1 <= t1.0 * t0.1 {
                        out.insert(v);
                    }
                }
            }
        }
        out
    }

    fn walk(a: [i32; 3], b: [i32; 3]) -> Vec<CoveredVoxel> {
        Supercover::new(Voxel::from_array(a), Voxel::from_array(b)).collect()
    }

    fn as_set(cover: &[CoveredVoxel]) -> BTreeSet<[i64; 3]> {
        cover
            .iter()
            .map(|c| c.voxel.to_array().map(i64::from))
            .collect()
    }

    #[test]
    fn paper_examples() {
        assert_eq!(walk([0, 0, 0], [1, 0, 0]).len(), 2);
        assert_eq!(walk([0, 0, 0], [1, 1, 0]).len(), 4);
        assert_eq!(walk([0, 0, 0], [1, 1, 1]).len(), 8);
        assert_eq!(walk([0, 0, 0], [0, 0, 0]).len(), 1);
    }

    #[test]
    fn ray_groups_are_steps() {
        let cover: Vec<_> = Supercover::ray(Voxel::new(0, 0, 0), [1, -1, 1], 3).collect();
        assert_eq!(cover.len(), 1 + 3 * 7);
        for c in &cover {
            let v = c.voxel.to_array();
            let step = v.iter().map(|x| x.unsigned_abs()).max().unwrap_or(0);
            assert_eq!(c.group, step);
        }
    }

    #[test]
    fn early_exit_stops_the_walk() {
        let mut seen = 0;
        let finished = visit_supercover(Voxel::new(0, 0, 0), Voxel::new(9, 4, 2), |_| {
            seen += 1;
            seen < 3
        });
        assert!(!finished);
        assert_eq!(seen, 3);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]
        #[test]
        fn equals_brute_force_oracle(
            a in proptest::array::uniform3(-20i32..20),
            d in proptest::array::uniform3(-10i32..=10),
        ) {
            let b: [i32; 3] = core::array::from_fn(|x| a[x] + d[x]);
            let cover = walk(a, b);
            let set = as_set(&cover);
            prop_assert_eq!(set.len(), cover.len(), "a voxel was produced twice");
            prop_assert_eq!(set, oracle(a.map(i64::from), b.map(i64::from)));
            // Groups never decrease: voxels come in order of first touch.
            prop_assert!(cover.windows(2).all(|w| w[0].group <= w[1].group));
        }

        #[test]
        fn symmetric_under_reversal(
            a in proptest::array::uniform3(-20i32..20),
            b in proptest::array::uniform3(-20i32..20),
        ) {
            prop_assert_eq!(as_set(&walk(a, b)), as_set(&walk(b, a)));
        }
    }
}
