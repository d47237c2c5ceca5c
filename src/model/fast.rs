//! The fast seed step for grid lattices: the same model, streamed row by row.
//!
//! On a grid every spring of one row and orientation joins two contiguous runs of points (see
//! [`GridLayout`]), so the step can be written as loops over contiguous slices that LLVM turns
//! into SIMD code, with no gather and no scatter:
//!
//! 1. **Spring pass** ([`FastGrid::spring_jobs`]): for each spring, the strain test and breaking
//!    exactly as the model says, then the spring's tension per unit length
//!    `t = k(ℓ − L)/ℓ` (zero for a dead spring) is stored, and its rest length shrinks
//!    (`L ← L + Δt·s·(αL0 − L)`, fused into the same loop: the shrink does not depend on the
//!    forces, so the result is unchanged).
//! 2. **Point pass** ([`FastGrid::point_jobs`]): each point sums `t·(x_n − x)` over its up to
//!    six neighbours in a fixed order (left, right, up, up-diagonal, down, down-diagonal) and
//!    integrates `v ← μ(v + Δt·F/m)`, `x ← x + Δt·v` into a second position buffer, which then
//!    becomes the current one.
//!
//! Every value depends only on the state at the start of the step, and each spring's and
//! point's arithmetic is fixed, so the result is bit-identical however the rows are split into
//! bands and whatever the number of threads that runs them. The summation order differs from
//! the plain passes in [`step`](super::step) (which add spring forces in spring order), so the
//! two round differently; crack patterns amplify rounding, so they agree in distribution, not
//! spring by spring.
//!
//! **Denormals.** A velocity component whose magnitude falls below [`VELOCITY_FLUSH`] after
//! integration is set to zero. A settling surface decays its velocities geometrically; without
//! the flush they would sink into the subnormal range, where x86 arithmetic is up to a hundred
//! times slower, long before they stop mattering (1e-30 in model units is far below f32 rounding
//! of any position).

use std::ops::Range;

use glam::Vec2;

use super::lattice::GridLayout;
use super::params::SimParams;
use super::surface::{PointArrays, SpringArrays};

/// Velocity components below this magnitude are flushed to zero by the fast step.
pub const VELOCITY_FLUSH: f32 = 1e-30;

/// Runs a set of independent jobs, in any order and on any threads.
///
/// [`Sequential`] runs them one after the other; the plugin runs them on Bevy's
/// `ComputeTaskPool`.
pub trait BandExecutor {
    /// Runs every job to completion before returning.
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>);
}

/// One job of a fast step: a band of rows.
pub trait BandJob: Send {
    /// Does the job's work.
    fn run(self);
}

/// Runs jobs one after the other on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl BandExecutor for Sequential {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        jobs.for_each(BandJob::run);
    }
}

/// Workspace of the fast step for one grid surface.
#[derive(Clone, Debug)]
pub struct FastGrid {
    layout: GridLayout,
    /// Tension per unit length of each spring, from the last spring pass.
    tension: Vec<f32>,
    /// Positions being written by the point pass.
    next_positions: Vec<Vec2>,
    /// Rows per band, and the number of bands asked for.
    band_rows: usize,
    requested_bands: usize,
    /// Per band: springs that broke in the last spring pass, and a per-spring scratch flag.
    band_breaks: Vec<Vec<u32>>,
    band_flags: Vec<Vec<u8>>,
}

impl FastGrid {
    /// A workspace for a grid of `layout`'s size, its rows split into `bands` bands (at least
    /// 1; more bands than rows are merged).
    pub fn new(layout: GridLayout, bands: usize) -> Self {
        let springs = layout.height.checked_sub(1).map_or(0, |_| {
            layout.row_start(layout.height - 1) + layout.width - 1
        });
        let band_rows = layout.height.div_ceil(bands.max(1)).max(1);
        let band_count = layout.height.div_ceil(band_rows);
        Self {
            layout,
            tension: vec![0.0; springs],
            next_positions: vec![Vec2::ZERO; layout.width * layout.height],
            band_rows,
            requested_bands: bands,
            band_breaks: vec![Vec::new(); band_count],
            band_flags: vec![vec![0; layout.width]; band_count],
        }
    }

    /// The grid's layout.
    pub fn layout(&self) -> GridLayout {
        self.layout
    }

    /// Number of bands the rows are split into (at most the number asked for).
    pub fn bands(&self) -> usize {
        self.band_breaks.len()
    }

    /// Number of bands asked for at construction.
    pub fn requested_bands(&self) -> usize {
        self.requested_bands
    }

    /// One whole fast step: the spring pass, then the point pass. Indices of springs that
    /// broke are pushed onto `broken` in spring order.
    pub fn step(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        broken: &mut Vec<u32>,
        executor: &impl BandExecutor,
    ) {
        self.spring_pass(points, springs, params, broken, executor);
        self.point_pass(points, params, executor);
    }

    /// The spring pass (forces' tensions, breaking, fused shrink) on every band.
    pub fn spring_pass(
        &mut self,
        points: &PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        broken: &mut Vec<u32>,
        executor: &impl BandExecutor,
    ) {
        executor.run_all(self.spring_jobs(&points.positions, springs, params));
        for band in &mut self.band_breaks {
            springs.broken += band.len();
            broken.extend_from_slice(band);
        }
    }

    /// The point pass (force sums and integration) on every band; then the new positions
    /// become current.
    pub fn point_pass(
        &mut self,
        points: &mut PointArrays,
        params: &SimParams,
        executor: &impl BandExecutor,
    ) {
        executor.run_all(self.point_jobs(points, params));
        std::mem::swap(&mut points.positions, &mut self.next_positions);
    }

    /// The spring pass split into one job per band.
    fn spring_jobs<'a>(
        &'a mut self,
        positions: &'a [Vec2],
        springs: &'a mut SpringArrays,
        params: &SimParams,
    ) -> impl Iterator<Item = SpringJob<'a>> + 'a {
        let layout = self.layout;
        let rate = params.dt * params.shrink_rate;
        let band_rows = self.band_rows;
        let total = self.tension.len();
        let mut rest = &mut springs.rest_lengths[..total];
        let mut alive = &mut springs.alive[..total];
        let mut tension = &mut self.tension[..];
        let mut target = &springs.target_lengths[..total];
        let mut stiffness = &springs.stiffness[..total];
        let mut limit = &springs.breaking_strain[..total];
        self.band_breaks
            .iter_mut()
            .zip(self.band_flags.iter_mut())
            .enumerate()
            .map(move |(i, (breaks, flags))| {
                let rows = i * band_rows..((i + 1) * band_rows).min(layout.height);
                let first = layout.row_start(rows.start).min(total);
                let end = layout.row_start(rows.end).min(total);
                let n = end - first;
                let take_mut = |s: &mut &'a mut [f32]| {
                    let (head, tail) = std::mem::take(s).split_at_mut(n);
                    *s = tail;
                    head
                };
                let take = |s: &mut &'a [f32]| {
                    let (head, tail) = s.split_at(n);
                    *s = tail;
                    head
                };
                let (alive_head, alive_tail) = std::mem::take(&mut alive).split_at_mut(n);
                alive = alive_tail;
                breaks.clear();
                SpringJob {
                    layout,
                    rows,
                    first,
                    positions,
                    rest: take_mut(&mut rest),
                    tension: take_mut(&mut tension),
                    alive: alive_head,
                    target: take(&mut target),
                    stiffness: take(&mut stiffness),
                    limit: take(&mut limit),
                    rate,
                    breaks,
                    flags,
                }
            })
    }

    /// The point pass split into one job per band.
    fn point_jobs<'a>(
        &'a mut self,
        points: &'a mut PointArrays,
        params: &SimParams,
    ) -> impl Iterator<Item = PointJob<'a>> + 'a {
        let layout = self.layout;
        let (dt, mu) = (params.dt, params.damping);
        let width = layout.width;
        let (band_rows, height) = (self.band_rows, layout.height);
        let positions = &points.positions[..];
        let tension = &self.tension[..];
        let masses = &points.masses[..];
        let fixed = &points.fixed[..];
        let mut next = &mut self.next_positions[..];
        let mut velocities = &mut points.velocities[..];
        (0..self.band_breaks.len()).map(move |i| {
            let rows = i * band_rows..((i + 1) * band_rows).min(height);
            let n = rows.len() * width;
            let (next_head, next_tail) = std::mem::take(&mut next).split_at_mut(n);
            next = next_tail;
            let (vel_head, vel_tail) = std::mem::take(&mut velocities).split_at_mut(n);
            velocities = vel_tail;
            PointJob {
                layout,
                rows,
                positions,
                tension,
                masses,
                fixed,
                next: next_head,
                velocities: vel_head,
                dt,
                mu,
            }
        })
    }
}

/// The spring pass over one band of rows.
pub struct SpringJob<'a> {
    layout: GridLayout,
    rows: Range<usize>,
    /// Index of the band's first spring.
    first: usize,
    positions: &'a [Vec2],
    rest: &'a mut [f32],
    tension: &'a mut [f32],
    alive: &'a mut [bool],
    target: &'a [f32],
    stiffness: &'a [f32],
    limit: &'a [f32],
    rate: f32,
    breaks: &'a mut Vec<u32>,
    flags: &'a mut Vec<u8>,
}

impl BandJob for SpringJob<'_> {
    fn run(self) {
        let SpringJob {
            layout,
            rows,
            first,
            positions,
            rest,
            tension,
            alive,
            target,
            stiffness,
            limit,
            rate,
            breaks,
            flags,
        } = self;
        let w = layout.width;
        for r in rows {
            let row = &positions[r * w..(r + 1) * w];
            let mut runs: [(usize, &[Vec2], &[Vec2]); 3] = [(0, &[], &[]); 3];
            runs[0] = (layout.horizontal(r, 0), &row[..w - 1], &row[1..]);
            let mut count = 1;
            if r + 1 < layout.height {
                let up = &positions[(r + 1) * w..(r + 2) * w];
                runs[1] = (layout.vertical(r, 0), row, up);
                runs[2] = if r % 2 == 0 {
                    (layout.diagonal(r, 0), &row[1..], &up[..w - 1])
                } else {
                    (layout.diagonal(r, 0), &row[..w - 1], &up[1..])
                };
                count = 3;
            }
            for &(start, a, b) in &runs[..count] {
                let local = start - first;
                let range = local..local + a.len();
                let flags = &mut flags[..a.len()];
                let any = spring_run(
                    a,
                    b,
                    &mut rest[range.clone()],
                    &mut tension[range.clone()],
                    &mut alive[range.clone()],
                    &target[range.clone()],
                    &stiffness[range.clone()],
                    &limit[range.clone()],
                    rate,
                    flags,
                );
                if any {
                    breaks.extend(
                        flags
                            .iter()
                            .enumerate()
                            .filter(|&(_, &f)| f != 0)
                            .map(|(i, _)| (start + i) as u32),
                    );
                }
            }
        }
    }
}

/// One contiguous run of springs from points `a[i]` to `b[i]`; returns whether any broke (and
/// flags them).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn spring_run(
    a: &[Vec2],
    b: &[Vec2],
    rest: &mut [f32],
    tension: &mut [f32],
    alive: &mut [bool],
    target: &[f32],
    stiffness: &[f32],
    limit: &[f32],
    rate: f32,
    flags: &mut [u8],
) -> bool {
    let n = a.len();
    let (b, rest, tension, alive) = (&b[..n], &mut rest[..n], &mut tension[..n], &mut alive[..n]);
    let (target, stiffness, limit, flags) =
        (&target[..n], &stiffness[..n], &limit[..n], &mut flags[..n]);
    let mut any = false;
    for i in 0..n {
        let d = b[i] - a[i];
        let l = (d.x * d.x + d.y * d.y).sqrt();
        let r = rest[i];
        let strain = (l - r) / r;
        let was = alive[i];
        let breaks = was & (strain >= limit[i]);
        let live = was & !breaks;
        tension[i] = if live & (l > 0.0) {
            stiffness[i] * (l - r) / l
        } else {
            0.0
        };
        alive[i] = live;
        flags[i] = breaks as u8;
        any |= breaks;
        rest[i] = r + rate * (target[i] - r);
    }
    any
}

/// The point pass over one band of rows.
pub struct PointJob<'a> {
    layout: GridLayout,
    rows: Range<usize>,
    positions: &'a [Vec2],
    tension: &'a [f32],
    masses: &'a [f32],
    fixed: &'a [bool],
    /// The band's slice of the new positions.
    next: &'a mut [Vec2],
    /// The band's slice of the velocities.
    velocities: &'a mut [Vec2],
    dt: f32,
    mu: f32,
}

/// Neighbour terms of one row: positions and tensions, each indexed by column, already
/// shifted so that index `c` is the neighbour of point `c` (see [`PointJob::run`]).
struct Side<'a> {
    vertical: (&'a [Vec2], &'a [f32]),
    diagonal: (&'a [Vec2], &'a [f32]),
}

impl<'a> Side<'a> {
    /// The interior columns' neighbours in row `rowp` (above or below) with the tensions `tv`
    /// of the vertical springs and `td` of the diagonals that reach it.
    fn shifted(rowp: &'a [Vec2], tv: &'a [f32], td: &'a [f32], even: bool) -> Self {
        let w = rowp.len();
        let n = w - 2;
        let diagonal = if even {
            (&rowp[..n], &td[..n])
        } else {
            (&rowp[2..], &td[1..])
        };
        Self {
            vertical: (&rowp[1..w - 1], &tv[1..w - 1]),
            diagonal,
        }
    }
}

impl BandJob for PointJob<'_> {
    fn run(self) {
        let layout = self.layout;
        let (w, h) = (layout.width, layout.height);
        let band_start = self.rows.start * w;
        for r in self.rows.clone() {
            let p = &self.positions[r * w..(r + 1) * w];
            let t = self.tension;
            let th = &t[layout.horizontal(r, 0)..layout.horizontal(r, 0) + w - 1];
            // Even rows' diagonals lean left (neighbour column c − 1), odd rows' lean right.
            let even = r % 2 == 0;
            let up = (r + 1 < h).then(|| {
                let pu = &self.positions[(r + 1) * w..(r + 2) * w];
                let tv = &t[layout.vertical(r, 0)..layout.vertical(r, 0) + w];
                let td = &t[layout.diagonal(r, 0)..layout.diagonal(r, 0) + w - 1];
                (pu, tv, td)
            });
            let down = (r > 0).then(|| {
                let pd = &self.positions[(r - 1) * w..r * w];
                let tv = &t[layout.vertical(r - 1, 0)..layout.vertical(r - 1, 0) + w];
                let td = &t[layout.diagonal(r - 1, 0)..layout.diagonal(r - 1, 0) + w - 1];
                (pd, tv, td)
            });
            let local = r * w - band_start;
            let out = RowOut {
                next: &mut self.next[local..local + w],
                velocities: &mut self.velocities[local..local + w],
                masses: &self.masses[r * w..(r + 1) * w],
                fixed: &self.fixed[r * w..(r + 1) * w],
                dt: self.dt,
                mu: self.mu,
            };
            point_row(p, th, up, down, even, out);
        }
    }
}

/// Per-point outputs and inputs of the integration of one row.
struct RowOut<'a> {
    next: &'a mut [Vec2],
    velocities: &'a mut [Vec2],
    masses: &'a [f32],
    fixed: &'a [bool],
    dt: f32,
    mu: f32,
}

impl RowOut<'_> {
    /// Integrates point `c` under force `f`.
    #[inline(always)]
    fn integrate(&mut self, c: usize, p: Vec2, f: Vec2) {
        let v = self.mu * (self.velocities[c] + self.dt * f / self.masses[c]);
        let v = Vec2::new(flush(v.x), flush(v.y));
        let free = !self.fixed[c];
        self.next[c] = if free { p + self.dt * v } else { p };
        self.velocities[c] = if free { v } else { self.velocities[c] };
    }
}

#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < VELOCITY_FLUSH { 0.0 } else { x }
}

type RowSide<'a> = Option<(&'a [Vec2], &'a [f32], &'a [f32])>;

/// Sums the forces on every point of one row and integrates them.
fn point_row(
    p: &[Vec2],
    th: &[f32],
    up: RowSide<'_>,
    down: RowSide<'_>,
    even: bool,
    mut out: RowOut<'_>,
) {
    let w = p.len();
    // The force on point c, with every bound checked: used for the first and last column.
    let force_at = |c: usize| {
        let pc = p[c];
        let mut f = Vec2::ZERO;
        if c > 0 {
            f += th[c - 1] * (p[c - 1] - pc);
        }
        if c + 1 < w {
            f += th[c] * (p[c + 1] - pc);
        }
        for (rowp, tv, td) in [up, down].into_iter().flatten() {
            f += tv[c] * (rowp[c] - pc);
            if even && c > 0 {
                f += td[c - 1] * (rowp[c - 1] - pc);
            } else if !even && c + 1 < w {
                f += td[c] * (rowp[c + 1] - pc);
            }
        }
        f
    };
    for c in [0, w - 1] {
        if c < w {
            out.integrate(c, p[c], force_at(c));
        }
        if w == 1 {
            break;
        }
    }
    if w <= 2 {
        return;
    }
    // Interior columns 1..w−1, shifted so that index i is column i + 1 and every neighbour is
    // at the same index of a shifted slice: no bound checks, so LLVM can vectorize.
    let n = w - 2;
    let centre = &p[1..w - 1];
    let left = (&p[..n], &th[..n]);
    let right = (&p[2..], &th[1..]);
    let up = up.map(|(rowp, tv, td)| Side::shifted(rowp, tv, td, even));
    let down = down.map(|(rowp, tv, td)| Side::shifted(rowp, tv, td, even));
    let mut interior = RowOut {
        next: &mut out.next[1..w - 1],
        velocities: &mut out.velocities[1..w - 1],
        masses: &out.masses[1..w - 1],
        fixed: &out.fixed[1..w - 1],
        dt: out.dt,
        mu: out.mu,
    };
    match (up, down) {
        (Some(u), Some(d)) => {
            interior_row::<true, true>(centre, left, right, &u, &d, &mut interior)
        }
        (Some(u), None) => interior_row::<true, false>(centre, left, right, &u, &u, &mut interior),
        (None, Some(d)) => interior_row::<false, true>(centre, left, right, &d, &d, &mut interior),
        (None, None) => {
            let none = Side {
                vertical: (centre, &th[..n]),
                diagonal: (centre, &th[..n]),
            };
            interior_row::<false, false>(centre, left, right, &none, &none, &mut interior)
        }
    }
}

/// The interior of one row; `UP` and `DOWN` say which neighbour rows exist.
#[inline(always)]
fn interior_row<const UP: bool, const DOWN: bool>(
    centre: &[Vec2],
    left: (&[Vec2], &[f32]),
    right: (&[Vec2], &[f32]),
    up: &Side<'_>,
    down: &Side<'_>,
    out: &mut RowOut<'_>,
) {
    let n = centre.len();
    let (lp, lt) = (&left.0[..n], &left.1[..n]);
    let (rp, rt) = (&right.0[..n], &right.1[..n]);
    let (uvp, uvt) = (&up.vertical.0[..n], &up.vertical.1[..n]);
    let (udp, udt) = (&up.diagonal.0[..n], &up.diagonal.1[..n]);
    let (dvp, dvt) = (&down.vertical.0[..n], &down.vertical.1[..n]);
    let (ddp, ddt) = (&down.diagonal.0[..n], &down.diagonal.1[..n]);
    for i in 0..n {
        let pc = centre[i];
        let mut f = lt[i] * (lp[i] - pc);
        f += rt[i] * (rp[i] - pc);
        if UP {
            f += uvt[i] * (uvp[i] - pc);
            f += udt[i] * (udp[i] - pc);
        }
        if DOWN {
            f += dvt[i] * (dvp[i] - pc);
            f += ddt[i] * (ddp[i] - pc);
        }
        out.integrate(i, pc, f);
    }
}
