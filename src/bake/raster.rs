//! Triangle rasterization: which cells of a grid (coverage samples or pixel centres) a
//! triangle covers, with a fill rule under which triangles that share an edge never both cover,
//! nor both miss, a cell on it; and the periodic copies of a triangle.

use bevy::math::{Rect, Vec2};

/// Maps the surface's plane onto a grid of `cols`×`rows` cells covering `region`: cell
/// `(c, r)` has its centre at `(c + ½, r + ½)` in grid coordinates, row 0 at the region's top.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Grid {
    pub cols: u32,
    pub rows: u32,
    left: f32,
    top: f32,
    scale: Vec2,
}

impl Grid {
    /// A grid of `cols`×`rows` cells over `region` (which has area).
    pub fn new(region: Rect, cols: u32, rows: u32) -> Self {
        Self {
            cols,
            rows,
            left: region.min.x,
            top: region.max.y,
            scale: Vec2::new(cols as f32 / region.width(), rows as f32 / region.height()),
        }
    }

    /// A point of the plane in grid coordinates.
    #[inline]
    pub fn place(self, p: Vec2) -> Vec2 {
        Vec2::new(
            (p.x - self.left) * self.scale.x,
            (self.top - p.y) * self.scale.y,
        )
    }
}

/// An edge with its endpoints in a canonical order (lower y first, then lower x), so two
/// triangles that share it compute the same crossings, bit for bit.
#[derive(Clone, Copy)]
struct Edge {
    lo: Vec2,
    hi: Vec2,
    /// dx/dy along the edge (computed once from `lo` and `hi`, so it is the same for both
    /// triangles that share the edge; unused for horizontal edges).
    slope: f32,
}

impl Edge {
    fn new(a: Vec2, b: Vec2) -> Self {
        let (lo, hi) = if (a.y, a.x) <= (b.y, b.x) {
            (a, b)
        } else {
            (b, a)
        };
        let slope = if hi.y > lo.y {
            (hi.x - lo.x) / (hi.y - lo.y)
        } else {
            0.0
        };
        Self { lo, hi, slope }
    }

    /// Where the edge crosses the line at height `y`, if it spans `[lo.y, hi.y)` there
    /// (horizontal edges never do).
    #[inline]
    fn crossing(&self, y: f32) -> Option<f32> {
        (self.lo.y <= y && y < self.hi.y).then_some(self.lo.x + (y - self.lo.y) * self.slope)
    }
}

/// First cell index whose centre is at or after `x` (cells `i` with `i + ½ ≥ x`), clamped
/// to `0..=limit`.
#[inline]
fn first_at_or_after(x: f32, limit: u32) -> u32 {
    // ceil(x − ½) by truncation, exact for the grid's range and inlined (`f32::ceil` is a
    // library call on targets without SSE4.1, and this runs for every span of every triangle).
    let v = (x - 0.5).clamp(-1.0, limit as f32);
    let t = v as i32;
    let ceil = if (t as f32) < v { t + 1 } else { t };
    ceil.clamp(0, limit as i32) as u32
}

/// Calls `span(row, start, end)` for each grid row whose centre line crosses the triangle
/// `corners` (grid coordinates, either orientation), with the cells `start..end` of that row
/// whose centres are inside. A centre is inside when it lies in `[left, right)` of the row's
/// crossing and its row's centre in `[top, bottom)` of the triangle (top-left rule).
pub(crate) fn for_each_span(grid: &Grid, corners: [Vec2; 3], mut span: impl FnMut(u32, u32, u32)) {
    let edges = [
        Edge::new(corners[0], corners[1]),
        Edge::new(corners[1], corners[2]),
        Edge::new(corners[2], corners[0]),
    ];
    let y_min = corners[0].y.min(corners[1].y).min(corners[2].y);
    let y_max = corners[0].y.max(corners[1].y).max(corners[2].y);
    let (first, last) = (
        first_at_or_after(y_min, grid.rows),
        first_at_or_after(y_max, grid.rows),
    );
    for row in first..last {
        let y = row as f32 + 0.5;
        let mut xs = [0.0f32; 2];
        let mut n = 0;
        for edge in &edges {
            if let Some(x) = edge.crossing(y)
                && n < 2
            {
                xs[n] = x;
                n += 1;
            }
        }
        if n < 2 {
            continue;
        }
        let (left, right) = (xs[0].min(xs[1]), xs[0].max(xs[1]));
        let (start, end) = (
            first_at_or_after(left, grid.cols),
            first_at_or_after(right, grid.cols),
        );
        if start < end {
            span(row, start, end);
        }
    }
}

/// The copies of one triangle to draw: its corners in the plane, each moved by a whole number
/// of periods so that all three sit at the minimum image of the first, and then repeated at
/// every multiple of the period whose copy overlaps `region`. Without a period, the corners as
/// they are. Each corner is computed as `corner + n·period` in one expression, so a corner
/// shared by two triangles lands on the same value in both.
///
/// The periods are counted with integers (an `f32` stops counting at 2²⁴, where `k + 1 == k`),
/// and when more than `max_copies` copies would overlap the region nothing is drawn: the
/// number of copies needed comes back as the error.
pub(crate) fn for_each_copy(
    corners: [Vec2; 3],
    period: Option<Vec2>,
    region: Rect,
    max_copies: u64,
    mut draw: impl FnMut([Vec2; 3]),
) -> Result<(), u64> {
    let Some(p) = period else {
        draw(corners);
        return Ok(());
    };
    let shift = |c: Vec2| ((corners[0] - c) / p).round();
    let n = [Vec2::ZERO, shift(corners[1]), shift(corners[2])];
    let wrapped = [0, 1, 2].map(|k| corners[k] + n[k] * p);
    let lo = wrapped[0].min(wrapped[1]).min(wrapped[2]);
    let hi = wrapped[0].max(wrapped[1]).max(wrapped[2]);
    // Whole periods k with the copy's box [lo + k·p, hi + k·p] overlapping the region, as
    // integers (`as` saturates, and gives 0 for NaN).
    let k_min = ((region.min - hi) / p).ceil();
    let k_max = ((region.max - lo) / p).floor();
    let (x0, x1) = (k_min.x as i64, k_max.x as i64);
    let (y0, y1) = (k_min.y as i64, k_max.y as i64);
    let count = |a: i64, b: i64| (b as i128 - a as i128 + 1).max(0) as u128;
    let copies = count(x0, x1).saturating_mul(count(y0, y1));
    if copies > max_copies as u128 {
        return Err(u64::try_from(copies).unwrap_or(u64::MAX));
    }
    // No copy overlaps along one axis: the other axis's range may still span billions of
    // periods, which the loops below would walk drawing nothing.
    if copies == 0 {
        return Ok(());
    }
    for ky in y0..=y1 {
        for kx in x0..=x1 {
            let k = Vec2::new(kx as f32, ky as f32);
            draw([0, 1, 2].map(|i| corners[i] + (n[i] + k) * p));
        }
    }
    Ok(())
}

/// The most copies [`for_each_copy`] draws of a triangle no larger than one period over
/// `region`: per axis, the whole periods the region spans plus two (a copy overlapping each
/// end), saturated at `u64::MAX`.
pub(crate) fn copies_needed(region: Rect, period: Vec2) -> u64 {
    let axis = |length: f32, p: f32| (length as f64 / p as f64).floor() + 2.0;
    let size = region.size();
    let copies = axis(size.x, period.x) * axis(size.y, period.y);
    // `as` saturates (and the product is positive: the region has area, the period is > 0).
    copies as u64
}

/// Area of a triangle (either orientation).
pub(crate) fn area(c: [Vec2; 3]) -> f32 {
    0.5 * (c[1] - c[0]).perp_dot(c[2] - c[0]).abs()
}

#[cfg(test)]
mod tests {
    use bevy::math::{Rect, Vec2};

    use super::{copies_needed, first_at_or_after, for_each_copy};

    /// The copies of a triangle over a region 2²⁵ periods from the origin, where an `f32`
    /// counter of periods no longer counts (`k + 1 == k` past 2²⁴): one period's width of
    /// region needs at most 3×3 copies, counted with integers.
    #[test]
    fn copies_are_counted_past_two_to_the_24_periods() {
        let corners = [
            Vec2::new(0.1, 0.1),
            Vec2::new(0.9, 0.1),
            Vec2::new(0.9, 0.9),
        ];
        let period = Vec2::ONE;
        for x in [(1u32 << 24) as f32, (1u32 << 25) as f32, 1e9] {
            let region = Rect::new(x, x, x + 1.0, x + 1.0);
            let mut copies = 0;
            let drawn = for_each_copy(corners, Some(period), region, 9, |_| {
                copies += 1;
                assert!(
                    copies <= 9,
                    "more than 3×3 copies at {x}: the count is stuck"
                );
            });
            assert_eq!(drawn, Ok(()), "at {x}");
            assert!(copies >= 1, "at least one copy at {x}");
        }
    }

    /// More copies than the bound allows: none is drawn, and the count needed comes back, also
    /// when it would not fit in 64 bits.
    #[test]
    fn copies_over_the_bound_are_refused_before_drawing() {
        // Less than half a period across, so its minimum image is itself: [0.1, 0.3]².
        let corners = [
            Vec2::new(0.1, 0.1),
            Vec2::new(0.3, 0.1),
            Vec2::new(0.3, 0.3),
        ];
        let region = Rect::new(0.0, 0.0, 10.0, 10.0);
        let mut drawn = 0;
        let needed = for_each_copy(corners, Some(Vec2::ONE), region, 99, |_| drawn += 1);
        assert_eq!((needed, drawn), (Err(100), 0));
        assert_eq!(
            for_each_copy(corners, Some(Vec2::ONE), region, 100, |_| drawn += 1),
            Ok(())
        );
        assert_eq!(drawn, 100);
        assert!(copies_needed(region, Vec2::ONE) >= 100);
        let huge = Rect::new(-3e38, -3e38, 3e38, 3e38);
        let tiny = Vec2::splat(1e-30);
        assert_eq!(
            for_each_copy(corners, Some(tiny), huge, u64::MAX, |_| drawn += 1),
            Err(u64::MAX)
        );
        assert_eq!(copies_needed(huge, tiny), u64::MAX);
        assert_eq!(drawn, 100);
    }

    /// A triangle that no copy along x brings over the region, whose y range spans about 10¹²
    /// periods: nothing to draw, and the call returns at once instead of walking every y period
    /// (found by the bake fuzz target). Run on a thread so that a hang fails the test.
    #[test]
    fn no_copy_along_one_axis_returns_at_once() {
        let corners = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.5, 0.0005),
        ];
        let period = Vec2::new(10.0, 1e-3);
        let region = Rect::new(2.0, 0.0, 3.0, 1e9);
        let (send, receive) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut drawn = 0u64;
            let result = for_each_copy(corners, Some(period), region, u64::MAX, |_| drawn += 1);
            let _ = send.send((result, drawn));
        });
        let got = receive.recv_timeout(std::time::Duration::from_secs(20));
        assert_eq!(
            got,
            Ok((Ok(()), 0)),
            "the copies of an empty axis were walked"
        );
    }

    #[test]
    fn first_at_or_after_is_the_clamped_ceiling() {
        let limit = 100;
        let mut x = -3.0f32;
        while x < 104.0 {
            for v in [x, x.next_up(), x.next_down()] {
                let expected = (v - 0.5).ceil().clamp(0.0, limit as f32) as u32;
                assert_eq!(first_at_or_after(v, limit), expected, "x = {v}");
            }
            x += 0.125;
        }
        assert_eq!(first_at_or_after(f32::NAN, limit), 0);
        assert_eq!(first_at_or_after(f32::INFINITY, limit), limit);
        assert_eq!(first_at_or_after(f32::NEG_INFINITY, limit), 0);
    }
}
