//! The point half of the fast step: each point of a row sums `t·(x_n − x)` over its up to six
//! neighbours in a fixed order (left, right, up, up-diagonal, down, down-diagonal) and
//! integrates `v ← μ(v + Δt·F/m)`, `x ← x + Δt·v`.

use std::ops::Range;

use glam::Vec2;

use super::VELOCITY_FLUSH;

/// One row of points as x and y lanes.
#[derive(Clone, Copy)]
pub(super) struct Lanes<'a> {
    pub x: &'a [f32],
    pub y: &'a [f32],
}

impl<'a> Lanes<'a> {
    pub(super) fn range(self, r: Range<usize>) -> Self {
        Self {
            x: &self.x[r.clone()],
            y: &self.y[r],
        }
    }
}

/// A neighbour row (above or below) as seen from a row: its points, the tensions of the
/// vertical springs to it and of the diagonals to it.
#[derive(Clone, Copy)]
pub(super) struct Neighbours<'a> {
    pub row: Lanes<'a>,
    pub vertical: &'a [f32],
    pub diagonal: &'a [f32],
}

/// Per-point outputs (new position and velocity lanes) and inputs of the integration of
/// one row.
pub(super) struct RowOut<'a> {
    pub x: &'a mut [f32],
    pub y: &'a mut [f32],
    pub vx: &'a mut [f32],
    pub vy: &'a mut [f32],
    pub old_vx: &'a [f32],
    pub old_vy: &'a [f32],
    pub masses: &'a [f32],
    pub fixed: &'a [bool],
    pub dt: f32,
    pub mu: f32,
}

impl RowOut<'_> {
    /// Integrates point `c` at `p` under force `f` into the output lanes.
    #[inline(always)]
    fn integrate(&mut self, c: usize, p: Vec2, f: Vec2) {
        let v = Vec2::new(self.old_vx[c], self.old_vy[c]);
        let (next, v) = integrate_point(p, v, f, self.masses[c], self.fixed[c], self.dt, self.mu);
        (self.x[c], self.y[c], self.vx[c], self.vy[c]) = (next.x, next.y, v.x, v.y);
    }

    /// The same row from column `start` on, `n` columns.
    fn columns(&mut self, start: usize, n: usize) -> RowOut<'_> {
        let r = start..start + n;
        RowOut {
            x: &mut self.x[r.clone()],
            y: &mut self.y[r.clone()],
            vx: &mut self.vx[r.clone()],
            vy: &mut self.vy[r.clone()],
            old_vx: &self.old_vx[r.clone()],
            old_vy: &self.old_vy[r.clone()],
            masses: &self.masses[r.clone()],
            fixed: &self.fixed[r],
            dt: self.dt,
            mu: self.mu,
        }
    }
}

/// The new position and velocity of a point at `p` with velocity `v` under force `f`:
/// `v ← μ(v + Δt·F/m)` (flushed, see [`VELOCITY_FLUSH`]), `x ← x + Δt·v`; a fixed point keeps
/// both.
#[inline(always)]
fn integrate_point(
    p: Vec2,
    v: Vec2,
    f: Vec2,
    m: f32,
    fixed: bool,
    dt: f32,
    mu: f32,
) -> (Vec2, Vec2) {
    let moved = mu * (v + dt * f / m);
    let moved = Vec2::new(flush(moved.x), flush(moved.y));
    if fixed {
        (p, v)
    } else {
        (p + dt * moved, moved)
    }
}

#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < VELOCITY_FLUSH { 0.0 } else { x }
}

/// The term `t·(x_n − x)` of one spring on a point at `(px, py)`.
#[inline(always)]
fn pull(t: f32, nx: f32, ny: f32, px: f32, py: f32) -> Vec2 {
    Vec2::new(t * (nx - px), t * (ny - py))
}

/// Sums the forces on every point of one row and integrates them.
#[inline(always)]
pub(super) fn point_row(
    p: Lanes<'_>,
    th: &[f32],
    up: Option<Neighbours<'_>>,
    down: Option<Neighbours<'_>>,
    even: bool,
    out: RowOut<'_>,
) {
    let w = p.x.len();
    // The force on point c with every bound checked, in the same order as the interior loop:
    // left, right, up, up-diagonal, down, down-diagonal. Used for the first and last column.
    let force_at = |c: usize| {
        let (px, py) = (p.x[c], p.y[c]);
        let mut f = Vec2::ZERO;
        if c > 0 {
            f += pull(th[c - 1], p.x[c - 1], p.y[c - 1], px, py);
        }
        if c + 1 < w {
            f += pull(th[c], p.x[c + 1], p.y[c + 1], px, py);
        }
        for n in [up, down].into_iter().flatten() {
            f += pull(n.vertical[c], n.row.x[c], n.row.y[c], px, py);
            if even && c > 0 {
                f += pull(n.diagonal[c - 1], n.row.x[c - 1], n.row.y[c - 1], px, py);
            } else if !even && c + 1 < w {
                f += pull(n.diagonal[c], n.row.x[c + 1], n.row.y[c + 1], px, py);
            }
        }
        f
    };
    let mut out = out;
    let edges: &[usize] = if w == 1 { &[0] } else { &[0, w - 1] };
    for &c in edges {
        out.integrate(c, Vec2::new(p.x[c], p.y[c]), force_at(c));
    }
    if w <= 2 {
        return;
    }
    // Interior columns 1..w−1, shifted so that index i is column i + 1 and every neighbour is
    // at the same index of a shifted slice, every slice cut to the same length: no bound
    // checks, so LLVM can vectorize.
    let n = w - 2;
    let inner = 1..w - 1;
    let centre = p.range(inner.clone());
    let left = (p.range(0..n), &th[..n]);
    let right = (p.range(2..w), &th[1..]);
    let up = up.map(|nb| shift(nb, even));
    let down = down.map(|nb| shift(nb, even));
    let _ = inner;
    let out = out.columns(1, n);
    let terms = Interior {
        centre,
        left,
        right,
    };
    match (up, down) {
        (Some(u), Some(d)) => terms.run::<true, true>(u, d, out),
        (Some(u), None) => terms.run::<true, false>(u, u, out),
        (None, Some(d)) => terms.run::<false, true>(d, d, out),
        (None, None) => {
            let none = ((left.0, left.1), (left.0, left.1));
            terms.run::<false, false>(none, none, out)
        }
    }
}

/// A neighbour row's `(vertical, diagonal)` terms for the interior columns: each the points
/// and the tensions, shifted so that index `i` belongs to column `i + 1`.
type Shifted<'a> = ((Lanes<'a>, &'a [f32]), (Lanes<'a>, &'a [f32]));

/// The [`Shifted`] terms of neighbour row `nb` (diagonals lean left on even rows).
fn shift(nb: Neighbours<'_>, even: bool) -> Shifted<'_> {
    let w = nb.row.x.len();
    let n = w - 2;
    let diagonal = if even {
        (nb.row.range(0..n), &nb.diagonal[..n])
    } else {
        (nb.row.range(2..w), &nb.diagonal[1..])
    };
    ((nb.row.range(1..w - 1), &nb.vertical[1..w - 1]), diagonal)
}

/// The first `n` points and tensions of a term.
#[inline(always)]
fn cut<'a>((lanes, t): (Lanes<'a>, &'a [f32]), n: usize) -> (&'a [f32], &'a [f32], &'a [f32]) {
    (&lanes.x[..n], &lanes.y[..n], &t[..n])
}

/// The interior columns of one row: the point itself and its left and right terms.
struct Interior<'a> {
    centre: Lanes<'a>,
    left: (Lanes<'a>, &'a [f32]),
    right: (Lanes<'a>, &'a [f32]),
}

impl Interior<'_> {
    /// Sums the forces and integrates; `UP` and `DOWN` say which neighbour rows exist.
    #[inline(always)]
    fn run<const UP: bool, const DOWN: bool>(
        &self,
        up: Shifted<'_>,
        down: Shifted<'_>,
        out: RowOut<'_>,
    ) {
        let n = self.centre.x.len();
        let (cx, cy) = (&self.centre.x[..n], &self.centre.y[..n]);
        let (lx, ly, lt) = cut(self.left, n);
        let (rx, ry, rt) = cut(self.right, n);
        let (uvx, uvy, uvt) = cut(up.0, n);
        let (udx, udy, udt) = cut(up.1, n);
        let (dvx, dvy, dvt) = cut(down.0, n);
        let (ddx, ddy, ddt) = cut(down.1, n);
        let (nx, ny, nvx, nvy) = (
            &mut out.x[..n],
            &mut out.y[..n],
            &mut out.vx[..n],
            &mut out.vy[..n],
        );
        let (ovx, ovy) = (&out.old_vx[..n], &out.old_vy[..n]);
        let (masses, fixed) = (&out.masses[..n], &out.fixed[..n]);
        let (dt, mu) = (out.dt, out.mu);
        // A plain loop over equal-length slices, no bound checks and no branches: LLVM
        // vectorizes it to the widest lanes the build has (8 with AVX2), each lane doing the
        // scalar operations, so every build gives the same bits.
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
            let (ovx_i, ovy_i, m) = (ovx[i], ovy[i], masses[i]);
            let vx = flush(mu * (ovx_i + dt * fx / m));
            let vy = flush(mu * (ovy_i + dt * fy / m));
            let held = fixed[i];
            nx[i] = if held { px } else { px + dt * vx };
            ny[i] = if held { py } else { py + dt * vy };
            nvx[i] = if held { ovx_i } else { vx };
            nvy[i] = if held { ovy_i } else { vy };
        }
    }
}
