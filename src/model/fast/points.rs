//! The point half of the fast step: each point of a row sums `t·(x_n − x)` over its up to six
//! neighbours in a fixed order (left, right, up, up-diagonal, down, down-diagonal) and
//! integrates `v ← μ(v + Δt·F/m)`, `x ← x + Δt·v`.
//!
//! Rows are stored with a ghost column on each side (lane index 0 and `w + 1`, column `c` at
//! `c + 1`), and the tensions of a row's horizontals and diagonals with a zero at each end, so
//! a point on the edge of the grid has a "neighbour" joined by a spring of tension zero. Every
//! column then runs the same branch-free loop, with no special case for the edges.

use bevy::math::Vec2;

use super::VELOCITY_FLUSH;

/// One row of points as x and y lanes with a ghost column on each side (`w + 2` values each, and
/// in the bands' scratch room past them for padded spring runs).
#[derive(Clone, Copy)]
pub(super) struct Lanes<'a> {
    pub x: &'a [f32],
    pub y: &'a [f32],
}

impl<'a> Lanes<'a> {
    /// The lanes' values `r` (lane indices, so column `c` is at `c + 1`).
    #[inline(always)]
    pub(super) fn range(self, r: std::ops::Range<usize>) -> Self {
        Self {
            x: &self.x[r.clone()],
            y: &self.y[r],
        }
    }

    /// Lane values `from..from + n`.
    #[inline(always)]
    fn at(self, from: usize, n: usize) -> (&'a [f32], &'a [f32]) {
        (&self.x[from..from + n], &self.y[from..from + n])
    }
}

/// A neighbour row (above or below) as seen from a row: its points, the tensions of the
/// vertical springs to it (`w`), and of the diagonals to it (`w + 1`: diagonal `j` at `j + 1`,
/// zeros at both ends).
#[derive(Clone, Copy)]
pub(super) struct Neighbours<'a> {
    pub row: Lanes<'a>,
    pub vertical: &'a [f32],
    pub diagonal: &'a [f32],
}

/// The integration's per-point state of one row, `w` values each: new positions (written),
/// velocities (read and written in place), masses and fixed flags.
pub(super) struct RowOut<'a> {
    pub next: &'a mut [Vec2],
    pub velocities: &'a mut [Vec2],
    pub masses: &'a [f32],
    pub fixed: &'a [bool],
    pub dt: f32,
    pub mu: f32,
}

#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < VELOCITY_FLUSH { 0.0 } else { x }
}

/// One term of the force sum for every point of the row: the neighbours' x and y and the
/// tensions of the springs to them.
type Term<'a> = (&'a [f32], &'a [f32], &'a [f32]);

/// The vertical and diagonal terms of neighbour row `nb` for a row of `w` points. Even rows'
/// diagonals lean left (neighbour column `c − 1`, tension `j = c − 1`), odd rows' lean right
/// (column `c + 1`, `j = c`); the springs to the row below follow the same rule.
#[inline(always)]
fn terms(nb: Neighbours<'_>, even: bool, w: usize) -> [Term<'_>; 2] {
    let (vx, vy) = nb.row.at(1, w);
    let (dx, dy, dt) = if even {
        let (x, y) = nb.row.at(0, w);
        (x, y, &nb.diagonal[..w])
    } else {
        let (x, y) = nb.row.at(2, w);
        (x, y, &nb.diagonal[1..w + 1])
    };
    [(vx, vy, &nb.vertical[..w]), (dx, dy, dt)]
}

/// Sums the forces on every point of one row and integrates them; returns whether every new
/// position is finite.
///
/// `p` is the row, `horizontal` the tensions of its horizontals (`w + 1`: spring `c` at
/// `c + 1`, zeros at both ends), `up` and `down` the rows above and below where they exist.
#[inline(always)]
pub(super) fn point_row(
    p: Lanes<'_>,
    horizontal: &[f32],
    up: Option<Neighbours<'_>>,
    down: Option<Neighbours<'_>>,
    even: bool,
    out: RowOut<'_>,
) -> bool {
    let w = out.next.len();
    let (lx, ly) = p.at(0, w);
    let (rx, ry) = p.at(2, w);
    let left = (lx, ly, &horizontal[..w]);
    let right = (rx, ry, &horizontal[1..w + 1]);
    let centre = p.at(1, w);
    // Rows that do not exist are never read (UP or DOWN false); any term stands in for them.
    let none = [left, left];
    match (up, down) {
        (Some(u), Some(d)) => row_loop::<true, true>(
            centre,
            [left, right],
            terms(u, even, w),
            terms(d, even, w),
            out,
        ),
        (Some(u), None) => {
            row_loop::<true, false>(centre, [left, right], terms(u, even, w), none, out)
        }
        (None, Some(d)) => {
            row_loop::<false, true>(centre, [left, right], none, terms(d, even, w), out)
        }
        (None, None) => row_loop::<false, false>(centre, [left, right], none, none, out),
    }
}

/// The first `n` values of each slice of a term.
#[inline(always)]
fn first(term: Term<'_>, n: usize) -> Term<'_> {
    (&term.0[..n], &term.1[..n], &term.2[..n])
}

/// The force sums and integration of one row; `UP` and `DOWN` say which neighbour rows exist.
#[inline(always)]
fn row_loop<const UP: bool, const DOWN: bool>(
    (cx, cy): (&[f32], &[f32]),
    [left, right]: [Term<'_>; 2],
    [up_v, up_d]: [Term<'_>; 2],
    [down_v, down_d]: [Term<'_>; 2],
    out: RowOut<'_>,
) -> bool {
    let RowOut {
        next,
        velocities,
        masses,
        fixed,
        dt,
        mu,
    } = out;
    point_kernel::<UP, DOWN>(
        (cx, cy),
        [left, right],
        [up_v, up_d],
        [down_v, down_d],
        (masses, fixed),
        next,
        velocities,
        (dt, mu),
    )
}

/// The loop of [`row_loop`], with the slices it writes as arguments of their own, so that the
/// vectorized loop needs no runtime overlap checks (see `spring_kernel` in
/// [`springs`](super::springs)).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn point_kernel<const UP: bool, const DOWN: bool>(
    (cx, cy): (&[f32], &[f32]),
    [left, right]: [Term<'_>; 2],
    [up_v, up_d]: [Term<'_>; 2],
    [down_v, down_d]: [Term<'_>; 2],
    (masses, fixed): (&[f32], &[bool]),
    next: &mut [Vec2],
    velocities: &mut [Vec2],
    (dt, mu): (f32, f32),
) -> bool {
    let n = next.len();
    let (cx, cy) = (&cx[..n], &cy[..n]);
    let ((lx, ly, lt), (rx, ry, rt)) = (first(left, n), first(right, n));
    let ((uvx, uvy, uvt), (udx, udy, udt)) = (first(up_v, n), first(up_d, n));
    let ((dvx, dvy, dvt), (ddx, ddy, ddt)) = (first(down_v, n), first(down_d, n));
    let (velocities, masses, fixed) = (&mut velocities[..n], &masses[..n], &fixed[..n]);
    let mut finite = true;
    // A plain loop over equal-length slices, no bound checks and no branches: LLVM vectorizes
    // it to the widest lanes the build has, each lane doing the scalar operations, so every
    // build gives the same bits.
    for i in 0..n {
        let (px, py) = (cx[i], cy[i]);
        let mut fx = lt[i] * (lx[i] - px);
        let mut fy = lt[i] * (ly[i] - py);
        fx += rt[i] * (rx[i] - px);
        fy += rt[i] * (ry[i] - py);
        if UP {
            fx += uvt[i] * (uvx[i] - px);
            fy += uvt[i] * (uvy[i] - py);
            fx += udt[i] * (udx[i] - px);
            fy += udt[i] * (udy[i] - py);
        }
        if DOWN {
            fx += dvt[i] * (dvx[i] - px);
            fy += dvt[i] * (dvy[i] - py);
            fx += ddt[i] * (ddx[i] - px);
            fy += ddt[i] * (ddy[i] - py);
        }
        // Δt/m once for both components: one division per point instead of two (the same
        // bits as Δt·F/m when m = 1).
        let (old, step) = (velocities[i], dt / masses[i]);
        let vx = flush(mu * (old.x + step * fx));
        let vy = flush(mu * (old.y + step * fy));
        let held = fixed[i];
        let (nx, ny) = if held {
            (px, py)
        } else {
            (px + dt * vx, py + dt * vy)
        };
        finite &= nx.is_finite() & ny.is_finite();
        next[i] = Vec2::new(nx, ny);
        velocities[i] = if held { old } else { Vec2::new(vx, vy) };
    }
    finite
}
