//! Periodic (torus) lattices: the separation of two points on a plane that repeats every period,
//! and the springs and triangles of a grid whose rows and columns wrap around.
//!
//! A periodic grid of `W`×`H` points at spacing `a` repeats every `(W·a, H·a·√3/2)`: point
//! `(W − 1, r)` is joined to `(0, r)` and row `H − 1` to row 0, so every point has six
//! neighbours and a pattern grown on it tiles seamlessly. `H` is even, so the half-spacing
//! shift of odd rows continues across the wrap.

use bevy::math::{DVec2, Vec2};

/// The fewest points per side of a periodic grid: below four, a spring and its wrapped copy
/// could join the same two points, or a spring could reach half a period.
pub const MIN_PERIODIC_SIDE: usize = 4;

/// `d` reduced by whole periods to the nearest copy (the minimum image): the vector from a
/// point to the closest periodic copy of another. Springs of a periodic lattice are shorter
/// than half a period, so on a spring this is the spring's own vector.
#[inline]
pub fn min_image(d: Vec2, period: Vec2) -> Vec2 {
    d - period * (d / period).round()
}

/// [`min_image`] in double precision, for the solvers that work in `f64`.
///
/// Within a quarter period on both axes the rounding is zero and `d` comes back as it is, so
/// most springs skip it (without SSE4.1, `round` is a library call).
#[inline]
pub fn min_image_f64(d: DVec2, period: DVec2) -> DVec2 {
    if d.x.abs() < 0.25 * period.x && d.y.abs() < 0.25 * period.y {
        return d;
    }
    d - period * (d / period).round()
}

/// The vector from `a` to `b`: `b − a`, or its minimum image when the plane has a `period`.
#[inline]
pub fn separation(a: Vec2, b: Vec2, period: Option<Vec2>) -> Vec2 {
    match period {
        Some(p) => min_image(b - a, p),
        None => b - a,
    }
}

/// `true` when a `width`×`height` grid can wrap: at least [`MIN_PERIODIC_SIDE`] points per
/// side, and an even number of rows.
pub fn periodic_size_ok(width: usize, height: usize) -> bool {
    width >= MIN_PERIODIC_SIDE && height >= MIN_PERIODIC_SIDE && height.is_multiple_of(2)
}

/// The springs and triangles of a periodic `w`×`h` grid (see [`periodic_size_ok`]), pushed onto
/// the given vectors: row by row, `w` horizontal springs `(c, r)`–`(c+1, r)`, `w` springs
/// `(c, r)`–`(c, r+1)` and `w` diagonals (indices modulo `w` and `h`), as the open grid orders
/// them; then two triangles per point, with their springs.
pub(crate) fn periodic_grid(
    w: usize,
    h: usize,
    springs: &mut Vec<[u32; 2]>,
    triangles: &mut Vec<[u32; 3]>,
    triangle_springs: &mut Vec<[u32; 3]>,
) {
    let id = |c: usize, r: usize| ((r % h) * w + c % w) as u32;
    for r in 0..h {
        for c in 0..w {
            springs.push([id(c, r), id(c + 1, r)]);
        }
        for c in 0..w {
            springs.push([id(c, r), id(c, r + 1)]);
        }
        for c in 0..w {
            // As in the open grid: on even rows the diagonal runs from (c+1, r) up-left to
            // (c, r+1); odd rows mirror it, (c, r) to (c+1, r+1).
            springs.push(if r % 2 == 0 {
                [id(c + 1, r), id(c, r + 1)]
            } else {
                [id(c, r), id(c + 1, r + 1)]
            });
        }
    }
    let row = |r: usize| (r % h) * 3 * w;
    let horizontal = |c: usize, r: usize| (row(r) + c % w) as u32;
    let vertical = |c: usize, r: usize| (row(r) + w + c % w) as u32;
    let diagonal = |c: usize, r: usize| (row(r) + 2 * w + c % w) as u32;
    for r in 0..h {
        for c in 0..w {
            let corners = [id(c, r), id(c + 1, r), id(c, r + 1), id(c + 1, r + 1)];
            let cell = CellSprings {
                bottom: horizontal(c, r),
                top: horizontal(c, r + 1),
                left: vertical(c, r),
                right: vertical(c + 1, r),
                diagonal: diagonal(c, r),
            };
            push_cell_triangles(r, corners, cell, triangles, triangle_springs);
        }
    }
}

/// The springs around one cell of a grid (between points `(c, r)`, `(c+1, r)`, `(c, r+1)` and
/// `(c+1, r+1)`), by their index.
pub(crate) struct CellSprings {
    /// `(c, r)`–`(c+1, r)`.
    pub bottom: u32,
    /// `(c, r+1)`–`(c+1, r+1)`.
    pub top: u32,
    /// `(c, r)`–`(c, r+1)`.
    pub left: u32,
    /// `(c+1, r)`–`(c+1, r+1)`.
    pub right: u32,
    /// The cell's diagonal.
    pub diagonal: u32,
}

/// Pushes the two triangles of the cell of row `r` with corners `[a, b, cc, d]` (`(c, r)`,
/// `(c+1, r)`, `(c, r+1)`, `(c+1, r+1)`), counter-clockwise, with their springs in corner order
/// (spring `e` joins corners `e` and `e + 1`): on even rows the diagonal is b–cc, on odd rows
/// a–d. Shared by open and periodic grids.
pub(crate) fn push_cell_triangles(
    r: usize,
    [a, b, cc, d]: [u32; 4],
    s: CellSprings,
    triangles: &mut Vec<[u32; 3]>,
    triangle_springs: &mut Vec<[u32; 3]>,
) {
    if r.is_multiple_of(2) {
        triangles.push([a, b, cc]);
        triangle_springs.push([s.bottom, s.diagonal, s.left]);
        triangles.push([b, d, cc]);
        triangle_springs.push([s.right, s.top, s.diagonal]);
    } else {
        triangles.push([a, b, d]);
        triangle_springs.push([s.bottom, s.right, s.diagonal]);
        triangles.push([a, d, cc]);
        triangle_springs.push([s.diagonal, s.top, s.left]);
    }
}
